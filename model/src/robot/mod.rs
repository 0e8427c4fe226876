//! The robot as a description says it is: a 7-joint arm with a parallel
//! gripper, read from a URDF (contract §11).
//!
//! A [`Robot`] holds what the planner, the limit guard, the simulator and
//! the contact judge need of the arm: the chain of the seven revolute
//! joints (each joint's origin with the fixed joints before it folded in,
//! and its axis), the position, velocity, acceleration and jerk limits, the
//! flange and the tool centre point, the fingers' travel, and every link's
//! collision geometry — arm links, hand body and fingers — anchored to the
//! frame that moves it.
//!
//! ProAct ships two descriptions, written from Franka's published
//! kinematics, limits and hand dimensions ([`Robot::fr3`], the default, and
//! [`Robot::panda`]; `model/robots/*.urdf`); a site names its own with
//! `model.robot = "path/to/robot.urdf"` ([`Robot::load`]).
//!
//! Conventions a description must follow (a clear error says which is
//! missing): exactly one root link (the base frame); a link whose name ends
//! in `tcp` (`fr3_hand_tcp`) on a chain from the root through exactly seven
//! revolute joints with limits, then fixed joints; the gripper's fingers as
//! prismatic joints (the second may `mimic` the first) whose parent, the
//! hand, is fixed to the seventh link. The flange is the hand's parent.

pub mod collide;
mod urdf;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::LazyLock;

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

pub use urdf::RobotError;

/// Number of arm joints.
pub const DOF: usize = 7;

/// A joint configuration, radians.
pub type Joints = [f64; DOF];

/// The joint limits of the arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Position limits, radians.
    pub q_min: Joints,
    pub q_max: Joints,
    /// Velocity limits, rad/s.
    pub dq_max: Joints,
    /// Acceleration limits, rad/s².
    pub ddq_max: Joints,
    /// Jerk limits, rad/s³.
    pub dddq_max: Joints,
}

/// A collision primitive in the frame of the link it belongs to.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// A box of these half extents, centred on its origin.
    Cuboid {
        half: Vector3<f64>,
    },
    /// A cylinder along its z axis (URDF's convention), centred.
    Cylinder {
        radius: f64,
        half_height: f64,
    },
    /// A capsule along its z axis: the segment's half length and radius.
    Capsule {
        radius: f64,
        half_height: f64,
    },
    Sphere {
        radius: f64,
    },
    /// The convex hull of these points (a mesh, scaled).
    Convex {
        points: Vec<Point3<f64>>,
    },
}

impl Shape {
    /// Points whose convex hull holds the shape: its bounding box's
    /// corners (a convex shape's own points), in its frame.
    pub fn corners(&self) -> Vec<Point3<f64>> {
        let b = |h: Vector3<f64>| -> Vec<Point3<f64>> {
            (0..8)
                .map(|k| {
                    let s = |bit: u32| if k & (1 << bit) != 0 { 1.0 } else { -1.0 };
                    Point3::new(s(0) * h.x, s(1) * h.y, s(2) * h.z)
                })
                .collect()
        };
        match self {
            Shape::Cuboid { half } => b(*half),
            Shape::Cylinder {
                radius,
                half_height,
            } => b(Vector3::new(*radius, *radius, *half_height)),
            Shape::Capsule {
                radius,
                half_height,
            } => b(Vector3::new(*radius, *radius, half_height + radius)),
            Shape::Sphere { radius } => b(Vector3::repeat(*radius)),
            Shape::Convex { points } => points.clone(),
        }
    }
}

/// What a part of the robot is, for the contact judge's rules.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The link the arm is mounted by (the root and what is fixed to it).
    Base,
    /// An arm link, moved by arm joint `i` (1–7).
    Link(usize),
    /// The hand body (fixed to the flange).
    Hand,
    /// A finger, moved by the gripper.
    Finger,
}

/// A link's travel along a finger joint.
#[derive(Debug, Clone, PartialEq)]
struct FingerJoint {
    /// The anchor frame to the finger joint's frame.
    origin: Isometry3<f64>,
    axis: Unit<Vector3<f64>>,
    /// The joint's travel for one unit of the first finger joint's.
    multiplier: f64,
    /// The joint frame to the link's frame.
    after: Isometry3<f64>,
}

