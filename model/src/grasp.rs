//! What a parallel-jaw grasp of the robot description looks like, and
//! whether its hand fits around an object standing in a container: the
//! grasp poses the motion planner searches (finger yaws, approach tilts,
//! grasp heights) and the test the simulator lays a container's contents
//! out by, so that what a person puts in a basket is what a real hand can
//! take out.
//!
//! The hand is the description's (its body and both fingers, opened just
//! wider than the object); the container is its floor and four walls. In a
//! basket with walls 10 cm high, a Franka Hand grasping a low object
//! straight down has its body (20.4 cm along the finger axis, its lowest
//! part 3.7 cm above the TCP) below the rim: it fits only where the whole
//! body does, so near a wall the approach tilts about the axis across the
//! fingers, the end of the body over the wall rising above its rim.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use parry3d::bounding_volume::BoundingVolume as _;
use parry3d::query;
use parry3d::shape::SharedShape;

use crate::objects::{ObjectKind, Symmetry};
use crate::robot::collide::{self, PartShape};
use crate::robot::{DOF, Robot};

/// How far below an object's top the TCP (the middle of the finger pads)
/// goes, metres, never below its centre: the usual grasp, then shallower
/// ones for when the hand cannot go that low (the hand body or a finger
/// would touch a wall the object stands beside, a neighbour stands in the
/// way low down, a tilted approach's lower finger would reach the floor).
/// The Franka Hand's pads are about 2 cm long: at 1 cm they still hold the
/// object's upper 2 cm.
pub const DEPTHS: [f64; 4] = [0.03, 0.018, 0.01, 0.005];

/// The approach tilts searched, radians: straight down first, then the
/// finger axis leaning out of the horizontal either way (one end of the
/// hand body rising, the other coming down). Within the 30° the planner's
/// joint-space moves allow.
pub const TILTS: [f64; 5] = [
    0.0,
    20.0 * std::f64::consts::PI / 180.0,
    -20.0 * std::f64::consts::PI / 180.0,
    30.0 * std::f64::consts::PI / 180.0,
    -30.0 * std::f64::consts::PI / 180.0,
];

/// Room left on each side of an object between pre-shaped fingers,
/// metres: more than the pose error of a clean estimate and the stroke the
/// grasp needs to centre it.
pub const PRESHAPE_MARGIN: f64 = 0.012;

/// The TCP frame at `p` with the fingers closing across `yaw` (the TCP's x
/// axis turned `yaw` about the vertical) and the approach tilted `tilt`
/// from straight down about that x axis.
pub fn tcp_frame(p: Vector3<f64>, yaw: f64, tilt: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(p),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI + tilt),
    )
}

/// The TCP heights of the grasps of an object centred at height `cz` with
/// half height `h` ([`DEPTHS`] below its top, not below its centre; each
/// once).
pub fn heights(cz: f64, h: f64) -> Vec<f64> {
    let mut out: Vec<f64> = Vec::with_capacity(DEPTHS.len());
    for d in DEPTHS {
        let z = (cz + h - d).max(cz);
        if out.last() != Some(&z) {
            out.push(z);
        }
    }
    out
}

/// The finger yaws of a grasp of `kind` at heading `yaw` (its rotation
/// about the vertical): across its y side (two, half a turn apart), across
/// its x side too where that fits between fingers `max_opening` apart, and
/// every 45° for a shape round in plan (a ball, a can).
pub fn yaws(kind: &ObjectKind, yaw: f64, max_opening: f64) -> Vec<f64> {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};
    match kind.symmetry {
        Symmetry::Sphere | Symmetry::Cylinder => {
            (0..8).map(|k| yaw + f64::from(k) * FRAC_PI_4).collect()
        }
        _ => {
            let mut v = vec![yaw, yaw + PI];
            if kind.size()[0] <= max_opening - 0.005 {
                v.extend([yaw + FRAC_PI_2, yaw - FRAC_PI_2]);
            }
            v
        }
    }
}

