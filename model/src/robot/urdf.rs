//! URDF to [`Robot`]: parsed with `urdf-rs`, then checked against what
//! ProAct needs of an arm, each refusal naming the element.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

use super::{DOF, FRANKA_READY, FingerJoint, Joints, Limits, Part, Robot, Role, Shape};
use crate::meshfile;

/// A description that cannot be used: the file, the element
/// (`joint fr3_joint4`, `link fr3_hand collision 1`) and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}: {element}: {message}")]
pub struct RobotError {
    pub file: String,
    pub element: String,
    pub message: String,
}

/// What ProAct assumes for a joint whose description gives no
/// acceleration limit, rad/s² (Franka Research 3's published value; the
/// description's note says so).
const DEFAULT_ACCELERATION: f64 = 10.0;
/// ... and no jerk limit, rad/s³ (the same source).
const DEFAULT_JERK: f64 = 5000.0;

/// How far inside its limits the ready pose is kept, radians.
const READY_MARGIN: f64 = 0.05;

fn iso(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = p.xyz.0;
    let [r, pi, ya] = p.rpy.0;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r, pi, ya),
    )
}

struct Ctx<'a> {
    source: &'a str,
    dir: &'a Path,
    packages: &'a BTreeMap<String, PathBuf>,
}

impl Ctx<'_> {
    fn err(&self, element: impl Into<String>, message: impl Into<String>) -> RobotError {
        RobotError {
            file: self.source.to_owned(),
            element: element.into(),
            message: message.into(),
        }
    }

    /// A mesh's file: `package://NAME/rest` through `model.urdf_packages`,
    /// `file://` as an absolute path, anything else relative to the URDF.
    fn mesh_path(&self, element: &str, filename: &str) -> Result<PathBuf, RobotError> {
        if let Some(rest) = filename.strip_prefix("package://") {
            let (pkg, tail) = rest.split_once('/').unwrap_or((rest, ""));
            let dir = self.packages.get(pkg).ok_or_else(|| {
                self.err(
                    element,
                    format!(
                        "mesh {filename:?}: package {pkg:?} is not in model.urdf_packages \
                         (set model.urdf_packages.{pkg} = \"DIR\")"
                    ),
                )
            })?;
            Ok(dir.join(tail))
        } else if let Some(abs) = filename.strip_prefix("file://") {
            Ok(PathBuf::from(abs))
        } else {
            Ok(self.dir.join(filename))
        }
    }
}

fn positive(v: f64) -> bool {
    v.is_finite() && v > 0.0
}

fn shape(ctx: &Ctx, element: &str, g: &urdf_rs::Geometry) -> Result<Shape, RobotError> {
    let bad = |what: &str| ctx.err(element, format!("{what} must be positive and finite"));
    Ok(match g {
        urdf_rs::Geometry::Box { size } => {
            if !size.0.iter().all(|&s| positive(s)) {
                return Err(bad("box size"));
            }
            Shape::Cuboid {
                half: Vector3::from(size.0) / 2.0,
            }
        }
        urdf_rs::Geometry::Cylinder { radius, length } => {
            if !positive(*radius) || !positive(*length) {
                return Err(bad("cylinder radius and length"));
            }
            Shape::Cylinder {
                radius: *radius,
                half_height: length / 2.0,
            }
        }
        urdf_rs::Geometry::Capsule { radius, length } => {
            if !(positive(*radius) && length.is_finite() && *length >= 0.0) {
                return Err(bad("capsule radius and length"));
            }
            Shape::Capsule {
                radius: *radius,
                half_height: length / 2.0,
            }
        }
        urdf_rs::Geometry::Sphere { radius } => {
            if !positive(*radius) {
                return Err(bad("sphere radius"));
            }
            Shape::Sphere { radius: *radius }
        }
        urdf_rs::Geometry::Mesh { filename, scale } => {
            let path = ctx.mesh_path(element, filename)?;
            let mesh = meshfile::load(&path)
                .map_err(|e| ctx.err(element, format!("mesh {filename:?}: {e}")))?;
            let s = scale.map_or([1.0; 3], |s| s.0);
            if !s.iter().all(|&k| positive(k)) {
                return Err(bad("mesh scale"));
            }
            let points: Vec<Point3<f64>> = mesh
                .vertices
                .iter()
                .map(|v| Point3::new(v.x * s[0], v.y * s[1], v.z * s[2]))
                .collect();
            meshfile::check_solid(&points)
                .map_err(|e| ctx.err(element, format!("mesh {filename:?}: {e}")))?;
            Shape::Convex { points }
        }
    })
}

