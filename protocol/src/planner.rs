//! Edge → planner: `PlanRequest`; planner → edge: `PlanReply`.
//! Carried as the payload of a Zenoh query on `{prefix}/planner/{robot}/plan`
//! and of its reply.

use std::borrow::Cow;
use std::fmt;

use base64::Engine as _;
use base64::engine::general_purpose::STANDARD as BASE64;
use schemars::{JsonSchema, Schema, SchemaGenerator, json_schema};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::goal::Goal;
use crate::ids::{ContainerId, ObjectId, RobotId};
use crate::plan::{Action, plan_length};
use crate::state::EnvState;
use crate::validate::{Invalid, Path, Validate, finite, text};
use crate::version::V1;

/// The longest `request_id` accepted.
pub const MAX_REQUEST_ID: usize = 128;
/// The largest image accepted inside a request, decoded (16 MiB).
pub const MAX_IMAGE_BYTES: usize = 16 << 20;
/// The longest free-text message (errors, failure reasons).
pub const MAX_MESSAGE: usize = 4096;

/// A change the plan monitor Φ detected (paper eq. 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum DisturbanceKind {
    ObjectAdded,
    ObjectRemoved,
    GoalChanged,
    /// A container left the work cell (taken away with what was in it).
    ContainerRemoved,
}

impl DisturbanceKind {
    pub fn as_str(self) -> &'static str {
        match self {
            DisturbanceKind::ObjectAdded => "object_added",
            DisturbanceKind::ObjectRemoved => "object_removed",
            DisturbanceKind::GoalChanged => "goal_changed",
            DisturbanceKind::ContainerRemoved => "container_removed",
        }
    }
}

impl fmt::Display for DisturbanceKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One disturbance and what it concerns: the object for an addition or a
/// removal, the container for `container_removed`, nothing for a goal
/// change.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Disturbance {
    pub kind: DisturbanceKind,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub object: Option<ObjectId>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub container: Option<ContainerId>,
}

impl Disturbance {
    /// An object added or removed.
    pub fn object(kind: DisturbanceKind, id: ObjectId) -> Self {
        Self {
            kind,
            object: Some(id),
            container: None,
        }
    }

    pub fn goal_changed() -> Self {
        Self {
            kind: DisturbanceKind::GoalChanged,
            object: None,
            container: None,
        }
    }

    pub fn container_removed(id: ContainerId) -> Self {
        Self {
            kind: DisturbanceKind::ContainerRemoved,
            object: None,
            container: Some(id),
        }
    }
}

/// Why the edge asks for a plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Reason {
    /// The first plan of an episode (the paper's P).
    Initial,
    /// Something changed or failed; the paper's P′.
    Replan,
}

/// How the planner grounds the scene in its prompt (the paper's Table III).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
pub enum Strategy {
    /// Augmented image with IDs + class labels + poses: the paper's method.
    #[default]
    #[serde(rename = "proact")]
    Proact,
    /// Raw image + object poses + basket bounds (LLM3 extended with an image).
    #[serde(rename = "llm3-image")]
    Llm3Image,
    /// Augmented image, no class labels: the model infers classes (OWG).
    #[serde(rename = "owg")]
    Owg,
    /// Raw image and class names only; the plan names classes and is
    /// grounded to instances afterwards (ViLA / RePlan-VLM).
    #[serde(rename = "vila")]
    Vila,
}

impl Strategy {
    pub const ALL: [Strategy; 4] = [
        Strategy::Proact,
        Strategy::Llm3Image,
        Strategy::Owg,
        Strategy::Vila,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Strategy::Proact => "proact",
            Strategy::Llm3Image => "llm3-image",
            Strategy::Owg => "owg",
            Strategy::Vila => "vila",
        }
    }
}

impl fmt::Display for Strategy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for Strategy {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Strategy::ALL
            .into_iter()
            .find(|k| k.as_str() == s)
            .ok_or_else(|| {
                format!("unknown strategy {s:?} (expected one of: proact, llm3-image, owg, vila)")
            })
    }
}

