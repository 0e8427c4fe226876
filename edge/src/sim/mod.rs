//! Everything simulated on the edge side, behind the agent's ports (the
//! `sim` feature, on by default): the simulated Panda as a
//! [`RobotDriver`](crate::driver::RobotDriver) ([`driver`]), the rendered
//! RGB-D camera as a [`CameraSource`](crate::camera::CameraSource)
//! ([`camera`]), and [`SimRig`], which ticks the world, fires the
//! scenario's disturbances and scores episodes on the truth.

pub mod camera;
pub mod driver;
pub mod ledger;
pub mod rig;

pub use rig::{RigConfig, SimRig, warn_hidden};
