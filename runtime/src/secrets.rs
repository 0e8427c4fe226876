//! Secrets come only from environment variables whose *names* the config
//! holds (e.g. `planner.openai.api_key_env = "OPENAI_API_KEY"`). A secret's
//! value is never stored in a config struct that derives `Debug` or
//! `Serialize`, never logged and never recorded.

use std::fmt;

use crate::error::{ConfigError, Origin};

/// A secret read from the environment. `Debug` and `Display` print only the
/// variable's name.
#[derive(Clone)]
pub struct Secret {
    var: String,
    value: String,
}

impl Secret {
    /// Reads the variable `var`; `Ok(None)` if it is unset or empty.
    pub fn from_env(var: &str) -> Option<Self> {
        std::env::var(var)
            .ok()
            .filter(|v| !v.trim().is_empty())
            .map(|value| Self {
                var: var.to_owned(),
                value,
            })
    }

    /// A secret obtained some other way (a vault, a test), labelled with the
    /// name it is known by.
    pub fn from_value(var: impl Into<String>, value: impl Into<String>) -> Self {
        Self {
            var: var.into(),
            value: value.into(),
        }
    }

    /// Reads `var`, or says which variable to set for what.
    pub fn require(var: &str, key: &str, what: &str) -> Result<Self, ConfigError> {
        Self::from_env(var).ok_or_else(|| {
            ConfigError::key(
                Origin::Env(var.to_owned()),
                key,
                format!("{what} needs an API key: set the environment variable {var}"),
            )
        })
    }

    /// The secret itself, for the one place that sends it.
    pub fn expose(&self) -> &str {
        &self.value
    }

    pub fn var(&self) -> &str {
        &self.var
    }
}

impl fmt::Debug for Secret {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Secret(${})", self.var)
    }
}

/// The value of an environment-variable *name* key: a plausible variable
/// name, not a key pasted in by mistake.
pub fn check_env_var_name(doc_origin: Origin, key: &str, name: &str) -> Result<(), ConfigError> {
    let ok = !name.is_empty()
        && name.len() <= 128
        && name
            .chars()
            .all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_')
        && !name.starts_with(|c: char| c.is_ascii_digit());
    if ok {
        Ok(())
    } else {
        Err(ConfigError::key(
            doc_origin,
            key,
            "the name of an environment variable (A-Z, 0-9, _), e.g. OPENAI_API_KEY; \
             the key itself never goes in a config file",
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn debug_never_shows_the_value() {
        let s = Secret {
            var: "X_KEY".into(),
            value: "sk-very-secret".into(),
        };
        assert_eq!(format!("{s:?}"), "Secret($X_KEY)");
        assert_eq!(s.expose(), "sk-very-secret");
    }

    #[test]
    fn variable_names_are_checked() {
        assert!(check_env_var_name(Origin::Set, "k", "OPENAI_API_KEY").is_ok());
        for bad in ["", "sk-abc123", "lower", "1ABC", "A B"] {
            assert!(check_env_var_name(Origin::Set, "k", bad).is_err(), "{bad}");
        }
    }
}
