//! JSON Schemas of the messages, generated from the types.
//!
//! The committed copies under `docs/schemas/` are checked against these by
//! `protocol/tests/schemas.rs`; run `UPDATE_SCHEMAS=1 cargo test -p
//! proact-protocol --test schemas` after changing a message.

use schemars::{JsonSchema, SchemaGenerator};

use crate::{EnvState, Event, Goal, Plan, PlanReply, PlanRequest, Stats};

/// `(file stem, pretty JSON)` for every top-level message.
pub fn all() -> Vec<(&'static str, String)> {
    vec![
        ("EnvState", one::<EnvState>()),
        ("Goal", one::<Goal>()),
        ("Plan", one::<Plan>()),
        ("PlanRequest", one::<PlanRequest>()),
        ("PlanReply", one::<PlanReply>()),
        ("Event", one::<Event>()),
        ("Stats", one::<Stats>()),
    ]
}

fn one<T: JsonSchema>() -> String {
    let schema = SchemaGenerator::default().into_root_schema_for::<T>();
    let mut text = serde_json::to_string_pretty(&schema).unwrap_or_default();
    text.push('\n');
    text
}
