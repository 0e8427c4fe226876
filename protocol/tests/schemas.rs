//! The JSON Schemas under `docs/schemas/` are the ones the types generate,
//! they accept the contract's example messages, and they refuse malformed ones.
//!
//! After changing a message: `UPDATE_SCHEMAS=1 cargo test -p proact-protocol --test schemas`.

use std::path::PathBuf;

use serde_json::{Value, json};

fn schema_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../docs/schemas")
}

fn golden(name: &str) -> Value {
    let path = format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"));
    serde_json::from_str(&std::fs::read_to_string(&path).expect("read")).expect("parse")
}

fn validator(name: &str) -> jsonschema::Validator {
    let path = schema_dir().join(format!("{name}.json"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let schema: Value = serde_json::from_str(&text).expect("schema is JSON");
    jsonschema::validator_for(&schema).unwrap_or_else(|e| panic!("{name}: invalid schema: {e}"))
}

#[test]
fn committed_schemas_are_up_to_date() {
    let dir = schema_dir();
    let update = std::env::var_os("UPDATE_SCHEMAS").is_some();
    let mut stale = Vec::new();
    for (name, text) in proact_protocol::schema::all() {
        let path = dir.join(format!("{name}.json"));
        if update {
            std::fs::create_dir_all(&dir).expect("create docs/schemas");
            std::fs::write(&path, &text).expect("write schema");
        } else if std::fs::read_to_string(&path).ok().as_deref() != Some(text.as_str()) {
            stale.push(path.display().to_string());
        }
    }
    assert!(
        stale.is_empty(),
        "out of date: {stale:?}; run UPDATE_SCHEMAS=1 cargo test -p proact-protocol --test schemas"
    );
}

#[test]
fn schemas_accept_the_contract_examples() {
    for (schema, file) in [
        ("EnvState", "env_state.json"),
        ("Goal", "goal.json"),
        ("Goal", "goal_text_only.json"),
        ("Plan", "plan.json"),
        ("PlanRequest", "plan_request.json"),
        ("PlanReply", "plan_reply_ok.json"),
        ("PlanReply", "plan_reply_error.json"),
        ("PlanReply", "plan_reply_superseded.json"),
        ("Event", "event_disturbance.json"),
        ("Event", "event_action_started.json"),
        ("Event", "event_episode_finished.json"),
        ("Stats", "stats.json"),
    ] {
        let v = validator(schema);
        let msg = golden(file);
        let errors: Vec<String> = v.iter_errors(&msg).map(|e| e.to_string()).collect();
        assert!(errors.is_empty(), "{schema} refuses {file}: {errors:?}");
    }
}

#[test]
fn schemas_refuse_malformed_messages() {
    type Breaker = Box<dyn Fn(&mut Value)>;
    let cases: Vec<(&str, &str, Breaker)> = vec![
        ("Goal", "goal.json", Box::new(|m| m["v"] = json!(2))),
        ("Goal", "goal.json", Box::new(|m| m["text"] = json!(""))),
        (
            "Plan",
            "plan.json",
            Box::new(|m| m["actions"][0]["op"] = json!("push")),
        ),
        ("Plan", "plan.json", Box::new(|m| m["robot"] = json!("r/1"))),
        ("Plan", "plan.json", Box::new(|m| m["extra"] = json!(true))),
        (
            "Plan",
            "plan.json",
            Box::new(|m| m["actions"][0]["target"] = json!("table")),
        ),
        (
            "EnvState",
            "env_state.json",
            Box::new(|m| m["objects"][0]["confidence"] = json!(2.0)),
        ),
        (
            "EnvState",
            "env_state.json",
            Box::new(|m| m["objects"][0]["pose"]["q"] = json!([0, 0, 1])),
        ),
        (
            "EnvState",
            "env_state.json",
            Box::new(|m| m["gripper"] = json!({ "holding": "two" })),
        ),
        (
            "PlanRequest",
            "plan_request.json",
            Box::new(|m| m["reason"] = json!("why")),
        ),
        (
            "PlanRequest",
            "plan_request.json",
            Box::new(|m| m["strategy"] = json!("gpt")),
        ),
        (
            "PlanReply",
            "plan_reply_ok.json",
            Box::new(|m| m["status"] = json!("fine")),
        ),
        (
            "PlanReply",
            "plan_reply_ok.json",
            Box::new(|m| m["latency_ms"] = json!(-1)),
        ),
        (
            "Event",
            "event_disturbance.json",
            Box::new(|m| m["kind"] = json!("exploded")),
        ),
        (
            "Event",
            "event_disturbance.json",
            Box::new(|m| m["disturbance"] = json!("object_moved")),
        ),
        (
            "Stats",
            "stats.json",
            Box::new(|m| m["requests"] = json!(-1)),
        ),
    ];
    for (i, (schema, file, break_it)) in cases.into_iter().enumerate() {
        let mut msg = golden(file);
        break_it(&mut msg);
        assert!(
            !validator(schema).is_valid(&msg),
            "case {i}: {schema} accepts a malformed {file}: {msg}"
        );
    }
}
