//! Primitive actions and the plan the edge adopts.

use std::fmt;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::ids::{ContainerId, ObjectId, RobotId};
use crate::validate::{Invalid, Path, Validate};
use crate::version::V1;

/// The most actions one plan may hold. A sorting plan is two actions per
/// object; this bound only stops a runaway VLM answer.
pub const MAX_PLAN_LEN: usize = 1024;

/// One of the paper's primitive actions, `pick(obj_id)` and
/// `place(obj_id, basket_id)`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "op", rename_all = "snake_case", deny_unknown_fields)]
pub enum Action {
    Pick {
        object: ObjectId,
    },
    Place {
        object: ObjectId,
        target: ContainerId,
    },
}

impl Action {
    pub fn object(&self) -> ObjectId {
        match self {
            Action::Pick { object } | Action::Place { object, .. } => *object,
        }
    }

    pub fn is_pick(&self) -> bool {
        matches!(self, Action::Pick { .. })
    }
}

impl fmt::Display for Action {
    /// The paper's notation: `pick(3)`, `place(3, red_basket)`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Action::Pick { object } => write!(f, "pick({object})"),
            Action::Place { object, target } => write!(f, "place({object}, {target})"),
        }
    }
}

/// The plan an edge adopted, published on `{prefix}/robots/{robot}/plan`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    pub v: V1,
    pub robot: RobotId,
    /// The `seq` of the request whose reply this plan came from.
    pub seq: u64,
    #[schemars(length(max = 1024))]
    pub actions: Vec<Action>,
}

pub(crate) fn plan_length(at: Path<'_>, actions: &[Action]) -> Result<(), Invalid> {
    if actions.len() > MAX_PLAN_LEN {
        return Err(at.invalid(format_args!(
            "holds {} actions (at most {MAX_PLAN_LEN})",
            actions.len()
        )));
    }
    Ok(())
}

impl Validate for Plan {
    fn validate_at(&self, at: Path<'_>) -> Result<(), Invalid> {
        plan_length(at.field("actions"), &self.actions)
    }
}
