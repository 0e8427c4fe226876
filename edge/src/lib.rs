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
pub mod journal;
pub mod link;
pub mod monitor;
pub mod motion;
pub mod perception;
pub mod viz;

pub use config::EdgeConfig;

/// A protocol pose (`p`, `q` as x, y, z, w) as an isometry.
pub fn isometry(p: &proact_protocol::Pose) -> nalgebra::Isometry3<f64> {
    let [x, y, z] = p.p;
    let [qx, qy, qz, qw] = p.q;
    nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(x, y, z),
        nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(qw, qx, qy, qz)),
    )
}
pub use monitor::MonitorMode;