/// One link of the description with its collision geometry.
#[derive(Debug, Clone, PartialEq)]
pub struct Part {
    /// The link's name without the description's common prefix (`link3`,
    /// `hand`, `leftfinger`): what contact reports call it.
    pub name: String,
    /// The link's name in the description.
    pub link: String,
    pub role: Role,
    /// The frame that moves it: 0 the base, `i` the child of arm joint `i`.
    anchor: usize,
    /// The anchor frame to this link's frame (for a finger, to the finger
    /// joint's parent: see `finger`).
    offset: Isometry3<f64>,
    finger: Option<FingerJoint>,
    /// Collision shapes in the link's frame.
    pub shapes: Vec<(Isometry3<f64>, Shape)>,
}

/// A robot description: kinematics, limits and collision geometry.
#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    /// The URDF's robot name.
    pub name: String,
    /// Where it came from: `"builtin fr3"` or the file's path.
    pub source: String,
    /// The arm joints' names, base to wrist.
    pub joint_names: [String; DOF],
    /// Each arm joint's frame at zero angle in the previous joint's child
    /// frame (joint 1: in the base frame), fixed joints between folded in.
    origins: [Isometry3<f64>; DOF],
    axes: [Unit<Vector3<f64>>; DOF],
    /// Joint 7's child frame to the flange.
    flange: Isometry3<f64>,
    tcp_from_flange: Isometry3<f64>,
    pub limits: Limits,
    /// Where the arm waits: Franka's ready pose, kept inside the limits.
    pub ready: Joints,
    /// Each finger's travel from closed, metres: the fingers open to
    /// twice this.
    pub finger_max: f64,
    pub parts: Vec<Part>,
    /// What the description left out and ProAct assumed (a missing
    /// acceleration or jerk limit), for the operator to read.
    pub notes: Vec<String>,
}

/// Franka's "ready" pose: what the arm starts at and returns to.
pub const FRANKA_READY: Joints = [
    0.0,
    -std::f64::consts::FRAC_PI_4,
    0.0,
    -3.0 * std::f64::consts::FRAC_PI_4,
    0.0,
    std::f64::consts::FRAC_PI_2,
    std::f64::consts::FRAC_PI_4,
];

const FR3_URDF: &str = include_str!("../../robots/fr3.urdf");
const PANDA_URDF: &str = include_str!("../../robots/panda.urdf");

/// The names [`Robot::load`] knows without a file.
pub const BUILTIN: [&str; 2] = ["fr3", "panda"];

static FR3: LazyLock<Robot> = LazyLock::new(|| builtin(FR3_URDF, "fr3"));
static PANDA: LazyLock<Robot> = LazyLock::new(|| builtin(PANDA_URDF, "panda"));

fn builtin(text: &str, name: &str) -> Robot {
    match Robot::parse(
        text,
        Path::new("."),
        &BTreeMap::new(),
        &format!("builtin {name}"),
    ) {
        Ok(r) => r,
        // The shipped descriptions are parsed by this crate's tests; a
        // failure here is a build defect, not an input error.
        Err(e) => panic!("the shipped {name} description does not parse: {e}"),
    }
}