/// A container as its floor and four walls: each box's pose and half
/// extents, given its footprint centre, outer size and wall thickness.
pub fn container_boxes(
    center: [f64; 2],
    size: [f64; 3],
    wall: f64,
) -> [(Isometry3<f64>, [f64; 3]); 5] {
    let (cx, cy) = (center[0], center[1]);
    let [sx, sy, sz] = size;
    let w = wall / 2.0;
    let at = |x: f64, y: f64, z: f64| Isometry3::translation(x, y, z);
    [
        (at(cx, cy, w), [sx / 2.0, sy / 2.0, w]),
        (at(cx - sx / 2.0 + w, cy, sz / 2.0), [w, sy / 2.0, sz / 2.0]),
        (at(cx + sx / 2.0 - w, cy, sz / 2.0), [w, sy / 2.0, sz / 2.0]),
        (at(cx, cy - sy / 2.0 + w, sz / 2.0), [sx / 2.0, w, sz / 2.0]),
        (at(cx, cy + sy / 2.0 - w, sz / 2.0), [sx / 2.0, w, sz / 2.0]),
    ]
}

/// The hand and finger shapes of `robot`, placed for a TCP at `tcp` with
/// the fingers `opening` apart.
fn hand_at(
    robot: &Robot,
    shapes: &[PartShape],
    tcp: &Isometry3<f64>,
    opening: f64,
) -> Vec<(Isometry3<f64>, SharedShape)> {
    // The hand's parts are fixed to the flange: place the arm's anchors so
    // that the TCP lands at `tcp` (any joint values do; the ready pose's).
    let q = robot.ready;
    let anchors = robot.anchors(&q);
    let to_world = tcp * robot.tcp(&q).inverse();
    let moved: [Isometry3<f64>; DOF + 1] = std::array::from_fn(|k| to_world * anchors[k]);
    shapes
        .iter()
        .map(|s| {
            (
                robot.part_pose(&robot.parts[s.part], &moved, opening) * s.local,
                s.shape.clone(),
            )
        })
        .collect()
}

/// Whether some grasp of `robot`'s hand closes on an object of `kind` at
/// `pose` standing in the container (`center`, `size`, `wall`) with the
/// hand and fingers clear of its floor and walls: some finger yaw
/// ([`yaws`]), approach tilt ([`TILTS`]) and height ([`heights`]), the
/// fingers opened [`PRESHAPE_MARGIN`] wider than the object each side (at
/// most fully).
pub fn fits_in_container(
    robot: &Robot,
    kind: &ObjectKind,
    pose: &Isometry3<f64>,
    center: [f64; 2],
    size: [f64; 3],
    wall: f64,
) -> bool {
    fits_with(robot, kind, pose, (center, size, wall), &TILTS)
}

