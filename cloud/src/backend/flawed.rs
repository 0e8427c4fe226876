//! `flawed`: the builtin planner with seeded error injection, for stress
//! tests of what validation, re-asking and continuous monitoring recover.
//! Synthetic: the faults have the shapes real VLM answers fail in, not
//! their frequencies. Each answer is the optimal plan written as a model
//! would write it (the paper's `{"Full Plan": [...]}` text, so it goes
//! through parsing, grounding and validation like a VLM's); with
//! probability `planner.flawed.rate` one fault of `planner.flawed.kinds`
//! is injected:
//!
//! | kind | the answer |
//! |---|---|
//! | `hallucinated_id` | one step names an object ID that is not in the scene |
//! | `wrong_container` | one place targets another container than the goal's |
//! | `missing_object` | the last object's pick and place are left out |
//! | `prose` | a description of the plan instead of the format |
//! | `truncated` | the JSON cut off halfway (a token limit) |
//! | `ignores_disturbance` | the plan as if the request's disturbances had not happened: an added object left out, a removed object or container still used |
//!
//! Whether and which fault is drawn from `planner.flawed.seed`, the
//! request's fingerprint (its state, goal, disturbances and history: what a
//! replay matches on) and the attempt: the same request gets the same
//! answer on every run and thread schedule (a replayed or re-run evaluation
//! repeats it), and a re-ask is a fresh draw. A fault that does not apply (a
//! wrong container with one container, nothing to leave out) leaves the
//! answer correct.

use std::fmt;

use proact_protocol::{Action, DisturbanceKind, ObjectId, PlanRequest};
use serde::Deserialize;

use crate::backend::{Answer, BackendError, BoxFuture, Completion, Conversation, VlmBackend};
use crate::builtin;

/// The kinds of fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Flaw {
    HallucinatedId,
    WrongContainer,
    MissingObject,
    Prose,
    Truncated,
    IgnoresDisturbance,
}

impl Flaw {
    pub const ALL: [Flaw; 6] = [
        Flaw::HallucinatedId,
        Flaw::WrongContainer,
        Flaw::MissingObject,
        Flaw::Prose,
        Flaw::Truncated,
        Flaw::IgnoresDisturbance,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Flaw::HallucinatedId => "hallucinated_id",
            Flaw::WrongContainer => "wrong_container",
            Flaw::MissingObject => "missing_object",
            Flaw::Prose => "prose",
            Flaw::Truncated => "truncated",
            Flaw::IgnoresDisturbance => "ignores_disturbance",
        }
    }
}

impl fmt::Display for Flaw {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// `[planner.flawed]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FlawedSettings {
    /// Probability that an answer carries a fault, [0, 1].
    pub rate: f64,
    /// The faults drawn from (uniformly); at least one.
    pub kinds: Vec<Flaw>,
    pub seed: u64,
}

impl Default for FlawedSettings {
    fn default() -> Self {
        Self {
            rate: 0.3,
            kinds: Flaw::ALL.to_vec(),
            seed: 0,
        }
    }
}

/// The builtin planner with faults injected.
#[derive(Debug, Clone)]
pub struct FlawedBackend {
    settings: FlawedSettings,
    model: String,
}

impl FlawedBackend {
    pub fn new(settings: FlawedSettings) -> Self {
        let kinds: Vec<&str> = settings.kinds.iter().map(|k| k.as_str()).collect();
        let model = format!(
            "builtin, {:.0} % faults ({}), seed {}",
            settings.rate * 100.0,
            kinds.join(", "),
            settings.seed
        );
        Self { settings, model }
    }

    /// The fault for attempt `attempt` (0-based) of `req`, if one is drawn.
    pub fn draw(&self, req: &PlanRequest, attempt: usize) -> Option<Flaw> {
        let mut h = fnv1a(self.settings.seed.to_le_bytes().as_slice(), FNV_OFFSET);
        h = fnv1a(
            crate::fingerprint::fingerprint(req)
                .to_le_bytes()
                .as_slice(),
            h,
        );
        h = fnv1a((attempt as u64).to_le_bytes().as_slice(), h);
        let a = splitmix(h);
        let u = (a >> 11) as f64 / (1u64 << 53) as f64;
        if u >= self.settings.rate || self.settings.kinds.is_empty() {
            return None;
        }
        let b = splitmix(a);
        let i = (b % self.settings.kinds.len() as u64) as usize;
        self.settings.kinds.get(i).copied()
    }
}

