use std::f64::consts::FRAC_PI_2;

use super::*;

/// Franka's modified-DH parameters `(a_{i−1}, d_i, α_{i−1})`, joints 1–7:
/// the reference the descriptions' joint origins are checked against.
const DH: [(f64, f64, f64); DOF] = [
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -FRAC_PI_2),
    (0.0, 0.316, FRAC_PI_2),
    (0.0825, 0.0, FRAC_PI_2),
    (-0.0825, 0.384, -FRAC_PI_2),
    (0.0, 0.0, FRAC_PI_2),
    (0.088, 0.0, FRAC_PI_2),
];

/// `RotX(α)·TransX(a)·RotZ(θ)·TransZ(d)`, as the definition writes it.
fn dh(a: f64, d: f64, alpha: f64, theta: f64) -> Isometry3<f64> {
    let rx = Isometry3::rotation(Vector3::x() * alpha);
    let rz = Isometry3::rotation(Vector3::z() * theta);
    rx * Isometry3::translation(a, 0.0, 0.0) * rz * Isometry3::translation(0.0, 0.0, d)
}

fn lcg(seed: u64) -> impl FnMut() -> f64 {
    let mut x = seed;
    move || {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (x >> 11) as f64 / (1u64 << 53) as f64
    }
}

#[test]
fn forward_kinematics_from_the_urdf_equals_the_dh_chain() {
    for robot in [Robot::fr3(), Robot::panda()] {
        let mut next = lcg(12345);
        let l = robot.limits;
        for _ in 0..1000 {
            let q: Joints =
                std::array::from_fn(|i| l.q_min[i] + (l.q_max[i] - l.q_min[i]) * next());
            let mut t = Isometry3::identity();
            let frames = robot.link_frames(&q);
            for (i, &(a, d, alpha)) in DH.iter().enumerate() {
                t *= dh(a, d, alpha, q[i]);
                let f = frames[i];
                assert!(
                    (t.translation.vector - f.translation.vector).norm() < 1e-9,
                    "{} link {} {q:?}",
                    robot.name,
                    i + 1
                );
                assert!(
                    t.rotation.angle_to(&f.rotation) < 1e-9,
                    "{} {i} {q:?}",
                    robot.name
                );
            }
            // flange 0.107 along z; TCP 0.1034 further, turned −45° about z
            let flange = t * Isometry3::translation(0.0, 0.0, 0.107);
            let tcp = flange
                * Isometry3::from_parts(
                    Translation3::new(0.0, 0.0, 0.1034),
                    UnitQuaternion::from_axis_angle(
                        &Vector3::z_axis(),
                        -std::f64::consts::FRAC_PI_4,
                    ),
                );
            let got = robot.tcp(&q);
            assert!((got.translation.vector - tcp.translation.vector).norm() < 1e-9);
            assert!(got.rotation.angle_to(&tcp.rotation) < 1e-9);
        }
    }
}

