//! Triangle meshes and the primitives ProAct draws its own fixtures with
//! (boxes, cylinders, spheres, baskets). Objects' meshes come from library
//! files ([`crate::objects::library`]).
//!
//! A mesh in an object frame: x forward, y left, z up, origin at the centre
//! of the object's bounding box, outward-facing counter-clockwise
//! triangles.

use std::f64::consts::{PI, TAU};

use nalgebra::{Point3, Vector3};

/// A triangle mesh.
#[derive(Debug, Clone, PartialEq)]
pub struct Mesh {
    pub vertices: Vec<Point3<f64>>,
    pub triangles: Vec<[u32; 3]>,
}

impl Mesh {
    /// A mesh with no triangles.
    pub fn empty() -> Self {
        Self::new()
    }

    fn new() -> Self {
        Self {
            vertices: Vec::new(),
            triangles: Vec::new(),
        }
    }

    fn vertex(&mut self, p: Point3<f64>) -> u32 {
        self.vertices.push(p);
        u32::try_from(self.vertices.len() - 1).unwrap_or(u32::MAX)
    }

    fn quad(&mut self, a: u32, b: u32, c: u32, d: u32) {
        self.triangles.push([a, b, c]);
        self.triangles.push([a, c, d]);
    }

    /// Appends `other`.
    pub fn append(&mut self, other: &Mesh) {
        let base = u32::try_from(self.vertices.len()).unwrap_or(u32::MAX);
        self.vertices.extend_from_slice(&other.vertices);
        self.triangles.extend(
            other
                .triangles
                .iter()
                .map(|t| [t[0] + base, t[1] + base, t[2] + base]),
        );
    }

    /// Moves every vertex by `d`.
    pub fn translated(mut self, d: Vector3<f64>) -> Self {
        for v in &mut self.vertices {
            *v += d;
        }
        self
    }

    /// Axis-aligned bounds `(min, max)`.
    pub fn bounds(&self) -> (Point3<f64>, Point3<f64>) {
        let mut lo = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
        let mut hi = Point3::new(f64::NEG_INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        for v in &self.vertices {
            for i in 0..3 {
                lo[i] = lo[i].min(v[i]);
                hi[i] = hi[i].max(v[i]);
            }
        }
        (lo, hi)
    }

    /// Surface area, for area-weighted sampling.
    pub fn area(&self) -> f64 {
        self.triangles.iter().map(|t| self.triangle_area(t)).sum()
    }

    fn triangle_area(&self, t: &[u32; 3]) -> f64 {
        let [a, b, c] = t.map(|i| self.vertices[i as usize]);
        (b - a).cross(&(c - a)).norm() / 2.0
    }

    /// Enclosed volume (divergence theorem); positive for a closed,
    /// outward-oriented mesh.
    pub fn volume(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.vertices[i as usize].coords);
                a.dot(&b.cross(&c)) / 6.0
            })
            .sum()
    }

    /// `n` points on the surface, area-weighted, deterministic: triangle k
    /// gets points in proportion to its area, placed on a low-discrepancy
    /// pattern inside it.
    pub fn sample_surface(&self, n: usize) -> Vec<Point3<f64>> {
        self.sample_surface_with_normals(n)
            .into_iter()
            .map(|(p, _)| p)
            .collect()
    }

    /// As [`Mesh::sample_surface`], each point with the unit normal of the
    /// triangle it lies on (outward for an outward-oriented mesh).
    pub fn sample_surface_with_normals(&self, n: usize) -> Vec<(Point3<f64>, Vector3<f64>)> {
        let total = self.area();
        if total <= 0.0 || n == 0 {
            return Vec::new();
        }
        let mut out = Vec::with_capacity(n);
        let mut carry = 0.0;
        let mut k = 0u64;
        let point_in = |t: &[u32; 3], k: u64| {
            let [a, b, c] = t.map(|i| self.vertices[i as usize]);
            // R2 sequence (plastic number), folded into the triangle.
            let (mut u, mut v) = (
                (k as f64 * 0.754_877_666).fract(),
                (k as f64 * 0.569_840_291).fract(),
            );
            if u + v > 1.0 {
                u = 1.0 - u;
                v = 1.0 - v;
            }
            let normal = (b - a)
                .cross(&(c - a))
                .try_normalize(1e-18)
                .unwrap_or_else(Vector3::z);
            (a + (b - a) * u + (c - a) * v, normal)
        };
        for t in &self.triangles {
            carry += self.triangle_area(t) / total * n as f64;
            while carry >= 1.0 && out.len() < n {
                carry -= 1.0;
                k += 1;
                out.push(point_in(t, k));
            }
        }
        // Rounding can leave the last point or so; take it from the largest face.
        if let Some(big) = self
            .triangles
            .iter()
            .max_by(|a, b| self.triangle_area(a).total_cmp(&self.triangle_area(b)))
        {
            while out.len() < n {
                k += 1;
                out.push(point_in(big, k));
            }
        }
        out
    }
}

