//! One trial on a simulated rig: the whole closed loop (episode level), or
//! the plan made at the moment the last disturbance is detected (plan
//! level); the perfect observer that efficiency is measured against.

use super::*;

/// One trial.
#[derive(Debug, Clone, Default)]
pub(crate) struct Trial {
    pub(crate) success: bool,
    /// Plan level: the backend's first answer was valid and its plan
    /// reached the goal.
    pub(crate) first_attempt: bool,
    pub(crate) steps: u32,
    /// What efficiency is measured against; `None` when the perfect
    /// observer (episode) or the optimal planner (plan) could not finish.
    pub(crate) min_steps: Option<u32>,
    pub(crate) replans: u32,
    /// Replans the relevance filter saved.
    pub(crate) filtered: u32,
    pub(crate) vlm_calls: u32,
    /// Tokens the backend under test reported over the trial.
    pub(crate) tokens: Option<TokenUsage>,
    pub(crate) wasted: u32,
    pub(crate) aborted: u32,
    /// Detection latencies with their disturbances' kinds.
    pub(crate) latencies_ms: Vec<(DisturbanceKind, f64)>,
    pub(crate) missed_detections: u32,
    pub(crate) false_detections: u32,
    /// Simulated seconds to the episode's end.
    pub(crate) simulated_s: f64,
    pub(crate) motion_s: f64,
    pub(crate) longest_action_s: f64,
    /// Contacts the judge counted, by pair.
    pub(crate) contacts: u32,
    pub(crate) contact_pairs: std::collections::BTreeMap<String, u32>,
    /// Plan level: why the plan under test did not reach the goal
    /// ([`failure_kind`]).
    pub(crate) plan_failure: Option<&'static str>,
    pub(crate) error: Option<String>,
}

impl Trial {
    /// The measures every trial shares, from its outcome.
    fn of(o: &proact_edge::agent::Outcome) -> Self {
        Self {
            success: o.success,
            wasted: o.wasted_actions,
            aborted: o.aborted_actions,
            latencies_ms: o
                .detection_latency_by_kind
                .iter()
                .map(|&(k, s)| (k, s * 1e3))
                .collect(),
            missed_detections: o.missed_detections,
            false_detections: o.false_detections,
            simulated_s: o.time_s,
            motion_s: o.action_s,
            longest_action_s: o.longest_action_s,
            contacts: o.contacts,
            contact_pairs: o.contact_pairs.clone(),
            ..Self::default()
        }
    }
}

pub(crate) struct Ctx<'a> {
    pub(crate) config: &'a ProactConfig,
    pub(crate) agent: AgentConfig,
    pub(crate) rig: RigConfig,
    pub(crate) under_test: Backend,
    pub(crate) builtin: Backend,
    /// The perfect observer's run per scenario (index into the options'
    /// scenarios). It sees the ground truth, so seeds do not change it.
    pub(crate) oracle: Vec<std::sync::OnceLock<Option<Observed>>>,
}

