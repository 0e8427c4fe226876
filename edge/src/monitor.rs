//! The plan monitor Φ (paper eq. 2). This file holds its modes; the monitor
//! itself is built on the state estimator.

use std::fmt;
use std::str::FromStr;

use std::collections::BTreeSet;

use proact_protocol::{
    Action, ContainerId, Disturbance, DisturbanceKind, EnvState, Goal, ObjectId,
};
use serde::Deserialize;

/// When Φ compares s(t) with s(t−Δt). `continuous` is the paper's method; the
/// others are the reactive baselines it is compared with, run on the same code.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Deserialize, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum MonitorMode {
    /// Every tick, including during an action: pre-failure replanning.
    #[default]
    Continuous,
    /// Only before an action starts (discrete pre-action checks).
    PreAction,
    /// Only after the whole plan ran; then verify the goal and replan.
    PostExecution,
    /// Only when an action fails.
    OnFailure,
}

impl MonitorMode {
    pub const ALL: [MonitorMode; 4] = [
        MonitorMode::Continuous,
        MonitorMode::PreAction,
        MonitorMode::PostExecution,
        MonitorMode::OnFailure,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            MonitorMode::Continuous => "continuous",
            MonitorMode::PreAction => "pre-action",
            MonitorMode::PostExecution => "post-execution",
            MonitorMode::OnFailure => "on-failure",
        }
    }
}

impl fmt::Display for MonitorMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for MonitorMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL.into_iter().find(|m| m.as_str() == s).ok_or_else(|| {
            format!(
                "unknown monitor mode {s:?} (expected one of: continuous, pre-action, post-execution, on-failure)"
            )
        })
    }
}

/// Where in execution the agent asks Φ to look.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Moment {
    /// Any tick, including in the middle of an action.
    Tick,
    /// Just before an action starts.
    BeforeAction,
    /// The whole plan has run.
    PlanDone,
    /// An action failed.
    ActionFailed,
}

impl MonitorMode {
    /// Whether this mode compares states at `moment`.
    pub fn checks_at(self, moment: Moment) -> bool {
        match self {
            MonitorMode::Continuous => true,
            MonitorMode::PreAction => matches!(moment, Moment::BeforeAction | Moment::PlanDone),
            MonitorMode::PostExecution => moment == Moment::PlanDone,
            MonitorMode::OnFailure => moment == Moment::ActionFailed,
        }
    }
}

/// What Φ compares between two moments: the object IDs, the container IDs
/// and the goal in force.
#[derive(Debug, Clone)]
struct Snapshot {
    objects: BTreeSet<ObjectId>,
    containers: BTreeSet<ContainerId>,
    goal: Goal,
}

impl Snapshot {
    fn of(state: &EnvState, goal: &Goal) -> Self {
        Self {
            objects: state.objects.iter().map(|o| o.id).collect(),
            containers: state.containers.iter().map(|c| c.id.clone()).collect(),
            goal: goal.clone(),
        }
    }

    /// Whether `state` and `goal` show the same IDs and goal (checked
    /// without allocating: the usual tick finds nothing new).
    fn same_as(&self, state: &EnvState, goal: &Goal) -> bool {
        self.objects.len() == state.objects.len()
            && state.objects.iter().all(|o| self.objects.contains(&o.id))
            && self.containers.len() == state.containers.len()
            && state
                .containers
                .iter()
                .all(|c| self.containers.contains(&c.id))
            && self.goal == *goal
    }
}

/// Φ (paper eq. 2): compares s(t) with the state at its previous check,
/// s(t − Δt), and the goal in force with the one then; reports what changed.
#[derive(Debug, Clone)]
pub struct Monitor {
    pub mode: MonitorMode,
    baseline: Option<Snapshot>,
    /// Checks made and checks that found something.
    pub checks: u64,
}

impl Monitor {
    pub fn new(mode: MonitorMode) -> Self {
        Self {
            mode,
            baseline: None,
            checks: 0,
        }
    }

