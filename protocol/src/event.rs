//! `Event`: what happened on a robot, published on `{prefix}/robots/{robot}/events`.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::goal::Goal;
use crate::ids::{ContainerId, ObjectId, RobotId};
use crate::plan::{Action, plan_length};
use crate::planner::{Disturbance, DisturbanceKind, ErrorCode, MAX_MESSAGE, Reason, ReplyStatus};
use crate::validate::{Invalid, Path, Validate, finite, text};
use crate::version::V1;

/// One event. The kind-specific fields sit beside `kind` at the top level:
/// `{"v":1,"robot":"r1","stamp_ms":1200,"kind":"action_started","step":3,"action":{...}}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Event {
    pub v: V1,
    pub robot: RobotId,
    /// Milliseconds on the edge's clock.
    pub stamp_ms: u64,
    #[serde(flatten)]
    pub body: EventBody,
}

/// The kinds of event and what each carries. `step` counts executed actions
/// of the episode from 1, as a scenario's `when = { action = K }` does.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
#[non_exhaustive]
pub enum EventBody {
    /// An episode began with this goal.
    EpisodeStarted {
        #[serde(default, skip_serializing_if = "Option::is_none")]
        scenario: Option<String>,
        goal: Goal,
    },
    /// Φ saw a change (paper eq. 2).
    Disturbance {
        disturbance: DisturbanceKind,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        object: Option<ObjectId>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        container: Option<ContainerId>,
    },
    /// A plan request went out.
    ReplanRequested {
        request_id: String,
        seq: u64,
        reason: Reason,
        #[serde(default)]
        disturbances: Vec<Disturbance>,
    },
    /// The reply to the newest request was adopted.
    PlanAdopted {
        seq: u64,
        actions: Vec<Action>,
        backend: String,
        latency_ms: f64,
    },
    /// A reply arrived for a request that is no longer the newest, or said
    /// `superseded`; it was not adopted.
    ReplyIgnored {
        seq: u64,
        newest_seq: u64,
        status: ReplyStatus,
    },
    /// The planner answered the newest request with an error.
    PlanFailed {
        seq: u64,
        code: ErrorCode,
        message: String,
    },
    /// No planner answered within the edge's planner timeout; the robot holds.
    PlannerUnreachable {
        seq: u64,
        waited_ms: u64,
    },
    ActionStarted {
        step: u32,
        action: Action,
        /// The planned length of the action's motion (arm and gripper),
        /// milliseconds: progress through the action is elapsed / this.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        motion_ms: Option<u64>,
    },
    ActionFinished {
        step: u32,
        action: Action,
    },
    /// Stopped on purpose (a disturbance made it stale) before it finished.
    ActionAborted {
        step: u32,
        action: Action,
        reason: String,
    },
    /// Could not be executed (no IK, collision, unreachable, gripper empty).
    ActionFailed {
        step: u32,
        action: Action,
        reason: String,
    },
    EpisodeFinished {
        success: bool,
        steps: u32,
        replans: u32,
        wasted_actions: u32,
    },
    /// The plan ran out with nothing left to replan for, but the goal
    /// assigns nothing (text only): whether it is met cannot be checked.
    /// Precedes `episode_finished` with `success: false`.
    PlanCompleted {
        steps: u32,
        replans: u32,
    },
    /// The robot cannot be commanded (no fresh joint state, a driver
    /// fault): the agent holds, sends nothing to the arm, and waits.
    RobotHolding {
        reason: String,
    },
    /// The robot is back (a fresh joint state): the agent goes on.
    RobotResumed {
        held_ms: u64,
    },
    /// The goal in force cannot be planned in the scene as perceived (it
    /// names a container that is not there: taken away): the agent holds
    /// still, asks nothing, and waits for a new goal.
    GoalBlocked {
        reason: String,
    },
}

impl EventBody {
    /// The wire name of this kind (`"plan_adopted"`, ...).
    pub fn kind(&self) -> &'static str {
        match self {
            EventBody::EpisodeStarted { .. } => "episode_started",
            EventBody::Disturbance { .. } => "disturbance",
            EventBody::ReplanRequested { .. } => "replan_requested",
            EventBody::PlanAdopted { .. } => "plan_adopted",
            EventBody::ReplyIgnored { .. } => "reply_ignored",
            EventBody::PlanFailed { .. } => "plan_failed",
            EventBody::PlannerUnreachable { .. } => "planner_unreachable",
            EventBody::ActionStarted { .. } => "action_started",
            EventBody::ActionFinished { .. } => "action_finished",
            EventBody::ActionAborted { .. } => "action_aborted",
            EventBody::ActionFailed { .. } => "action_failed",
            EventBody::EpisodeFinished { .. } => "episode_finished",
            EventBody::PlanCompleted { .. } => "plan_completed",
            EventBody::RobotHolding { .. } => "robot_holding",
            EventBody::RobotResumed { .. } => "robot_resumed",
            EventBody::GoalBlocked { .. } => "goal_blocked",
        }
    }
}

impl Validate for Event {
    fn validate_at(&self, at: Path<'_>) -> Result<(), Invalid> {
        match &self.body {
            EventBody::EpisodeStarted { scenario, goal } => {
                if let Some(s) = scenario {
                    text(at.field("scenario"), s, 256, false)?;
                }
                goal.validate_at(at.field("goal"))
            }
            EventBody::ReplanRequested { request_id, .. } => {
                text(at.field("request_id"), request_id, 128, false)
            }
            EventBody::PlanAdopted {
                actions,
                backend,
                latency_ms,
                ..
            } => {
                plan_length(at.field("actions"), actions)?;
                text(at.field("backend"), backend, 64, false)?;
                finite(at.field("latency_ms"), *latency_ms)
            }
            EventBody::PlanFailed { message, .. } => {
                text(at.field("message"), message, MAX_MESSAGE, true)
            }
            EventBody::ActionAborted { reason, .. }
            | EventBody::ActionFailed { reason, .. }
            | EventBody::RobotHolding { reason }
            | EventBody::GoalBlocked { reason } => {
                text(at.field("reason"), reason, MAX_MESSAGE, false)
            }
            EventBody::Disturbance { .. }
            | EventBody::ReplyIgnored { .. }
            | EventBody::PlannerUnreachable { .. }
            | EventBody::ActionStarted { .. }
            | EventBody::ActionFinished { .. }
            | EventBody::EpisodeFinished { .. }
            | EventBody::PlanCompleted { .. }
            | EventBody::RobotResumed { .. } => Ok(()),
        }
    }
}