/// The common prefix of the arm's link names (`fr3_` of `fr3_link1`),
/// dropped from part names.
fn prefix(links: &[&str]) -> String {
    let Some(first) = links.first() else {
        return String::new();
    };
    let mut n = first.len();
    for l in links {
        n = n.min(
            first
                .bytes()
                .zip(l.bytes())
                .take_while(|(a, b)| a == b)
                .count(),
        );
    }
    // Cut at the last separator, so `link1`/`link2` keep their names.
    first[..n]
        .rfind(['_', '/'])
        .map_or(String::new(), |k| first[..=k].to_owned())
}

pub(super) fn build(
    text: &str,
    dir: &Path,
    packages: &BTreeMap<String, PathBuf>,
    source: &str,
) -> Result<Robot, RobotError> {
    let ctx = Ctx {
        source,
        dir,
        packages,
    };
    let urdf = urdf_rs::read_from_string(text)
        .map_err(|e| ctx.err("robot", format!("not a URDF this parser reads: {e}")))?;
    let links: HashMap<&str, &urdf_rs::Link> =
        urdf.links.iter().map(|l| (l.name.as_str(), l)).collect();
    if links.len() != urdf.links.len() {
        let mut seen = std::collections::HashSet::new();
        let dup = urdf
            .links
            .iter()
            .find(|l| !seen.insert(l.name.as_str()))
            .map_or("", |l| l.name.as_str());
        return Err(ctx.err(format!("link {dup}"), "defined twice"));
    }
    // child link → the joint that moves it
    let mut parent_joint: HashMap<&str, &urdf_rs::Joint> = HashMap::new();
    for j in &urdf.joints {
        for end in [&j.parent.link, &j.child.link] {
            if !links.contains_key(end.as_str()) {
                return Err(ctx.err(
                    format!("joint {}", j.name),
                    format!("names link {end:?}, which the description does not define"),
                ));
            }
        }
        if parent_joint.insert(j.child.link.as_str(), j).is_some() {
            return Err(ctx.err(
                format!("link {}", j.child.link),
                "is the child of two joints",
            ));
        }
    }
    let roots: Vec<&str> = urdf
        .links
        .iter()
        .map(|l| l.name.as_str())
        .filter(|l| !parent_joint.contains_key(l))
        .collect();
    if roots.len() != 1 {
        return Err(ctx.err(
            "robot",
            format!("needs exactly one root link (the base), has {roots:?}"),
        ));
    }
    // The TCP: a link named `…hand_tcp`, else the one link named `…tcp`.
    let tcps: Vec<&str> = {
        let hand: Vec<&str> = urdf
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|n| n.ends_with("hand_tcp"))
            .collect();
        if hand.is_empty() {
            urdf.links
                .iter()
                .map(|l| l.name.as_str())
                .filter(|n| n.ends_with("tcp"))
                .collect()
        } else {
            hand
        }
    };
    let tcp = match tcps.as_slice() {
        [one] => *one,
        [] => {
            return Err(ctx.err(
                "robot",
                "no TCP link: name the tool centre point's link `…_tcp` (a fixed joint \
                 from the hand, between the fingertips)",
            ));
        }
        many => {
            return Err(ctx.err("robot", format!("more than one TCP link: {many:?}")));
        }
    };
    // The path root → TCP, root first.
    let mut path: Vec<&urdf_rs::Joint> = Vec::new();
    let mut at = tcp;
    while let Some(j) = parent_joint.get(at) {
        if path.len() > urdf.joints.len() {
            return Err(ctx.err(format!("link {at}"), "joints form a loop"));
        }
        path.push(j);
        at = j.parent.link.as_str();
    }
    path.reverse();
    let arm: Vec<usize> = path
        .iter()
        .enumerate()
        .filter(|(_, j)| j.joint_type != urdf_rs::JointType::Fixed)
        .map(|(k, _)| k)
        .collect();
    for &k in &arm {
        let j = path[k];
        if j.joint_type != urdf_rs::JointType::Revolute {
            return Err(ctx.err(
                format!("joint {}", j.name),
                format!(
                    "{:?} on the way to the TCP: the arm's joints must be revolute with limits",
                    j.joint_type
                ),
            ));
        }
    }
    if arm.len() != DOF {
        return Err(ctx.err(
            "robot",
            format!(
                "{} revolute joints between the root and {tcp}; ProAct drives 7-joint arms",
                arm.len()
            ),
        ));
    }
    let mut notes = Vec::new();
    let mut origins = [Isometry3::identity(); DOF];
    let mut axes = [Vector3::z_axis(); DOF];
    let mut names: [String; DOF] = Default::default();
    let mut limits = Limits {
        q_min: [0.0; DOF],
        q_max: [0.0; DOF],
        dq_max: [0.0; DOF],
        ddq_max: [0.0; DOF],
        dddq_max: [0.0; DOF],
    };
    let mut fixed = Isometry3::identity();
    let mut i = 0;
    // link name → (anchor, offset) for every link on the path
    let mut anchor_of: HashMap<&str, (usize, Isometry3<f64>)> = HashMap::new();
    anchor_of.insert(roots[0], (0, Isometry3::identity()));
    for j in &path {
        let el = format!("joint {}", j.name);
        if j.joint_type == urdf_rs::JointType::Fixed {
            fixed *= iso(&j.origin);
            let (a, off) = anchor_of
                .get(j.parent.link.as_str())
                .copied()
                .unwrap_or((i, Isometry3::identity()));
            anchor_of.insert(j.child.link.as_str(), (a, off * iso(&j.origin)));
            continue;
        }
        origins[i] = fixed * iso(&j.origin);
        fixed = Isometry3::identity();
        let axis = Vector3::from(j.axis.xyz.0);
        axes[i] =
            Unit::try_new(axis, 1e-9).ok_or_else(|| ctx.err(&el, "axis is the zero vector"))?;
        let l = &j.limit;
        if !(l.lower.is_finite() && l.upper.is_finite() && l.lower < l.upper) {
            return Err(ctx.err(
                &el,
                format!(
                    "limit lower {} upper {}: needs lower < upper",
                    l.lower, l.upper
                ),
            ));
        }
        if !positive(l.velocity) {
            return Err(ctx.err(&el, "limit velocity must be given, positive and finite"));
        }
        limits.q_min[i] = l.lower;
        limits.q_max[i] = l.upper;
        limits.dq_max[i] = l.velocity;
        // URDF 1.2's acceleration and jerk: an absent one is assumed (and
        // noted), a given one must be usable.
        let mut derived = |value: f64, what: &str, unit: &str, default: f64| {
            if value.is_infinite() {
                notes.push(format!("{el}: no {what} limit; assuming {default} {unit}"));
                Ok(default)
            } else if positive(value) {
                Ok(value)
            } else {
                Err(ctx.err(&el, format!("limit {what} must be positive")))
            }
        };
        limits.ddq_max[i] = derived(
            l.acceleration,
            "acceleration",
            "rad/s²",
            DEFAULT_ACCELERATION,
        )?;
        limits.dddq_max[i] = derived(l.jerk, "jerk", "rad/s³", DEFAULT_JERK)?;
        names[i] = j.name.clone();
        i += 1;
        anchor_of.insert(j.child.link.as_str(), (i, Isometry3::identity()));
    }
    // The fingers: prismatic joints whose parent is fixed to link 7.
    let fingers: Vec<&urdf_rs::Joint> = urdf
        .joints
        .iter()
        .filter(|j| j.joint_type == urdf_rs::JointType::Prismatic)
        .collect();
    let Some(first) = fingers.iter().find(|j| j.mimic.is_none()).copied() else {
        return Err(ctx.err(
            "robot",
            "no gripper: ProAct needs the fingers as prismatic joints from the hand",
        ));
    };
    let hand = first.parent.link.as_str();
    let Some(&(DOF, _)) = anchor_of.get(hand) else {
        return Err(ctx.err(
            format!("joint {}", first.name),
            format!(
                "its parent {hand:?} is not fixed to the arm's last link between it and the TCP"
            ),
        ));
    };
    let finger_max = first.limit.upper;
    if !(positive(finger_max) && first.limit.lower.abs() < 1e-9) {
        return Err(ctx.err(
            format!("joint {}", first.name),
            "a finger's limits must be lower = 0 (closed) and upper > 0",
        ));
    }
    for f in &fingers {
        if f.parent.link != first.parent.link {
            return Err(ctx.err(
                format!("joint {}", f.name),
                format!("fingers must share one parent, the hand ({hand:?})"),
            ));
        }
        if let Some(m) = &f.mimic
            && m.joint != first.name
        {
            return Err(ctx.err(
                format!("joint {}", f.name),
                format!(
                    "mimics {:?}, not the first finger {:?}",
                    m.joint, first.name
                ),
            ));
        }
    }
    // The flange is the hand's parent.
    let flange_link = parent_joint
        .get(hand)
        .map_or(hand, |j| j.parent.link.as_str());
    let flange = anchor_of
        .get(flange_link)
        .map_or(Isometry3::identity(), |&(_, off)| off);
    let tcp_pose = anchor_of
        .get(tcp)
        .map_or(Isometry3::identity(), |&(_, off)| off);
    let tcp_from_flange = flange.inverse() * tcp_pose;
    // Every link: its anchor, and the finger joint above it if one.
    let pre = prefix(
        &urdf
            .links
            .iter()
            .map(|l| l.name.as_str())
            .collect::<Vec<_>>(),
    );
    let mut parts = Vec::new();
    for link in &urdf.links {
        let name = link.name.as_str();
        // Walk up to a link of the path, collecting fixed transforms and at
        // most one finger joint.
        let mut below = Isometry3::identity();
        let mut finger: Option<(&urdf_rs::Joint, Isometry3<f64>)> = None;
        let mut at = name;
        let (anchor, offset) = loop {
            if let Some(&a) = anchor_of.get(at) {
                break a;
            }
            let Some(j) = parent_joint.get(at) else {
                break (0, Isometry3::identity());
            };
            match j.joint_type {
                urdf_rs::JointType::Fixed => below = iso(&j.origin) * below,
                urdf_rs::JointType::Prismatic if finger.is_none() => {
                    finger = Some((j, below));
                    below = Isometry3::identity();
                }
                _ => {
                    return Err(ctx.err(
                        format!("joint {}", j.name),
                        format!(
                            "{:?} joint off the arm: only the 7 arm joints and the fingers may move",
                            j.joint_type
                        ),
                    ));
                }
            }
            at = j.parent.link.as_str();
        };
        let (offset, finger) = match finger {
            None => (offset * below, None),
            Some((j, after)) => {
                let multiplier = j.mimic.as_ref().and_then(|m| m.multiplier).unwrap_or(1.0);
                let axis = Unit::try_new(Vector3::from(j.axis.xyz.0), 1e-9).ok_or_else(|| {
                    ctx.err(format!("joint {}", j.name), "axis is the zero vector")
                })?;
                (
                    offset * below,
                    Some(FingerJoint {
                        origin: iso(&j.origin),
                        axis,
                        multiplier,
                        after,
                    }),
                )
            }
        };
        let role = if finger.is_some() {
            Role::Finger
        } else if anchor == 0 {
            Role::Base
        } else if is_at_or_below(name, hand, &parent_joint) {
            Role::Hand
        } else {
            Role::Link(anchor)
        };
        let mut shapes = Vec::new();
        for (k, c) in link.collision.iter().enumerate() {
            let el = format!("link {name} collision {}", k + 1);
            shapes.push((iso(&c.origin), shape(&ctx, &el, &c.geometry)?));
        }
        let shapes = capsules(shapes);
        if shapes.is_empty() {
            continue;
        }
        parts.push(Part {
            name: name.strip_prefix(pre.as_str()).unwrap_or(name).to_owned(),
            link: name.to_owned(),
            role,
            anchor,
            offset,
            finger,
            shapes,
        });
    }
    let ready: Joints = std::array::from_fn(|k| {
        let (lo, hi) = (limits.q_min[k], limits.q_max[k]);
        let m = READY_MARGIN.min((hi - lo) / 2.0);
        FRANKA_READY[k].clamp(lo + m, hi - m)
    });
    Ok(Robot {
        name: urdf.name.clone(),
        source: source.to_owned(),
        joint_names: names,
        origins,
        axes,
        flange,
        tcp_from_flange,
        limits,
        ready,
        finger_max,
        parts,
        notes,
    })
}

