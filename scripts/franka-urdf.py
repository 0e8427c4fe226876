#!/usr/bin/env python3
"""Writes model/robots/fr3.urdf and panda.urdf from Franka's published numbers:
the modified-DH parameters as joint origins, the joint limits, the
self-collision capsules of the links, the bounds of the hand's collision
mesh and the finger boxes. Run from the repository root after changing
any of them; the URDFs are what ProAct reads."""
PI2 = "1.5707963267948966"
def capsule(xyz, direction, r, l):
    # a capsule as a URDF cylinder and two spheres (URDF 1.0 has no capsule)
    rpy = {"z": "0 0 0", "x": "0 %s 0" % PI2, "y": "%s 0 0" % PI2}[direction]
    ax = {"x": 0, "y": 1, "z": 2}[direction]
    out = []
    out.append(f'    <collision>\n      <origin xyz="{xyz[0]:g} {xyz[1]:g} {xyz[2]:g}" rpy="{rpy}"/>\n      <geometry><cylinder radius="{r:g}" length="{l:g}"/></geometry>\n    </collision>')
    for s in (-1, 1):
        p = list(xyz); p[ax] += s * l / 2
        out.append(f'    <collision>\n      <origin xyz="{p[0]:g} {p[1]:g} {p[2]:g}"/>\n      <geometry><sphere radius="{r:g}"/></geometry>\n    </collision>')
    return "\n".join(out)
def box(xyz, size, rpy="0 0 0"):
    return f'    <collision>\n      <origin xyz="{xyz[0]:g} {xyz[1]:g} {xyz[2]:g}" rpy="{rpy}"/>\n      <geometry><box size="{size[0]:g} {size[1]:g} {size[2]:g}"/></geometry>\n    </collision>'

LINK_CAPS = {
 0: [((-0.075, 0, 0.06), "x", 0.06, 0.03)],
 1: [((0, 0, -0.1915), "z", 0.06, 0.283)],
 2: [((0, 0, 0), "z", 0.06, 0.12)],
 3: [((0, 0, -0.145), "z", 0.06, 0.15)],
 4: [((0, 0, 0), "z", 0.06, 0.12)],
 5: [((0, 0, -0.26), "z", 0.06, 0.10), ((0, 0.08, -0.13), "z", 0.025, 0.14)],
 6: [((0, 0, -0.03), "z", 0.05, 0.08)],
 7: [((0, 0, 0.01), "z", 0.04, 0.14), ((0.06, 0, 0.082), "x", 0.03, 0.01)],
}
JOINTS = [  # xyz, rpy
 ("0 0 0.333", "0 0 0"),
 ("0 0 0", f"-{PI2} 0 0"),
 ("0 -0.316 0", f"{PI2} 0 0"),
 ("0.0825 0 0", f"{PI2} 0 0"),
 ("-0.0825 0.384 0", f"-{PI2} 0 0"),
 ("0 0 0", f"{PI2} 0 0"),
 ("0.088 0 0", f"{PI2} 0 0"),
]
ROBOTS = {
 "fr3": dict(
   title="Franka Research 3",
   lower=[-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159],
   upper=[2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159],
   velocity=[2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26],
   acceleration=[10]*7,
   jerk=[5000]*7,
   effort=[87, 87, 87, 87, 12, 12, 12]),
 "panda": dict(
   title="Franka Emika Panda",
   lower=[-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973],
   upper=[2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973],
   velocity=[2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100],
   acceleration=[15, 7.5, 10, 12.5, 15, 20, 20],
   jerk=[7500, 3750, 5000, 6250, 7500, 10000, 10000],
   effort=[87, 87, 87, 87, 12, 12, 12]),
}
FINGER_BOXES = [((0, 0.0185, 0.011), (0.022, 0.015, 0.020), "0 0 0"),
                ((0, 0.0068, 0.0022), (0.022, 0.0088, 0.0038), "0 0 0"),
                ((0, 0.0159, 0.02835), (0.0175, 0.007, 0.0235), "{a} 0 0"),
                ((0, 0.00758, 0.04525), (0.0175, 0.0152, 0.0185), "0 0 0")]
