//! [`SimRig`]: the simulated work cell around one hardware-free agent. Each
//! tick it moves the world on (the scenario's disturbances fire: at a time,
//! or at a point of an action from the progress the agent reports; goal
//! changes reach the agent through `set_goal`, as an operator's goal would),
//! moves the simulated arm along its trajectory, renders a camera frame
//! when one is due, steps the agent with the simulated ports, and scores
//! the episode on the simulator's truth: success, wasted actions (what a
//! perfect observer would not have started) and detection latencies.

use proact_model::Workcell;
use proact_protocol::{
    Action, EnvState, EventBody, Goal, Location, PlanReply, PlanRequest, RobotId,
};
use proact_sim::scenario::Scenario;
use proact_sim::world::{Fired, Where, World};

use super::camera::SimCamera;
use super::driver::SimArm;
use super::ledger::{self, Ledger};
use crate::agent::{Agent, AgentConfig, Io, Outbound, Outcome, PlanLink};
use crate::perception::segment::Segmenter;
use crate::runner::Cell;

/// What the simulation adds to the agent's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct RigConfig {
    /// A camera frame every this many ticks.
    pub camera_every: u32,
    /// Depth noise of the simulated camera, metres (σ).
    pub depth_noise_m: f64,
    pub seed: u64,
    /// The robot geometry the contact judge uses (`sim.robot`); the
    /// planner's when `None`.
    pub judge_robot: Option<std::sync::Arc<proact_model::robot::Robot>>,
    /// An episode with a contact has failed (`sim.contacts_fail`).
    pub contacts_fail: bool,
}

impl RigConfig {
    pub fn from_edge(cfg: &crate::EdgeConfig) -> Self {
        let tick_hz = cfg.sim.tick_hz;
        Self {
            camera_every: ((tick_hz / cfg.sim.camera.fps.max(1e-3)).round() as u32).max(1),
            depth_noise_m: cfg.sim.depth_noise_m,
            seed: cfg.sim.seed,
            judge_robot: (*cfg.sim_robot != *proact_model::arm::robot())
                .then(|| cfg.sim_robot.clone()),
            contacts_fail: cfg.sim.contacts_fail,
        }
    }
}

impl Default for RigConfig {
    fn default() -> Self {
        Self {
            camera_every: 2,
            depth_noise_m: 0.0,
            seed: 0,
            judge_robot: None,
            contacts_fail: false,
        }
    }
}

/// What only the simulator's truth can tell about an episode.
#[derive(Debug, Clone, Default)]
struct Score {
    /// Disturbances fired and Φ's reports of them, paired by identity.
    ledger: Ledger,
    wasted: u32,
    /// Each wasted action's true object (if any) and whether a pick.
    wasted_by: Vec<(Option<u32>, bool)>,
    /// Set when the agent finished: the goal in force holds in the truth.
    success: Option<bool>,
    /// The latest pick refused for an object in the way: the true objects
    /// of the pick and of the obstacle its reason names.
    refused: Option<(u32, u32)>,
}

/// One simulated robot cell with its edge agent.
#[derive(Debug)]
pub struct SimRig {
    world: World,
    arm: SimArm,
    camera: SimCamera,
    agent: Agent,
    cfg: AgentConfig,
    rig: RigConfig,
    scenario: Scenario,
    /// A perfect observer: the camera hands over the ground truth.
    ground_truth: bool,
    tick: u64,
    score: Score,
    /// A goal change that fired, on its way to the agent through the
    /// link's goal intake (the path an operator's goal takes).
    goal_intake: Option<Goal>,
    /// What the world held before the tick, while disturbances remain
    /// (a buffer reused every tick: removed objects are gone after it).
    before: ledger::Before,
}

