//! Parsing a VLM's answer into steps, grounding them to objects, and
//! validating the plan against the state.
//!
//! Accepted answers (the paper's format and the variants models produce):
//! - `{"Full Plan": ["pick(['3'], {})", "place(['3'], {'red_basket'})"]}`
//! - calls without the paper's brackets: `pick(3)`, `place(3, red_basket)`
//! - JSON objects per step: `{"action": "place", "object": 3, "target": "red_basket"}`
//! - a bare JSON array, other plan keys (`plan`, `actions`, `steps`)
//! - any of these inside a fenced code block or with prose around them
//! - as a last resort, `pick(...)` / `place(...)` calls found anywhere in prose.

use std::fmt;

use proact_protocol::{Action, ContainerId, EnvState, ObjectId, Strategy};
use serde_json::Value;

/// How a step names its object: an ID, or (the `vila` strategy) a class.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ObjectRef {
    Id(ObjectId),
    Class(String),
}

impl fmt::Display for ObjectRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ObjectRef::Id(id) => write!(f, "{id}"),
            ObjectRef::Class(c) => f.write_str(c),
        }
    }
}

/// One parsed step, before grounding.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Step {
    Pick(ObjectRef),
    Place(ObjectRef, String),
}

impl fmt::Display for Step {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Step::Pick(o) => write!(f, "pick({o})"),
            Step::Place(o, t) => write!(f, "place({o}, {t})"),
        }
    }
}

/// Why an answer is not a usable plan. The message is written to be fed
/// back to the model when it is asked again.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}{message}", step.map(|i| format!("step {}: ", i + 1)).unwrap_or_default())]
pub struct PlanError {
    /// Zero-based index of the offending step, if one is at fault.
    pub step: Option<usize>,
    pub message: String,
}

impl PlanError {
    fn at(step: usize, message: impl Into<String>) -> Self {
        Self {
            step: Some(step),
            message: message.into(),
        }
    }

    fn whole(message: impl Into<String>) -> Self {
        Self {
            step: None,
            message: message.into(),
        }
    }
}

/// How many JSON starts to try before falling back to scanning prose.
const MAX_JSON_CANDIDATES: usize = 64;

/// Parses a model's answer into steps.
pub fn parse_answer(text: &str) -> Result<Vec<Step>, PlanError> {
    let mut json_error = None;
    for (n, (i, _)) in text.match_indices(['{', '[']).enumerate() {
        if n >= MAX_JSON_CANDIDATES {
            break;
        }
        let mut values = serde_json::Deserializer::from_str(&text[i..]).into_iter::<Value>();
        match values.next() {
            Some(Ok(value)) => {
                if let Some(items) = plan_array(&value) {
                    return items
                        .iter()
                        .enumerate()
                        .map(|(k, item)| step_from_json(item).map_err(|m| PlanError::at(k, m)))
                        .collect();
                }
            }
            Some(Err(e)) if json_error.is_none() => json_error = Some(e.to_string()),
            _ => {}
        }
    }
    // JSON that names a plan but does not parse (cut short, unbalanced) is
    // an error, not prose to scavenge steps from.
    if let Some(e) = json_error
        && text.to_ascii_lowercase().contains("full plan")
    {
        return Err(PlanError::whole(format!(
            "the JSON plan does not parse: {e}"
        )));
    }
    let steps = scan_calls(text)?;
    if steps.is_empty() {
        return Err(PlanError::whole(
            "no plan found: expected JSON like {\"Full Plan\": [\"pick(['3'], {})\", \"place(['3'], {'red_basket'})\"]}",
        ));
    }
    Ok(steps)
}

/// The array of steps inside a JSON answer, if it has one.
fn plan_array(v: &Value) -> Option<&Vec<Value>> {
    match v {
        Value::Array(items) if items.iter().all(looks_like_step) => Some(items),
        Value::Object(map) => map.iter().find_map(|(k, v)| {
            let key: String = k
                .chars()
                .filter(|c| c.is_ascii_alphanumeric())
                .collect::<String>()
                .to_ascii_lowercase();
            match (key.as_str(), v) {
                ("fullplan" | "plan" | "actions" | "steps" | "taskplan", Value::Array(items)) => {
                    Some(items)
                }
                _ => None,
            }
        }),
        _ => None,
    }
}

fn looks_like_step(v: &Value) -> bool {
    match v {
        Value::String(s) => {
            let s = s.trim_start().to_ascii_lowercase();
            s.starts_with("pick") || s.starts_with("place")
        }
        Value::Object(m) => field(m, &["op", "action", "name", "type"]).is_some(),
        _ => false,
    }
}

fn field<'a>(m: &'a serde_json::Map<String, Value>, names: &[&str]) -> Option<&'a Value> {
    m.iter()
        .find(|(k, _)| names.iter().any(|n| k.eq_ignore_ascii_case(n)))
        .map(|(_, v)| v)
}

