//! The one codec: `encode` and `decode` for every message.
//!
//! `decode` is strict. It rejects, naming the message and the field:
//! bytes that are not one JSON value (syntax errors, trailing garbage), an
//! unknown `v`, unknown fields (messages are closed; `Event` is the exception,
//! its kinds carry their own fields), missing fields, wrong types, unknown
//! enum values (action `op`, disturbance `kind`, ...), invalid IDs, and
//! semantic errors found by [`Validate`] (ranges, unit quaternions, names of
//! objects and containers that the message does not contain).
//!
//! `encode` validates too: a message that would be rejected on the far side
//! is never sent (and serde_json would quietly write a NaN as `null`).

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::validate::{Invalid, Validate};

/// A top-level message of the contract. Sealed: the set is the contract's.
pub trait Message: Serialize + DeserializeOwned + Validate + private::Sealed {
    /// The message's name as the contract spells it (`"PlanRequest"`).
    const NAME: &'static str;
}

mod private {
    pub trait Sealed {}
}

macro_rules! messages {
    ($($ty:ty => $name:literal),* $(,)?) => {
        $(
            impl private::Sealed for $ty {}
            impl Message for $ty {
                const NAME: &'static str = $name;
            }
        )*
    };
}

messages! {
    crate::EnvState => "EnvState",
    crate::Goal => "Goal",
    crate::Plan => "Plan",
    crate::PlanRequest => "PlanRequest",
    crate::PlanReply => "PlanReply",
    crate::Event => "Event",
    crate::Stats => "Stats",
}

/// Why bytes did not decode into a message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum DecodeError {
    /// Not JSON (or not UTF-8, or cut short).
    #[error("{message}: not valid JSON: {reason}")]
    Syntax {
        message: &'static str,
        reason: String,
    },
    /// More bytes after the message's JSON value.
    #[error("{message}: unexpected data after the JSON value (line {line}, column {column})")]
    Trailing {
        message: &'static str,
        line: usize,
        column: usize,
    },
    /// JSON of the wrong shape: missing or unknown field, wrong type, unknown
    /// enum value, invalid ID, unsupported `v`.
    #[error("{message}{}: {reason}", dotted(field))]
    Shape {
        message: &'static str,
        field: String,
        reason: String,
    },
    /// Well-formed but semantically invalid.
    #[error("{message}{}: {reason}", dotted(field))]
    Invalid {
        message: &'static str,
        field: String,
        reason: String,
    },
}

fn dotted(field: &str) -> String {
    if field.is_empty() {
        String::new()
    } else {
        format!(".{field}")
    }
}

impl DecodeError {
    /// The offending field's path (`state.objects[2].pose.q`), if known.
    pub fn field(&self) -> Option<&str> {
        match self {
            DecodeError::Shape { field, .. } | DecodeError::Invalid { field, .. } => {
                Some(field.as_str())
            }
            _ => None,
        }
    }

    /// The message type that was being decoded.
    pub fn message(&self) -> &'static str {
        match self {
            DecodeError::Syntax { message, .. }
            | DecodeError::Trailing { message, .. }
            | DecodeError::Shape { message, .. }
            | DecodeError::Invalid { message, .. } => message,
        }
    }
}

/// Why a message could not be encoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("refusing to encode an invalid {message}{}: {reason}", dotted(field))]
pub struct EncodeError {
    pub message: &'static str,
    pub field: String,
    pub reason: String,
}

/// Decodes one message from `bytes` (UTF-8 JSON).
pub fn decode<M: Message>(bytes: &[u8]) -> Result<M, DecodeError> {
    // The fast path: plain serde_json. Only a message that fails is decoded
    // again with path tracking, to name the offending field.
    let msg: M = match serde_json::from_slice(bytes) {
        Ok(m) => m,
        Err(_) => return Err(explain::<M>(bytes)),
    };
    msg.validate()
        .map_err(|Invalid { field, reason }| DecodeError::Invalid {
            message: M::NAME,
            field,
            reason,
        })?;
    Ok(msg)
}

/// Why `bytes` do not decode as `M`, with the path of the offending field.
fn explain<M: Message>(bytes: &[u8]) -> DecodeError {
    let mut de = serde_json::Deserializer::from_slice(bytes);
    match serde_path_to_error::deserialize::<_, M>(&mut de) {
        Err(e) => {
            let field = path_string(e.path());
            let inner = e.into_inner();
            if inner.is_syntax() || inner.is_eof() || inner.is_io() {
                DecodeError::Syntax {
                    message: M::NAME,
                    reason: inner.to_string(),
                }
            } else {
                DecodeError::Shape {
                    message: M::NAME,
                    field,
                    reason: inner.to_string(),
                }
            }
        }
        Ok(_) => match de.end() {
            Err(e) => DecodeError::Trailing {
                message: M::NAME,
                line: e.line(),
                column: e.column(),
            },
            Ok(()) => DecodeError::Syntax {
                message: M::NAME,
                reason: "does not decode".into(),
            },
        },
    }
}

/// Encodes a message as compact JSON, after validating it.
pub fn encode<M: Message>(msg: &M) -> Result<Vec<u8>, EncodeError> {
    msg.validate()
        .map_err(|Invalid { field, reason }| EncodeError {
            message: M::NAME,
            field,
            reason,
        })?;
    serde_json::to_vec(msg).map_err(|e| EncodeError {
        message: M::NAME,
        field: String::new(),
        reason: e.to_string(),
    })
}

/// serde_path_to_error renders the root as "."; we render it as "".
fn path_string(path: &serde_path_to_error::Path) -> String {
    if path.iter().next().is_none() {
        String::new()
    } else {
        path.to_string()
    }
}
