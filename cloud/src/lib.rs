//! # proact-cloud
//!
//! The planner service a fleet of robots shares: the paper's L, served over
//! Zenoh. It builds the paper's prompts, calls VLM backends, parses and
//! validates plans, and batches and supersedes requests across robots.
//!
//! Built so far:
//! - [`config`]: the `[planner]` section and its subsections.

pub mod config;

pub use config::{BackendKind, PlannerConfig};
