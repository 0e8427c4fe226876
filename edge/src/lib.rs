//! # proact-edge
//!
//! The edge agent that runs next to the robot: the environment state
//! estimator E, the plan monitor Φ, motion planning M and interruptible
//! execution, and the Zenoh link to the planner.
//!
//! Built so far:
//! - [`config`]: the `[edge]`, `[perception]` and `[sim]` sections;
//! - [`monitor`]: Φ's modes;
//! - [`perception`]: masks, label maps, the paper's CMR new-object test,
//!   the `Segmenter` trait and its sim backend.

pub mod agent;
pub mod collision;
pub mod config;
pub mod driver;
pub mod link;
pub mod monitor;
pub mod motion;
pub mod perception;
pub mod viz;

pub use config::EdgeConfig;
pub use monitor::MonitorMode;
