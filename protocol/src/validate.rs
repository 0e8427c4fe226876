//! Semantic checks that serde cannot express: ranges, unit quaternions,
//! cross references inside a message.
//!
//! A check reports *where* it failed as a field path (`state.objects[2].pose.q`).
//! Paths are built lazily from a stack of borrowed segments, so a message that
//! passes allocates nothing.

use std::fmt;

/// A semantic error: the field that is wrong and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Invalid {
    pub field: String,
    pub reason: String,
}

impl fmt::Display for Invalid {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.field, self.reason)
    }
}

impl std::error::Error for Invalid {}

/// Where in a message a check is looking.
#[derive(Debug, Clone, Copy)]
pub enum Path<'a> {
    Root,
    Field(&'a Path<'a>, &'static str),
    Index(&'a Path<'a>, usize),
    Key(&'a Path<'a>, &'a str),
}

impl<'a> Path<'a> {
    pub fn field(&'a self, name: &'static str) -> Path<'a> {
        Path::Field(self, name)
    }

    pub fn index(&'a self, i: usize) -> Path<'a> {
        Path::Index(self, i)
    }

    pub fn key(&'a self, k: &'a str) -> Path<'a> {
        Path::Key(self, k)
    }

    /// An error at this path.
    pub fn invalid(&self, reason: impl fmt::Display) -> Invalid {
        Invalid {
            field: self.to_string(),
            reason: reason.to_string(),
        }
    }
}

impl fmt::Display for Path<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Path::Root => Ok(()),
            Path::Field(Path::Root, name) => f.write_str(name),
            Path::Field(parent, name) => write!(f, "{parent}.{name}"),
            Path::Index(parent, i) => write!(f, "{parent}[{i}]"),
            Path::Key(parent, k) => write!(f, "{parent}[{k:?}]"),
        }
    }
}

/// Every message checks itself before it is encoded and after it is decoded.
pub trait Validate {
    fn validate_at(&self, at: Path<'_>) -> Result<(), Invalid>;

    fn validate(&self) -> Result<(), Invalid> {
        self.validate_at(Path::Root)
    }
}

pub(crate) fn finite(at: Path<'_>, x: f64) -> Result<(), Invalid> {
    if x.is_finite() {
        Ok(())
    } else {
        Err(at.invalid(format_args!("{x} is not a finite number")))
    }
}

pub(crate) fn all_finite(at: Path<'_>, xs: &[f64]) -> Result<(), Invalid> {
    for (i, &x) in xs.iter().enumerate() {
        finite(at.index(i), x)?;
    }
    Ok(())
}

/// Free text (instructions, messages): bounded so that one message cannot
/// carry megabytes of prose, and free of control characters other than
/// newlines and tabs.
pub(crate) fn text(at: Path<'_>, s: &str, max: usize, allow_empty: bool) -> Result<(), Invalid> {
    if !allow_empty && s.trim().is_empty() {
        return Err(at.invalid("is empty"));
    }
    if s.len() > max {
        return Err(at.invalid(format_args!("is {} bytes long (at most {max})", s.len())));
    }
    if let Some(c) = s
        .chars()
        .find(|&c| c.is_control() && c != '\n' && c != '\t')
    {
        return Err(at.invalid(format_args!("contains the control character {c:?}")));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_render_like_field_accessors() {
        let root = Path::Root;
        let state = root.field("state");
        let objects = state.field("objects");
        let second = objects.index(2);
        let q = second.field("q");
        assert_eq!(q.to_string(), "state.objects[2].q");
        let assign = root.field("assign");
        assert_eq!(assign.key("*").to_string(), "assign[\"*\"]");
        assert_eq!(Path::Root.to_string(), "");
    }

    #[test]
    fn text_rules() {
        let at = Path::Root;
        assert!(text(at.field("t"), "sort", 10, false).is_ok());
        assert!(text(at.field("t"), "  ", 10, false).is_err());
        assert!(text(at.field("t"), "", 10, true).is_ok());
        assert!(text(at.field("t"), "01234567890", 10, false).is_err());
        assert!(text(at.field("t"), "a\u{7}b", 10, false).is_err());
        assert!(text(at.field("t"), "a\nb", 10, false).is_ok());
    }
}
