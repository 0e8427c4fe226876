//! The arm this process drives: the [`Robot`] that `model.robot` names
//! (default: the shipped Franka Research 3), chosen once at start-up with
//! [`select`], and its kinematics as free functions for the planner, the
//! limit guard, the simulator and the renderer.
//!
//! One process drives one kind of arm (a fleet runs many of the same), so
//! the description is the process's, like its clock; what may differ — the
//! geometry the simulator judges contacts with (`sim.robot`) — is a
//! [`Robot`] value passed to whoever needs it.

use std::f64::consts::PI;
use std::sync::OnceLock;

use nalgebra::Isometry3;

pub use crate::robot::{DOF, Joints, Limits, Robot};

static ACTIVE: OnceLock<Robot> = OnceLock::new();

/// The arm's description: the one [`select`]ed, else the shipped FR3.
pub fn robot() -> &'static Robot {
    ACTIVE.get_or_init(|| Robot::fr3().clone())
}

/// Another robot was chosen first.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "the arm is already {current} ({from}); one process drives one kind of arm, not also {wanted}"
)]
pub struct AlreadySelected {
    pub current: String,
    pub from: String,
    pub wanted: String,
}

/// Makes `robot` the arm of this process. Choosing the same description
/// again is fine; another one after the first use is refused.
pub fn select(robot: Robot) -> Result<(), AlreadySelected> {
    let wanted = robot.source.clone();
    let mut fresh = Some(robot);
    let now = ACTIVE.get_or_init(|| fresh.take().unwrap_or_else(|| Robot::fr3().clone()));
    match fresh {
        None => Ok(()),
        Some(r) if r == *now => Ok(()),
        Some(_) => Err(AlreadySelected {
            current: now.name.clone(),
            from: now.source.clone(),
            wanted,
        }),
    }
}

/// The arm's joint limits.
pub fn limits() -> &'static Limits {
    &robot().limits
}

/// The pose the arm starts at and returns to.
pub fn ready() -> Joints {
    robot().ready
}

/// Each finger's travel from closed, metres (the fingers open to twice it).
pub fn finger_max() -> f64 {
    robot().finger_max
}

/// The widest the fingers open, metres.
pub fn max_opening() -> f64 {
    robot().max_opening()
}

/// Frames of links 1–7 and the flange, in the base frame.
pub fn link_frames(q: &Joints) -> [Isometry3<f64>; DOF + 1] {
    robot().link_frames(q)
}

/// The flange pose.
pub fn flange(q: &Joints) -> Isometry3<f64> {
    robot().flange(q)
}

/// The flange-to-TCP transform of the hand.
pub fn tcp_from_flange() -> Isometry3<f64> {
    robot().tcp_from_flange()
}

/// The tool centre point pose.
pub fn tcp(q: &Joints) -> Isometry3<f64> {
    robot().tcp(q)
}

/// The first joint outside its limits, with its value and limits.
pub fn limit_violation(q: &Joints) -> Option<(usize, f64, f64, f64)> {
    robot().limit_violation(q)
}

/// Wraps an angle to (−π, π].
pub fn wrap(a: f64) -> f64 {
    let mut a = a % (2.0 * PI);
    if a > PI {
        a -= 2.0 * PI;
    } else if a <= -PI {
        a += 2.0 * PI;
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_arm_is_the_fr3_and_another_cannot_replace_it_once_used() {
        assert_eq!(robot().name, "fr3");
        assert_eq!(select(Robot::fr3().clone()), Ok(()));
        let e = select(Robot::panda().clone()).expect_err("second robot");
        assert!(e.to_string().contains("one process drives one kind"), "{e}");
        assert_eq!(limit_violation(&ready()), None);
        assert!((wrap(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap(-0.5) + 0.5).abs() < 1e-12);
    }
}