/// Image formats the edge sends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
pub enum ImageEncoding {
    #[serde(rename = "image/jpeg", alias = "jpeg", alias = "jpg")]
    Jpeg,
    #[serde(rename = "image/png", alias = "png")]
    Png,
}

impl ImageEncoding {
    /// The MIME type, which is also the Zenoh encoding of the image key.
    pub fn mime(self) -> &'static str {
        match self {
            ImageEncoding::Jpeg => "image/jpeg",
            ImageEncoding::Png => "image/png",
        }
    }
}

/// Image bytes, base64 on the wire.
#[derive(Clone, PartialEq, Eq, Default)]
pub struct Base64Bytes(pub Vec<u8>);

impl fmt::Debug for Base64Bytes {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "<{} bytes>", self.0.len())
    }
}

impl Serialize for Base64Bytes {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&BASE64.encode(&self.0))
    }
}

impl<'de> Deserialize<'de> for Base64Bytes {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = Cow::<'de, str>::deserialize(d)?;
        if s.len() / 4 * 3 > MAX_IMAGE_BYTES + 3 {
            return Err(serde::de::Error::custom(format_args!(
                "image is larger than {MAX_IMAGE_BYTES} bytes"
            )));
        }
        BASE64
            .decode(s.as_bytes())
            .map(Base64Bytes)
            .map_err(|e| serde::de::Error::custom(format_args!("invalid base64: {e}")))
    }
}

impl JsonSchema for Base64Bytes {
    fn schema_name() -> Cow<'static, str> {
        Cow::Borrowed("Base64")
    }

    fn json_schema(_: &mut SchemaGenerator) -> Schema {
        json_schema!({
            "type": "string",
            "contentEncoding": "base64",
            "pattern": "^[A-Za-z0-9+/]*={0,2}$",
        })
    }
}

/// An image inside a request: the augmented image, or the raw one for the
/// baseline strategies.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ImageData {
    pub encoding: ImageEncoding,
    pub data: Base64Bytes,
}

/// An action that failed, carried by the next request (on-failure mode).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ActionFailure {
    pub action: Action,
    /// What stopped it, e.g. `"no IK solution for the pre-grasp pose"`.
    #[schemars(length(min = 1, max = 4096))]
    pub reason: String,
}

impl ActionFailure {
    /// The phrase with which a failure reason names a perceived object in
    /// the way, followed by its ID (`"… link 7 would hit object 2
    /// (mustard_bottle)"`): the edge's motion planner words collisions so
    /// (docs/protocol.md, "Failure reasons").
    pub const OBSTACLE: &'static str = " would hit object ";

    /// The perceived object the reason names as in the way
    /// ([`ActionFailure::OBSTACLE`]), if it names one.
    pub fn obstacle(&self) -> Option<ObjectId> {
        let (_, after) = self.reason.split_once(Self::OBSTACLE)?;
        let digits: String = after.chars().take_while(char::is_ascii_digit).collect();
        digits.parse().ok()
    }
}

/// A request for a plan: the paper's P (`initial`) or P′ (`replan`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PlanRequest {
    pub v: V1,
    pub robot: RobotId,
    /// Unique per request, for logs and recordings.
    #[schemars(length(min = 1, max = 128))]
    pub request_id: String,
    /// Increases with every request of this robot; the reply echoes it.
    pub seq: u64,
    pub reason: Reason,
    #[serde(default)]
    pub disturbances: Vec<Disturbance>,
    pub goal: Goal,
    pub state: EnvState,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub image: Option<ImageData>,
    /// Actions already executed in this episode.
    #[serde(default)]
    pub done: Vec<Action>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub strategy: Option<Strategy>,
    /// Milliseconds the edge is willing to wait for the reply.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub deadline_ms: Option<u64>,
    /// The action whose failure caused this request, if one did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failure: Option<ActionFailure>,
    /// The robot does not wait for this answer (a plan asked ahead while it
    /// keeps working): served after requests of robots that hold still.
    /// Absent means false — an edge holds while it waits.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub background: bool,
    /// Milliseconds the robot has already waited for an answer to this
    /// request when it sends it again (a re-send, or its planner instance
    /// went away and another one gets it): the planner queues it by when it
    /// was first asked, not by when this copy arrived, so a robot moved off
    /// a dead instance does not wait at the back of the new one's queue.
    /// Absent: the first send. At most [`PlanRequest::MAX_WAITED_MS`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(range(max = 86_400_000))]
    pub waited_ms: Option<u64>,
}