/// Whether `link` is `hand` or fixed below it.
fn is_at_or_below(link: &str, hand: &str, parent_joint: &HashMap<&str, &urdf_rs::Joint>) -> bool {
    let mut at = link;
    loop {
        if at == hand {
            return true;
        }
        match parent_joint.get(at) {
            Some(j) if j.joint_type == urdf_rs::JointType::Fixed => at = j.parent.link.as_str(),
            _ => return false,
        }
    }
}

/// A cylinder with a sphere of its radius on each end is a capsule (URDF
/// has none, so descriptions write one so, as Franka's do): one shape, the
/// same solid.
fn capsules(mut shapes: Vec<(Isometry3<f64>, Shape)>) -> Vec<(Isometry3<f64>, Shape)> {
    const TOL: f64 = 1e-6;
    let mut k = 0;
    while k < shapes.len() {
        let (at, s) = &shapes[k];
        let Shape::Cylinder {
            radius,
            half_height,
        } = *s
        else {
            k += 1;
            continue;
        };
        let at = *at;
        let end = |sign: f64| at * Point3::new(0.0, 0.0, sign * half_height);
        let cap = |sign: f64, shapes: &[(Isometry3<f64>, Shape)]| {
            shapes.iter().position(|(p, s)| {
                matches!(s, Shape::Sphere { radius: r } if (r - radius).abs() < TOL)
                    && (p.translation.vector - end(sign).coords).norm() < TOL
            })
        };
        match (cap(1.0, &shapes), cap(-1.0, &shapes)) {
            (Some(a), Some(b)) if a != b => {
                shapes[k] = (
                    at,
                    Shape::Capsule {
                        radius,
                        half_height,
                    },
                );
                let (hi, lo) = (a.max(b), a.min(b));
                shapes.remove(hi);
                shapes.remove(lo);
                k = 0;
            }
            _ => k += 1,
        }
    }
    shapes
}
