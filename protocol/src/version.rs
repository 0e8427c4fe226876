//! The protocol version field `"v": 1` that every message carries.

use std::borrow::Cow;

use schemars::{JsonSchema, Schema, SchemaGenerator, json_schema};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// The version this build speaks.
pub const PROTOCOL_VERSION: u64 = 1;

/// `"v": 1`. Any other value is rejected while decoding, with a message that
/// says which version this build speaks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct V1;

impl Serialize for V1 {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u64(PROTOCOL_VERSION)
    }
}

impl<'de> Deserialize<'de> for V1 {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let found = serde_json::Value::deserialize(d)?;
        if found.as_u64() == Some(PROTOCOL_VERSION) {
            Ok(V1)
        } else {
            Err(serde::de::Error::custom(format_args!(
                "unsupported protocol version {found} (this build speaks v {PROTOCOL_VERSION})"
            )))
        }
    }
}

impl JsonSchema for V1 {
    fn schema_name() -> Cow<'static, str> {
        Cow::Borrowed("ProtocolVersion")
    }

    fn json_schema(_: &mut SchemaGenerator) -> Schema {
        json_schema!({
            "description": "Protocol version; this is version 1.",
            "type": "integer",
            "const": PROTOCOL_VERSION,
        })
    }
}
