//! Validated identifiers.
//!
//! Robot, planner-instance and container IDs travel inside key expressions and
//! messages, so they are checked once, where they enter, and carried as
//! newtypes afterwards. All three share the contract's alphabet
//! `[A-Za-z0-9_-]{1,64}` (`../shared/CONTRACT.md` §2): no `/`, `*` or `$`, so an
//! ID can never widen or split a key expression.

use std::borrow::Cow;
use std::fmt;
use std::str::FromStr;

use schemars::{JsonSchema, Schema, SchemaGenerator, json_schema};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Object IDs are plain `u32`s assigned by the edge's tracker; they stay
/// stable for as long as the object is tracked.
pub type ObjectId = u32;

/// The longest ID accepted.
pub const MAX_ID_LEN: usize = 64;

/// Why a string is not a valid ID.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum IdError {
    #[error("is empty (expected 1 to {MAX_ID_LEN} characters of [A-Za-z0-9_-])")]
    Empty,
    #[error("is {len} characters long (at most {MAX_ID_LEN})")]
    TooLong { len: usize },
    #[error("contains {found:?} at byte {at} (allowed: A-Z a-z 0-9 _ -)")]
    BadChar { found: char, at: usize },
    #[error("{0:?} is reserved for an object location and cannot name a container")]
    Reserved(&'static str),
}

fn check_name(s: &str) -> Result<(), IdError> {
    if s.is_empty() {
        return Err(IdError::Empty);
    }
    if s.len() > MAX_ID_LEN {
        return Err(IdError::TooLong { len: s.len() });
    }
    if let Some((at, found)) = s
        .char_indices()
        .find(|&(_, c)| !(c.is_ascii_alphanumeric() || c == '_' || c == '-'))
    {
        return Err(IdError::BadChar { found, at });
    }
    Ok(())
}

macro_rules! id_newtype {
    ($(#[$doc:meta])* $name:ident, $schema_name:literal, $extra:expr) => {
        $(#[$doc])*
        #[derive(Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
        pub struct $name(String);

        impl $name {
            /// Validates `s` and wraps it.
            pub fn new(s: impl Into<String>) -> Result<Self, IdError> {
                let s = s.into();
                check_name(&s)?;
                let extra: fn(&str) -> Result<(), IdError> = $extra;
                extra(&s)?;
                Ok(Self(s))
            }

            pub fn as_str(&self) -> &str {
                &self.0
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(&self.0)
            }
        }

        impl fmt::Debug for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, "{}({:?})", stringify!($name), self.0)
            }
        }

        impl AsRef<str> for $name {
            fn as_ref(&self) -> &str {
                &self.0
            }
        }

        impl FromStr for $name {
            type Err = IdError;
            fn from_str(s: &str) -> Result<Self, IdError> {
                Self::new(s)
            }
        }

        impl TryFrom<&str> for $name {
            type Error = IdError;
            fn try_from(s: &str) -> Result<Self, IdError> {
                Self::new(s)
            }
        }

        impl PartialEq<str> for $name {
            fn eq(&self, other: &str) -> bool {
                self.0 == other
            }
        }

        impl PartialEq<&str> for $name {
            fn eq(&self, other: &&str) -> bool {
                self.0 == *other
            }
        }

        impl Serialize for $name {
            fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.serialize_str(&self.0)
            }
        }

        impl<'de> Deserialize<'de> for $name {
            fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                let s = Cow::<'de, str>::deserialize(d)?;
                Self::new(&*s).map_err(|e| {
                    serde::de::Error::custom(format_args!(
                        "invalid {} {:?}: {e}",
                        $schema_name,
                        truncate(&s),
                    ))
                })
            }
        }

        impl JsonSchema for $name {
            fn schema_name() -> Cow<'static, str> {
                Cow::Borrowed($schema_name)
            }

            fn json_schema(_: &mut SchemaGenerator) -> Schema {
                id_schema($schema_name)
            }
        }
    };
}

// Deserialize error messages must not echo arbitrarily long input.
fn truncate(s: &str) -> &str {
    match s.char_indices().nth(80) {
        Some((i, _)) => &s[..i],
        None => s,
    }
}

fn id_schema(name: &str) -> Schema {
    let mut schema = json_schema!({
        "type": "string",
        "minLength": 1,
        "maxLength": MAX_ID_LEN,
        "pattern": "^[A-Za-z0-9_-]{1,64}$",
    });
    if name == "ContainerId" {
        schema.insert(
            "not".into(),
            serde_json::json!({ "enum": ["table", "gripper"] }),
        );
    }
    schema
}

fn no_extra(_: &str) -> Result<(), IdError> {
    Ok(())
}

fn not_a_location(s: &str) -> Result<(), IdError> {
    match s {
        "table" => Err(IdError::Reserved("table")),
        "gripper" => Err(IdError::Reserved("gripper")),
        _ => Ok(()),
    }
}

id_newtype!(
    /// A robot's ID: one path segment of `{prefix}/robots/{robot}/...`.
    RobotId,
    "RobotId",
    no_extra
);

id_newtype!(
    /// A planner instance's ID, as in `{prefix}/planner/alive/{instance}`.
    InstanceId,
    "InstanceId",
    no_extra
);

id_newtype!(
    /// A container's ID (e.g. `red_basket`). `table` and `gripper` are
    /// reserved: they are object locations.
    ContainerId,
    "ContainerId",
    not_a_location
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_the_contract_alphabet() {
        for ok in ["r1", "robot_07", "A-b_C", &"x".repeat(64)] {
            assert!(RobotId::new(ok).is_ok(), "{ok}");
        }
    }

    #[test]
    fn rejects_everything_else() {
        assert_eq!(RobotId::new(""), Err(IdError::Empty));
        assert_eq!(
            RobotId::new("x".repeat(65)),
            Err(IdError::TooLong { len: 65 })
        );
        assert_eq!(
            RobotId::new("r/1"),
            Err(IdError::BadChar { found: '/', at: 1 })
        );
        for bad in ["r*", "r$", "r 1", "é", "a.b", "**"] {
            assert!(RobotId::new(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn container_ids_cannot_be_locations() {
        assert_eq!(ContainerId::new("table"), Err(IdError::Reserved("table")));
        assert_eq!(
            ContainerId::new("gripper"),
            Err(IdError::Reserved("gripper"))
        );
        assert!(ContainerId::new("red_basket").is_ok());
        // A robot may be called "table"; only containers are restricted.
        assert!(RobotId::new("table").is_ok());
    }

    #[test]
    fn deserialize_names_the_problem() {
        let err = serde_json::from_str::<RobotId>("\"a/b\"").unwrap_err();
        assert!(err.to_string().contains("invalid RobotId"), "{err}");
        assert!(err.to_string().contains("'/'"), "{err}");
    }
}
