//! The edge agent's hot loop: perception → monitor Φ → executor, one
//! synchronous step per simulation tick with an injected clock (the
//! simulator's); it never awaits. The planner is behind [`PlanLink`]: the
//! loop hands it requests and polls it for replies without blocking, so the
//! same loop runs over Zenoh (`crate::link`) or against an in-process
//! planner (evaluation).
//!
//! Execution: plan action by action; each action's motion is planned from
//! the perceived state when it starts. When Φ reports a disturbance (at the
//! moments its mode looks), a moving arm stops within its deceleration
//! limit — before it can pick something that has gone or finish a plan
//! that no longer fits — and a new plan is requested with the paper's P′:
//! reason, disturbances, current state, augmented image, actions done. The
//! robot holds still (the gripper keeps its object) until the reply to the
//! newest request arrives; older replies are ignored.

use std::sync::Arc;

use proact_protocol::{
    Action, ActionFailure, Base64Bytes, Disturbance, Event, EventBody, Goal, ImageData,
    ImageEncoding, Location, Plan, PlanReply, PlanRequest, Reason, ReplyStatus, RobotId, Strategy,
    V1,
};
use proact_sim::panda;
use proact_sim::scenario::Scenario;
use proact_sim::world::{Fired, World};

use crate::driver::{LimitGuard, RobotDriver};
use crate::monitor::{self, Moment, Monitor, MonitorMode};
use crate::motion::{self, Grip, Motion, MotionParams, Segment};
use crate::perception::augment::{self, Encoding};
use crate::perception::estimator::{Estimator, EstimatorParams, Proprioception};
use crate::perception::segment::{ErrorModel, Segmenter, SimSegmenter};
use crate::perception::sim_sensor::SimSensor;

/// Failures of one action in a row after which the episode stops (the
/// planner keeps proposing what the robot cannot do).
const MAX_REPEATED_FAILURES: u32 = 3;

/// Where the TCP shows a held object to the camera when the hand hides it.
const INSPECT_AT: [f64; 3] = [0.60, 0.0, 0.32];