impl PlanRequest {
    /// The largest `waited_ms` accepted (a day).
    pub const MAX_WAITED_MS: u64 = 86_400_000;
}

impl Validate for PlanRequest {
    fn validate_at(&self, at: Path<'_>) -> Result<(), Invalid> {
        request_id(at.field("request_id"), &self.request_id)?;
        if let Some(w) = self.waited_ms
            && w > Self::MAX_WAITED_MS
        {
            return Err(at.field("waited_ms").invalid(format_args!(
                "is {w}; at most {} (a day)",
                Self::MAX_WAITED_MS
            )));
        }
        let state = at.field("state");
        self.state.validate_at(state)?;
        if self.state.robot != self.robot {
            return Err(state.field("robot").invalid(format_args!(
                "is {:?} but the request is for robot {:?}",
                self.state.robot.as_str(),
                self.robot.as_str()
            )));
        }
        let goal = at.field("goal");
        self.goal.validate_at(goal)?;
        if let Some(assign) = &self.goal.assign {
            let assign_at = goal.field("assign");
            for (category, container) in assign {
                if self.state.container(container.as_str()).is_none() {
                    return Err(assign_at.key(category).invalid(format_args!(
                        "names container {:?}, which is not in state.containers",
                        container.as_str()
                    )));
                }
            }
        }
        let disturbances = at.field("disturbances");
        for (i, d) in self.disturbances.iter().enumerate() {
            if let (DisturbanceKind::ObjectAdded, Some(id)) = (d.kind, d.object)
                && self.state.object(id).is_none()
            {
                return Err(disturbances.index(i).field("object").invalid(format_args!(
                    "object {id} was added but is not in state.objects"
                )));
            }
        }
        if let Some(image) = &self.image
            && image.data.0.is_empty()
        {
            return Err(at.field("image").field("data").invalid("is empty"));
        }
        plan_length(at.field("done"), &self.done)?;
        if let Some(f) = &self.failure {
            text(
                at.field("failure").field("reason"),
                &f.reason,
                MAX_MESSAGE,
                false,
            )?;
        }
        Ok(())
    }
}

fn request_id(at: Path<'_>, id: &str) -> Result<(), Invalid> {
    if id.is_empty() || id.len() > MAX_REQUEST_ID {
        return Err(at.invalid(format_args!(
            "must be 1 to {MAX_REQUEST_ID} bytes long, not {}",
            id.len()
        )));
    }
    if let Some(c) = id.chars().find(|c| c.is_control() || c.is_whitespace()) {
        return Err(at.invalid(format_args!("contains {c:?}")));
    }
    Ok(())
}

/// Outcome of a request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ReplyStatus {
    Ok,
    Error,
    /// A newer request of the same robot arrived before this one was served.
    Superseded,
}

/// Machine-readable error codes of a `PlanReply`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum ErrorCode {
    /// The request did not parse or failed validation.
    BadRequest,
    /// The backend kept answering with plans that failed validation.
    InvalidPlan,
    /// The planner's queue is full; try again later.
    Overloaded,
    /// The request's `deadline_ms` passed before a plan was ready.
    DeadlineExceeded,
    /// The backend failed (HTTP error, timeout, refused).
    BackendError,
    /// The backend cannot plan this goal (e.g. builtin without `assign`).
    Unsupported,
    /// A bug in the planner.
    Internal,
}

impl ErrorCode {
    pub fn as_str(self) -> &'static str {
        match self {
            ErrorCode::BadRequest => "bad_request",
            ErrorCode::InvalidPlan => "invalid_plan",
            ErrorCode::Overloaded => "overloaded",
            ErrorCode::DeadlineExceeded => "deadline_exceeded",
            ErrorCode::BackendError => "backend_error",
            ErrorCode::Unsupported => "unsupported",
            ErrorCode::Internal => "internal",
        }
    }
}

