//! # proact-cloud
//!
//! The planner service a fleet of robots shares: the paper's L, served over
//! Zenoh. It builds the paper's prompts, calls VLM backends, parses and
//! validates plans, and batches and supersedes requests across robots.
//!
//! Layout:
//! - [`config`]: the `[planner]` section and its subsections;
//! - [`builtin`]: the optimal symbolic planner (an oracle; `min_steps`);
//! - [`prompt`]: the paper's prompt template and its four strategies;
//! - [`parse`]: VLM answer → steps → grounded actions → validated plan.

pub mod backend;
pub mod builtin;
pub mod config;
pub mod fingerprint;
pub mod metrics;
pub mod metrics_http;
pub mod parse;
pub mod planner;
pub mod prompt;
pub mod record;
pub mod scheduler;
pub mod service;
pub mod testkit;

pub use config::{BackendKind, PlannerConfig};