/// A scalar JSON value as a token (`3`, `"3"`, `["3"]`, `{"red_basket"}`).
fn token_of(v: &Value) -> Option<String> {
    match v {
        Value::Number(n) => Some(n.to_string()),
        Value::String(s) => Some(s.trim().to_owned()),
        Value::Array(a) if a.len() == 1 => token_of(&a[0]),
        _ => None,
    }
}

fn step_from_json(v: &Value) -> Result<Step, String> {
    match v {
        Value::String(s) => parse_call(s),
        Value::Object(m) => {
            let op = field(m, &["op", "action", "name", "type"])
                .and_then(Value::as_str)
                .ok_or("a step object needs \"op\": \"pick\" or \"place\"")?;
            let args = field(m, &["args", "arguments"]).and_then(Value::as_array);
            let object = field(m, &["object", "obj", "object_id", "obj_id", "id"])
                .or_else(|| args.and_then(|a| a.first()))
                .and_then(token_of)
                .ok_or_else(|| format!("{op}: missing \"object\""))?;
            let target = field(
                m,
                &["target", "basket", "basket_id", "container", "container_id"],
            )
            .or_else(|| args.and_then(|a| a.get(1)))
            .and_then(token_of);
            let args: Vec<String> = std::iter::once(object).chain(target).collect();
            build(op, &args)
        }
        other => Err(format!(
            "expected a step like \"pick(['3'], {{}})\", found {other}"
        )),
    }
}

/// Parses `pick(['3'], {})`, `place(3, red_basket)`, `place(['3'], {'red_basket'})`.
pub fn parse_call(s: &str) -> Result<Step, String> {
    let s = s.trim();
    let open = s
        .find('(')
        .ok_or_else(|| format!("{s:?} is not a call like pick(3) or place(3, red_basket)"))?;
    let close = s
        .rfind(')')
        .filter(|&c| c > open)
        .ok_or_else(|| format!("{s:?}: missing ')'"))?;
    let name = s[..open].trim();
    let args: Vec<String> = s[open + 1..close]
        .split(|c: char| !(c.is_ascii_alphanumeric() || c == '_' || c == '-'))
        .filter(|t| !t.is_empty())
        .map(str::to_owned)
        .collect();
    build(name, &args).map_err(|e| format!("{s:?}: {e}"))
}

/// A step from its action name and argument tokens (object, then basket).
fn build(op: &str, args: &[String]) -> Result<Step, String> {
    match (op.trim().to_ascii_lowercase().as_str(), args) {
        ("pick" | "pick_up" | "pickup" | "grasp", [object]) => Ok(Step::Pick(object_ref(object)?)),
        ("pick" | "pick_up" | "pickup" | "grasp", _) => Err(format!(
            "pick takes one argument, the object ID, not {}",
            args.len()
        )),
        ("place" | "put" | "place_in", [object, target]) => {
            Ok(Step::Place(object_ref(object)?, target.clone()))
        }
        ("place" | "put" | "place_in", _) => Err(format!(
            "place takes two arguments, the object ID and the basket ID, not {}",
            args.len()
        )),
        (other, _) => Err(format!(
            "unknown action {other:?}: the actions are pick and place"
        )),
    }
}

fn object_ref(token: &str) -> Result<ObjectRef, String> {
    let t = token.trim();
    let digits = t
        .strip_prefix("object")
        .or_else(|| t.strip_prefix("obj"))
        .or_else(|| t.strip_prefix("id"))
        .map(|r| r.trim_start_matches(['_', '-']))
        .filter(|r| !r.is_empty() && r.bytes().all(|b| b.is_ascii_digit()))
        .unwrap_or(t);
    if !digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit()) {
        digits
            .parse()
            .map(ObjectRef::Id)
            .map_err(|_| format!("object ID {digits} is out of range"))
    } else {
        Ok(ObjectRef::Class(t.to_ascii_lowercase()))
    }
}

/// The last resort: `pick(...)` / `place(...)` calls anywhere in prose.
fn scan_calls(text: &str) -> Result<Vec<Step>, PlanError> {
    let lower = text.to_ascii_lowercase();
    let mut steps = Vec::new();
    let mut at = 0;
    while let Some(rel) = lower[at..].find('p') {
        let i = at + rel;
        at = i + 1;
        let word_start = i == 0 || !lower.as_bytes()[i - 1].is_ascii_alphanumeric();
        let rest = &lower[i..];
        let name_len = if rest.starts_with("pick") {
            4
        } else if rest.starts_with("place") {
            5
        } else {
            continue;
        };
        let after = rest[name_len..].trim_start();
        if !word_start || !after.starts_with('(') {
            continue;
        }
        let open = i + (rest.len() - after.len());
        let Some(close) = matching_paren(&text[open..]).map(|c| open + c) else {
            return Err(PlanError::at(
                steps.len(),
                format!(
                    "{:?} is never closed: the answer looks cut short",
                    text[i..].chars().take(40).collect::<String>()
                ),
            ));
        };
        let call = &text[i..=close];
        let step = parse_call(call).map_err(|m| PlanError::at(steps.len(), m))?;
        steps.push(step);
        at = close + 1;
    }
    Ok(steps)
}