impl Robot {
    /// Franka Research 3 with the Franka Hand (the default robot).
    pub fn fr3() -> &'static Robot {
        &FR3
    }

    /// Franka Emika Panda with the Franka Hand.
    pub fn panda() -> &'static Robot {
        &PANDA
    }

    /// The shipped description `name` (`"fr3"`, `"panda"`), if one.
    pub fn builtin(name: &str) -> Option<&'static Robot> {
        match name {
            "fr3" => Some(Self::fr3()),
            "panda" => Some(Self::panda()),
            _ => None,
        }
    }

    /// `spec` as `model.robot` says it: a shipped name or a URDF path
    /// (relative to `base_dir`); `packages` resolves `package://NAME/…`.
    pub fn load(
        spec: &str,
        base_dir: &Path,
        packages: &BTreeMap<String, PathBuf>,
    ) -> Result<Robot, RobotError> {
        if let Some(r) = Self::builtin(spec) {
            return Ok(r.clone());
        }
        let path = base_dir.join(spec);
        let text = std::fs::read_to_string(&path).map_err(|e| RobotError {
            file: path.display().to_string(),
            element: "file".into(),
            message: if spec.ends_with(".urdf") || spec.contains('/') {
                format!("cannot read it: {e}")
            } else {
                format!("cannot read it ({e}); model.robot is \"fr3\", \"panda\" or a URDF path")
            },
        })?;
        let dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
        Self::parse(&text, &dir, packages, &path.display().to_string())
    }

    /// A description from URDF text; mesh paths are relative to `dir`.
    pub fn parse(
        text: &str,
        dir: &Path,
        packages: &BTreeMap<String, PathBuf>,
        source: &str,
    ) -> Result<Robot, RobotError> {
        urdf::build(text, dir, packages, source)
    }

    /// Frames of links 1–7 and the flange, in the base frame.
    pub fn link_frames(&self, q: &Joints) -> [Isometry3<f64>; DOF + 1] {
        let mut out = [Isometry3::identity(); DOF + 1];
        let mut t = Isometry3::<f64>::identity();
        for i in 0..DOF {
            let o = &self.origins[i];
            let (s, c) = (q[i] / 2.0).sin_cos();
            let a = self.axes[i].into_inner() * s;
            let turn = UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(c, a.x, a.y, a.z));
            t *= Isometry3::from_parts(o.translation, o.rotation * turn);
            out[i] = t;
        }
        out[DOF] = t * self.flange;
        out
    }

    /// The flange pose.
    pub fn flange(&self, q: &Joints) -> Isometry3<f64> {
        self.link_frames(q)[DOF]
    }

    /// The flange-to-TCP transform.
    pub fn tcp_from_flange(&self) -> Isometry3<f64> {
        self.tcp_from_flange
    }

    /// The tool centre point pose.
    pub fn tcp(&self, q: &Joints) -> Isometry3<f64> {
        self.flange(q) * self.tcp_from_flange
    }

    /// The first joint outside its position limits (or not finite), with
    /// its value and limits.
    pub fn limit_violation(&self, q: &Joints) -> Option<(usize, f64, f64, f64)> {
        let l = &self.limits;
        (0..DOF)
            .find(|&i| !(l.q_min[i]..=l.q_max[i]).contains(&q[i]) || !q[i].is_finite())
            .map(|i| (i, q[i], l.q_min[i], l.q_max[i]))
    }

    /// The base frame and the frames of links 1–7 (what parts are
    /// anchored to), for [`Robot::part_pose`].
    pub fn anchors(&self, q: &Joints) -> [Isometry3<f64>; DOF + 1] {
        let f = self.link_frames(q);
        let mut out = [Isometry3::identity(); DOF + 1];
        out[1..].copy_from_slice(&f[..DOF]);
        out
    }

    /// The pose of part `p`'s link frame, given [`Robot::anchors`] and the
    /// distance between the fingers.
    pub fn part_pose(
        &self,
        p: &Part,
        anchors: &[Isometry3<f64>; DOF + 1],
        opening: f64,
    ) -> Isometry3<f64> {
        let base = anchors[p.anchor] * p.offset;
        match &p.finger {
            None => base,
            Some(f) => {
                let travel = (opening / 2.0).clamp(0.0, self.finger_max) * f.multiplier;
                base * f.origin * Translation3::from(f.axis.into_inner() * travel) * f.after
            }
        }
    }

    /// The axis-aligned bounds, in the TCP frame, of the parts whose role
    /// `which` accepts, the fingers `opening` apart (what perception takes
    /// for the hand in a depth image).
    pub fn bounds_in_tcp(
        &self,
        which: impl Fn(Role) -> bool,
        opening: f64,
    ) -> ([f64; 3], [f64; 3]) {
        let q = self.ready;
        let anchors = self.anchors(&q);
        let to_tcp = self.tcp(&q).inverse();
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for p in self.parts.iter().filter(|p| which(p.role)) {
            let at = to_tcp * self.part_pose(p, &anchors, opening);
            for (local, shape) in &p.shapes {
                for c in shape.corners() {
                    let v = at * local * c;
                    for k in 0..3 {
                        lo[k] = lo[k].min(v[k]);
                        hi[k] = hi[k].max(v[k]);
                    }
                }
            }
        }
        (lo, hi)
    }

    /// The fingers' widest opening, metres.
    pub fn max_opening(&self) -> f64 {
        2.0 * self.finger_max
    }
}

#[cfg(test)]
mod tests;
