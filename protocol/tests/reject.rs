//! Every rejection path of `decode`: the error names the message, the field
//! (where there is one) and what is wrong.

use proact_protocol::*;

fn data(name: &str) -> String {
    let path = format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// A golden message as a JSON value, to be broken in one place.
fn golden(name: &str) -> serde_json::Value {
    serde_json::from_str(&data(name)).expect("golden parses")
}

/// Decodes `json` as `M` and checks that it fails at `field` with a reason
/// containing `reason`.
#[track_caller]
fn rejects<M: Message + std::fmt::Debug>(json: &serde_json::Value, field: &str, reason: &str) {
    rejects_bytes::<M>(json.to_string().as_bytes(), Some(field), reason);
}

#[track_caller]
fn rejects_bytes<M: Message + std::fmt::Debug>(bytes: &[u8], field: Option<&str>, reason: &str) {
    let err = decode::<M>(bytes).expect_err("must be rejected");
    let shown = err.to_string();
    assert_eq!(err.field(), field, "field of: {shown}");
    assert!(
        shown.contains(reason),
        "{shown:?} should contain {reason:?}"
    );
    assert!(
        shown.starts_with(M::NAME),
        "{shown:?} should name {}",
        M::NAME
    );
}

#[test]
fn unknown_or_missing_version() {
    let mut g = golden("goal.json");
    g["v"] = 2.into();
    rejects::<Goal>(
        &g,
        "v",
        "unsupported protocol version 2 (this build speaks v 1)",
    );
    g["v"] = "1".into();
    rejects::<Goal>(&g, "v", "unsupported protocol version \"1\"");
    g.as_object_mut().expect("object").remove("v");
    rejects::<Goal>(&g, "", "missing field `v`");
    let mut s = golden("env_state.json");
    s["v"] = 0.into();
    rejects::<EnvState>(&s, "v", "unsupported protocol version 0");
}

#[test]
fn syntax_and_trailing_garbage() {
    let good = data("plan.json");
    rejects_bytes::<Plan>(b"", None, "not valid JSON");
    rejects_bytes::<Plan>(b"{\"v\":1,", None, "not valid JSON");
    rejects_bytes::<Plan>(&good.as_bytes()[..good.len() / 2], None, "not valid JSON");
    rejects_bytes::<Plan>(b"\xff\xfe", None, "not valid JSON");
    let trailing = format!("{} x", good.trim());
    rejects_bytes::<Plan>(
        trailing.as_bytes(),
        None,
        "unexpected data after the JSON value",
    );
    let twice = format!("{good}{good}");
    rejects_bytes::<Plan>(
        twice.as_bytes(),
        None,
        "unexpected data after the JSON value",
    );
    // Whitespace around the value is fine.
    assert!(decode::<Plan>(format!("\n {good} \n").as_bytes()).is_ok());
}

#[test]
fn unknown_and_missing_fields() {
    let mut p = golden("plan.json");
    p["colour"] = "red".into();
    rejects::<Plan>(&p, "colour", "unknown field `colour`");
    let mut p = golden("plan.json");
    p["actions"][1]["speed"] = 1.into();
    rejects::<Plan>(&p, "actions[1]", "unknown field `speed`");
    let mut p = golden("plan.json");
    p.as_object_mut().expect("object").remove("seq");
    rejects::<Plan>(&p, "", "missing field `seq`");
    let mut r = golden("plan_request.json");
    r["state"]["objects"][0]
        .as_object_mut()
        .expect("object")
        .remove("pose");
    rejects::<PlanRequest>(&r, "state.objects[0]", "missing field `pose`");
}

#[test]
fn unknown_action_ops_and_enum_values() {
    let mut p = golden("plan.json");
    p["actions"][1]["op"] = "push".into();
    rejects::<Plan>(&p, "actions[1].op", "unknown variant `push`");
    let mut p = golden("plan.json");
    p["actions"][0]
        .as_object_mut()
        .expect("object")
        .remove("target");
    rejects::<Plan>(&p, "actions[0]", "missing field `target`");
    let mut r = golden("plan_request.json");
    r["disturbances"][0]["kind"] = "object_moved".into();
    rejects::<PlanRequest>(&r, "disturbances[0].kind", "unknown variant `object_moved`");
    let mut r = golden("plan_request.json");
    r["reason"] = "because".into();
    rejects::<PlanRequest>(&r, "reason", "unknown variant `because`");
    let mut r = golden("plan_request.json");
    r["strategy"] = "gpt".into();
    rejects::<PlanRequest>(&r, "strategy", "unknown variant `gpt`");
    let mut r = golden("plan_request.json");
    r["image"]["encoding"] = "image/bmp".into();
    rejects::<PlanRequest>(&r, "image.encoding", "unknown variant `image/bmp`");
    let mut e = golden("plan_reply_error.json");
    e["error"]["code"] = "oops".into();
    rejects::<PlanReply>(&e, "error.code", "unknown variant `oops`");
    let mut e = golden("plan_reply_ok.json");
    e["status"] = "maybe".into();
    rejects::<PlanReply>(&e, "status", "unknown variant `maybe`");
    let mut ev = golden("event_disturbance.json");
    ev["kind"] = "exploded".into();
    rejects_bytes::<Event>(
        ev.to_string().as_bytes(),
        Some(""),
        "unknown variant `exploded`",
    );
}

#[test]
fn invalid_ids() {
    let mut p = golden("plan.json");
    p["robot"] = "r/1".into();
    rejects::<Plan>(&p, "robot", "invalid RobotId \"r/1\"");
    let mut p = golden("plan.json");
    p["robot"] = "".into();
    rejects::<Plan>(&p, "robot", "is empty");
    let mut p = golden("plan.json");
    p["robot"] = "r".repeat(65).into();
    rejects::<Plan>(&p, "robot", "65 characters long");
    let mut p = golden("plan.json");
    p["actions"][0]["target"] = "table".into();
    rejects::<Plan>(&p, "actions[0]", "reserved");
    let mut p = golden("plan.json");
    p["actions"][1]["object"] = (-1).into();
    rejects::<Plan>(&p, "actions[1]", "invalid value: integer `-1`");
    let mut p = golden("plan.json");
    p["actions"][1]["object"] = 4_294_967_296_u64.into();
    rejects::<Plan>(&p, "actions[1]", "invalid value");
    let mut s = golden("env_state.json");
    s["objects"][0]["location"] = "shelf*".into();
    rejects::<EnvState>(&s, "objects[0].location", "invalid location");
    let mut st = golden("stats.json");
    st["instance"] = "a b".into();
    rejects::<Stats>(&st, "instance", "invalid InstanceId");
}

#[test]
fn out_of_range_values() {
    let mut s = golden("env_state.json");
    s["objects"][0]["confidence"] = 1.5.into();
    rejects::<EnvState>(&s, "objects[0].confidence", "outside [0, 1]");
    let mut s = golden("env_state.json");
    s["objects"][1]["pose"]["q"] = serde_json::json!([0, 0, 0, 0]);
    rejects::<EnvState>(&s, "objects[1].pose.q", "quaternion norm is 0.0000");
    let mut s = golden("env_state.json");
    s["objects"][1]["pose"]["q"] = serde_json::json!([0, 0, 1]);
    rejects::<EnvState>(&s, "objects[1].pose.q", "invalid length 3");
    let mut s = golden("env_state.json");
    s["containers"][0]["max"] = serde_json::json!([0.2, 0.51, 0.1]);
    rejects::<EnvState>(&s, "containers[0].max", "x bound 0.2 is not above min 0.32");
    let mut s = golden("env_state.json");
    s["seq"] = (-3).into();
    rejects::<EnvState>(&s, "seq", "invalid value");
    rejects_bytes::<EnvState>(
        data("env_state.json")
            .replace("0.35, 0.05", "1e999, 0.05")
            .as_bytes(),
        None,
        "number out of range",
    );
    let mut r = golden("plan_reply_ok.json");
    r["latency_ms"] = (-1.0).into();
    rejects::<PlanReply>(&r, "latency_ms", "negative");
    let mut g = golden("goal.json");
    g["text"] = "".into();
    rejects::<Goal>(&g, "text", "is empty");
    let mut g = golden("goal.json");
    g["text"] = "x".repeat(5000).into();
    rejects::<Goal>(&g, "text", "5000 bytes long");
    let mut g = golden("goal.json");
    g["assign"]["toys and games"] = "red_basket".into();
    rejects::<Goal>(&g, "assign[\"toys and games\"]", "a category must be");
    let mut r = golden("plan_request.json");
    r["image"]["data"] = "not base64!".into();
    rejects::<PlanRequest>(&r, "image.data", "invalid base64");
    let mut r = golden("plan_request.json");
    r["request_id"] = "".into();
    rejects::<PlanRequest>(&r, "request_id", "1 to 128 bytes");
}

#[test]
fn unknown_objects_and_containers() {
    let mut s = golden("env_state.json");
    s["objects"][2]["location"] = "blue_basket".into();
    rejects::<EnvState>(
        &s,
        "objects[2].location",
        "\"blue_basket\", which is not in containers",
    );
    let mut s = golden("env_state.json");
    s["gripper"]["holding"] = 9.into();
    rejects::<EnvState>(
        &s,
        "gripper.holding",
        "names object 9, which is not in objects",
    );
    let mut s = golden("env_state.json");
    s["gripper"]["holding"] = serde_json::Value::Null;
    rejects::<EnvState>(&s, "gripper.holding", "object 2's location is \"gripper\"");
    let mut s = golden("env_state.json");
    s["gripper"]["holding"] = 1.into();
    rejects::<EnvState>(
        &s,
        "gripper.holding",
        "object 1's location is not \"gripper\"",
    );
    let mut s = golden("env_state.json");
    s["objects"][0]["location"] = "gripper".into();
    rejects::<EnvState>(&s, "objects[1].location", "both in the gripper");
    let mut s = golden("env_state.json");
    s["objects"][1]["id"] = 1.into();
    rejects::<EnvState>(&s, "objects[1].id", "object 1 appears twice");
    let mut s = golden("env_state.json");
    s["containers"][1]["id"] = "red_basket".into();
    rejects::<EnvState>(&s, "containers[1].id", "appears twice");
    let mut r = golden("plan_request.json");
    r["goal"]["assign"]["food"] = "green_basket".into();
    rejects::<PlanRequest>(
        &r,
        "goal.assign[\"food\"]",
        "\"green_basket\", which is not in state.containers",
    );
    let mut r = golden("plan_request.json");
    r["disturbances"][0]["object"] = 77.into();
    rejects::<PlanRequest>(
        &r,
        "disturbances[0].object",
        "object 77 was added but is not in state.objects",
    );
    let mut r = golden("plan_request.json");
    r["state"]["robot"] = "r2".into();
    rejects::<PlanRequest>(
        &r,
        "state.robot",
        "is \"r2\" but the request is for robot \"r1\"",
    );
}

#[test]
fn reply_status_consistency() {
    let mut r = golden("plan_reply_error.json");
    r.as_object_mut().expect("object").remove("error");
    rejects::<PlanReply>(&r, "error", "required when status is \"error\"");
    let mut r = golden("plan_reply_ok.json");
    r["error"] = serde_json::json!({ "code": "internal", "message": "x" });
    rejects::<PlanReply>(&r, "error", "must be absent");
    let mut r = golden("plan_reply_superseded.json");
    r["plan"] = serde_json::json!([{ "op": "pick", "object": 1 }]);
    rejects::<PlanReply>(&r, "plan", "must be empty unless status is \"ok\"");
}

#[test]
fn not_an_object_at_all() {
    // serde's derived decoders also take a struct as an array of its fields
    // (positional form); an empty or short one is still refused.
    rejects_bytes::<Goal>(b"[]", Some(""), "invalid length 0");
    rejects_bytes::<Goal>(b"null", Some(""), "invalid type: null");
    rejects_bytes::<Goal>(b"\"goal\"", Some(""), "invalid type: string");
}
