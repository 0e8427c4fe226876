//! Stage-two checks of config values, with errors that name the key and its
//! origin.

use std::fmt::Display;

use crate::error::ConfigError;
use crate::layers::ConfigDoc;

/// Checks values of one config document.
#[derive(Debug, Clone, Copy)]
pub struct Checker<'a> {
    doc: &'a ConfigDoc,
}

impl<'a> Checker<'a> {
    pub fn new(doc: &'a ConfigDoc) -> Self {
        Self { doc }
    }

    pub fn doc(&self) -> &'a ConfigDoc {
        self.doc
    }

    /// An error at `key`: "expected ...".
    pub fn fail(&self, key: &str, expected: impl Into<String>) -> ConfigError {
        ConfigError::key(self.doc.origin(key), key, expected)
    }

    /// `lo <= v <= hi`.
    pub fn range<T: PartialOrd + Display + Copy>(
        &self,
        key: &str,
        v: T,
        lo: T,
        hi: T,
    ) -> Result<T, ConfigError> {
        if lo <= v && v <= hi {
            Ok(v)
        } else {
            Err(self.fail(
                key,
                format!("expected a value from {lo} to {hi}, found {v}"),
            ))
        }
    }

    /// `v > 0` and finite.
    pub fn positive(&self, key: &str, v: f64) -> Result<f64, ConfigError> {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(self.fail(key, format!("expected a positive number, found {v}")))
        }
    }

    /// `v >= 1`.
    pub fn at_least_one<T: PartialOrd + Display + Copy + From<u8>>(
        &self,
        key: &str,
        v: T,
    ) -> Result<T, ConfigError> {
        if v >= T::from(1) {
            Ok(v)
        } else {
            Err(self.fail(key, format!("expected at least 1, found {v}")))
        }
    }

    /// Parses `v` with `parse`, mapping its error into one at `key`.
    pub fn parse<T, E: Display>(
        &self,
        key: &str,
        v: &str,
        parse: impl FnOnce(&str) -> Result<T, E>,
    ) -> Result<T, ConfigError> {
        parse(v).map_err(|e| self.fail(key, e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_key_and_bounds() {
        let doc = ConfigDoc::default();
        let c = Checker::new(&doc);
        assert_eq!(c.range("a.b", 0.5, 0.0, 1.0), Ok(0.5));
        let e = c
            .range("a.b", 2, 0, 1)
            .expect_err("out of range")
            .to_string();
        assert_eq!(
            e,
            "built-in default: key `a.b`: expected a value from 0 to 1, found 2"
        );
        assert!(c.positive("x", 0.0).is_err());
        assert!(c.positive("x", f64::NAN).is_err());
        assert!(c.at_least_one("n", 0u32).is_err());
        assert_eq!(c.at_least_one("n", 3u32), Ok(3));
    }
}