/// Warns about each object of `scenario` that `camera` cannot see at the
/// start (see [`proact_sim::generate::hidden`]): perception cannot report
/// it, and the episode will likely fail for that reason alone. Call once
/// per scenario, not per trial (it renders the scene).
pub fn warn_hidden(scenario: &Scenario, camera: &proact_model::camera::Camera) {
    for (uid, kind, px) in proact_sim::generate::hidden(scenario, *camera) {
        tracing::warn!(
            "scenario {}: the camera sees {px} px of object #{uid} ({kind}; file order, \
             added ones last) at the start (fewer than {}): hidden behind a basket wall, \
             a taller object or the arm, perception cannot report it",
            scenario.name,
            proact_sim::generate::MIN_VIEW_PX
        );
    }
}

impl SimRig {
    /// `scenario` simulated around an agent with `segmenter`. See
    /// [`warn_hidden`] for a check of the camera's view.
    pub fn new(
        cfg: AgentConfig,
        rig: RigConfig,
        scenario: &Scenario,
        segmenter: Box<dyn Segmenter>,
    ) -> Self {
        let workcell: Workcell = scenario.workcell();
        let mut agent = Agent::new(cfg.clone(), &workcell, segmenter);
        agent.set_goal(scenario.goal.clone());
        let mut world = World::new(scenario, cfg.tick_hz);
        if let Some(r) = &rig.judge_robot {
            world.judge_with((**r).clone());
        }
        Self {
            world,
            arm: SimArm::default(),
            camera: SimCamera::new(*agent.camera(), rig.depth_noise_m, rig.seed),
            agent,
            cfg,
            rig,
            scenario: scenario.clone(),
            ground_truth: false,
            tick: 0,
            score: Score {
                ledger: Ledger::new(&scenario.goal),
                ..Score::default()
            },
            goal_intake: None,
            before: Vec::new(),
        }
    }

    /// The sim segmenter with a perfect detector.
    pub fn perfect_detector(seed: u64) -> Box<dyn Segmenter> {
        Box::new(crate::perception::segment::SimSegmenter::new(
            crate::perception::segment::ErrorModel::default(),
            60,
            seed,
        ))
    }

    /// A perfect observer: the state is the simulator's ground truth (IDs
    /// are its uids), available at once every tick; no estimator.
    pub fn with_ground_truth(mut self) -> Self {
        self.ground_truth = true;
        self
    }

    /// The next episode on `scenario` with the same settings and the same
    /// segmenter (an ONNX session or a noisy detector stays as configured).
    pub fn next_episode(self, scenario: &Scenario) -> Self {
        let ground_truth = self.ground_truth;
        let (cfg, rig) = (self.cfg.clone(), self.rig.clone());
        let segmenter = self.agent.into_segmenter();
        let mut next = Self::new(cfg, rig, scenario, segmenter);
        next.ground_truth = ground_truth;
        next
    }

    pub fn agent(&self) -> &Agent {
        &self.agent
    }

