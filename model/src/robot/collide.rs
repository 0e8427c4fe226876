//! A description's collision primitives as parry3d shapes, for the
//! planner's collision checks and the simulator's contact judge alike.

use nalgebra::Isometry3;
use parry3d::math::{Pose, Rot3, Vector};
use parry3d::shape::SharedShape;

use super::{Robot, Role, Shape};

/// An isometry as parry's single-precision pose.
pub fn pose(iso: &Isometry3<f64>) -> Pose {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    Pose::from_parts(
        Vector::new(t.x as f32, t.y as f32, t.z as f32),
        Rot3::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32),
    )
}

/// Points as parry's single-precision vectors (a mesh's vertices for its
/// convex hull).
pub fn points(points: &[nalgebra::Point3<f64>]) -> Vec<Vector> {
    points
        .iter()
        .map(|p| Vector::new(p.x as f32, p.y as f32, p.z as f32))
        .collect()
}

/// The parry shape of `s` and the turn from its frame to the shape's
/// (parry's cylinder stands along y, URDF's along z). `None` for a convex
/// hull parry cannot build.
pub fn shape(s: &Shape) -> Option<(Isometry3<f64>, SharedShape)> {
    let quarter = Isometry3::rotation(nalgebra::Vector3::x() * std::f64::consts::FRAC_PI_2);
    Some(match s {
        Shape::Cuboid { half } => (
            Isometry3::identity(),
            SharedShape::cuboid(half.x as f32, half.y as f32, half.z as f32),
        ),
        Shape::Cylinder {
            radius,
            half_height,
        } => (
            quarter,
            SharedShape::cylinder(*half_height as f32, *radius as f32),
        ),
        Shape::Capsule {
            radius,
            half_height,
        } => (
            Isometry3::identity(),
            SharedShape::capsule_z(*half_height as f32, *radius as f32),
        ),
        Shape::Sphere { radius } => (Isometry3::identity(), SharedShape::ball(*radius as f32)),
        Shape::Convex { points: p } => {
            (Isometry3::identity(), SharedShape::convex_hull(&points(p))?)
        }
    })
}

/// One collision shape of a robot: its part, the part's frame to the
/// shape's, and the shape.
#[derive(Clone)]
pub struct PartShape {
    pub part: usize,
    pub role: Role,
    pub local: Isometry3<f64>,
    pub shape: SharedShape,
}

impl std::fmt::Debug for PartShape {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PartShape")
            .field("part", &self.part)
            .field("role", &self.role)
            .finish_non_exhaustive()
    }
}

/// Every collision shape of `robot` whose part's role `which` accepts.
pub fn shapes(robot: &Robot, which: impl Fn(Role) -> bool) -> Vec<PartShape> {
    let mut out = Vec::new();
    for (k, p) in robot.parts.iter().enumerate() {
        if !which(p.role) {
            continue;
        }
        for (local, s) in &p.shapes {
            if let Some((turn, shape)) = shape(s) {
                out.push(PartShape {
                    part: k,
                    role: p.role,
                    local: local * turn,
                    shape,
                });
            }
        }
    }
    out
}

/// One convex hull per part whose role `which` accepts, of all its
/// shapes (in the part's frame): coarser than [`shapes`] where a part is
/// not convex — never smaller — and one test instead of several.
pub fn hulls(robot: &Robot, which: impl Fn(Role) -> bool) -> Vec<PartShape> {
    let mut out = Vec::new();
    for (k, p) in robot.parts.iter().enumerate() {
        if !which(p.role) {
            continue;
        }
        let points: Vec<Vector> = p
            .shapes
            .iter()
            .flat_map(|(local, s)| s.corners().into_iter().map(move |c| local * c))
            .map(|c| Vector::new(c.x as f32, c.y as f32, c.z as f32))
            .collect();
        if let Some(shape) = SharedShape::convex_hull(&points) {
            out.push(PartShape {
                part: k,
                role: p.role,
                local: Isometry3::identity(),
                shape,
            });
        }
    }
    out
}

/// The hand as the planner checks it: the hand body's own shapes (it
/// narrows towards the fingers) and each finger as the convex hull of its
/// shapes (a few millimetres more than its notch).
pub fn hand(robot: &Robot) -> Vec<PartShape> {
    let mut v = shapes(robot, |r| r == Role::Hand);
    v.extend(hulls(robot, |r| r == Role::Finger));
    v
}
