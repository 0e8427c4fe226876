//! Configuration errors that name the source, the key and what was expected.

use std::fmt;
use std::path::PathBuf;

/// Where a configuration value came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Origin {
    /// A config file.
    File(PathBuf),
    /// An environment variable (`PROACT__SECTION__KEY`).
    Env(String),
    /// A `--set KEY=VALUE` argument.
    Set,
    /// The built-in default.
    Default,
}

impl fmt::Display for Origin {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Origin::File(p) => write!(f, "{}", p.display()),
            Origin::Env(var) => write!(f, "environment variable {var}"),
            Origin::Set => f.write_str("--set"),
            Origin::Default => f.write_str("built-in default"),
        }
    }
}

/// A configuration error: `{origin}: key `{key}`: {problem}`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{path}: cannot read config file: {reason}", path = .path.display())]
    Read { path: PathBuf, reason: String },
    /// The file is not valid TOML.
    #[error("{path}: invalid TOML: {reason}", path = .path.display())]
    Syntax { path: PathBuf, reason: String },
    /// A `--set` argument is not `KEY=VALUE`.
    #[error("--set {arg:?}: {reason}")]
    BadOverride { arg: String, reason: String },
    /// A key has the wrong type or value, or is unknown.
    #[error("{origin}: key `{key}`: {expected}")]
    Key {
        origin: Origin,
        key: String,
        expected: String,
    },
}

impl ConfigError {
    pub fn key(origin: Origin, key: impl Into<String>, expected: impl Into<String>) -> Self {
        ConfigError::Key {
            origin,
            key: key.into(),
            expected: expected.into(),
        }
    }
}