    pub fn agent_mut(&mut self) -> &mut Agent {
        &mut self.agent
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The simulated arm (what it followed, how often it stopped).
    pub fn arm(&self) -> &SimArm {
        &self.arm
    }

    /// Disturbances that fired and that Φ has not reported yet.
    pub fn undetected(&self) -> usize {
        self.score.ledger.pending()
    }

    /// The episode's outcome: the agent's counts, scored on the truth.
    pub fn outcome(&self) -> Outcome {
        let mut o = self.agent.outcome().clone();
        o.success = self.score.success.unwrap_or(false);
        o.wasted_actions = self.score.wasted;
        o.wasted_by.clone_from(&self.score.wasted_by);
        let ledger = &self.score.ledger;
        o.detection_latency_s = ledger.latencies.iter().map(|l| l.1).collect();
        o.detection_latency_by_kind = ledger.latencies.clone();
        o.missed_detections = ledger.pending() as u32;
        for m in ledger.describe_pending() {
            tracing::debug!("Φ never reported {m}");
        }
        o.false_detections = ledger.false_reports;
        let contacts = self.world.contacts();
        o.contacts = contacts.contacts;
        o.contact_pairs.clone_from(&contacts.pairs);
        if let Some((at, pair, depth)) = &contacts.first {
            tracing::debug!(
                "first contact at {at:.2} s: {pair}, {:.1} mm deep",
                depth * 1e3
            );
        }
        // A robot that touched the world where it should not has failed,
        // whatever the scene ended as (`sim.contacts_fail`).
        if self.rig.contacts_fail {
            o.success &= o.contacts == 0;
        }
        o
    }

    /// Runs the episode to its end as fast as it goes (for in-process
    /// planners that answer at once); returns the outcome.
    pub fn run(&mut self, link: &mut dyn PlanLink) -> Outcome {
        let mut link = link;
        crate::runner::run(
            self,
            &mut link,
            crate::runner::Pacing::Fastest,
            &crate::runner::Until::EpisodeEnd,
            |_, _| {},
        );
        self.outcome()
    }

    fn capture(&mut self) {
        if self.ground_truth {
            self.camera
                .observe_truth(&self.world, &self.agent.config().robot);
        } else {
            self.camera.capture(&self.world);
        }
    }

    /// One tick; `idle`: after the episode (the world goes on, new goals
    /// start planning again).
    fn tick(&mut self, link: &mut dyn PlanLink, idle: bool) {
        self.before.clear();
        if !self.world.all_fired() {
            ledger::before(&self.world, &mut self.before);
        }
        for f in self.world.tick() {
            tracing::debug!(at = self.world.time, "disturbance fired: {f:?}");
            if f == Fired::GoalChanged {
                self.goal_intake = Some(self.world.goal.clone());
            }
            self.score
                .ledger
                .fired(self.world.time, &f, &self.before, &self.world);
        }
        self.arm.advance(&mut self.world, 1.0 / self.cfg.tick_hz);
        self.world.judge_contacts();
        self.tick += 1;
        if self.ground_truth || self.tick.is_multiple_of(u64::from(self.rig.camera_every)) {
            self.capture();
        }
        let now = self.world.time;
        let mut driver = self.arm.driver(&mut self.world);
        let mut link = Intake {
            link,
            goal: &mut self.goal_intake,
        };
        let mut io = Io {
            driver: &mut driver,
            camera: &mut self.camera,
            link: &mut link,
        };
        if idle {
            self.agent.idle(now, &mut io);
        } else {
            self.agent.step(now, &mut io);
        }
        self.after_step();
    }

    /// Scores what the agent did this step and feeds the world what it
    /// needs: the action's progress, the goal in force.
    fn after_step(&mut self) {
        let now = self.world.time;
        let events = self.agent.step_events().to_vec();
        for e in &events {
            match &e.body {
                EventBody::Disturbance {
                    disturbance,
                    object,
                    container,
                } => self.score.ledger.reported(
                    now,
                    *disturbance,
                    *object,
                    container.as_ref(),
                    self.agent.latest_state(),
                    &self.world,
                ),
                EventBody::ReplanRequested {
                    reason: proact_protocol::Reason::Initial,
                    ..
                } => {
                    if let Some(state) = self.agent.latest_state() {
                        self.score.ledger.initial(now, state, &self.world);
                    }
                }
                EventBody::ActionStarted { step, action, .. } => {
                    if let Some(uid) = self.wasted(action) {
                        tracing::debug!(
                            "step {step}: {action:?} is wasted (the observer would not start it): \
                             perceived {:?}, held {:?}",
                            self.agent
                                .latest_state()
                                .and_then(|s| s.object(action.object()))
                                .map(|o| (&o.label, &o.location, o.pose.p)),
                            self.world.held()
                        );
                        self.score.wasted += 1;
                        self.score.wasted_by.push((uid, action.is_pick()));
                    }
                    self.world.set_action(*step, 0.0);
                }
                // An action that ends before a progress its disturbances
                // wait for (stopped, failed) ends their moment too: the
                // person acts during that action either way.
                EventBody::ActionFinished { step, .. } | EventBody::ActionAborted { step, .. } => {
                    self.world.set_action(*step, 1.0)
                }
                EventBody::ActionFailed {
                    step,
                    action,
                    reason,
                } => {
                    let failure = proact_protocol::ActionFailure {
                        action: action.clone(),
                        reason: reason.clone(),
                    };
                    if let (Action::Pick { object }, Some(by), Some(state)) =
                        (action, failure.obstacle(), self.agent.latest_state())
                        && let (Some(y), Some(x)) = (
                            truth_of(&self.world, state, *object),
                            truth_of(&self.world, state, by),
                        )
                    {
                        self.score.refused = Some((y, x));
                    }
                    self.world.set_action(*step, 1.0);
                }
                EventBody::EpisodeFinished { .. } => {
                    self.score.success = Some(self.world.goal_reached());
                    let misplaced = self.world.misplaced();
                    if !misplaced.is_empty() {
                        tracing::warn!(
                            "episode over, the world's goal is not met: {}",
                            misplaced.join("; ")
                        );
                    }
                }
                EventBody::EpisodeStarted { .. } => self.score.success = None,
                _ => {}
            }
        }
        if let Some((step, progress)) = self.agent.action_progress() {
            self.world.set_action(step, progress);
        }
        if let Some(state) = self.agent.latest_state() {
            self.score.ledger.saw(state, &self.world);
        }
        // An operator's goal (from the goal key) is the goal in force —
        // unless the scenario's own change is still on its way.
        if self.goal_intake.is_none()
            && let Some(g) = self.agent.goal()
            && *g != self.world.goal
        {
            self.world.goal = g.clone();
        }
    }

    /// Whether a perfect observer would not have started `action` now:
    /// `Some` with the true object it concerns (`None` if none), else
    /// `None`.
    fn wasted(&self, action: &Action) -> Option<Option<u32>> {
        let Some(state) = self.agent.latest_state() else {
            return Some(None);
        };
        let Some(uid) = truth_of(&self.world, state, action.object()) else {
            return Some(None);
        };
        let Some(o) = self.world.object(uid) else {
            return Some(None);
        };
        let target = self
            .world
            .goal
            .target_for_object(o.kind.label, Some(o.kind.category))
            .cloned();
        let wasted = match action {
            Action::Pick { .. } => {
                let in_target = matches!(o.at, Where::In(i) if Some(&self.world.containers[i].id) == target.as_ref());
                (in_target || target.is_none()) && !self.blocks_in_truth(uid)
            }
            Action::Place { target: t, .. } => {
                self.world.held() != Some(uid) || target.as_ref() != Some(t)
            }
        };
        wasted.then_some(Some(uid))
    }
}

impl SimRig {
    /// Whether the true object `x`, which the goal leaves where it is, is
    /// moved out of the way of a pick that was refused for it and that
    /// the truth refuses for it too: the motion planner, asked for that
    /// pick from the true state and the arm's joints now, names `x` in the
    /// way. Moving it aside is then the least a perfect observer must do
    /// as well, not a wasted action (generated G7-0099: a tennis ball that
    /// a goal change sends elsewhere, let go in a full basket between a
    /// mustard bottle and a sugar box that the wrist hits on every way
    /// down). Where only the perceived poses put `x` in the way, the pick
    /// stays wasted.
    fn blocks_in_truth(&self, x: u32) -> bool {
        let Some((y, by)) = self.score.refused else {
            return false;
        };
        if by != x || self.world.held().is_some() {
            return false;
        }
        let truth = self
            .world
            .truth(&self.agent.config().robot, self.world.tick);
        match crate::motion::Planner::new(self.cfg.motion).pick(&self.world.q, &truth, y) {
            Err(crate::motion::MotionError::Collision { hit, .. }) => {
                let blocks = proact_protocol::ActionFailure {
                    action: Action::Pick { object: y },
                    reason: hit.clone(),
                }
                .obstacle()
                    == Some(x);
                if blocks {
                    tracing::debug!(
                        "object #{x} is moved out of the way of #{y}, whose pick the truth \
                         refuses too ({hit}): not wasted"
                    );
                }
                blocks
            }
            _ => false,
        }
    }
}

/// The agent's link with the simulator's goal changes fed in through its
/// goal intake, as an operator's goal arrives over the goal key.
struct Intake<'a, 'b> {
    link: &'a mut dyn PlanLink,
    goal: &'b mut Option<Goal>,
}

impl PlanLink for Intake<'_, '_> {
    fn request(&mut self, req: &PlanRequest) {
        self.link.request(req);
    }
    fn poll(&mut self) -> Option<PlanReply> {
        self.link.poll()
    }
    fn publish(&mut self, out: Outbound<'_>) {
        self.link.publish(out);
    }
    fn goal(&mut self) -> Option<Goal> {
        self.goal.take().or_else(|| self.link.goal())
    }
    fn planners_alive(&self) -> Option<usize> {
        self.link.planners_alive()
    }
    fn wants_images(&self) -> bool {
        self.link.wants_images()
    }
}

/// The simulator object a perceived ID stands for: the held one for a held
/// ID, else the nearest true object within 5 cm, one of the same label
/// first (a track whose label flickered to a look-alike's is still that
/// object: S4 under noise, the added baseball's pick judged wasted because
/// its young track read "tennis_ball" for a frame).
fn truth_of(world: &World, state: &EnvState, id: proact_protocol::ObjectId) -> Option<u32> {
    let o = state.object(id)?;
    if o.location == Location::Gripper {
        return world.held();
    }
    let p = nalgebra::Vector3::from(o.pose.p);
    let nearest = |same: bool| {
        world
            .objects
            .iter()
            .filter(|t| !same || t.kind.label == o.label)
            .map(|t| (t.uid, (t.pose.translation.vector - p).norm()))
            .filter(|&(_, d)| d < 0.05)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(u, _)| u)
    };
    nearest(true).or_else(|| nearest(false))
}

