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
    /// The perfect observer's steps per scenario (index into the options'
    /// scenarios). It sees the ground truth, so seeds do not change it.
    pub(crate) oracle: Vec<std::sync::OnceLock<Option<u32>>>,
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
        let rig = RigConfig { seed, ..self.rig };
        let segmenter = self
            .config
            .edge
            .perception
            .segmenter(seed)
            .context("cannot start the segmenter")?;
        Ok(SimRig::new(cfg, rig, scenario, segmenter))
    }

    /// The perfect observer's steps on scenario `index`.
    pub(crate) fn oracle_steps(&self, index: usize, scenario: &Scenario) -> Option<u32> {
        *self.oracle[index]
            .get_or_init(|| observe(self.agent.clone(), self.rig, scenario, &self.builtin))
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
        // Executed = run to the end or run until it failed; an action
        // stopped early because the scene changed is not counted.
        Trial {
            steps: o.steps + o.failed_actions,
            min_steps: self.oracle_steps(index, scenario),
            replans: o.replans,
            filtered: o.filtered,
            vlm_calls: link.calls,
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
        link.replies.push_back(reply);
        rig.agent_mut().freeze();
        while !rig.agent().finished() {
            rig.step(&mut link);
        }
        let o = rig.outcome();
        Trial {
            success: ok && o.success,
            first_attempt: ok && o.success && first,
            steps: planned,
            min_steps,
            replans: 0,
            vlm_calls: test.calls,
            ..Trial::of(&o)
        }
    }
}

/// A perfect observer's steps on `scenario` (ground-truth state without
/// delay, continuous monitoring, the optimal planner): the minimum that
/// efficiency is measured against. `None` if even it cannot finish. Seeds
/// change nothing for it (it does not perceive).
pub(crate) fn observe(
    mut cfg: AgentConfig,
    rig: RigConfig,
    scenario: &Scenario,
    builtin: &Backend,
) -> Option<u32> {
    cfg.monitor = MonitorMode::Continuous;
    let mut rig = SimRig::new(cfg, rig, scenario, SimRig::perfect_detector(0)).with_ground_truth();
    let o = rig.run(&mut InProcess::new(builtin));
    o.success.then_some(o.steps)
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
}

pub(crate) fn failed(e: String) -> Trial {
    Trial {
        error: Some(e),
        ..Trial::default()
    }
}