fn matching_paren(s: &str) -> Option<usize> {
    let mut depth = 0usize;
    for (i, c) in s.char_indices() {
        match c {
            '(' => depth += 1,
            ')' => {
                depth = depth.checked_sub(1)?;
                if depth == 0 {
                    return Some(i);
                }
            }
            '\n' if depth > 0 && i > 200 => return None,
            _ => {}
        }
    }
    None
}

/// Grounds steps to actions. Object IDs stay IDs; class names (allowed for
/// the `vila` strategy only) go to the first object of that class in the
/// state, as detector-grounded planners do. Container names match case
/// insensitively.
pub fn ground(
    steps: &[Step],
    state: &EnvState,
    strategy: Strategy,
) -> Result<Vec<Action>, PlanError> {
    let resolve = |i: usize, r: &ObjectRef| -> Result<ObjectId, PlanError> {
        match r {
            ObjectRef::Id(id) => Ok(*id),
            ObjectRef::Class(class) if strategy == Strategy::Vila => state
                .objects
                .iter()
                .find(|o| o.label.eq_ignore_ascii_case(class))
                .map(|o| o.id)
                .ok_or_else(|| {
                    PlanError::at(
                        i,
                        format!("there is no object of class {class:?} in the scene"),
                    )
                }),
            ObjectRef::Class(class) => Err(PlanError::at(
                i,
                format!("{class:?} is not an object ID; refer to objects by their numeric IDs"),
            )),
        }
    };
    steps
        .iter()
        .enumerate()
        .map(|(i, step)| match step {
            Step::Pick(r) => Ok(Action::Pick {
                object: resolve(i, r)?,
            }),
            Step::Place(r, target) => {
                let object = resolve(i, r)?;
                let target = state
                    .containers
                    .iter()
                    .find(|c| c.id.as_str().eq_ignore_ascii_case(target))
                    .map(|c| c.id.clone())
                    .or_else(|| ContainerId::new(target.as_str()).ok())
                    .ok_or_else(|| PlanError::at(i, format!("{target:?} is not a basket ID")))?;
                Ok(Action::Place { object, target })
            }
        })
        .collect()
}

/// Checks a plan against the state: every object exists, every target is a
/// known container, picks and places alternate, each place puts down the
/// object in the gripper, and no pick is left without its place.
pub fn validate(actions: &[Action], state: &EnvState) -> Result<(), PlanError> {
    let known = || {
        let ids: Vec<String> = state.objects.iter().map(|o| o.id.to_string()).collect();
        ids.join(", ")
    };
    let mut holding = state.gripper.holding;
    for (i, a) in actions.iter().enumerate() {
        let id = a.object();
        if state.object(id).is_none() {
            return Err(PlanError::at(
                i,
                format!(
                    "{a}: object {id} is not in the environment (objects: {})",
                    known()
                ),
            ));
        }
        match a {
            Action::Pick { .. } => {
                if let Some(h) = holding {
                    return Err(PlanError::at(
                        i,
                        if h == id {
                            format!("{a}: object {id} is already in the gripper; place it")
                        } else {
                            format!("{a}: the gripper still holds object {h}; place it first")
                        },
                    ));
                }
                holding = Some(id);
            }
            Action::Place { target, .. } => {
                if state.container(target.as_str()).is_none() {
                    let names: Vec<&str> = state.containers.iter().map(|c| c.id.as_str()).collect();
                    return Err(PlanError::at(
                        i,
                        format!(
                            "{a}: {target} is not a basket here (baskets: {})",
                            names.join(", ")
                        ),
                    ));
                }
                if holding != Some(id) {
                    return Err(PlanError::at(
                        i,
                        match holding {
                            None => {
                                format!("{a}: object {id} is not in the gripper; pick it first")
                            }
                            Some(h) => format!("{a}: the gripper holds object {h}, not {id}"),
                        },
                    ));
                }
                holding = None;
            }
        }
    }
    if let Some(h) = holding
        && holding != state.gripper.holding
    {
        let last = actions.len().saturating_sub(1);
        return Err(PlanError::at(
            last,
            format!("the plan ends holding object {h}: every pick needs its place"),
        ));
    }
    Ok(())
}