/// A box with side lengths `size`, centred on the origin.
pub fn cuboid(size: [f64; 3]) -> Mesh {
    let [hx, hy, hz] = size.map(|s| s / 2.0);
    let mut m = Mesh::new();
    let v: Vec<u32> = (0..8)
        .map(|i| {
            m.vertex(Point3::new(
                if i & 1 == 0 { -hx } else { hx },
                if i & 2 == 0 { -hy } else { hy },
                if i & 4 == 0 { -hz } else { hz },
            ))
        })
        .collect();
    // Faces, counter-clockwise seen from outside.
    m.quad(v[0], v[2], v[3], v[1]); // -z
    m.quad(v[4], v[5], v[7], v[6]); // +z
    m.quad(v[0], v[1], v[5], v[4]); // -y
    m.quad(v[2], v[6], v[7], v[3]); // +y
    m.quad(v[0], v[4], v[6], v[2]); // -x
    m.quad(v[1], v[3], v[7], v[5]); // +x
    m
}

/// A UV sphere of radius `r` with `rings` latitude bands.
pub fn sphere(r: f64, rings: u32) -> Mesh {
    let rings = rings.max(3);
    let segments = 2 * rings;
    let mut m = Mesh::new();
    let top = m.vertex(Point3::new(0.0, 0.0, r));
    let mut grid = Vec::new();
    for i in 1..rings {
        let phi = PI * f64::from(i) / f64::from(rings);
        let row: Vec<u32> = (0..segments)
            .map(|j| {
                let th = TAU * f64::from(j) / f64::from(segments);
                m.vertex(Point3::new(
                    r * phi.sin() * th.cos(),
                    r * phi.sin() * th.sin(),
                    r * phi.cos(),
                ))
            })
            .collect();
        grid.push(row);
    }
    let bottom = m.vertex(Point3::new(0.0, 0.0, -r));
    let s = segments as usize;
    for j in 0..s {
        let k = (j + 1) % s;
        m.triangles.push([top, grid[0][j], grid[0][k]]);
        let last = &grid[grid.len() - 1];
        m.triangles.push([bottom, last[k], last[j]]);
    }
    for w in grid.windows(2) {
        for j in 0..s {
            let k = (j + 1) % s;
            m.quad(w[0][j], w[1][j], w[1][k], w[0][k]);
        }
    }
    m
}