impl Cell for SimRig {
    fn start(&mut self, link: &mut dyn PlanLink) {
        self.capture();
        let now = self.world.time;
        let mut driver = self.arm.driver(&mut self.world);
        let mut io = Io {
            driver: &mut driver,
            camera: &mut self.camera,
            link,
        };
        self.agent.start(now, &mut io);
        self.after_step();
    }

    fn step(&mut self, link: &mut dyn PlanLink) {
        if !self.agent.finished() {
            self.tick(link, false);
        }
    }

    fn idle(&mut self, link: &mut dyn PlanLink) {
        self.tick(link, true);
    }

    fn agent(&self) -> &Agent {
        &self.agent
    }

    fn tick_s(&self) -> f64 {
        1.0 / self.cfg.tick_hz
    }

    fn robot(&self) -> &RobotId {
        &self.cfg.robot
    }

    fn outcome(&self) -> Outcome {
        SimRig::outcome(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proact_protocol::RobotId;

    #[test]
    fn a_perceived_id_is_the_true_object_where_it_is_whatever_label_it_reads() {
        // S5: cube 1 in the red basket, banana 2 in the gripper, tennis
        // ball 3 and mustard bottle 4 on the table (IDs are the uids).
        let scenario = proact_sim::builtin("S5").expect("S5");
        let world = World::new(&scenario, 100.0);
        let mut state = world.truth(&RobotId::new("r").expect("id"), 0);
        assert_eq!(truth_of(&world, &state, 3), Some(3));
        assert_eq!(truth_of(&world, &state, 2), world.held(), "in the hand");
        // The ball's track reads its look-alike's label: still the ball.
        if let Some(o) = state.objects.iter_mut().find(|o| o.id == 3) {
            o.label = "baseball".into();
        }
        assert_eq!(truth_of(&world, &state, 3), Some(3));
        // Perceived 10 cm from anything true: nothing.
        if let Some(o) = state.objects.iter_mut().find(|o| o.id == 3) {
            o.pose.p[1] += 0.10;
        }
        assert_eq!(truth_of(&world, &state, 3), None);
        assert_eq!(truth_of(&world, &state, 99), None, "no such ID");
    }
}
