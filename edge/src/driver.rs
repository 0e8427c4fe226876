//! The robot port: [`RobotDriver`] is everything the executor asks of an
//! arm with a parallel gripper — the measured joint state, follow a
//! time-parameterised joint trajectory, replace it with a controlled stop,
//! open or close the gripper and learn what it grasped — with faults as
//! typed errors. A simulated Panda (`crate::sim`), a ROS 2
//! FollowJointTrajectory client or an FCI loop sit behind it alike: the
//! driver runs the trajectory at its own control rate; the executor polls.
//!
//! [`LimitGuard`] is the agent's own check of every trajectory before it
//! reaches any driver: inside the Franka's joint position limits, within
//! its velocity limits, and starting where the arm is. A trajectory that
//! breaks one is refused, never clamped silently.

use std::sync::Arc;

use proact_model::arm::{self, DOF, Joints};

use crate::motion::{Grip, JointPath};

/// Why the robot did not do what it was asked, or a fault it reports.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DriverError {
    #[error("joint {joint} to {value:.4} rad is outside its limits [{min:.4}, {max:.4}]")]
    JointLimit {
        joint: usize,
        value: f64,
        min: f64,
        max: f64,
    },
    #[error("joint {joint} would move at {speed:.3} rad/s, above its limit {limit:.3} rad/s")]
    Velocity {
        joint: usize,
        speed: f64,
        limit: f64,
    },
    #[error(
        "the trajectory starts {gap:.4} rad away from where joint {joint} is; the arm would jump"
    )]
    StartMismatch { joint: usize, gap: f64 },
    #[error("the robot refused the command: {0}")]
    Rejected(String),
    #[error("robot fault: {0}")]
    Fault(String),
    #[error("the robot did not answer within {0:.1} s")]
    Timeout(f64),
    #[error("the joint state is {age_ms:.0} ms old; holding")]
    Stale { age_ms: f64 },
}

/// The arm's measured joint positions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointState {
    pub q: Joints,
    /// When it was measured, seconds on the agent's clock.
    pub stamp_s: f64,
}

/// Where the arm is with the trajectory it was given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MotionStatus {
    /// No trajectory given, or the last one was stopped and the arm is at rest.
    Idle,
    /// Following the current trajectory, `t` seconds into it.
    Following { t: f64 },
    /// The current trajectory ran to its end; the arm is at rest there.
    Done,
}

/// Where the gripper is with its last command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GripStatus {
    /// No command given since the last result was read.
    Idle,
    /// Opening or closing.
    Moving,
    /// The command finished; `grasped`: closing caught an object (a
    /// failed grasp leaves the hand open again, as the Franka hand does).
    Done { grasped: bool },
}

/// A robot arm with a parallel gripper. Methods never block: commands
/// start something, the status calls say how far it got.
pub trait RobotDriver {
    /// The latest measured joint state.
    fn joint_state(&self) -> Result<JointState, DriverError>;
    /// Starts following `path` from its beginning (the arm is there and at
    /// rest), replacing any trajectory in progress.
    fn follow(&mut self, path: Arc<JointPath>) -> Result<(), DriverError>;
    /// The trajectory in progress.
    fn motion_status(&mut self) -> Result<MotionStatus, DriverError>;
    /// Replaces the trajectory in progress with `stop`, a decelerating
    /// continuation from where the arm is now (within the deceleration
    /// limit) that ends at rest. Default: follow it like any trajectory.
    fn stop(&mut self, stop: Arc<JointPath>) -> Result<(), DriverError> {
        self.follow(stop)
    }
    /// Starts opening or closing the gripper.
    fn grip(&mut self, g: Grip) -> Result<(), DriverError>;
    /// The gripper command in progress; a finished result is reported once.
    fn grip_status(&mut self) -> Result<GripStatus, DriverError>;
    /// Whether the gripper is closed on an object now.
    fn grasped(&self) -> bool;
    /// The arm's joint positions and whether the hand held an object at
    /// `stamp_s` (agent clock) — a camera frame's time, so that perception
    /// pairs a frame with the arm that is in it, not with the arm as it is
    /// when the frame is processed. `None`: the driver keeps no history
    /// (its frames are taken at the current state).
    fn state_at(&self, stamp_s: f64) -> Option<(Joints, bool)> {
        let _ = stamp_s;
        None
    }
}