/// The planner as the loop sees it: never blocks.
pub trait PlanLink {
    /// Sends a plan request (replacing any older one in flight).
    fn request(&mut self, req: &PlanRequest);
    /// A reply, if one has arrived.
    fn poll(&mut self) -> Option<PlanReply>;
    /// Publishes what the robot does (state, image, events, adopted plans);
    /// default: nowhere.
    fn publish(&mut self, _out: Outbound<'_>) {}
    /// A goal put on the robot's goal key since the last call, if any.
    fn goal(&mut self) -> Option<Goal> {
        None
    }
    /// How many planner instances are known to be up (their liveliness
    /// tokens), where the link can tell; `None` where it cannot.
    fn planners_alive(&self) -> Option<usize> {
        None
    }
    /// Whether anyone consumes images (published, or attached to plan
    /// requests); when not, the agent does not encode them.
    fn wants_images(&self) -> bool {
        true
    }
}

/// Seconds without any planner alive before the agent reports
/// `planner_unreachable` without waiting for the full timeout (liveliness
/// discovery takes a moment after start).
const NO_PLANNER_GRACE_S: f64 = 1.0;

/// What the agent publishes.
#[derive(Debug, Clone, Copy)]
pub enum Outbound<'a> {
    State(&'a proact_protocol::EnvState),
    Image { bytes: &'a [u8], mime: &'static str },
    Event(&'a Event),
    Plan(&'a Plan),
}

/// The agent's settings.
#[derive(Debug, Clone)]
pub struct AgentConfig {
    pub robot: RobotId,
    pub monitor: MonitorMode,
    pub relevance_filter: bool,
    pub strategy: Strategy,
    pub perception: EstimatorParams,
    pub motion: MotionParams,
    pub camera: proact_sim::camera::Camera,
    pub tick_hz: f64,
    /// The camera delivers a frame (and perception runs) every this many
    /// ticks; Φ and the executor run every tick on the latest state.
    pub camera_every: u32,
    pub depth_noise_m: f64,
    pub seed: u64,
    pub image: Encoding,
    /// Seconds between re-sent requests while no reply comes, first and most.
    pub retry: (f64, f64),
    /// Seconds without a reply before `planner_unreachable`.
    pub planner_timeout_s: f64,
    /// Publish the state every this many ticks (and the image at `image_every`).
    pub state_every: u32,
    pub image_every: u32,
    /// Give up after this much simulated time.
    pub max_time_s: f64,
}

impl AgentConfig {
    pub fn from_edge(cfg: &crate::EdgeConfig) -> Self {
        let tick_hz = cfg.sim.tick_hz;
        Self {
            robot: cfg.robot.clone(),
            monitor: cfg.edge.monitor,
            relevance_filter: cfg.edge.relevance_filter,
            strategy: cfg.edge.strategy,
            perception: cfg.perception.estimator_params(),
            motion: MotionParams::default(),
            camera: cfg.sim.camera.camera(),
            tick_hz,
            camera_every: ((tick_hz / cfg.sim.camera.fps.max(1e-3)).round() as u32).max(1),
            depth_noise_m: cfg.sim.depth_noise_m,
            seed: cfg.sim.seed,
            image: cfg.edge.image_encoding(),
            retry: (
                cfg.edge.retry_initial_ms as f64 / 1e3,
                cfg.edge.retry_max_ms as f64 / 1e3,
            ),
            planner_timeout_s: cfg.edge.planner_timeout_ms as f64 / 1e3,
            state_every: ((tick_hz / cfg.edge.state_rate_hz.max(1e-3)).floor() as u32).max(1),
            image_every: ((tick_hz / cfg.edge.image_rate_hz.max(1e-3)).floor() as u32).max(1),
            max_time_s: 600.0,
        }
    }
}

/// What an episode came to.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Outcome {
    pub success: bool,
    /// Actions executed to the end.
    pub steps: u32,
    pub replans: u32,
    pub planner_calls: u32,
    pub wasted_actions: u32,
    pub aborted_actions: u32,
    pub failed_actions: u32,
    /// Seconds from each disturbance firing to Φ reporting it.
    pub detection_latency_s: Vec<f64>,
    /// Simulated seconds the episode took.
    pub time_s: f64,
    /// Replans the relevance filter saved.
    pub filtered: u32,
    /// The plan length of the first adopted plan.
    pub first_plan_len: u32,
}

/// Where the executor is.
#[derive(Debug, Clone)]
enum Exec {
    /// Waiting for the reply to request `seq`, holding still.
    Waiting {
        since: f64,
        next_retry: f64,
        backoff: f64,
        warned: bool,
    },
    /// Running `plan[index]`. Shared, so that the per-tick copy of this
    /// state does not copy trajectories.
    Running {
        index: usize,
        motion: Arc<Motion>,
        segment: usize,
        t: f64,
        /// A controlled stop in progress, then a replan for these.
        stopping: Option<(Arc<motion::JointPath>, Vec<Disturbance>)>,
    },
    /// Between actions (the next one is planned on the next tick).
    Between {
        index: usize,
    },
    Finished,
}

/// One simulated robot with its edge agent.
#[derive(Debug)]
pub struct Agent {
    pub cfg: AgentConfig,
    pub world: World,
    scenario_name: String,
    sensor: SimSensor,
    pub estimator: Estimator<Box<dyn Segmenter>>,
    monitor: Monitor,
    planner: motion::Planner,
    goal: Goal,
    plan: Vec<Action>,
    done: Vec<Action>,
    exec: Exec,
    seq: u64,
    pending: Option<PlanRequest>,
    tick: u64,
    pub outcome: Outcome,
    /// Disturbances fired in the world and not yet reported by Φ: (time, fired).
    undetected: Vec<(f64, Fired)>,
    /// Disturbances waiting for the next request.
    carry: Vec<Disturbance>,
    failure: Option<ActionFailure>,
    /// The same action failing again and again: (action, times).
    repeated: Option<(Action, u32)>,
    /// Every joint command passes the Franka's limits first.
    guard: LimitGuard,
    /// The state from the latest camera frame.
    latest: Option<proact_protocol::EnvState>,
    /// Perceive the simulator's ground truth instead of running the
    /// estimator (a perfect observer, for reference runs).
    ground_truth: bool,
    /// No more plan requests: the adopted plan is executed as it is and the
    /// episode ends when it is done or fails (plan-level evaluation).
    frozen: bool,
    /// Planner instances up at the last tick (where the link can tell):
    /// when one comes back while a request waits, it is re-sent at once.
    planners_seen: Option<usize>,
}

impl Agent {
    /// An agent on `scenario` with the sim segmenter (a perfect detector).
    pub fn new(cfg: AgentConfig, scenario: &Scenario) -> Self {
        let seg = Box::new(SimSegmenter::new(ErrorModel::default(), 60, cfg.seed));
        Self::with_segmenter(cfg, scenario, seg)
    }

    /// An agent on `scenario` with any segmenter.
    pub fn with_segmenter(
        cfg: AgentConfig,
        scenario: &Scenario,
        segmenter: Box<dyn Segmenter>,
    ) -> Self {
        let world = World::new(scenario, cfg.tick_hz);
        let containers = world.truth(&cfg.robot, 0).containers;
        let estimator = Estimator::new(cfg.perception, segmenter, cfg.camera, containers);
        Self {
            sensor: SimSensor::new(cfg.camera, cfg.depth_noise_m, cfg.seed),
            estimator,
            monitor: Monitor::new(cfg.monitor),
            planner: motion::Planner::new(cfg.motion),
            goal: scenario.goal.clone(),
            scenario_name: scenario.name.clone(),
            plan: Vec::new(),
            done: Vec::new(),
            exec: Exec::Finished,
            seq: 0,
            pending: None,
            planners_seen: None,
            tick: 0,
            outcome: Outcome::default(),
            undetected: Vec::new(),
            carry: Vec::new(),
            failure: None,
            repeated: None,
            guard: LimitGuard::default(),
            latest: None,
            ground_truth: false,
            frozen: false,
            world,
            cfg,
        }
    }

    /// A perfect observer: the state is the simulator's ground truth (IDs
    /// are its uids), available at once; no camera, no estimator.
    pub fn with_ground_truth(mut self) -> Self {
        self.ground_truth = true;
        self
    }

    /// Executes the adopted plan as it is from now on: no replanning; the
    /// episode ends when the plan has run (success = goal reached) or an
    /// action fails or a replan would be needed (the goal check decides).
    pub fn freeze(&mut self) {
        self.frozen = true;
    }

    /// The newest request's sequence number (0 before the first).
    pub fn seq(&self) -> u64 {
        self.seq
    }

    /// The request waiting for its reply, if any.
    pub fn pending(&self) -> Option<&PlanRequest> {
        self.pending.as_ref()
    }

    /// The state from the latest camera frame (or the ground truth).
    pub fn latest_state(&self) -> Option<&proact_protocol::EnvState> {
        self.latest.as_ref()
    }

    /// The latest camera frame, RGB8 row-major.
    pub fn camera_rgb(&self) -> &[u8] {
        &self.sensor.frame.rgb
    }

    /// Disturbances that fired in the world and that Φ has not reported yet.
    pub fn undetected(&self) -> usize {
        self.undetected.len()
    }

    fn now_ms(&self) -> u64 {
        (self.world.time * 1e3).round() as u64
    }

    fn event(&self, link: &mut dyn PlanLink, body: EventBody) {
        let e = Event {
            v: V1,
            robot: self.cfg.robot.clone(),
            stamp_ms: self.now_ms(),
            body,
        };
        link.publish(Outbound::Event(&e));
    }

    /// This tick's state: a new camera frame through the estimator when one
    /// is due, else the latest frame's.
    fn perceive_tick(&mut self) -> proact_protocol::EnvState {
        let due = self.ground_truth
            || self
                .tick
                .is_multiple_of(u64::from(self.cfg.camera_every.max(1)));
        match &self.latest {
            Some(s) if !due => s.clone(),
            _ => {
                let s = self.perceive();
                self.latest = Some(s.clone());
                s
            }
        }
    }

    fn perceive(&mut self) -> proact_protocol::EnvState {
        if self.ground_truth {
            return self.perceive_now();
        }
        self.sensor.capture(&self.world);
        let robot = Proprioception {
            tcp: panda::tcp(&self.world.q),
            grasped: self.world.held().is_some(),
        };
        // The sim segmenter cannot fail on a simulated frame of the right size.
        if let Err(e) = self
            .estimator
            .step(&self.sensor.view(), &robot, self.world.time)
        {
            tracing::error!("perception: {e}");
        }
        self.estimator.state(&self.cfg.robot, self.now_ms())
    }

    /// The image for the planner: augmented (IDs drawn) for the strategies
    /// that ground by ID, the raw frame for the baselines that do not
    /// (llm3-image, vila).
    fn image(&self) -> Option<ImageData> {
        let raw = matches!(self.cfg.strategy, Strategy::Llm3Image | Strategy::Vila);
        let rgb = if raw {
            self.sensor.frame.rgb.clone()
        } else {
            self.estimator.augmented(&self.sensor.frame.rgb)
        };
        let c = &self.cfg.camera;
        let bytes = augment::encode(&rgb, c.width, c.height, self.cfg.image).ok()?;
        Some(ImageData {
            encoding: match self.cfg.image {
                Encoding::Jpeg { .. } => ImageEncoding::Jpeg,
                Encoding::Png => ImageEncoding::Png,
            },
            data: Base64Bytes(bytes),
        })
    }

    fn send_request(
        &mut self,
        link: &mut dyn PlanLink,
        state: &proact_protocol::EnvState,
        reason: Reason,
        disturbances: Vec<Disturbance>,
    ) {
        if self.frozen && reason == Reason::Replan {
            // Plan level: the plan under test has run as far as it goes.
            let success = self.world.goal_reached();
            self.finish(link, success);
            return;
        }
        self.seq += 1;
        let image = if link.wants_images() && !self.ground_truth {
            self.image()
        } else {
            None
        };
        let req = PlanRequest {
            v: V1,
            robot: self.cfg.robot.clone(),
            request_id: format!("{}-{}", self.cfg.robot, self.seq),
            seq: self.seq,
            reason,
            disturbances: disturbances.clone(),
            goal: self.goal.clone(),
            state: state.clone(),
            image,
            done: self.done.clone(),
            strategy: Some(self.cfg.strategy),
            deadline_ms: None,
            failure: self.failure.take(),
        };
        self.event(
            link,
            EventBody::ReplanRequested {
                request_id: req.request_id.clone(),
                seq: req.seq,
                reason,
                disturbances,
            },
        );
        link.request(&req);
        self.outcome.planner_calls += 1;
        if reason == Reason::Replan {
            self.outcome.replans += 1;
        }
        self.monitor.rebase(state, &self.goal);
        self.pending = Some(req);
        self.planners_seen = link.planners_alive();
        let t = self.world.time;
        self.exec = Exec::Waiting {
            since: t,
            next_retry: t + self.cfg.retry.0,
            backoff: self.cfg.retry.0,
            warned: false,
        };
    }

    /// Starts the episode: first perception, the initial plan request.
    pub fn start(&mut self, link: &mut dyn PlanLink) {
        let goal = self.goal.clone();
        self.event(
            link,
            EventBody::EpisodeStarted {
                scenario: Some(self.scenario_name.clone()),
                goal,
            },
        );
        let mut state = self.perceive();
        if self.world.held().is_some() && state.gripper.holding.is_none() {
            state = self.inspect_held();
        }
        link.publish(Outbound::State(&state));
        self.send_request(link, &state, Reason::Initial, Vec::new());
    }

    /// The gripper is closed on something the camera cannot see (the hand
    /// hides it): bring it into view below the hand, as an operator would
    /// have the robot do, until perception has it.
    fn inspect_held(&mut self) -> proact_protocol::EnvState {
        let mut state = self.estimator.state(&self.cfg.robot, self.now_ms());
        let scene = crate::collision::Scene::from_state(&state, &[]);
        let Ok(m) = self.planner.move_to(
            &self.world.q,
            INSPECT_AT.into(),
            "show the held object",
            &scene,
            None,
        ) else {
            return state;
        };
        let dt = 1.0 / self.cfg.tick_hz;
        for seg in &m.segments {
            if let Segment::Move(path) = seg {
                let mut t = 0.0;
                while t < path.duration() {
                    t += dt;
                    if let Err(e) = self.guard.command(&mut self.world, &path.at(t).0, dt) {
                        tracing::warn!("showing the held object: {e}");
                        return state;
                    }
                    for f in self.world.tick() {
                        self.undetected.push((self.world.time, f));
                    }
                    state = self.perceive();
                    if state.gripper.holding.is_some() {
                        return state;
                    }
                }
            }
        }
        for _ in 0..self.cfg.perception.update_every.max(1) * 2 {
            for f in self.world.tick() {
                self.undetected.push((self.world.time, f));
            }
            self.estimator.request_update();
            state = self.perceive();
            if state.gripper.holding.is_some() {
                break;
            }
        }
        state
    }

    /// Waiting for a plan (holding still).
    pub fn waiting(&self) -> bool {
        matches!(self.exec, Exec::Waiting { .. })
    }

    pub fn finished(&self) -> bool {
        matches!(self.exec, Exec::Finished)
    }

    /// After the episode: the world goes on, the state is published, and a
    /// new goal on the goal key starts planning again. For agents that run
    /// until stopped.
    pub fn idle(&mut self, link: &mut dyn PlanLink) {
        if !self.finished() {
            self.step(link);
            return;
        }
        let state = self.tick_world(link);
        if self.world.goal != self.goal {
            self.goal = self.world.goal.clone();
            let found = self.monitor.check(Moment::Tick, &state, &self.goal);
            self.cfg.max_time_s = self.world.time + 600.0;
            self.send_request(link, &state, Reason::Replan, found);
        }
    }

    /// One tick of the world: the scenario's disturbances fire, the camera
    /// frame (when due) goes through perception, the state is published at
    /// its rate, and a goal put on the goal key reaches the world (in the
    /// simulator the scenario's goal changes arrive the same way).
    fn tick_world(&mut self, link: &mut dyn PlanLink) -> proact_protocol::EnvState {
        for f in self.world.tick() {
            self.undetected.push((self.world.time, f));
        }
        self.tick += 1;
        let state = self.perceive_tick();
        if self.tick.is_multiple_of(u64::from(self.cfg.state_every)) {
            link.publish(Outbound::State(&state));
        }
        if let Some(g) = link.goal() {
            self.world.goal = g;
        }
        state
    }

    /// Runs the episode to its end; returns the outcome.
    pub fn run(&mut self, link: &mut dyn PlanLink) -> Outcome {
        self.start(link);
        while !self.finished() {
            self.step(link);
        }
        self.outcome.clone()
    }

    /// One tick of the hot loop.
    pub fn step(&mut self, link: &mut dyn PlanLink) {
        if self.finished() {
            return;
        }
        let dt = 1.0 / self.cfg.tick_hz;
        // The world moves on; what the scenario does fires now.
        let state = self.tick_world(link);
        if self.tick.is_multiple_of(u64::from(self.cfg.image_every))
            && link.wants_images()
            && let Some(img) = self.image()
        {
            link.publish(Outbound::Image {
                bytes: &img.data.0,
                mime: img.encoding.mime(),
            });
        }
        if self.world.goal != self.goal {
            self.goal = self.world.goal.clone();
        }
        if self.world.time > self.cfg.max_time_s {
            self.finish(link, false);
            return;
        }

        // Replies that come while not waiting (older requests, re-sent
        // duplicates) are never adopted; they are reported.
        if !self.waiting() {
            while let Some(reply) = link.poll() {
                let newest_seq = self.seq;
                self.event(
                    link,
                    EventBody::ReplyIgnored {
                        seq: reply.seq,
                        newest_seq,
                        status: reply.status,
                    },
                );
            }
        }

        // Φ at this tick.
        let disturbances = self.look(link, Moment::Tick, &state);

        match self.exec.clone() {
            Exec::Waiting {
                since,
                next_retry,
                backoff,
                warned,
            } => {
                if !disturbances.is_empty() {
                    // The world changed while we waited: ask again.
                    let mut all = self
                        .pending
                        .as_ref()
                        .map(|p| p.disturbances.clone())
                        .unwrap_or_default();
                    all.extend(disturbances);
                    self.send_request(link, &state, Reason::Replan, all);
                    return;
                }
                self.poll(link, &state);
                if let Exec::Waiting { .. } = self.exec {
                    let t = self.world.time;
                    let mut exec = Exec::Waiting {
                        since,
                        next_retry,
                        backoff,
                        warned,
                    };
                    // A planner came (back) up: its queryable did not see
                    // what was sent while it was away; ask now instead of
                    // at the next backoff step.
                    let alive = link.planners_alive();
                    let back = matches!((self.planners_seen, alive), (Some(0), Some(n)) if n > 0);
                    self.planners_seen = alive;
                    if back && let Some(req) = &self.pending {
                        link.request(req);
                        exec = Exec::Waiting {
                            since,
                            next_retry: t + self.cfg.retry.0,
                            backoff: self.cfg.retry.0,
                            warned,
                        };
                    } else if t >= next_retry
                        && let Some(req) = &self.pending
                    {
                        link.request(req);
                        let b = (backoff * 2.0).min(self.cfg.retry.1);
                        exec = Exec::Waiting {
                            since,
                            next_retry: t + b,
                            backoff: b,
                            warned,
                        };
                    }
                    let nobody = link.planners_alive() == Some(0)
                        && t - since >= NO_PLANNER_GRACE_S.min(self.cfg.planner_timeout_s);
                    if !warned && (t - since >= self.cfg.planner_timeout_s || nobody) {
                        let seq = self.seq;
                        self.event(
                            link,
                            EventBody::PlannerUnreachable {
                                seq,
                                waited_ms: ((t - since) * 1e3) as u64,
                            },
                        );
                        if let Exec::Waiting {
                            since,
                            next_retry,
                            backoff,
                            ..
                        } = exec
                        {
                            exec = Exec::Waiting {
                                since,
                                next_retry,
                                backoff,
                                warned: true,
                            };
                        }
                    }
                    self.exec = exec;
                }
            }
            Exec::Between { index } => {
                if !disturbances.is_empty() {
                    self.send_request(link, &state, Reason::Replan, disturbances);
                    return;
                }
                self.begin_action(link, index, &state);
            }
            Exec::Running {
                index,
                motion,
                segment,
                t,
                stopping,
            } => {
                if let Some((path, why)) = stopping {
                    let t = t + dt;
                    let (q, _) = path.at(t);
                    if let Err(e) = self.guard.command(&mut self.world, &q, dt) {
                        tracing::error!("controlled stop: {e}");
                    }
                    if t >= path.duration() {
                        let action = self.plan[index].clone();
                        self.outcome.aborted_actions += 1;
                        self.event(
                            link,
                            EventBody::ActionAborted {
                                step: self.done.len() as u32 + 1,
                                action,
                                reason:
                                    "the scene changed: replanning before acting on a stale plan"
                                        .into(),
                            },
                        );
                        let state = self.perceive_now();
                        self.send_request(link, &state, Reason::Replan, why);
                    } else {
                        self.exec = Exec::Running {
                            index,
                            motion,
                            segment,
                            t,
                            stopping: Some((path, why)),
                        };
                    }
                    return;
                }
                if !disturbances.is_empty() {
                    // Stop within the deceleration limit, then replan.
                    if let Some(Segment::Move(path)) = motion.segments.get(segment) {
                        let stop = path.stopping_from(t);
                        self.exec = Exec::Running {
                            index,
                            motion,
                            segment,
                            t: 0.0,
                            stopping: Some((Arc::new(stop), disturbances)),
                        };
                    } else {
                        // Between segments (a gripper command): at rest.
                        let action = self.plan[index].clone();
                        self.outcome.aborted_actions += 1;
                        self.event(
                            link,
                            EventBody::ActionAborted {
                                step: self.done.len() as u32 + 1,
                                action,
                                reason: "the scene changed".into(),
                            },
                        );
                        self.send_request(link, &state, Reason::Replan, disturbances);
                    }
                    return;
                }
                self.advance(link, index, motion, segment, t + dt);
            }
            Exec::Finished => {}
        }
    }

    fn perceive_now(&mut self) -> proact_protocol::EnvState {
        if self.ground_truth {
            let mut s = self.world.truth(&self.cfg.robot, self.tick);
            s.stamp_ms = self.now_ms();
            return s;
        }
        self.estimator.state(&self.cfg.robot, self.now_ms())
    }

    /// Φ at `moment`; records detection latencies; applies the filter.
    fn look(
        &mut self,
        link: &mut dyn PlanLink,
        moment: Moment,
        state: &proact_protocol::EnvState,
    ) -> Vec<Disturbance> {
        let found = self.monitor.check(moment, state, &self.goal);
        if found.is_empty() {
            return found;
        }
        let t = self.world.time;
        let n = found.len().min(self.undetected.len());
        for (fired_at, _) in self.undetected.drain(..n) {
            self.outcome.detection_latency_s.push(t - fired_at);
        }
        for d in &found {
            self.event(
                link,
                EventBody::Disturbance {
                    disturbance: d.kind,
                    object: d.object,
                    container: d.container.clone(),
                },
            );
        }
        let remaining: Vec<Action> = match &self.exec {
            Exec::Running { index, .. } | Exec::Between { index } => self.plan[*index..].to_vec(),
            _ => Vec::new(),
        };
        if !self.cfg.relevance_filter {
            return found;
        }
        let (keep, skip): (Vec<_>, Vec<_>) = found
            .into_iter()
            .partition(|d| monitor::relevant(d, &remaining, state, &self.goal));
        if !skip.is_empty() && keep.is_empty() {
            self.outcome.filtered += 1;
        }
        keep
    }

    fn poll(&mut self, link: &mut dyn PlanLink, state: &proact_protocol::EnvState) {
        while let Some(reply) = link.poll() {
            if reply.seq != self.seq {
                self.event(
                    link,
                    EventBody::ReplyIgnored {
                        seq: reply.seq,
                        newest_seq: self.seq,
                        status: reply.status,
                    },
                );
                continue;
            }
            match reply.status {
                ReplyStatus::Ok => {
                    self.event(
                        link,
                        EventBody::PlanAdopted {
                            seq: reply.seq,
                            actions: reply.plan.clone(),
                            backend: reply.backend.clone(),
                            latency_ms: reply.latency_ms,
                        },
                    );
                    let plan = Plan {
                        v: V1,
                        robot: self.cfg.robot.clone(),
                        seq: reply.seq,
                        actions: reply.plan.clone(),
                    };
                    link.publish(Outbound::Plan(&plan));
                    if self.outcome.first_plan_len == 0 {
                        self.outcome.first_plan_len = reply.plan.len() as u32;
                    }
                    self.pending = None;
                    self.plan = reply.plan;
                    self.exec = Exec::Between { index: 0 };
                    if self.plan.is_empty() {
                        self.plan_done(link, state);
                    }
                }
                ReplyStatus::Superseded => {}
                ReplyStatus::Error => {
                    let (code, message) = reply
                        .error
                        .map(|e| (e.code, e.message))
                        .unwrap_or((proact_protocol::ErrorCode::Internal, "no detail".into()));
                    self.event(
                        link,
                        EventBody::PlanFailed {
                            seq: reply.seq,
                            code,
                            message: message.clone(),
                        },
                    );
                    tracing::warn!("plan {} failed: {message}", reply.seq);
                    // Keep holding; ask again after the backoff.
                }
            }
            return;
        }
    }

    fn begin_action(
        &mut self,
        link: &mut dyn PlanLink,
        index: usize,
        state: &proact_protocol::EnvState,
    ) {
        if index >= self.plan.len() {
            self.plan_done(link, state);
            return;
        }
        let before = self.look(link, Moment::BeforeAction, state);
        if !before.is_empty() {
            self.send_request(link, state, Reason::Replan, before);
            return;
        }
        let action = self.plan[index].clone();
        self.count_waste(&action);
        let step = self.done.len() as u32 + 1;
        self.event(
            link,
            EventBody::ActionStarted {
                step,
                action: action.clone(),
            },
        );
        let q = self.world.q;
        let motion = match &action {
            Action::Pick { object } => self.planner.pick(&q, state, *object),
            Action::Place { object, target } => {
                let label = state
                    .object(*object)
                    .map(|o| o.label.clone())
                    .unwrap_or_default();
                match state.container(target.as_str()) {
                    Some(c) => self
                        .planner
                        .place(&q, state, &label, motion::hang_of(&label), c),
                    None => Err(motion::MotionError::UnknownContainer(target.to_string())),
                }
            }
        };
        match motion {
            Ok(m) => {
                self.world.set_action(step, 0.0);
                self.exec = Exec::Running {
                    index,
                    motion: Arc::new(m),
                    segment: 0,
                    t: 0.0,
                    stopping: None,
                };
            }
            Err(e) => self.action_failed(link, index, e.to_string(), state),
        }
    }

    fn action_failed(
        &mut self,
        link: &mut dyn PlanLink,
        index: usize,
        reason: String,
        state: &proact_protocol::EnvState,
    ) {
        let action = self.plan[index].clone();
        self.outcome.failed_actions += 1;
        let step = self.done.len() as u32 + 1;
        self.event(
            link,
            EventBody::ActionFailed {
                step,
                action: action.clone(),
                reason: reason.clone(),
            },
        );
        let times = match &self.repeated {
            Some((a, n)) if *a == action => n + 1,
            _ => 1,
        };
        self.repeated = Some((action.clone(), times));
        // Look again properly before trying anything else: the failure may
        // come from a stale or poor estimate.
        self.estimator.request_update();
        if times > MAX_REPEATED_FAILURES {
            tracing::error!("{action:?} failed {times} times in a row ({reason}); giving up");
            self.finish(link, false);
            return;
        }
        self.failure = Some(ActionFailure { action, reason });
        let found = self.look(link, Moment::ActionFailed, state);
        // A failed action always calls for a new plan, except in the
        // post-execution baseline, which by definition looks only at the end.
        if self.cfg.monitor != MonitorMode::PostExecution || !found.is_empty() {
            let mut all = std::mem::take(&mut self.carry);
            all.extend(found);
            self.send_request(link, state, Reason::Replan, all);
        } else {
            // Modes that do not replan on failure go on with the plan.
            self.failure = None;
            self.exec = Exec::Between { index: index + 1 };
        }
    }

    /// A perfect observer's view of `action` at its start, from the truth.
    fn count_waste(&mut self, action: &Action) {
        let Some(uid) = self.truth_of(action.object()) else {
            self.outcome.wasted_actions += 1;
            return;
        };
        let Some(o) = self.world.object(uid) else {
            self.outcome.wasted_actions += 1;
            return;
        };
        let target = self.world.goal.target_for_label(o.kind.label).cloned();
        let wasted = match action {
            Action::Pick { .. } => {
                let in_target = matches!(o.at, proact_sim::world::Where::In(i) if Some(&self.world.containers[i].id) == target.as_ref());
                in_target || target.is_none()
            }
            Action::Place { target: t, .. } => {
                self.world.held() != Some(uid) || target.as_ref() != Some(t)
            }
        };
        if wasted {
            self.outcome.wasted_actions += 1;
        }
    }

    /// The simulator object a perceived ID stands for: the nearest true
    /// object with the same label (the held one for a held ID).
    fn truth_of(&self, id: proact_protocol::ObjectId) -> Option<u32> {
        if self.ground_truth {
            return self.world.object(id).map(|o| o.uid);
        }
        let t = self.estimator.tracks().iter().find(|t| t.id == id)?;
        if t.is_held() {
            return self.world.held();
        }
        let p = t.pose.translation.vector;
        self.world
            .objects
            .iter()
            .filter(|o| o.kind.label == t.label())
            .map(|o| (o.uid, (o.pose.translation.vector - p).norm()))
            .filter(|&(_, d)| d < 0.05)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(u, _)| u)
    }

    fn advance(
        &mut self,
        link: &mut dyn PlanLink,
        index: usize,
        motion: Arc<Motion>,
        mut segment: usize,
        mut t: f64,
    ) {
        let step = self.done.len() as u32 + 1;
        loop {
            let Some(seg) = motion.segments.get(segment) else {
                self.finish_action(link, index);
                return;
            };
            match seg {
                Segment::Move(path) => {
                    let d = path.duration();
                    let (q, _) = path.at(t.min(d));
                    if let Err(e) = self
                        .guard
                        .command(&mut self.world, &q, 1.0 / self.cfg.tick_hz)
                    {
                        let state = self.perceive_now();
                        self.action_failed(link, index, format!("driver: {e}"), &state);
                        return;
                    }
                    if t < d {
                        break;
                    }
                    t -= d;
                    segment += 1;
                }
                Segment::Grip(g) => {
                    if t < motion::GRIP_TIME {
                        break;
                    }
                    t -= motion::GRIP_TIME;
                    match g {
                        Grip::Close => {
                            if !self.world.grip(Grip::Close).unwrap_or(false) {
                                let state = self.perceive_now();
                                self.action_failed(
                                    link,
                                    index,
                                    "grasp failed: nothing between the fingers".into(),
                                    &state,
                                );
                                return;
                            }
                        }
                        Grip::Open => {
                            let _ = self.world.grip(Grip::Open);
                        }
                    }
                    segment += 1;
                }
            }
        }
        let progress = (motion.segments[..segment.min(motion.segments.len())]
            .iter()
            .map(Segment::duration)
            .sum::<f64>()
            + t)
            / motion.duration().max(1e-9);
        self.world.set_action(step, progress);
        self.exec = Exec::Running {
            index,
            motion,
            segment,
            t,
            stopping: None,
        };
    }

    fn finish_action(&mut self, link: &mut dyn PlanLink, index: usize) {
        let action = self.plan[index].clone();
        let step = self.done.len() as u32 + 1;
        self.world.set_action(step, 1.0);
        self.event(
            link,
            EventBody::ActionFinished {
                step,
                action: action.clone(),
            },
        );
        self.done.push(action);
        self.outcome.steps += 1;
        self.repeated = None;
        self.exec = Exec::Between { index: index + 1 };
    }

    fn plan_done(&mut self, link: &mut dyn PlanLink, state: &proact_protocol::EnvState) {
        let found = self.look(link, Moment::PlanDone, state);
        let reached = self.perceived_goal_reached(state);
        if found.is_empty() && reached {
            let success = self.world.goal_reached();
            self.finish(link, success);
        } else {
            self.send_request(link, state, Reason::Replan, found);
        }
    }

    /// The goal check on the perceived state.
    fn perceived_goal_reached(&self, state: &proact_protocol::EnvState) -> bool {
        state
            .objects
            .iter()
            .all(|o| match self.goal.target_for_label(&o.label) {
                None => true,
                Some(t) => o.location == Location::Container(t.clone()),
            })
    }

    fn finish(&mut self, link: &mut dyn PlanLink, success: bool) {
        self.outcome.success = success;
        self.outcome.time_s = self.world.time;
        let o = &self.outcome;
        let body = EventBody::EpisodeFinished {
            success,
            steps: o.steps,
            replans: o.replans,
            wasted_actions: o.wasted_actions,
        };
        self.event(link, body);
        self.exec = Exec::Finished;
    }
}
