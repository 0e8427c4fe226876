//! Where the arm can work: a top-down hand over a table point at a height.
//!
//! The Franka's reach (855 mm) is a sphere about its shoulder; a hand that
//! points straight down reaches less: on this arm about 0.80 m from the
//! base axis at 3 cm above the table, 0.81 m at 9–16 cm, 0.78 m at 30 cm
//! and 0.74 m at 42 cm, rotationally symmetric. Close in front of the base
//! (under 0.245 m at 9–16 cm) it cannot turn to every finger yaw. The usable
//! table's far corners (1.0 m away) are out of reach at any height.
//!
//! The scenario validator asks the same IK the motion planner uses, at the
//! height the planner carries objects at and for every finger yaw, so
//! whatever it accepts the arm can attempt (docs/scenarios.md); the IK's
//! coverage of what the rule accepts is tested on a grid
//! (`model/tests/ik_grid.rs`).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::objects::ObjectKind;
use crate::{arm, ik};

/// Clearance the motion planner keeps above the tallest thing when it
/// carries (the edge's `motion.clearance` default).
pub const CLEARANCE: f64 = 0.05;
/// The lowest transit height (the edge's `motion.min_transit` default).
pub const MIN_TRANSIT: f64 = 0.30;
/// Fingertips close this far below an object's top.
pub const GRASP_BELOW_TOP: f64 = 0.03;

/// How far below the TCP a held object of `kind` reaches.
pub fn hang(kind: &ObjectKind) -> f64 {
    let h = kind.size()[2];
    (h - GRASP_BELOW_TOP).max(h / 2.0)
}

/// The TCP height the planner carries at, given the highest top on the
/// table (objects, container rims) and the longest hang of what it carries.
pub fn carry_height(highest_top: f64, longest_hang: f64) -> f64 {
    (highest_top + longest_hang + CLEARANCE).max(MIN_TRANSIT)
}

/// The hand pointing down at `(x, y, z)`, fingers closing across `yaw`.
pub fn top_down(x: f64, y: f64, z: f64, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

/// Finger yaws the reach rule asks for, radians: every 45° (a parallel
/// gripper grasps the same way at `yaw` and `yaw + π`).
pub const RULE_YAWS: [f64; 4] = [
    0.0,
    std::f64::consts::FRAC_PI_4,
    std::f64::consts::FRAC_PI_2,
    3.0 * std::f64::consts::FRAC_PI_4,
];

/// Whether a top-down hand reaches `(x, y)` at height `z` with its fingers
/// across any yaw (each of [`RULE_YAWS`], either way round): whatever way
/// an object there turns, some grasp of it can be reached.
pub fn reachable(x: f64, y: f64, z: f64) -> bool {
    let mut seed = arm::ready();
    // Face the point: the search starts on the right side of the arm.
    seed[0] = y
        .atan2(x)
        .clamp(arm::limits().q_min[0], arm::limits().q_max[0]);
    RULE_YAWS.iter().all(|&yaw| {
        [yaw, yaw + std::f64::consts::PI]
            .iter()
            .any(|&a| ik::solve(&top_down(x, y, z, a), &seed).is_ok())
    })
}

/// Top-down grasp poses `(x, y, z, yaw)` over where an object's centre can
/// be (the usable table less the smallest footprint radius of the library),
/// every `dx` by `dy` metres, at three grasp heights (a flat box's
/// fingertips to a tall bottle's) and four yaws halfway between
/// [`RULE_YAWS`]: the IK coverage test's and benchmark's grid.
pub fn grasp_grid(dx: f64, dy: f64) -> Vec<(f64, f64, f64, f64)> {
    use crate::table::{X_RANGE, Y_RANGE};
    let r = crate::objects::kinds()
        .iter()
        .map(|k| k.footprint_radius())
        .fold(f64::INFINITY, f64::min);
    let (x0, x1) = (X_RANGE.0 + r, X_RANGE.1 - r);
    let (y0, y1) = (Y_RANGE.0 + r, Y_RANGE.1 - r);
    let mut poses = Vec::new();
    let xs = ((x1 - x0) / dx).floor() as usize;
    let ys = ((y1 - y0) / dy).floor() as usize;
    for i in 0..=xs {
        for j in 0..=ys {
            let (x, y) = (x0 + i as f64 * dx, y0 + j as f64 * dy);
            for z in [0.02, 0.09, 0.16] {
                for k in 0..4 {
                    let yaw = (f64::from(k) + 0.5) * std::f64::consts::FRAC_PI_4;
                    poses.push((x, y, z, yaw));
                }
            }
        }
    }
    poses
}

/// How far from the base axis the hand reaches at height `z` in the
/// direction of `(x, y)` (bisection to 5 mm): for error messages.
pub fn reach_towards(x: f64, y: f64, z: f64) -> f64 {
    let a = y.atan2(x);
    let (mut lo, mut hi) = (0.3, 1.0);
    if !reachable(lo * a.cos(), lo * a.sin(), z) {
        return 0.0;
    }
    while hi - lo > 0.005 {
        let mid = (lo + hi) / 2.0;
        if reachable(mid * a.cos(), mid * a.sin(), z) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reach_shrinks_with_height_and_misses_the_far_corners() {
        // Straight ahead.
        assert!(reachable(0.78, 0.0, 0.03));
        assert!(reachable(0.72, 0.0, 0.42));
        assert!(!reachable(0.80, 0.0, 0.42));
        // The usable table's corner is out of reach at any height.
        assert!(!reachable(0.80, 0.60, 0.03));
        let low = reach_towards(1.0, 0.0, 0.03);
        let high = reach_towards(1.0, 0.0, 0.42);
        assert!(low > high + 0.03, "{low} vs {high}");
        assert!((0.70..0.85).contains(&high), "{high}");
        // Close to the base, over the whole width.
        for y in [-0.5, 0.0, 0.5] {
            assert!(reachable(0.25, y, 0.05), "{y}");
        }
    }
}