impl fmt::Display for ErrorCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ReplyError {
    pub code: ErrorCode,
    #[schemars(length(max = 4096))]
    pub message: String,
    /// With `overloaded`: when to ask again, in milliseconds (a rate limit
    /// binds that long); the edge waits at least this before re-sending.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub retry_after_ms: Option<u64>,
}

/// The planner's answer to one `PlanRequest`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PlanReply {
    pub v: V1,
    pub robot: RobotId,
    /// Echoes the request's `request_id` (empty if the request did not parse).
    #[schemars(length(max = 128))]
    pub request_id: String,
    /// Echoes the request's `seq` (0 if the request did not parse).
    pub seq: u64,
    pub status: ReplyStatus,
    /// The full plan from the current state; empty unless `status` is `ok`.
    pub plan: Vec<Action>,
    /// Which backend answered (`builtin`, `openai`, ...).
    #[schemars(length(min = 1, max = 64))]
    pub backend: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
    /// Milliseconds from receipt of the request to the reply.
    #[schemars(range(min = 0.0))]
    pub latency_ms: f64,
    /// Backend calls made (asking again after an invalid plan counts).
    pub attempts: u32,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<ReplyError>,
    /// Tokens the backend reported for all its calls on this request;
    /// absent where it reports none (the builtin planner, a provider
    /// answering without a `usage` block).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub usage: Option<TokenUsage>,
}

/// Tokens a model provider reported: prompt (input, the image included)
/// and answer (output).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TokenUsage {
    pub prompt: u64,
    pub answer: u64,
}

impl TokenUsage {
    /// The sum of `a` and `b`, where either may be unreported.
    pub fn add(a: Option<Self>, b: Option<Self>) -> Option<Self> {
        match (a, b) {
            (None, None) => None,
            (a, b) => {
                let (a, b) = (a.unwrap_or_default(), b.unwrap_or_default());
                Some(Self {
                    prompt: a.prompt.saturating_add(b.prompt),
                    answer: a.answer.saturating_add(b.answer),
                })
            }
        }
    }
}

impl Validate for PlanReply {
    fn validate_at(&self, at: Path<'_>) -> Result<(), Invalid> {
        if !self.request_id.is_empty() {
            request_id(at.field("request_id"), &self.request_id)?;
        }
        text(at.field("backend"), &self.backend, 64, false)?;
        if let Some(model) = &self.model {
            text(at.field("model"), model, 256, false)?;
        }
        let latency = at.field("latency_ms");
        finite(latency, self.latency_ms)?;
        if self.latency_ms < 0.0 {
            return Err(latency.invalid(format_args!("{} is negative", self.latency_ms)));
        }
        plan_length(at.field("plan"), &self.plan)?;
        match (self.status, &self.error) {
            (ReplyStatus::Error, None) => {
                return Err(at
                    .field("error")
                    .invalid("is required when status is \"error\""));
            }
            (ReplyStatus::Ok, Some(_)) => {
                return Err(at
                    .field("error")
                    .invalid("must be absent when status is \"ok\""));
            }
            (ReplyStatus::Error | ReplyStatus::Superseded, _) if !self.plan.is_empty() => {
                return Err(at
                    .field("plan")
                    .invalid("must be empty unless status is \"ok\""));
            }
            _ => {}
        }
        if let Some(e) = &self.error {
            text(
                at.field("error").field("message"),
                &e.message,
                MAX_MESSAGE,
                true,
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failure_names_the_object_in_the_way() {
        let f = |reason: &str| ActionFailure {
            action: Action::Pick { object: 5 },
            reason: reason.into(),
        };
        let hit = f("collision on down to object 5: link 7 would hit object 12 (mustard_bottle)");
        assert_eq!(hit.obstacle(), Some(12));
        let wall = f("collision on down to object 5: the fingers would hit the wall of red_basket");
        assert_eq!(wall.obstacle(), None);
        assert_eq!(f("no IK solution for the pre-grasp pose").obstacle(), None);
        assert_eq!(f("the fingers would hit object ").obstacle(), None);
    }
}
