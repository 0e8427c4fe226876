//! The simulated Panda behind the [`RobotDriver`] port: the arm follows the
//! trajectory it is given at the simulator's tick, a stop replaces it, the
//! gripper takes its stroke time and then grasps what is between the
//! fingers (a grasp on nothing opens again, as the Franka hand does).
//!
//! The arm's state lives here; the world it moves is lent per call
//! ([`SimArm::driver`]) by the rig that owns both.

use std::sync::Arc;

use proact_sim::world::World;

use crate::driver::{DriverError, GripStatus, JointState, MotionStatus, RobotDriver};
use crate::motion::{GRIP_TIME, Grip, JointPath};

/// What the simulated arm is doing.
#[derive(Debug, Clone, Default)]
pub struct SimArm {
    /// The trajectory and the time into it.
    path: Option<(Arc<JointPath>, f64)>,
    /// The last trajectory reached its end.
    done: bool,
    /// The gripper command and its elapsed time, then its result.
    grip: Option<(Grip, f64)>,
    grip_result: Option<bool>,
    /// Trajectories followed and stops, for tests.
    pub followed: u64,
    pub stops: u64,
}

impl SimArm {
    /// Advances the arm and the gripper by `dt` seconds in `world`.
    pub fn advance(&mut self, world: &mut World, dt: f64) {
        if let Some((path, t)) = &mut self.path {
            *t += dt;
            let end = path.duration();
            world.set_joints(path.at(t.min(end)).0);
            if *t >= end {
                self.path = None;
                self.done = true;
            }
        }
        if let Some((g, t)) = &mut self.grip {
            *t += dt;
            if *t >= GRIP_TIME {
                let g = *g;
                self.grip = None;
                self.grip_result = Some(match g {
                    Grip::Close => {
                        let got = world.close_gripper().is_some();
                        if !got {
                            world.open_gripper();
                        }
                        got
                    }
                    Grip::Open => {
                        if let Some((uid, at)) = world.open_gripper() {
                            let p = world.object(uid).map(|o| o.pose.translation.vector);
                            tracing::debug!("sim: let go of object {uid} at {p:?} ({at:?})");
                        }
                        false
                    }
                    Grip::Preshape { mm } => {
                        world.open_gripper_to(f64::from(mm) * 1e-3);
                        false
                    }
                });
            }
        }
    }

    /// Whether the arm or the gripper is moving.
    pub fn busy(&self) -> bool {
        self.path.is_some() || self.grip.is_some()
    }

    /// The driver over `world` for one agent step.
    pub fn driver<'a>(&'a mut self, world: &'a mut World) -> SimDriver<'a> {
        SimDriver { arm: self, world }
    }
}

/// [`SimArm`] with the world lent to it.
#[derive(Debug)]
pub struct SimDriver<'a> {
    arm: &'a mut SimArm,
    world: &'a mut World,
}

impl RobotDriver for SimDriver<'_> {
    fn joint_state(&self) -> Result<JointState, DriverError> {
        Ok(JointState {
            q: self.world.q,
            stamp_s: self.world.time,
        })
    }

    fn follow(&mut self, path: Arc<JointPath>) -> Result<(), DriverError> {
        self.arm.path = Some((path, 0.0));
        self.arm.done = false;
        self.arm.followed += 1;
        Ok(())
    }

    fn motion_status(&mut self) -> Result<MotionStatus, DriverError> {
        Ok(match &self.arm.path {
            Some((_, t)) => MotionStatus::Following { t: *t },
            None if self.arm.done => MotionStatus::Done,
            None => MotionStatus::Idle,
        })
    }

    fn stop(&mut self, stop: Arc<JointPath>) -> Result<(), DriverError> {
        self.arm.path = Some((stop, 0.0));
        self.arm.done = false;
        self.arm.stops += 1;
        Ok(())
    }

    fn grip(&mut self, g: Grip) -> Result<(), DriverError> {
        self.arm.grip = Some((g, 0.0));
        self.arm.grip_result = None;
        Ok(())
    }

    fn grip_status(&mut self) -> Result<GripStatus, DriverError> {
        if self.arm.grip.is_some() {
            return Ok(GripStatus::Moving);
        }
        Ok(match self.arm.grip_result.take() {
            Some(grasped) => GripStatus::Done { grasped },
            None => GripStatus::Idle,
        })
    }

    fn grasped(&self) -> bool {
        self.world.held().is_some()
    }
}