impl Ctx<'_> {
    /// A rig on `scenario` for one trial: these settings, this seed.
    pub(crate) fn rig(
        &self,
        scenario: &Scenario,
        strategy: Strategy,
        watch: Watch,
        seed: u64,
    ) -> anyhow::Result<SimRig> {
        let mut cfg = self.agent.clone();
        cfg.strategy = strategy;
        cfg.monitor = watch.mode;
        cfg.relevance_filter = watch.relevance;
        let rig = RigConfig {
            seed,
            ..self.rig.clone()
        };
        let segmenter = self
            .config
            .edge
            .perception
            .segmenter(seed)
            .context("cannot start the segmenter")?;
        Ok(SimRig::new(cfg, rig, scenario, segmenter))
    }

    /// The perfect observer's run of scenario `index`.
    pub(crate) fn oracle(&self, index: usize, scenario: &Scenario) -> Option<&Observed> {
        self.oracle[index]
            .get_or_init(|| {
                observe(
                    self.agent.clone(),
                    self.rig.clone(),
                    scenario,
                    &self.builtin,
                )
            })
            .as_ref()
    }

    pub(crate) fn episode(
        &self,
        index: usize,
        scenario: &Scenario,
        strategy: Strategy,
        watch: Watch,
        seed: u64,
    ) -> Trial {
        let mut rig = match self.rig(scenario, strategy, watch, seed) {
            Ok(r) => r,
            Err(e) => return failed(format!("{e:#}")),
        };
        let mut link = InProcess::new(&self.under_test);
        let o = rig.run(&mut link);
        let oracle = self.oracle(index, scenario);
        // Executed = run to the end or run until it failed; an action
        // stopped early because the scene changed is not counted.
        Trial {
            steps: o.steps + o.failed_actions,
            min_steps: oracle.map(|b| b.steps),
            wasted: wasted_beyond(&o.wasted_by, oracle.map_or(&[], |b| &b.wasted_by)),
            replans: o.replans,
            filtered: o.filtered,
            vlm_calls: link.calls,
            tokens: link.tokens,
            ..Trial::of(&o)
        }
    }

    pub(crate) fn plan(&self, scenario: &Scenario, strategy: Strategy, seed: u64) -> Trial {
        // The paper's detection (continuous) brings the scene to the moment
        // its last disturbance has been seen; the builtin planner drives.
        let watch = Watch {
            mode: MonitorMode::Continuous,
            relevance: self.agent.relevance_filter,
        };
        let mut rig = match self.rig(scenario, strategy, watch, seed) {
            Ok(r) => r,
            Err(e) => return failed(format!("{e:#}")),
        };
        let mut link = InProcess::new(&self.builtin);
        // The captured request goes to the backend under test: with the
        // image it would send.
        link.images = self.under_test.planner.backend().reads_prompt();
        let mut threshold = None;
        let mut before = rig.agent().seq();
        let check = |rig: &SimRig, before: u64, threshold: &mut Option<u64>| {
            if threshold.is_none() && rig.world().all_fired() && rig.undetected() == 0 {
                *threshold = Some(before);
            }
            threshold.is_some_and(|t| rig.agent().waiting() && rig.agent().seq() > t)
        };
        link.hold = true;
        rig.start(&mut link);
        let mut captured = check(&rig, before, &mut threshold);
        link.hold = false;
        if captured {
            // The initial request is the one under test; hold its builtin
            // answer back.
            link.replies.clear();
        } else if let Some(req) = rig.agent().pending().cloned() {
            link.request(&req);
        }
        while !captured && !rig.agent().finished() {
            before = rig.agent().seq();
            rig.step(&mut link);
            captured = check(&rig, before, &mut threshold);
            if captured {
                link.replies.clear();
            }
        }
        let Some(req) = rig.agent().pending().cloned().filter(|_| captured) else {
            return failed(format!(
                "{}: the episode ended before its last disturbance was detected",
                scenario.name
            ));
        };
        let min_steps = proact_cloud::builtin::min_steps(&req.state, &req.goal)
            .ok()
            .and_then(|n| u32::try_from(n).ok());
        let mut test = InProcess::new(&self.under_test);
        let reply = test.answer(&req);
        let planned = reply.plan.len() as u32;
        let ok = reply.status == ReplyStatus::Ok;
        let first = reply.attempts == 1;
        let plan_reply = reply.clone();
        link.replies.push_back(reply);
        rig.agent_mut().freeze();
        while !rig.agent().finished() {
            rig.step(&mut link);
        }
        let o = rig.outcome();
        let plan_failure = failure_kind(&plan_reply, &req, ok && o.success);
        Trial {
            success: ok && o.success,
            plan_failure,
            first_attempt: ok && o.success && first,
            steps: planned,
            min_steps,
            replans: 0,
            vlm_calls: test.calls,
            tokens: test.tokens,
            ..Trial::of(&o)
        }
    }
}

