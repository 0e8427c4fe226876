//! # proact-runtime
//!
//! What every ProAct process needs besides the wire contract:
//! - [`layers`]: configuration in layers (defaults ← file ← `PROACT__*`
//!   environment ← `--set KEY=VALUE`), merged into a [`ConfigDoc`] that
//!   remembers where each key came from;
//! - [`error`]: [`ConfigError`], which names the file (or variable, or
//!   `--set`), the key and what was expected;
//! - [`zenoh_section`]: the shared `[zenoh]` and `prefix` keys and the Zenoh
//!   session they open;
//! - [`check`]: [`Checker`], the stage-two helper that validates keys;
//! - [`cli`]: [`ConfigArgs`], `--config FILE` and `--set KEY=VALUE`;
//! - [`secrets`]: API keys from the environment variables config names
//!   ([`Secret`], never in `Debug` or `Serialize`);
//! - [`record`]: the MCAP writer settings shared by recordings;
//! - [`logging`]: the tracing subscriber (colour only on a terminal).
//!
//! Each crate owns the config sections of what it runs (`[edge]` in
//! proact-edge, `[planner]` in proact-cloud) and validates them in its own
//! second stage; this crate holds only the machinery and the shared keys.

pub mod check;
pub mod cli;
pub mod error;
pub mod layers;
pub mod logging;
pub mod record;
pub mod secrets;
pub mod zenoh_section;

pub use check::Checker;
pub use cli::ConfigArgs;
pub use error::{ConfigError, Origin};
pub use layers::ConfigDoc;
pub use record::Recorder;
pub use secrets::Secret;
pub use zenoh_section::{ZenohMode, ZenohRaw, ZenohSettings, key_space};