for name, r in ROBOTS.items():
    p = name + "_"
    o = []
    o.append('<?xml version="1.0" encoding="utf-8"?>')
    o.append(f'<!-- The {r["title"]} with the Franka Hand, as ProAct plans for it and judges it.')
    o.append('     Written for ProAct from Franka\'s published kinematics (the modified-DH')
    o.append('     parameters as URDF joint origins), joint limits (position, velocity,')
    o.append('     acceleration and jerk: URDF 1.2 <limit> attributes), and the hand\'s and')
    o.append('     fingers\' published dimensions. Links are collision primitives: each arm')
    o.append('     link\'s capsule as a cylinder with two spheres; the hand body two boxes')
    o.append('     with the bounds of Franka\'s collision mesh of the hand: 20.4 cm along the')
    o.append('     finger axis (y), 6.3 cm across (x) for the first 2 cm below the flange,')
    o.append('     4.2 cm across from there down to 6.6 cm; each finger four boxes.')
    o.append('     No visual meshes: ProAct renders what it checks. -->')
    o.append(f'<robot name="{name}" version="1.2">')
    for i in range(8):
        o.append(f'  <link name="{p}link{i}">')
        for c in LINK_CAPS[i]:
            o.append(capsule(*c))
        o.append('  </link>')
    for j in range(7):
        xyz, rpy = JOINTS[j]
        o.append(f'  <joint name="{p}joint{j+1}" type="revolute">')
        o.append(f'    <parent link="{p}link{j}"/>\n    <child link="{p}link{j+1}"/>')
        o.append(f'    <origin xyz="{xyz}" rpy="{rpy}"/>\n    <axis xyz="0 0 1"/>')
        o.append(f'    <limit lower="{r["lower"][j]}" upper="{r["upper"][j]}" effort="{r["effort"][j]}" velocity="{r["velocity"][j]}" acceleration="{r["acceleration"][j]}" jerk="{r["jerk"][j]}"/>')
        o.append('  </joint>')
    o.append(f'  <link name="{p}link8"/>')
    o.append(f'  <joint name="{p}joint8" type="fixed">\n    <parent link="{p}link7"/>\n    <child link="{p}link8"/>\n    <origin xyz="0 0 0.107" rpy="0 0 0"/>\n  </joint>')
    o.append(f'  <link name="{p}hand">')
    # Franka's collision mesh of the hand: 20.4 cm along the finger axis;
    # 6.3 cm across for the first 2 cm below the flange, 4.2 cm across
    # from there down to 6.6 cm (3.74 cm above the TCP).
    o.append(box((0, 0, 0.01), (0.063, 0.204, 0.02)))
    o.append(box((0, 0, 0.043), (0.042, 0.204, 0.046)))
    o.append('  </link>')
    o.append(f'  <joint name="{p}hand_joint" type="fixed">\n    <parent link="{p}link8"/>\n    <child link="{p}hand"/>\n    <origin xyz="0 0 0" rpy="0 0 -0.7853981633974483"/>\n  </joint>')
    o.append(f'  <link name="{p}hand_tcp"/>')
    o.append(f'  <joint name="{p}hand_tcp_joint" type="fixed">\n    <parent link="{p}hand"/>\n    <child link="{p}hand_tcp"/>\n    <origin xyz="0 0 0.1034" rpy="0 0 0"/>\n  </joint>')
    for side, sgn in (("left", 1), ("right", -1)):
        o.append(f'  <link name="{p}{side}finger">')
        for xyz, size, rpy in FINGER_BOXES:
            a = "0.5235987755982988" if sgn > 0 else "-0.5235987755982988"
            rr = rpy.format(a=a)
            if sgn < 0 and "{a}" in rpy:
                rr = f"{a} 0 3.141592653589793"
            o.append(box(xyz, size, rr))
        o.append('  </link>')
    o.append(f'  <joint name="{p}finger_joint1" type="prismatic">\n    <parent link="{p}hand"/>\n    <child link="{p}leftfinger"/>\n    <origin xyz="0 0 0.0584" rpy="0 0 0"/>\n    <axis xyz="0 1 0"/>\n    <limit lower="0.0" upper="0.04" effort="100" velocity="0.2"/>\n  </joint>')
    o.append(f'  <joint name="{p}finger_joint2" type="prismatic">\n    <parent link="{p}hand"/>\n    <child link="{p}rightfinger"/>\n    <origin xyz="0 0 0.0584" rpy="0 0 3.141592653589793"/>\n    <axis xyz="0 1 0"/>\n    <limit lower="0.0" upper="0.04" effort="100" velocity="0.2"/>\n    <mimic joint="{p}finger_joint1"/>\n  </joint>')
    o.append('</robot>')
    open(f"model/robots/{name}.urdf", "w").write("\n".join(o) + "\n")