#[test]
fn the_shipped_descriptions_carry_the_published_limits() {
    let fr3 = Robot::fr3();
    assert_eq!(fr3.name, "fr3");
    assert_eq!(fr3.limits.q_min[5], 0.5445);
    assert_eq!(fr3.limits.q_max[3], -0.1518);
    assert_eq!(
        fr3.limits.dq_max,
        [2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26]
    );
    assert_eq!(fr3.limits.ddq_max, [10.0; DOF]);
    assert_eq!(fr3.limits.dddq_max, [5000.0; DOF]);
    let panda = Robot::panda();
    assert_eq!(
        panda.limits.q_max,
        [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
    );
    assert_eq!(
        panda.limits.ddq_max,
        [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]
    );
    for r in [fr3, panda] {
        assert!(r.notes.is_empty(), "{:?}", r.notes);
        assert_eq!(r.finger_max, 0.04);
        assert_eq!(r.ready, FRANKA_READY, "{}", r.name);
        assert_eq!(r.limit_violation(&r.ready), None);
        // Franka's ready pose: the TCP at (0.3069, 0, 0.4869), pointing down.
        let t = r.tcp(&r.ready);
        assert!((t.translation.vector - Vector3::new(0.3069, 0.0, 0.4869)).norm() < 1e-3);
        assert!((t.rotation * Vector3::z() - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-6);
    }
    let mut q = fr3.ready;
    q[5] = 0.3;
    assert_eq!(fr3.limit_violation(&q), Some((5, 0.3, 0.5445, 4.5169)));
}

#[test]
fn every_link_the_hand_and_both_fingers_have_collision_geometry() {
    let r = Robot::fr3();
    let names: Vec<&str> = r.parts.iter().map(|p| p.name.as_str()).collect();
    for want in [
        "link0",
        "link1",
        "link2",
        "link3",
        "link4",
        "link5",
        "link6",
        "link7",
        "hand",
        "leftfinger",
        "rightfinger",
    ] {
        assert!(names.contains(&want), "{want} missing from {names:?}");
    }
    let role = |n: &str| r.parts.iter().find(|p| p.name == n).map(|p| p.role);
    assert_eq!(role("link0"), Some(Role::Base));
    assert_eq!(role("link4"), Some(Role::Link(4)));
    assert_eq!(role("hand"), Some(Role::Hand));
    assert_eq!(role("leftfinger"), Some(Role::Finger));
    // The hand body: 20.4 cm along the finger axis, 6.3 cm across.
    let hand = r.parts.iter().find(|p| p.name == "hand").expect("hand");
    assert!(matches!(
        hand.shapes[0].1,
        Shape::Cuboid { half } if (half.y - 0.102).abs() < 1e-12 && (half.x - 0.0315).abs() < 1e-12
    ));
}

#[test]
fn the_fingers_open_along_the_tcp_y_axis_to_the_commanded_width() {
    let r = Robot::fr3();
    let q = r.ready;
    let anchors = r.anchors(&q);
    let tcp = r.tcp(&q);
    for opening in [0.0, 0.03, 0.08] {
        for (name, sign) in [("leftfinger", 1.0), ("rightfinger", -1.0)] {
            let p = r.parts.iter().find(|p| p.name == name).expect("finger");
            let at = tcp.inverse() * r.part_pose(p, &anchors, opening);
            // the finger frame: opening/2 along the TCP's y, 4.5 cm above it
            let v = at.translation.vector;
            assert!(
                (v.y - sign * opening / 2.0).abs() < 1e-9,
                "{name} {opening} {v:?}"
            );
            assert!(
                v.x.abs() < 1e-9 && (v.z + 0.045).abs() < 1e-9,
                "{name} {v:?}"
            );
        }
    }
}

const MINIMAL_ARM: &str = r#"<?xml version="1.0"?>
<robot name="arm">
  <link name="a_link0"/>
  JOINTS
  <link name="a_link7"/>
  <link name="a_hand">HAND</link>
  <joint name="a_hand_joint" type="fixed"><parent link="a_link7"/><child link="a_hand"/><origin xyz="0 0 0.1"/></joint>
  <link name="a_hand_tcp"/>
  <joint name="a_tcp_joint" type="fixed"><parent link="a_hand"/><child link="a_hand_tcp"/><origin xyz="0 0 0.1"/></joint>
  <link name="a_finger"/>
  <joint name="a_finger_joint" type="prismatic"><parent link="a_hand"/><child link="a_finger"/><axis xyz="0 1 0"/><limit lower="0" upper="0.04" velocity="0.1"/></joint>
</robot>"#;

fn arm(joints: usize, limit: &str, hand: &str) -> String {
    let mut j = String::new();
    for i in 1..=joints {
        if i < joints {
            j.push_str(&format!("<link name=\"a_link{i}\"/>"));
        }
        j.push_str(&format!(
            "<joint name=\"a_joint{i}\" type=\"revolute\"><parent link=\"a_link{}\"/>\
             <child link=\"a_link{}\"/><origin xyz=\"0 0 0.1\"/><axis xyz=\"0 0 1\"/>{limit}</joint>",
            i - 1,
            if i == joints { 7 } else { i }
        ));
    }
    MINIMAL_ARM.replace("JOINTS", &j).replace("HAND", hand)
}

fn parse(text: &str) -> Result<Robot, RobotError> {
    Robot::parse(text, Path::new("."), &BTreeMap::new(), "test.urdf")
}

#[test]
fn a_minimal_description_parses_with_notes_for_what_it_leaves_out() {
    let r =
        parse(&arm(7, r#"<limit lower="-1" upper="1" velocity="2"/>"#, "")).expect("minimal arm");
    assert_eq!(r.joint_names[6], "a_joint7");
    assert_eq!(r.limits.ddq_max, [10.0; DOF]);
    assert_eq!(r.notes.len(), 14, "{:?}", r.notes);
    // ready pose kept inside the limits
    assert_eq!(r.limit_violation(&r.ready), None);
    assert!((r.tcp(&[0.0; DOF]).translation.z - 0.9).abs() < 1e-12);
}

#[test]
fn bad_descriptions_are_refused_naming_the_element() {
    let ok = r#"<limit lower="-1" upper="1" velocity="2"/>"#;
    let cases = [
        (arm(6, ok, ""), "robot", "6 revolute joints"),
        (
            arm(7, r#"<limit lower="1" upper="-1" velocity="2"/>"#, ""),
            "joint a_joint1",
            "lower < upper",
        ),
        (
            arm(7, r#"<limit lower="-1" upper="1" velocity="0"/>"#, ""),
            "joint a_joint1",
            "velocity",
        ),
        (
            arm(
                7,
                ok,
                r#"<collision><geometry><box size="0.1 -0.1 0.1"/></geometry></collision>"#,
            ),
            "link a_hand collision 1",
            "box size",
        ),
        (
            arm(
                7,
                ok,
                r#"<collision><geometry><mesh filename="package://missing/hand.stl"/></geometry></collision>"#,
            ),
            "link a_hand collision 1",
            "model.urdf_packages",
        ),
        (
            arm(
                7,
                ok,
                r#"<collision><geometry><mesh filename="meshes/none.stl"/></geometry></collision>"#,
            ),
            "link a_hand collision 1",
            "cannot read",
        ),
        (
            arm(7, ok, "").replace("a_hand_tcp", "a_hand_end"),
            "robot",
            "no TCP link",
        ),
        (
            arm(7, ok, "").replace("type=\"prismatic\"", "type=\"fixed\""),
            "robot",
            "no gripper",
        ),
        (
            "<robot name=\"x\"><link name=\"a\"/>".to_owned(),
            "robot",
            "not a URDF",
        ),
        (
            arm(7, ok, "").replace("<parent link=\"a_link6\"/>", "<parent link=\"a_nowhere\"/>"),
            "joint a_joint7",
            "a_nowhere",
        ),
    ];
    for (text, element, says) in cases {
        let e = parse(&text).expect_err(says);
        assert_eq!(e.element, element, "{e}");
        assert!(e.message.contains(says), "{e}");
        assert!(e.to_string().starts_with("test.urdf: "), "{e}");
    }
}

#[test]
fn package_urls_resolve_through_the_configured_directories() {
    let dir = tempfile::tempdir().expect("tempdir");
    let pkg = dir.path().join("share/my_hand");
    std::fs::create_dir_all(pkg.join("meshes")).expect("mkdir");
    // A 6.3 × 20.4 × 6.6 cm box as an OBJ.
    let mut obj = String::new();
    for k in 0..8 {
        let s = |b: u32, h: f64| if k & (1 << b) != 0 { h } else { -h };
        obj.push_str(&format!(
            "v {} {} {}\n",
            s(0, 0.0315),
            s(1, 0.102),
            s(2, 0.033)
        ));
    }
    obj.push_str("f 1 2 4\nf 1 4 3\nf 5 6 8\nf 5 8 7\n");
    std::fs::write(pkg.join("meshes/hand.obj"), obj).expect("write");
    let text = arm(
        7,
        r#"<limit lower="-1" upper="1" velocity="2" acceleration="5" jerk="100"/>"#,
        r#"<collision><geometry><mesh filename="package://my_hand/meshes/hand.obj" scale="1 1 2"/></geometry></collision>"#,
    );
    // URDF 1.2: the acceleration and jerk attributes count.
    let text = text.replace(
        "<robot name=\"arm\">",
        "<robot name=\"arm\" version=\"1.2\">",
    );
    let urdf = dir.path().join("robot.urdf");
    std::fs::write(&urdf, &text).expect("write");
    let e = Robot::load(
        urdf.to_str().expect("utf8"),
        Path::new("/"),
        &BTreeMap::new(),
    )
    .expect_err("no package");
    assert!(e.message.contains("my_hand"), "{e}");
    let packages = BTreeMap::from([("my_hand".to_owned(), pkg.clone())]);
    let r = Robot::load(urdf.to_str().expect("utf8"), Path::new("/"), &packages).expect("loads");
    assert!(r.notes.is_empty(), "{:?}", r.notes);
    let hand = r.parts.iter().find(|p| p.role == Role::Hand).expect("hand");
    let Shape::Convex { points } = &hand.shapes[0].1 else {
        panic!("{:?}", hand.shapes)
    };
    let top = points.iter().map(|p| p.z).fold(f64::MIN, f64::max);
    assert!((top - 0.066).abs() < 1e-9, "scaled: {top}");
    // A relative path works too, from the URDF's directory.
    let rel = text.replace("package://my_hand/", "share/my_hand/");
    std::fs::write(&urdf, rel).expect("write");
    Robot::load("robot.urdf", dir.path(), &BTreeMap::new()).expect("relative mesh path");
    // builtin names need no file
    assert_eq!(
        Robot::load("panda", Path::new("/nonexistent"), &BTreeMap::new()).map(|r| r.name),
        Ok("panda".into())
    );
    let e = Robot::load("ur5", Path::new("/nonexistent"), &BTreeMap::new()).expect_err("unknown");
    assert!(
        e.message.contains("\"fr3\", \"panda\" or a URDF path"),
        "{e}"
    );
}