    /// Takes `state` and `goal` as the reference without reporting (the
    /// state a plan was requested for).
    pub fn rebase(&mut self, state: &EnvState, goal: &Goal) {
        self.baseline = Some(Snapshot::of(state, goal));
    }

    /// At `moment`: when the mode looks then, the disturbances since the
    /// last look (and the reference moves to now); otherwise none.
    pub fn check(&mut self, moment: Moment, state: &EnvState, goal: &Goal) -> Vec<Disturbance> {
        if !self.mode.checks_at(moment) {
            return Vec::new();
        }
        self.checks += 1;
        if self
            .baseline
            .as_ref()
            .is_some_and(|b| b.same_as(state, goal))
        {
            return Vec::new();
        }
        let now = Snapshot::of(state, goal);
        let mut out = Vec::new();
        if let Some(before) = &self.baseline {
            for id in now.objects.difference(&before.objects) {
                out.push(Disturbance::object(DisturbanceKind::ObjectAdded, *id));
            }
            for id in before.objects.difference(&now.objects) {
                out.push(Disturbance::object(DisturbanceKind::ObjectRemoved, *id));
            }
            for id in before.containers.difference(&now.containers) {
                out.push(Disturbance::container_removed(id.clone()));
            }
            if before.goal != now.goal {
                out.push(Disturbance::goal_changed());
            }
        }
        self.baseline = Some(now);
        out
    }
}

/// The relevance filter: whether a disturbance can affect the rest of the
/// plan or the goal. An added object matters unless it already sits in the
/// container the goal assigns it (or the goal assigns it none); a removed
/// one matters only if the remaining plan names it — the goal asks nothing
/// of an object that is gone, so one the plan no longer touches changes
/// nothing; a container taken away matters if the remaining plan or the
/// goal uses it; a goal change always matters.
pub fn relevant(d: &Disturbance, remaining: &[Action], state: &EnvState, goal: &Goal) -> bool {
    match d.kind {
        DisturbanceKind::GoalChanged => true,
        DisturbanceKind::ObjectAdded => match d.object.and_then(|id| state.object(id)) {
            Some(o) => match goal.target_for_object(&o.label, o.category()) {
                Some(target) => o.location.container() != Some(target),
                None => false,
            },
            None => true,
        },
        DisturbanceKind::ObjectRemoved => match d.object {
            Some(id) => remaining.iter().any(|a| a.object() == id),
            None => true,
        },
        // A container that the rest of the plan or the goal uses.
        DisturbanceKind::ContainerRemoved => match &d.container {
            Some(c) => {
                remaining
                    .iter()
                    .any(|a| matches!(a, Action::Place { target, .. } if target == c))
                    || goal
                        .assign
                        .as_ref()
                        .is_some_and(|m| m.values().any(|t| t == c))
            }
            None => true,
        },
    }
}

#[cfg(test)]
mod tests {
    use proact_protocol::{Disturbance, DisturbanceKind, EnvState, Goal};

    use super::*;

    fn state(ids: &[u32]) -> EnvState {
        with_containers(ids, &["red_basket", "white_basket"])
    }

