//! `Goal`: the instruction in force, as text and (optionally) as an
//! assignment of object categories to containers.

use std::collections::BTreeMap;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::catalog::category_of;
use crate::ids::ContainerId;
use crate::validate::{Invalid, Path, Validate, text};
use crate::version::V1;

/// The longest instruction accepted, in bytes.
pub const MAX_GOAL_TEXT: usize = 4096;

/// The catch-all key of `assign`: every category not named explicitly.
pub const ANY_CATEGORY: &str = "*";

/// A task objective. `text` is what a VLM reads; `assign` is the same goal
/// in machine form (category → container), which the builtin planner and the
/// success check use. A goal without `assign` can only be planned by a VLM.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Goal {
    pub v: V1,
    /// The natural-language instruction.
    #[schemars(length(min = 1, max = 4096))]
    pub text: String,
    /// Category (e.g. `"shape"`, `"food"`), object label, or `"*"` →
    /// container ID. A label entry wins over its category's, which wins over `"*"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub assign: Option<BTreeMap<String, ContainerId>>,
}

impl Goal {
    pub fn new(text: impl Into<String>) -> Self {
        Self {
            v: V1,
            text: text.into(),
            assign: None,
        }
    }

    /// The container that objects of `category` belong in under this goal:
    /// the category's own entry, else the `"*"` entry.
    pub fn target_for(&self, category: &str) -> Option<&ContainerId> {
        let assign = self.assign.as_ref()?;
        assign.get(category).or_else(|| assign.get(ANY_CATEGORY))
    }

    /// The container an object with `label` belongs in: an entry for the
    /// label itself, else for its catalog category, else `"*"`. `None`: the
    /// goal does not constrain the object.
    pub fn target_for_label(&self, label: &str) -> Option<&ContainerId> {
        self.target_for_object(label, None)
    }

    /// As [`Goal::target_for_label`] for an object whose category is
    /// known (a site's own kinds are in no catalog: the edge reports their
    /// category with them); `None` looks the label up in the catalog.
    pub fn target_for_object(&self, label: &str, category: Option<&str>) -> Option<&ContainerId> {
        let assign = self.assign.as_ref()?;
        assign
            .get(label)
            .or_else(|| {
                category
                    .or_else(|| category_of(label))
                    .and_then(|c| assign.get(c))
            })
            .or_else(|| assign.get(ANY_CATEGORY))
    }
}

/// How an end state measures against a goal: the one success rule that
/// the simulator, the agent and the evaluation share ([`Goal::verdict`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Every object is in the container the goal assigns its label (an
    /// object whose label the goal assigns nothing may be anywhere).
    Reached,
    /// Some object is not where the goal wants it.
    NotReached,
    /// The goal is text only (no `assign`), or its `assign` is empty while
    /// there are objects: no end state can be checked against it, and none
    /// is called a success. (An empty `assign` on an empty scene is met:
    /// nothing to do.)
    CannotJudge,
}

impl Goal {
    /// The verdict on `objects`, each as (label, category where known, the
    /// container it is in; `None` on the table or in the gripper).
    pub fn verdict<'a>(
        &self,
        objects: impl IntoIterator<Item = (&'a str, Option<&'a str>, Option<&'a ContainerId>)>,
    ) -> Verdict {
        let Some(assign) = &self.assign else {
            return Verdict::CannotJudge;
        };
        let mut objects = objects.into_iter().peekable();
        if assign.is_empty() && objects.peek().is_some() {
            return Verdict::CannotJudge;
        }
        let met = objects.all(|(label, category, at)| {
            self.target_for_object(label, category)
                .is_none_or(|t| at == Some(t))
        });
        if met {
            Verdict::Reached
        } else {
            Verdict::NotReached
        }
    }
}

impl Validate for Goal {
    fn validate_at(&self, at: Path<'_>) -> Result<(), Invalid> {
        text(at.field("text"), &self.text, MAX_GOAL_TEXT, false)?;
        if let Some(assign) = &self.assign {
            let at = at.field("assign");
            for key in assign.keys() {
                let ok = key == ANY_CATEGORY
                    || (!key.is_empty()
                        && key.len() <= 64
                        && key
                            .chars()
                            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-'));
                if !ok {
                    return Err(at.key(key).invalid(
                        "a category must be \"*\" or 1 to 64 characters of [A-Za-z0-9_-]",
                    ));
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod verdict_tests {
    use super::*;

    #[test]
    fn one_rule_for_every_judge() {
        let red = ContainerId::new("red_basket").expect("id");
        let white = ContainerId::new("white_basket").expect("id");
        let mut goal = Goal::new("Shapes to red.");
        assert_eq!(
            goal.verdict([("cube", None, Some(&red))]),
            Verdict::CannotJudge
        );
        assert_eq!(goal.verdict(std::iter::empty()), Verdict::CannotJudge);
        goal.assign = Some(BTreeMap::new());
        assert_eq!(
            goal.verdict([("cube", None, Some(&red))]),
            Verdict::CannotJudge
        );
        // Nothing to do, and nothing to judge it on: done.
        assert_eq!(goal.verdict(std::iter::empty()), Verdict::Reached);
        goal.assign = Some(BTreeMap::from([("shape".to_owned(), red.clone())]));
        assert_eq!(goal.verdict([("cube", None, Some(&red))]), Verdict::Reached);
        assert_eq!(
            goal.verdict([("cube", None, Some(&white))]),
            Verdict::NotReached
        );
        assert_eq!(goal.verdict([("cube", None, None)]), Verdict::NotReached);
        // A category the edge reports wins over the catalog's.
        assert_eq!(
            goal.verdict([("lab_brick", Some("shape"), Some(&red))]),
            Verdict::Reached
        );
        assert_eq!(
            goal.verdict([("lab_brick", Some("shape"), None)]),
            Verdict::NotReached
        );
        // The banana (food) is not constrained by this goal.
        assert_eq!(
            goal.verdict([("cube", None, Some(&red)), ("banana", None, None)]),
            Verdict::Reached
        );
        assert_eq!(goal.verdict(std::iter::empty()), Verdict::Reached);
    }
}