/// What the perfect observer did on a scenario.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Observed {
    /// Its steps: the minimum efficiency is measured against.
    pub(crate) steps: u32,
    /// The actions of its own that the wasted-action rule flags (true
    /// object, pick): what the scenario needs although the rule would call
    /// it wasted — a blocker moved aside out of its target.
    pub(crate) wasted_by: Vec<(Option<u32>, bool)>,
}

/// A perfect observer's run of `scenario` (ground-truth state without
/// delay, continuous monitoring, the optimal planner). `None` if even it
/// cannot finish. Seeds change nothing for it (it does not perceive).
pub(crate) fn observe(
    mut cfg: AgentConfig,
    rig: RigConfig,
    scenario: &Scenario,
    builtin: &Backend,
) -> Option<Observed> {
    cfg.monitor = MonitorMode::Continuous;
    let mut rig = SimRig::new(cfg, rig, scenario, SimRig::perfect_detector(0)).with_ground_truth();
    let o = rig.run(&mut InProcess::new(builtin));
    o.success.then_some(Observed {
        steps: o.steps,
        wasted_by: o.wasted_by,
    })
}

/// The wasted actions of `run` beyond those the perfect observer took too
/// (`observer`, matched once each by true object and kind): what it took
/// was needed, whatever the rule says of it. Without a true object an
/// action matches nothing.
pub(crate) fn wasted_beyond(run: &[(Option<u32>, bool)], observer: &[(Option<u32>, bool)]) -> u32 {
    let mut left: Vec<(Option<u32>, bool)> = observer.to_vec();
    let mut wasted = 0;
    for w in run {
        match left.iter().position(|o| o.0.is_some() && o == w) {
            Some(i) => {
                left.swap_remove(i);
            }
            None => wasted += 1,
        }
    }
    wasted
}

/// [`observe`] with the config's agent settings, for one-off summaries.
pub fn oracle_steps(config: &ProactConfig, scenario: &Scenario) -> Option<u32> {
    let rt = tokio::runtime::Builder::new_current_thread().build().ok()?;
    observe(
        AgentConfig::from_edge(&config.edge),
        RigConfig::from_edge(&config.edge),
        scenario,
        &builtin(&rt),
    )
    .map(|o| o.steps)
}

/// Why a plan-level trial failed, as a kind: for a refused answer the
/// planner's last validation error — `unknown_id` (an object that is not in
/// the scene), `unknown_container`, `malformed` (JSON that does not parse,
/// a call never closed), `prose` (no plan in the answer), `inconsistent`
/// (picks and places out of order) — or the error code (`backend_error`,
/// `unsupported`, ...); for a valid plan, `wrong_container` (an object put
/// where the goal does not want it), `incomplete` (an object the goal wants
/// elsewhere left untouched) or `execution` (the plan was right and its
/// execution failed). `None` when the goal was reached.
pub(crate) fn failure_kind(
    reply: &PlanReply,
    req: &PlanRequest,
    reached: bool,
) -> Option<&'static str> {
    if reached {
        return None;
    }
    if reply.status != ReplyStatus::Ok {
        let Some(e) = &reply.error else {
            return Some("no_reply");
        };
        if e.code != ErrorCode::InvalidPlan {
            return Some(e.code.as_str());
        }
        let m = e.message.as_str();
        let last = m.rsplit_once("last: ").map_or(m, |(_, l)| l);
        return Some(
            if last.contains("is not in the environment") || last.contains("no object of class") {
                "unknown_id"
            } else if last.contains("is not a basket") {
                "unknown_container"
            } else if last.contains("does not parse")
                || last.contains("never closed")
                || last.contains("missing ')'")
            {
                "malformed"
            } else if last.contains("no plan found") {
                "prose"
            } else {
                "inconsistent"
            },
        );
    }
    let target = |id| {
        let o = req.state.object(id)?;
        req.goal.target_for_object(&o.label, o.category())
    };
    let wrong = reply.plan.iter().any(|a| match a {
        proact_protocol::Action::Place { object, target: t } => {
            target(*object).is_some_and(|want| want != t)
        }
        proact_protocol::Action::Pick { .. } => false,
    });
    if wrong {
        return Some("wrong_container");
    }
    let left = req.state.objects.iter().any(|o| {
        let misplaced = req
            .goal
            .target_for_object(&o.label, o.category())
            .is_some_and(|t| o.location.container() != Some(t));
        misplaced && !reply.plan.iter().any(|a| a.object() == o.id)
    });
    Some(if left { "incomplete" } else { "execution" })
}

