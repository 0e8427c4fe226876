#!/usr/bin/env python3
"""Writes ProAct's built-in object library: model/objects/builtin.toml and
one Wavefront OBJ per kind in model/objects/meshes/. Sizes follow the YCB
objects the paper used (to the centimetre); colours are chosen so that
Lambert-shaded renders stay recognisable. Meshes are in metres, outward
counter-clockwise triangles, centred in x and y with the base on z = 0 (the
library format of contract section 11). Run from the repository root after
changing a shape; the files are what ProAct reads."""
import math
import os

class Mesh:
    def __init__(self):
        self.v, self.t = [], []
    def vertex(self, p):
        self.v.append(tuple(p)); return len(self.v) - 1
    def quad(self, a, b, c, d):
        self.t += [(a, b, c), (a, c, d)]
    def append(self, o):
        base = len(self.v); self.v += o.v
        self.t += [(a + base, b + base, c + base) for a, b, c in o.t]
    def translated(self, d):
        self.v = [(x + d[0], y + d[1], z + d[2]) for x, y, z in self.v]; return self
    def bounds(self):
        return ([min(p[i] for p in self.v) for i in range(3)],
                [max(p[i] for p in self.v) for i in range(3)])
    def centred(self):
        lo, hi = self.bounds()
        return self.translated([-(lo[i] + hi[i]) / 2 for i in range(3)])

def cuboid(size):
    hx, hy, hz = (s / 2 for s in size)
    m = Mesh()
    v = [m.vertex((hx if i & 1 else -hx, hy if i & 2 else -hy, hz if i & 4 else -hz)) for i in range(8)]
    m.quad(v[0], v[2], v[3], v[1]); m.quad(v[4], v[5], v[7], v[6])
    m.quad(v[0], v[1], v[5], v[4]); m.quad(v[2], v[6], v[7], v[3])
    m.quad(v[0], v[4], v[6], v[2]); m.quad(v[1], v[3], v[7], v[5])
    return m

def sphere(r, rings=12):
    seg = 2 * rings
    m = Mesh(); top = m.vertex((0, 0, r)); grid = []
    for i in range(1, rings):
        phi = math.pi * i / rings
        grid.append([m.vertex((r * math.sin(phi) * math.cos(math.tau * j / seg),
                               r * math.sin(phi) * math.sin(math.tau * j / seg),
                               r * math.cos(phi))) for j in range(seg)])
    bottom = m.vertex((0, 0, -r))
    for j in range(seg):
        k = (j + 1) % seg
        m.t.append((top, grid[0][j], grid[0][k])); m.t.append((bottom, grid[-1][k], grid[-1][j]))
    for a, b in zip(grid, grid[1:]):
        for j in range(seg):
            k = (j + 1) % seg
            m.quad(a[j], b[j], b[k], a[k])
    return m

def cylinder(r, h, seg=24):
    m = Mesh()
    ring = lambda z: [m.vertex((r * math.cos(math.tau * j / seg), r * math.sin(math.tau * j / seg), z)) for j in range(seg)]
    bottom, top = ring(-h / 2), ring(h / 2)
    cb, ct = m.vertex((0, 0, -h / 2)), m.vertex((0, 0, h / 2))
    for j in range(seg):
        k = (j + 1) % seg
        m.quad(bottom[j], bottom[k], top[k], top[j])
        m.t.append((cb, bottom[k], bottom[j])); m.t.append((ct, top[j], top[k]))
    return m

def banana(length, thickness, bend, n_len=24, n_around=12):
    # a tube swept along a circular arc in the xy plane, thickest in the
    # middle and tapering to its ends, `length` along its chord
    radius = length / 2 / math.sin(bend / 2)
    m = Mesh(); rings = []; centres = []
    for i in range(n_len + 1):
        t = i / n_len; a = -bend / 2 + bend * t
        c = (radius * math.sin(a), radius * (1 - math.cos(a)) - radius * (1 - math.cos(bend / 2)), 0.0)
        normal = (-math.sin(a), math.cos(a), 0.0)
        binormal = (0.0, 0.0, 1.0)  # tangent × normal
        rr = thickness / 2 * max(1 - (2 * t - 1) ** 4, 0.08)
        rings.append([m.vertex(tuple(c[q] + (normal[q] * math.cos(math.tau * j / n_around)
                                             + binormal[q] * math.sin(math.tau * j / n_around)) * rr
                                     for q in range(3))) for j in range(n_around)])
        centres.append(c)
    for a, b in zip(rings, rings[1:]):
        for j in range(n_around):
            k = (j + 1) % n_around
            m.quad(a[j], a[k], b[k], b[j])
    start, end = m.vertex(centres[0]), m.vertex(centres[-1])
    for j in range(n_around):
        k = (j + 1) % n_around
        m.t.append((start, rings[0][k], rings[0][j])); m.t.append((end, rings[-1][j], rings[-1][k]))
    return m.centred()

def mug(r, h):
    # a cylinder with a box handle on +x
    m = cylinder(r, h)
    m.append(cuboid((0.025, 0.012, h * 0.6)).translated((r + 0.0095, 0, 0)))
    return m.centred()

KINDS = [
    # name, category, mesh, colour, symmetry (None: inferred by the reader)
    ("cube", "shape", cuboid((0.05, 0.05, 0.05)), (40, 90, 210), "box"),
    ("tennis_ball", "shape", sphere(0.0327), (205, 225, 50), "sphere"),
    ("baseball", "shape", sphere(0.0365), (235, 232, 220), "sphere"),
    ("banana", "food", banana(0.19, 0.036, 1.1), (240, 205, 45), "none"),
    # printed labels: the real bottle and box look different turned over
    ("mustard_bottle", "food", cuboid((0.095, 0.058, 0.19)), (235, 180, 20), "none"),
    ("sugar_box", "food", cuboid((0.092, 0.045, 0.175)), (70, 110, 200), "none"),
    ("apple", "food", sphere(0.0375), (200, 30, 35), "sphere"),
    ("mug", "food", mug(0.04, 0.08), (150, 60, 40), "none"),
]

def main():
    out = "model/objects"
    os.makedirs(f"{out}/meshes", exist_ok=True)
    toml = ["# ProAct's built-in object library (contract section 11), written by",
            "# scripts/object-meshes.py. A site's own library has the same form.", ""]
    for name, category, m, colour, symmetry in KINDS:
        lo, _ = m.bounds()
        m.translated((0, 0, -lo[2]))  # the base on z = 0
        with open(f"{out}/meshes/{name}.obj", "w") as f:
            f.write(f"# {name}: metres, base on z = 0 (scripts/object-meshes.py)\n")
            for p in m.v:
                f.write("v %.7f %.7f %.7f\n" % tuple(0.0 if abs(c) < 5e-8 else c for c in p))
            for a, b, c in m.t:
                f.write(f"f {a + 1} {b + 1} {c + 1}\n")
        toml += ["[[kind]]", f'name = "{name}"', f'category = "{category}"',
                 f'mesh = "meshes/{name}.obj"', "color = [%d, %d, %d]" % colour,
                 f'symmetry = "{symmetry}"', ""]
    with open(f"{out}/builtin.toml", "w") as f:
        f.write("\n".join(toml))

main()
