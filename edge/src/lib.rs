//! # proact-edge
//!
//! The edge agent that runs next to the robot: the environment state
//! estimator E, the plan monitor Φ, motion planning M and interruptible
//! execution, and the Zenoh link to the planner. The agent is
//! hardware-free: it reaches the robot, the camera and the planner only
//! through ports, so the simulator, a real arm and an evaluation harness
//! drive the same code.
//!
//! Layout:
//! - [`agent`]: the synchronous hot loop ([`Agent`], [`AgentConfig`], the
//!   [`PlanLink`] port, [`Io`] for the ports lent per step), its executor,
//!   plan requests and [`Outcome`];
//! - [`driver`]: the robot port [`RobotDriver`] and the [`LimitGuard`] every
//!   trajectory passes; [`camera`]: the camera port [`CameraSource`];
//! - [`runner`]: the one paced loop ([`runner::run`]), the [`Cell`] trait and
//!   [`HardwareCell`] (an agent on outside ports);
//! - [`perception`]: segmentation, tracking, CMR, poses, the augmented image;
//! - [`monitor`]: Φ's modes; [`motion`]: pick/place trajectories;
//!   [`collision`]: the parry3d scene;
//! - [`link`]: `ZenohLink`, the only module with Zenoh and tokio;
//!   [`journal`]: the local event record; [`viz`]: Foxglove channels;
//! - [`config`]: `[edge]`, `[perception]`, `[sim]`;
//! - `sim` (feature `sim`, default on): the simulated Panda and camera
//!   behind the ports and the scoring [`SimRig`](sim::SimRig).

pub mod agent;
pub mod camera;
pub mod collision;
pub mod config;
pub mod driver;
pub mod journal;
pub mod link;
pub mod monitor;
pub mod motion;
pub mod perception;
pub mod ros2;
pub mod runner;
#[cfg(feature = "sim")]
pub mod sim;
pub mod viz;

pub use agent::{Agent, AgentConfig, Io, Outbound, Outcome, PlanLink};
pub use camera::{CameraSource, Capture};
pub use config::EdgeConfig;
pub use driver::{DriverError, LimitGuard, RobotDriver};
pub use monitor::MonitorMode;
pub use proact_model::isometry;
pub use runner::{Cell, HardwareCell};