pub(crate) fn failed(e: String) -> Trial {
    Trial {
        error: Some(e),
        ..Trial::default()
    }
}

#[cfg(test)]
mod tests {
    use proact_cloud::backend::flawed::{self, Flaw};
    use proact_cloud::reply::{Answerer, planned};
    use proact_cloud::testkit::fixtures::s2_replan;
    use proact_protocol::Action;

    use super::*;

    #[test]
    fn a_wasted_action_the_observer_took_too_is_excused_once() {
        // The run picked object 6 out of its target twice and placed 3
        // wrongly; the observer moved 6 aside once (the scenario needs it).
        let run = [(Some(6), true), (Some(6), true), (Some(3), false)];
        assert_eq!(wasted_beyond(&run, &[(Some(6), true)]), 2);
        // Matched by object and kind: a place of 6 does not excuse a pick.
        assert_eq!(wasted_beyond(&run, &[(Some(6), false)]), 3);
        // No observer run (it failed): nothing is excused.
        assert_eq!(wasted_beyond(&run, &[]), 3);
        // An action on no true object matches nothing, not even its like.
        assert_eq!(wasted_beyond(&[(None, true)], &[(None, true)]), 1);
    }

    /// What the planner makes of a flawed answer of kind `flaw` to S2's
    /// replan request, as a reply.
    fn reply_to(flaw: Option<Flaw>) -> (PlanReply, PlanRequest) {
        let req = s2_replan(Strategy::Proact);
        let plan = proact_cloud::builtin::plan(&req.state, &req.goal).expect("plan");
        let text = flawed::write(&req, plan, flaw);
        let steps = proact_cloud::parse::parse_answer(&text);
        let result = steps
            .and_then(|s| proact_cloud::parse::ground(&s, &req.state, Strategy::Proact))
            .and_then(|a| proact_cloud::parse::validate(&a, &req.state).map(|()| a))
            .map_err(|e| {
                (
                    ErrorCode::InvalidPlan,
                    format!("no valid plan after 1 attempt(s); last: {e}"),
                )
            });
        (planned(&req, Answerer::BUILTIN, 0.0, 1, result), req)
    }

    #[test]
    fn each_kind_of_bad_plan_is_named() {
        for (flaw, kind) in [
            (Flaw::HallucinatedId, "unknown_id"),
            (Flaw::Prose, "prose"),
            (Flaw::Truncated, "malformed"),
            (Flaw::WrongContainer, "wrong_container"),
            (Flaw::MissingObject, "incomplete"),
            (Flaw::IgnoresDisturbance, "incomplete"),
        ] {
            let (reply, req) = reply_to(Some(flaw));
            assert_eq!(failure_kind(&reply, &req, false), Some(kind), "{flaw}");
        }
        let (reply, req) = reply_to(None);
        assert_eq!(failure_kind(&reply, &req, true), None);
        assert_eq!(failure_kind(&reply, &req, false), Some("execution"));
        // Picks and places out of order; a backend that failed.
        let mut bad = reply.clone();
        bad.status = ReplyStatus::Error;
        bad.error = Some(proact_protocol::ReplyError {
            code: ErrorCode::InvalidPlan,
            message: "no valid plan after 3 attempt(s); last: step 2: pick(3): the gripper \
                      still holds object 2; place it first"
                .into(),
            retry_after_ms: None,
        });
        assert_eq!(failure_kind(&bad, &req, false), Some("inconsistent"));
        if let Some(e) = &mut bad.error {
            e.code = ErrorCode::BackendError;
        }
        assert_eq!(failure_kind(&bad, &req, false), Some("backend_error"));
        assert!(reply.plan.iter().any(|a| matches!(a, Action::Place { .. })));
    }
}