/// [`fits_in_container`] trying only `tilts`.
fn fits_with(
    robot: &Robot,
    kind: &ObjectKind,
    pose: &Isometry3<f64>,
    (center, size, wall): ([f64; 2], [f64; 3], f64),
    tilts: &[f64],
) -> bool {
    static PROCESS: std::sync::OnceLock<Vec<PartShape>> = std::sync::OnceLock::new();
    let own;
    let shapes: &[PartShape] = if std::ptr::eq(robot, crate::arm::robot()) {
        PROCESS.get_or_init(|| collide::hand(robot))
    } else {
        own = collide::hand(robot);
        &own
    };
    // Boxes of the container, with their bounds for a first test.
    let boxes: Vec<(
        parry3d::math::Pose,
        SharedShape,
        parry3d::bounding_volume::Aabb,
    )> = container_boxes(center, size, wall)
        .iter()
        .map(|(p, h)| {
            let pose = collide::pose(p);
            let shape = SharedShape::cuboid(h[0] as f32, h[1] as f32, h[2] as f32);
            let aabb = shape.compute_aabb(&pose);
            (pose, shape, aabb)
        })
        .collect();
    let (_, _, heading) = pose.rotation.euler_angles();
    let c = pose.translation.vector;
    let half = kind.size().map(|s| s / 2.0);
    for yaw in yaws(kind, heading, robot.max_opening()) {
        let across = Vector3::new(-yaw.sin(), yaw.cos(), 0.0);
        let extent: f64 = (0..3)
            .map(|k| 2.0 * half[k] * (pose.rotation * Vector3::ith(k, 1.0)).dot(&across).abs())
            .sum();
        let opening = (extent + 2.0 * PRESHAPE_MARGIN).min(robot.max_opening());
        for &tilt in tilts {
            for z in heights(c.z, half[2]) {
                let tcp = tcp_frame(Vector3::new(c.x, c.y, z), yaw, tilt);
                let clear = hand_at(robot, shapes, &tcp, opening).iter().all(|(at, s)| {
                    let p = collide::pose(at);
                    let aabb = s.compute_aabb(&p);
                    boxes.iter().all(|(bp, b, bb)| {
                        !aabb.intersects(bb)
                            || !query::intersection_test(&p, s.as_ref(), bp, b.as_ref())
                                .map(|r| r.intersecting)
                                .unwrap_or(false)
                    })
                });
                if clear {
                    return true;
                }
            }
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects::object;

    const BASKET: ([f64; 2], [f64; 3], f64) = ([0.5, 0.0], [0.26, 0.22, 0.10], 0.008);

    /// The kind standing on the basket's floor at `(dx, dy)` from its
    /// centre, heading `yaw`.
    fn at(kind: &ObjectKind, dx: f64, dy: f64, yaw: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(0.5 + dx, dy, BASKET.2 + kind.size()[2] / 2.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        )
    }

    fn fits(name: &str, dx: f64, dy: f64, yaw: f64, tilts: &[f64]) -> bool {
        let k = object(name).expect("kind");
        fits_with(Robot::fr3(), k, &at(k, dx, dy, yaw), BASKET, tilts)
    }

    #[test]
    fn what_a_franka_hand_picks_in_a_basket() {
        let level = [0.0];
        // On the basket's centre lines a cube is picked straight down: the
        // fingers closing across the basket, the 20.4 cm body spans the
        // 20.4 cm between its long walls.
        for d in [0.0, 0.04, 0.08] {
            assert!(fits("cube", d, 0.0, 0.0, &level), "{d}");
            assert!(fits("cube", 0.0, d, 0.0, &level), "{d}");
        }
        // Towards a corner, straight down only 2 cm each way off the
        // centre; tilted out to 7 cm (the corner slot, 6.5 and 4.7 cm).
        assert!(fits("cube", 0.02, 0.02, 0.0, &level));
        assert!(!fits("cube", 0.03, 0.03, 0.0, &level));
        assert!(fits("cube", 0.065, 0.047, 0.0, &TILTS));
        assert!(fits("cube", 0.07, 0.07, 0.0, &TILTS));
        assert!(!fits("cube", 0.08, 0.08, 0.0, &TILTS));
        // A banana lying along the long walls: on the centre line straight
        // down; 3 to 4 cm off it (6 to 7 cm from the wall) tilted; not
        // 1 to 2 cm off it, nor 5.5 cm from the wall.
        assert!(fits("banana", 0.0, 0.0, 0.0, &level));
        assert!(!fits("banana", 0.0, 0.03, 0.0, &level));
        assert!(fits("banana", 0.0, 0.03, 0.0, &TILTS));
        assert!(fits("banana", 0.0, 0.04, 0.0, &TILTS));
        assert!(!fits("banana", 0.0, 0.015, 0.0, &TILTS));
        assert!(!fits("banana", 0.0, 0.047, 0.0, &TILTS));
    }

    #[test]
    fn grasp_heights_stay_above_the_centre_and_each_is_tried_once() {
        let near = |a: Vec<f64>, b: &[f64]| {
            a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12)
        };
        assert!(near(heights(0.033, 0.025), &[0.033, 0.040, 0.048, 0.053]));
        // A low object: the deeper grasps would go below its centre.
        assert!(
            near(heights(0.01, 0.01), &[0.01, 0.015]),
            "{:?}",
            heights(0.01, 0.01)
        );
    }
}
