//! # proact-sim
//!
//! The simulated Franka tabletop that ProAct's closed loop, tests and
//! evaluation run on: a Franka arm (FR3 by default) on a table, baskets, YCB-like objects and one
//! RGB-D camera that sees the workspace. What is true of the robot and the
//! cell whether simulated or not (kinematics, IK, the camera model, the
//! object library and meshes, the table) lives in `proact-model`.
//!
//! Layout:
//! - [`scenario`]: scenario files (contract §4), validated with
//!   file/line/field errors; [`builtin`] the shipped S1–S7 by name;
//! - [`world`]: the world state, gripper attach/release, settling,
//!   disturbances at a time or an action's progress, the fixed-tick clock,
//!   the goal check and ground truth;
//! - [`contact`]: the contact judge — the robot's true geometry (links,
//!   hand, fingers) against the table, containers and objects every tick;
//! - [`render`]: the z-buffered software rasterizer (RGB8, depth, instance
//!   buffer) of the pinhole camera.

pub mod contact;
pub mod dataset;
pub mod generate;
pub mod render;
pub mod scenario;
pub mod world;

pub use scenario::{Scenario, ScenarioError, builtin};
pub use world::World;