impl VlmBackend for FlawedBackend {
    fn name(&self) -> &'static str {
        "flawed"
    }

    fn model(&self) -> Option<&str> {
        Some(&self.model)
    }

    fn max_concurrency(&self) -> usize {
        usize::MAX
    }

    fn is_instant(&self) -> bool {
        true
    }

    fn reads_prompt(&self) -> bool {
        false
    }

    fn complete<'a>(
        &'a self,
        c: Conversation<'a>,
    ) -> BoxFuture<'a, Result<Completion, BackendError>> {
        let answer = builtin::plan(&c.request.state, &c.request.goal)
            .map_err(|e| BackendError::Unsupported(e.to_string()))
            .map(|plan| {
                let flaw = self.draw(c.request, c.turns.len());
                if let Some(f) = flaw {
                    tracing::debug!(
                        "flawed: {} attempt {}: {f}",
                        c.request.request_id,
                        c.turns.len() + 1
                    );
                }
                Completion::from(Answer::Text(write(c.request, plan, flaw)))
            });
        Box::pin(std::future::ready(answer))
    }
}

/// `plan` as a model's answer, with `flaw` injected where it applies.
pub fn write(req: &PlanRequest, mut plan: Vec<Action>, flaw: Option<Flaw>) -> String {
    let state = &req.state;
    let unknown = || -> ObjectId { state.objects.iter().map(|o| o.id).max().unwrap_or(0) + 7 };
    match flaw {
        None => {}
        Some(Flaw::HallucinatedId) => {
            if let Some(first) = plan.first().map(Action::object) {
                let ghost = unknown();
                for a in plan.iter_mut().filter(|a| a.object() == first) {
                    *a = match a.clone() {
                        Action::Pick { .. } => Action::Pick { object: ghost },
                        Action::Place { target, .. } => Action::Place {
                            object: ghost,
                            target,
                        },
                    };
                }
            }
        }
        Some(Flaw::WrongContainer) => {
            let place = plan.iter_mut().find_map(|a| match a {
                Action::Place { target, .. } => Some(target),
                _ => None,
            });
            if let Some(target) = place
                && let Some(other) = state.containers.iter().find(|c| c.id != *target)
            {
                *target = other.id.clone();
            }
        }
        Some(Flaw::MissingObject) => {
            if let Some(last) = plan.last().map(Action::object) {
                plan.retain(|a| a.object() != last);
            }
        }
        Some(Flaw::Prose) => {
            let n = plan
                .iter()
                .filter(|a| matches!(a, Action::Pick { .. }))
                .count();
            return format!(
                "Looking at the image, I would move {n} object(s): first the one nearest \
                 the gripper, then the others, each into the basket its category belongs to."
            );
        }
        Some(Flaw::Truncated) => {
            let text = full_plan(&plan);
            let cut = text
                .char_indices()
                .map(|(i, _)| i)
                .take_while(|&i| i <= text.len() / 2)
                .last()
                .unwrap_or(0);
            return text[..cut].to_owned();
        }
        Some(Flaw::IgnoresDisturbance) => {
            for d in &req.disturbances {
                match (d.kind, d.object, &d.container) {
                    (DisturbanceKind::ObjectAdded, Some(id), _) => {
                        plan.retain(|a| a.object() != id)
                    }
                    (DisturbanceKind::ObjectRemoved, Some(id), _) => {
                        if let Some(target) = state.containers.first().map(|c| c.id.clone()) {
                            plan.splice(
                                0..0,
                                [
                                    Action::Pick { object: id },
                                    Action::Place { object: id, target },
                                ],
                            );
                        }
                    }
                    (DisturbanceKind::ContainerRemoved, _, Some(gone)) => {
                        if let Some(Action::Place { target, .. }) =
                            plan.iter_mut().find(|a| matches!(a, Action::Place { .. }))
                        {
                            *target = gone.clone();
                        }
                    }
                    _ => {}
                }
            }
        }
    }
    full_plan(&plan)
}

/// The paper's answer format.
fn full_plan(plan: &[Action]) -> String {
    let steps: Vec<String> = plan
        .iter()
        .map(|a| match a {
            Action::Pick { object } => format!("\"pick(['{object}'], {{}})\""),
            Action::Place { object, target } => {
                format!("\"place(['{object}'], {{'{target}'}})\"")
            }
        })
        .collect();
    format!("{{\"Full Plan\": [{}]}}", steps.join(", "))
}