/// Slack on the velocity check for rounding in the trajectory sampling.
const VELOCITY_SLACK: f64 = 1.02;
/// Largest distance (rad, any joint) between a trajectory's start and the
/// measured configuration.
pub const START_TOLERANCE: f64 = 0.02;
/// The guard samples a trajectory at this period, seconds.
const CHECK_DT: f64 = 0.004;

/// Checks every trajectory against the Franka's limits before it goes to
/// the driver; counts what it refused.
#[derive(Debug, Clone, Default)]
pub struct LimitGuard {
    /// Trajectories refused so far.
    pub refused: u64,
}

impl LimitGuard {
    /// Checks `path` against the limits and the measured start `from`.
    pub fn check(&mut self, path: &JointPath, from: &Joints) -> Result<(), DriverError> {
        let r = Self::check_path(path, from);
        if r.is_err() {
            self.refused += 1;
        }
        r
    }

    /// Checks `path`, then hands it to `driver` to follow.
    pub fn follow(
        &mut self,
        driver: &mut dyn RobotDriver,
        path: Arc<JointPath>,
    ) -> Result<(), DriverError> {
        let from = driver.joint_state()?.q;
        self.check(&path, &from)?;
        driver.follow(path)
    }

    /// Checks `stop`, then hands it to `driver` as the stop.
    pub fn stop(
        &mut self,
        driver: &mut dyn RobotDriver,
        stop: Arc<JointPath>,
    ) -> Result<(), DriverError> {
        // A stop starts where the arm is moving through, not at rest: only
        // the limits along it are checked.
        let start = stop.at(0.0).0;
        self.check(&stop, &start)?;
        driver.stop(stop)
    }

    fn check_path(path: &JointPath, from: &Joints) -> Result<(), DriverError> {
        // The waypoints themselves (sampling holds the spline at the limits,
        // so a waypoint outside them would not show in the samples).
        for q in &path.points {
            if let Some((joint, value, min, max)) = arm::limit_violation(q) {
                return Err(DriverError::JointLimit {
                    joint,
                    value,
                    min,
                    max,
                });
            }
        }
        let start = path.at(0.0).0;
        for j in 0..DOF {
            let gap = (start[j] - from[j]).abs();
            if gap > START_TOLERANCE {
                return Err(DriverError::StartMismatch { joint: j, gap });
            }
        }
        let d = path.duration();
        let n = (d / CHECK_DT).ceil().max(1.0) as usize;
        let mut last = start;
        let mut t_last = 0.0;
        for k in 0..=n {
            let t = (k as f64 * CHECK_DT).min(d);
            let q = path.at(t).0;
            if let Some((joint, value, min, max)) = arm::limit_violation(&q) {
                return Err(DriverError::JointLimit {
                    joint,
                    value,
                    min,
                    max,
                });
            }
            let dt = t - t_last;
            if dt > 1e-9 {
                for j in 0..DOF {
                    let speed = (q[j] - last[j]).abs() / dt;
                    if speed > arm::limits().dq_max[j] * VELOCITY_SLACK {
                        return Err(DriverError::Velocity {
                            joint: j,
                            speed,
                            limit: arm::limits().dq_max[j],
                        });
                    }
                }
            }
            last = q;
            t_last = t;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::JointPath;

    #[test]
    fn the_guard_refuses_limit_breaking_trajectories_and_passes_the_rest() {
        let mut guard = LimitGuard::default();
        let q0 = arm::ready();
        let mut q1 = q0;
        q1[0] += 0.3;
        let ok = JointPath::timed(vec![q0, q1], 0.5);
        guard
            .check(&ok, &q0)
            .expect("a timed path is within limits");

        // Timed for 40 times the limits: 0.3 rad peaks at ~13 rad/s.
        let fast = JointPath::timed(vec![q0, q1], 40.0);
        assert!(matches!(
            guard.check(&fast, &q0),
            Err(DriverError::Velocity { joint: 0, .. })
        ));
        let mut out = q0;
        out[3] = 0.5; // joint 4 must stay below -0.0698
        let outside = JointPath::timed(vec![q0, out], 0.05);
        assert!(matches!(
            guard.check(&outside, &q0),
            Err(DriverError::JointLimit { joint: 3, .. })
        ));
        let mut elsewhere = q0;
        elsewhere[5] += 0.2;
        assert!(matches!(
            guard.check(&ok, &elsewhere),
            Err(DriverError::StartMismatch { joint: 5, .. })
        ));
        assert_eq!(guard.refused, 3);
    }
}
