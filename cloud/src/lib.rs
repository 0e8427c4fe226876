//! # proact-cloud
//!
//! The planner service a fleet of robots shares: the paper's L, served over
//! Zenoh. It builds the paper's prompts, calls VLM backends, parses and
//! validates plans, and batches and supersedes requests across robots.
//!
//! Layout:
//! - [`config`]: the `[planner]` section and its subsections; builds the
//!   configured backend ([`PlannerConfig::backend`]);
//! - [`service`]: the Zenoh queryables and liveliness, the driver task that
//!   runs the scheduler's decisions ([`service::serve`]);
//! - [`scheduler`]: supersession, batching, caps, fairness, deadlines — a
//!   plain state machine;
//! - [`planner`]: prompt → backend → parse → ground → validate, asking again;
//! - [`prompt`]: the paper's prompt template and its four strategies;
//! - [`parse`]: VLM answer → steps → grounded actions → validated plan;
//! - [`builtin`]: the optimal symbolic planner (an oracle; `min_steps`);
//! - [`backend`]: the [`VlmBackend`] trait and its implementations (builtin,
//!   scripted, OpenAI-compatible, Gemini, Anthropic, replay; HTTP retries);
//! - [`reply`]: plan replies built in one place (service, in-process
//!   planners, tests);
//! - [`fingerprint`]: stable request hashes for dedup and replay;
//! - [`record`]: the planner's exchanges as MCAP;
//! - [`metrics`], [`metrics_http`]: `Stats` and Prometheus;
//! - [`testkit`]: fixtures and the fake OpenAI-compatible server for tests.

pub mod backend;
pub mod builtin;
pub mod config;
pub mod fingerprint;
pub mod limits;
pub mod metrics;
pub mod metrics_http;
pub mod parse;
pub mod planner;
pub mod pool;
pub mod prompt;
pub mod record;
pub mod reply;
pub mod scheduler;
pub mod service;
pub mod testkit;

pub use backend::VlmBackend;
pub use config::{BackendKind, PlannerConfig};
pub use planner::Planner;
pub use service::{ServiceConfig, ServiceHandle, serve};