const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;

fn fnv1a(bytes: &[u8], mut h: u64) -> u64 {
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use proact_protocol::{ErrorCode, Strategy};

    use super::*;
    use crate::planner::Planner;
    use crate::testkit::fixtures::{cid, s2_replan};

    fn only(kind: Flaw, rate: f64) -> FlawedBackend {
        FlawedBackend::new(FlawedSettings {
            rate,
            kinds: vec![kind],
            seed: 3,
        })
    }

    fn plan(backend: FlawedBackend, attempts: u32) -> crate::planner::Outcome {
        let planner = Planner::new(Arc::new(backend), attempts, Strategy::Proact);
        let rt = tokio::runtime::Builder::new_current_thread()
            .build()
            .expect("runtime");
        rt.block_on(planner.plan(&s2_replan(Strategy::Proact)))
    }

    #[test]
    fn without_faults_the_answer_is_the_optimal_plan_in_the_papers_format() {
        let req = s2_replan(Strategy::Proact);
        let optimal = builtin::plan(&req.state, &req.goal).expect("plan");
        let o = plan(only(Flaw::Prose, 0.0), 1);
        assert_eq!(o.result, Ok(optimal));
        let answer = o.exchanges[0].answer.clone().unwrap_or_default();
        assert!(answer.starts_with("{\"Full Plan\": [\"pick(['"), "{answer}");
    }

    #[test]
    fn each_fault_has_its_shape() {
        let req = s2_replan(Strategy::Proact);
        let optimal = builtin::plan(&req.state, &req.goal).expect("plan");
        // Refused by the planner's parser or validator.
        for (kind, error) in [
            (Flaw::HallucinatedId, "is not in the environment"),
            (Flaw::Prose, ""),
            (Flaw::Truncated, "does not parse"),
        ] {
            let o = plan(only(kind, 1.0), 1);
            let Err((code, message)) = &o.result else {
                panic!("{kind}: accepted {:?}", o.result);
            };
            assert_eq!(*code, ErrorCode::InvalidPlan, "{kind}");
            assert!(message.contains(error), "{kind}: {message}");
        }
        // Valid plans that do the wrong thing (only the episode shows it).
        let wrong = plan(only(Flaw::WrongContainer, 1.0), 1)
            .result
            .expect("valid");
        assert_eq!(wrong.len(), optimal.len());
        assert_ne!(wrong, optimal);
        let red = cid("red_basket");
        let first_place = |p: &[Action]| {
            p.iter().find_map(|a| match a {
                Action::Place { target, .. } => Some(target.clone()),
                _ => None,
            })
        };
        assert_ne!(first_place(&wrong), first_place(&optimal));
        assert!(first_place(&optimal).is_some() && red.as_str() == "red_basket");
        let missing = plan(only(Flaw::MissingObject, 1.0), 1)
            .result
            .expect("valid");
        assert_eq!(missing.len(), optimal.len() - 2);
        // S2's request: cube 5 was added; ignoring it leaves it out.
        let ignored = plan(only(Flaw::IgnoresDisturbance, 1.0), 1)
            .result
            .expect("valid");
        assert!(optimal.iter().any(|a| a.object() == 5));
        assert!(ignored.iter().all(|a| a.object() != 5), "{ignored:?}");
    }

    #[test]
    fn a_reask_is_a_fresh_draw_and_runs_repeat() {
        let b = only(Flaw::Prose, 0.5);
        let mut req = s2_replan(Strategy::Proact);
        let mut faulty = 0;
        let x = req.state.objects[1].pose.p[0];
        for i in 0..400 {
            // Another request: the banana a little further along.
            req.state.objects[1].pose.p[0] = x + 1e-4 * f64::from(i);
            let first = b.draw(&req, 0);
            assert_eq!(first, b.draw(&req, 0), "the same request, the same draw");
            faulty += usize::from(first.is_some());
        }
        assert!((160..=240).contains(&faulty), "about half of 400: {faulty}");
        // With re-asks, the planner recovers from a prose answer.
        let o = plan(only(Flaw::Prose, 0.5), 20);
        assert!(o.result.is_ok(), "{:?}", o.result);
        let always = plan(only(Flaw::Prose, 1.0), 3);
        assert_eq!(always.attempts(), 3);
        assert!(always.result.is_err());
    }
}