    fn with_containers(ids: &[u32], containers: &[&str]) -> EnvState {
        let containers = containers
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let y = 0.4 - 0.8 * i as f64;
                format!(
                    r#"{{"id":"{c}","label":"basket","min":[0.3,{},0.0],"max":[0.6,{},0.1]}}"#,
                    y - 0.1,
                    y + 0.1
                )
            })
            .collect::<Vec<_>>()
            .join(",");
        let objects = ids
            .iter()
            .map(|&id| {
                format!(
                    r#"{{"id":{id},"label":"cube","pose":{{"p":[0.4,0.0,0.025],"q":[0,0,0,1]}},"location":"table","confidence":1.0}}"#
                )
            })
            .collect::<Vec<_>>()
            .join(",");
        let text = format!(
            r#"{{"v":1,"robot":"r1","seq":1,"stamp_ms":0,"objects":[{objects}],"containers":[{containers}],"gripper":{{"holding":null}}}}"#
        );
        proact_protocol::decode(text.as_bytes()).expect("state")
    }

    #[test]
    fn each_disturbance_in_each_mode() {
        let g1 = Goal::new("sort");
        let g2 = Goal::new("everything white");
        let cases: [(EnvState, &Goal, Vec<Disturbance>); 4] = [
            (
                state(&[1, 2, 3]),
                &g1,
                vec![Disturbance {
                    kind: DisturbanceKind::ObjectAdded,
                    object: Some(3),
                    container: None,
                }],
            ),
            (
                state(&[1]),
                &g1,
                vec![Disturbance {
                    kind: DisturbanceKind::ObjectRemoved,
                    object: Some(2),
                    container: None,
                }],
            ),
            (
                state(&[1, 2]),
                &g2,
                vec![Disturbance {
                    kind: DisturbanceKind::GoalChanged,
                    object: None,
                    container: None,
                }],
            ),
            (
                with_containers(&[1, 2], &["white_basket"]),
                &g1,
                vec![Disturbance::container_removed(
                    ContainerId::new("red_basket").expect("id"),
                )],
            ),
        ];
        let moments = [
            Moment::Tick,
            Moment::BeforeAction,
            Moment::PlanDone,
            Moment::ActionFailed,
        ];
        for mode in MonitorMode::ALL {
            for (now, goal, want) in &cases {
                for moment in moments {
                    let mut m = Monitor::new(mode);
                    m.rebase(&state(&[1, 2]), &g1);
                    let got = m.check(moment, now, goal);
                    if mode.checks_at(moment) {
                        assert_eq!(&got, want, "{mode} at {moment:?}");
                        assert!(m.check(moment, now, goal).is_empty(), "reported once");
                    } else {
                        assert!(got.is_empty(), "{mode} does not look at {moment:?}");
                        // The change is still reported at the mode's next look.
                        let next = moments
                            .into_iter()
                            .find(|&x| mode.checks_at(x))
                            .expect("some moment");
                        assert_eq!(&m.check(next, now, goal), want, "{mode} later");
                    }
                }
            }
        }
        assert!(MonitorMode::Continuous.checks_at(Moment::Tick));
        assert!(!MonitorMode::PreAction.checks_at(Moment::Tick));
        assert!(!MonitorMode::PostExecution.checks_at(Moment::BeforeAction));
        assert!(!MonitorMode::OnFailure.checks_at(Moment::PlanDone));
    }

    #[test]
    fn the_relevance_filter() {
        let s = state(&[1, 2]);
        let removed = Disturbance {
            kind: DisturbanceKind::ObjectRemoved,
            object: Some(7),
            container: None,
        };
        let pick1 = [Action::Pick { object: 1 }];
        assert!(
            !relevant(&removed, &pick1, &s, &Goal::new("x")),
            "7 is not in the plan"
        );
        let removed1 = Disturbance {
            kind: DisturbanceKind::ObjectRemoved,
            object: Some(1),
            container: None,
        };
        assert!(relevant(&removed1, &pick1, &s, &Goal::new("x")));
        let goal = Disturbance {
            kind: DisturbanceKind::GoalChanged,
            object: None,
            container: None,
        };
        assert!(relevant(&goal, &[], &s, &Goal::new("x")));

        let red = ContainerId::new("red_basket").expect("id");
        let gone = Disturbance::container_removed(red.clone());
        let place_red = [Action::Place {
            object: 1,
            target: red.clone(),
        }];
        assert!(relevant(&gone, &place_red, &s, &Goal::new("x")));
        assert!(
            !relevant(&gone, &pick1, &s, &Goal::new("x")),
            "neither the plan nor the goal uses it"
        );
        let mut sort = Goal::new("sort");
        sort.assign = Some([("shape".to_owned(), red)].into_iter().collect());
        assert!(relevant(&gone, &pick1, &s, &sort), "the goal uses it");
    }
}