/// A capped cylinder of radius `r` and height `h` along z.
pub fn cylinder(r: f64, h: f64, segments: u32) -> Mesh {
    let segments = segments.max(6);
    let mut m = Mesh::new();
    let (lo, hi) = (-h / 2.0, h / 2.0);
    let ring = |m: &mut Mesh, z: f64| -> Vec<u32> {
        (0..segments)
            .map(|j| {
                let th = TAU * f64::from(j) / f64::from(segments);
                m.vertex(Point3::new(r * th.cos(), r * th.sin(), z))
            })
            .collect()
    };
    let bottom = ring(&mut m, lo);
    let top = ring(&mut m, hi);
    let cb = m.vertex(Point3::new(0.0, 0.0, lo));
    let ct = m.vertex(Point3::new(0.0, 0.0, hi));
    let s = segments as usize;
    for j in 0..s {
        let k = (j + 1) % s;
        m.quad(bottom[j], bottom[k], top[k], top[j]);
        m.triangles.push([cb, bottom[k], bottom[j]]);
        m.triangles.push([ct, top[j], top[k]]);
    }
    m
}

/// An open basket: a floor and four walls of `wall` thickness, outer size
/// `size`, origin at the centre of its footprint on the floor's underside
/// (so a basket at height 0 stands on the table).
pub fn basket(size: [f64; 3], wall: f64) -> Mesh {
    let [sx, sy, sz] = size;
    let mut m = cuboid([sx, sy, wall]).translated(Vector3::new(0.0, 0.0, wall / 2.0));
    for (dx, dy, wx, wy) in [
        (sx / 2.0 - wall / 2.0, 0.0, wall, sy),
        (-(sx / 2.0 - wall / 2.0), 0.0, wall, sy),
        (0.0, sy / 2.0 - wall / 2.0, sx - 2.0 * wall, wall),
        (0.0, -(sy / 2.0 - wall / 2.0), sx - 2.0 * wall, wall),
    ] {
        m.append(&cuboid([wx, wy, sz - wall]).translated(Vector3::new(
            dx,
            dy,
            wall + (sz - wall) / 2.0,
        )));
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * b.abs().max(1e-12)
    }

    #[test]
    fn volumes_match_the_solids() {
        assert!(close(
            cuboid([0.05, 0.05, 0.05]).volume(),
            0.05f64.powi(3),
            1e-9
        ));
        let r = 0.0325;
        assert!(close(
            sphere(r, 24).volume(),
            4.0 / 3.0 * PI * r.powi(3),
            0.01
        ));
        assert!(close(
            cylinder(0.04, 0.08, 48).volume(),
            PI * 0.04f64.powi(2) * 0.08,
            0.01
        ));
    }

    #[test]
    fn bounds_are_centred_and_sized() {
        let (lo, hi) = sphere(0.03, 12).bounds();
        assert!((hi.z - lo.z - 0.06).abs() < 1e-9);
        assert!(((lo.coords + hi.coords) / 2.0).norm() < 1e-9);
    }

    #[test]
    fn surface_samples_lie_on_the_surface() {
        let c = cuboid([0.1, 0.06, 0.04]);
        let pts = c.sample_surface(2000);
        assert_eq!(pts.len(), 2000);
        for p in &pts {
            let on_face = (p.x.abs() - 0.05).abs() < 1e-9
                || (p.y.abs() - 0.03).abs() < 1e-9
                || (p.z.abs() - 0.02).abs() < 1e-9;
            assert!(on_face, "{p:?}");
        }
        let s = sphere(0.05, 16).sample_surface(500);
        for p in &s {
            assert!(p.coords.norm() <= 0.05 + 1e-9 && p.coords.norm() > 0.045);
        }
    }

    #[test]
    fn a_basket_is_open_at_the_top() {
        let b = basket([0.26, 0.22, 0.10], 0.008);
        let (lo, hi) = b.bounds();
        assert!((lo.z).abs() < 1e-12 && (hi.z - 0.10).abs() < 1e-12);
        assert!((hi.x - lo.x - 0.26).abs() < 1e-12);
        // Nothing covers the middle of the opening.
        let covers_middle = b
            .vertices
            .iter()
            .any(|v| v.z > 0.05 && v.x.abs() < 0.1 && v.y.abs() < 0.08);
        assert!(!covers_middle);
    }
}
