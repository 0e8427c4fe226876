//! The robot as the executor drives it: `RobotDriver` (joint state, joint
//! commands per control period, gripper), the simulator's implementation
//! (the simulated Panda in `World`), and a wrapper that enforces the
//! Franka's joint position and velocity limits on every command — a
//! command that would break one is refused, never clamped silently.

use proact_sim::panda::{self, DOF, DQ_MAX, Joints};
use proact_sim::world::World;

use crate::motion::Grip;

/// Why a command was refused.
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
    #[error("the robot refused the command: {0}")]
    Robot(String),
}

/// A robot arm with a parallel gripper.
pub trait RobotDriver {
    /// Measured joint positions.
    fn joints(&self) -> Joints;
    /// Moves to `q` over the next control period of `dt` seconds.
    fn command(&mut self, q: &Joints, dt: f64) -> Result<(), DriverError>;
    /// Closes or opens the gripper; `Ok(true)` when closing grasped something.
    fn grip(&mut self, g: Grip) -> Result<bool, DriverError>;
    /// Whether the gripper is closed on an object.
    fn grasped(&self) -> bool;
}

/// The simulated Panda.
impl RobotDriver for World {
    fn joints(&self) -> Joints {
        self.q
    }
    fn command(&mut self, q: &Joints, _dt: f64) -> Result<(), DriverError> {
        self.set_joints(*q);
        Ok(())
    }
    fn grip(&mut self, g: Grip) -> Result<bool, DriverError> {
        Ok(match g {
            Grip::Close => {
                let got = self.close_gripper().is_some();
                if !got {
                    // Closed on nothing: open again, as the Franka hand's
                    // failed grasp leaves it.
                    self.open_gripper();
                }
                got
            }
            Grip::Open => {
                self.open_gripper();
                false
            }
        })
    }
    fn grasped(&self) -> bool {
        self.held().is_some()
    }
}

/// Enforces joint position limits and `velocity_scale` × the joint velocity
/// limits between consecutive commands.
#[derive(Debug, Clone, Default)]
pub struct LimitGuard {
    last: Option<Joints>,
    /// Commands refused so far.
    pub refused: u64,
}

/// Slack on the velocity check for rounding in the trajectory sampling.
const VELOCITY_SLACK: f64 = 1.02;

impl LimitGuard {
    /// Checks `q` against the limits, then passes it to `driver`.
    pub fn command<D: RobotDriver + ?Sized>(
        &mut self,
        driver: &mut D,
        q: &Joints,
        dt: f64,
    ) -> Result<(), DriverError> {
        if let Err(e) = self.check(&driver.joints(), q, dt) {
            self.refused += 1;
            return Err(e);
        }
        driver.command(q, dt)?;
        self.last = Some(*q);
        Ok(())
    }

    fn check(&self, measured: &Joints, q: &Joints, dt: f64) -> Result<(), DriverError> {
        if let Some((joint, value, min, max)) = panda::limit_violation(q) {
            return Err(DriverError::JointLimit {
                joint,
                value,
                min,
                max,
            });
        }
        let from = self.last.unwrap_or(*measured);
        if dt > 0.0 {
            for j in 0..DOF {
                let speed = (q[j] - from[j]).abs() / dt;
                if speed > DQ_MAX[j] * VELOCITY_SLACK {
                    return Err(DriverError::Velocity {
                        joint: j,
                        speed,
                        limit: DQ_MAX[j],
                    });
                }
            }
        }
        Ok(())
    }
}

/// Any driver behind a [`LimitGuard`].
#[derive(Debug, Clone)]
pub struct Limited<D> {
    pub inner: D,
    pub guard: LimitGuard,
}

impl<D: RobotDriver> Limited<D> {
    pub fn new(inner: D) -> Self {
        Self {
            inner,
            guard: LimitGuard::default(),
        }
    }
}

impl<D: RobotDriver> RobotDriver for Limited<D> {
    fn joints(&self) -> Joints {
        self.inner.joints()
    }
    fn command(&mut self, q: &Joints, dt: f64) -> Result<(), DriverError> {
        self.guard.command(&mut self.inner, q, dt)
    }
    fn grip(&mut self, g: Grip) -> Result<bool, DriverError> {
        self.inner.grip(g)
    }
    fn grasped(&self) -> bool {
        self.inner.grasped()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn world() -> World {
        let p = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../config/scenarios/S1.toml");
        World::new(&proact_sim::scenario::Scenario::load(&p).expect("S1"), 30.0)
    }

    #[test]
    fn the_guard_refuses_limit_breaking_commands_and_passes_the_rest() {
        let mut arm = Limited::new(world());
        let q0 = arm.joints();
        let mut small = q0;
        small[0] += 0.01;
        arm.command(&small, 1.0 / 30.0).expect("within limits");
        assert_eq!(arm.joints(), small);
        let mut fast = small;
        fast[0] += 0.5; // 15 rad/s at 30 Hz
        assert!(matches!(
            arm.command(&fast, 1.0 / 30.0),
            Err(DriverError::Velocity { joint: 0, .. })
        ));
        let mut out = small;
        out[3] = 0.5; // joint 4 must stay below -0.0698
        assert!(matches!(
            arm.command(&out, 10.0),
            Err(DriverError::JointLimit { joint: 3, .. })
        ));
        assert_eq!(arm.joints(), small, "refused commands do not move the arm");
        assert_eq!(arm.guard.refused, 2);
    }

    #[test]
    fn the_sim_gripper_reports_what_it_grasped() {
        let mut w = world();
        assert!(
            !w.grip(Grip::Close).expect("closes"),
            "nothing between the fingers at the ready pose"
        );
        assert!(!w.grasped());
    }
}
