//! The edge agent: perception → monitor Φ → executor, one synchronous step
//! per tick of an injected clock; it never awaits and owns no hardware. It
//! talks to the world only through ports that the caller lends it for the
//! step ([`Io`]): the robot ([`RobotDriver`]), the camera
//! ([`CameraSource`]) and the planner ([`PlanLink`]). The work cell (its
//! containers and camera) is a value it is given; goals come in through
//! [`Agent::set_goal`] or the link's goal key. The same agent runs on the
//! simulator (`crate::sim::SimRig`), on a real arm, or in evaluation.
//!
//! Execution: plan action by action; each action's motion is planned from
//! the perceived state when it starts. When Φ reports a disturbance (at the
//! moments its mode looks), a moving arm stops within its deceleration
//! limit — before it can pick something that has gone or finish a plan
//! that no longer fits — and a new plan is requested with the paper's P′:
//! reason, disturbances, current state, augmented image, actions done. The
//! robot holds still (the gripper keeps its object) until the reply to the
//! newest request arrives; older replies are ignored.
//!
//! Layout: this file (settings, ports, perception, the public API),
//! [`executor`] (the action lifecycle and its states), `request.rs` (plan
//! requests, replies, re-sends and `planner_unreachable`), [`outcome`]
//! (what an episode came to).

pub mod executor;
pub mod outcome;
mod request;
mod startup;

use proact_model::Workcell;
use proact_model::arm::{self, Joints};
use proact_model::camera::Camera;
use proact_protocol::{
    Action, ActionFailure, Disturbance, EnvState, Event, EventBody, Goal, Plan, PlanReply,
    PlanRequest, Reason, RobotId, Strategy, V1,
};

pub use executor::Exec;
pub use outcome::Outcome;

use crate::camera::{CameraSource, Capture};
use crate::driver::{LimitGuard, RobotDriver};
use crate::monitor::{self, Moment, Monitor, MonitorMode};
use crate::motion::{self, MotionParams};
use crate::perception::augment::Encoding;
use crate::perception::estimator::{Estimator, EstimatorParams, Proprioception, Track};
use crate::perception::segment::Segmenter;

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

/// A borrowed link is a link (so that runners generic over the link take
/// `&mut dyn PlanLink` too).
impl<T: PlanLink + ?Sized> PlanLink for &mut T {
    fn request(&mut self, req: &PlanRequest) {
        (**self).request(req);
    }
    fn poll(&mut self) -> Option<PlanReply> {
        (**self).poll()
    }
    fn publish(&mut self, out: Outbound<'_>) {
        (**self).publish(out);
    }
    fn goal(&mut self) -> Option<Goal> {
        (**self).goal()
    }
    fn planners_alive(&self) -> Option<usize> {
        (**self).planners_alive()
    }
    fn wants_images(&self) -> bool {
        (**self).wants_images()
    }
}

/// What the agent publishes.
#[derive(Debug, Clone, Copy)]
pub enum Outbound<'a> {
    State(&'a EnvState),
    Image { bytes: &'a [u8], mime: &'static str },
    Event(&'a Event),
    Plan(&'a Plan),
}

/// The ports lent to the agent for one step.
pub struct Io<'a> {
    pub driver: &'a mut dyn RobotDriver,
    pub camera: &'a mut dyn CameraSource,
    pub link: &'a mut dyn PlanLink,
}

impl std::fmt::Debug for Io<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Io { driver, camera, link }")
    }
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
    /// The camera as configured; a workcell file's `[camera]` overrides it.
    pub camera: Camera,
    /// Ticks per second of the hot loop (Φ and the executor).
    pub tick_hz: f64,
    pub image: Encoding,
    /// Seconds between re-sent requests while no reply comes, first and most.
    pub retry: (f64, f64),
    /// Seconds without a reply before `planner_unreachable`.
    pub planner_timeout_s: f64,
    /// Publish the state every this many ticks (and the image at `image_every`).
    pub state_every: u32,
    pub image_every: u32,
    /// Give up an episode after this many seconds.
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
            motion: cfg.motion.params(),
            camera: cfg.sim.camera.camera(),
            tick_hz,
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

/// Failures of one action in a row after which the episode stops (the
/// planner keeps proposing what the robot cannot do).
const MAX_REPEATED_FAILURES: u32 = 3;

/// Refusals of the same request after which the episode stops: asking
/// the same question again gets the same answer from a deterministic
/// planner, and a sampling one has had `planner.max_attempts` tries each.
pub(crate) const MAX_REFUSALS: u32 = 3;

/// The longest a failed action waits for the fresh look it asked for
/// before the replan request goes out anyway (a camera that stopped),
/// seconds.
const REOBSERVE_S: f64 = 1.0;

/// The failure of a grasp that closed on nothing.
pub(crate) const EMPTY_GRASP: &str = "grasp failed: nothing between the fingers";

/// One robot's edge agent.
#[derive(Debug)]
pub struct Agent {
    cfg: AgentConfig,
    workcell: Workcell,
    estimator: Estimator<Box<dyn Segmenter>>,
    monitor: Monitor,
    planner: motion::Planner,
    /// The goal in force (`None` until one is given).
    goal: Option<Goal>,
    /// A goal arrived after the episode finished: plan for it.
    new_goal: bool,
    plan: Vec<Action>,
    done: Vec<Action>,
    exec: Exec,
    seq: u64,
    pending: Option<PlanRequest>,
    tick: u64,
    outcome: Outcome,
    /// Disturbances waiting for the next request.
    carry: Vec<Disturbance>,
    failure: Option<ActionFailure>,
    /// The running motion is a retreat after this failure: report it when
    /// the motion ends.
    failing: Option<String>,
    /// The plan ran out and a full update was asked for: the goal is judged
    /// once it has run (what changed during the last action's final frames
    /// is seen first).
    end_looked: bool,
    /// The arm went out of the camera's way for this plan's end look
    /// ([`Exec::Parking`]), or did not need to.
    parked: bool,
    /// The same action failing again and again: (action, times).
    repeated: Option<(Action, u32)>,
    /// How often each action has failed since an action last finished:
    /// two actions failing by turns (a pick blocked by an object whose own
    /// pick is blocked, generated G7-0547) are never in a row, and without
    /// progress they would take turns until the episode's time ran out.
    stalled: Vec<(Action, u32)>,
    /// The last refusal of a motion was for a collision with a perceived
    /// object (one whose pose may be off by the estimate's error).
    refused_by_object: bool,
    /// Replies refusing the newest request outright (no valid plan, a goal
    /// the backend cannot plan, a request it cannot read).
    refusals: u32,
    /// Every trajectory passes the Franka's limits first.
    guard: LimitGuard,
    /// The state from the latest capture.
    latest: Option<EnvState>,
    /// The latest frame's colour image (for the augmented image).
    rgb: Vec<u8>,
    /// The last capture was a state perceived elsewhere.
    external: bool,
    /// No more plan requests: the adopted plan is executed as it is and the
    /// episode ends when it is done or fails (plan-level evaluation).
    frozen: bool,
    /// Planner instances up at the last tick (where the link can tell):
    /// when one comes back while a request waits, it is re-sent at once.
    planners_seen: Option<usize>,
    /// An `overloaded` reply's retry-after: no re-send before this time.
    retry_not_before: Option<f64>,
    /// The clock: now, and when the episode started.
    now: f64,
    started: f64,
    /// When (agent clock) the running action started.
    action_since: Option<f64>,
    /// The last measured joint positions.
    joints: Joints,
    /// A driver fault already logged (not every tick).
    driver_fault: Option<String>,
    /// What a request blocked on the goal (`goal_blocked`) would have
    /// carried: the next request carries it.
    blocked: Option<(Reason, Vec<Disturbance>)>,
    /// Since when a pick is held off because its object's place looks empty
    /// (the executor's `doubtful_pick`).
    doubt_since: Option<f64>,
    /// Since when a stopped action waits for perception to see the grasp
    /// the gripper reports (the executor's `stop_tick`).
    hand_wait: Option<f64>,
    /// Since when (agent clock) the robot cannot be commanded (no fresh
    /// joint state): the agent holds and begins nothing.
    holding: Option<f64>,
    /// This step's events (for the host: scoring, progress lines).
    events: Vec<Event>,
}

impl Agent {
    /// An agent for `workcell` with `segmenter` behind its estimator.
    pub fn new(cfg: AgentConfig, workcell: &Workcell, segmenter: Box<dyn Segmenter>) -> Self {
        let camera = workcell.camera.camera(cfg.camera);
        let mut motion = cfg.motion;
        motion.camera_eye = Some(camera.base_from_camera.translation.vector.into());
        let estimator = Estimator::new(
            cfg.perception,
            segmenter,
            camera,
            workcell.container_states(),
        );
        Self {
            estimator,
            monitor: Monitor::new(cfg.monitor),
            planner: motion::Planner::new(motion),
            workcell: workcell.clone(),
            goal: None,
            new_goal: false,
            plan: Vec::new(),
            done: Vec::new(),
            exec: Exec::Idle,
            seq: 0,
            pending: None,
            planners_seen: None,
            retry_not_before: None,
            tick: 0,
            outcome: Outcome::default(),
            carry: Vec::new(),
            failure: None,
            failing: None,
            end_looked: false,
            parked: false,
            repeated: None,
            stalled: Vec::new(),
            refused_by_object: false,
            refusals: 0,
            guard: LimitGuard::default(),
            latest: None,
            rgb: Vec::new(),
            external: false,
            frozen: false,
            now: 0.0,
            started: 0.0,
            action_since: None,
            joints: arm::ready(),
            driver_fault: None,
            blocked: None,
            doubt_since: None,
            hand_wait: None,
            holding: None,
            events: Vec::new(),
            cfg,
        }
    }

    /// Gives the segmenter back (to build the next episode's agent with).
    pub fn into_segmenter(self) -> Box<dyn Segmenter> {
        self.estimator.into_segmenter()
    }

    /// Sets the goal in force, as an operator's goal arrives. Φ reports the
    /// change at its next look; after an episode it starts planning again.
    pub fn set_goal(&mut self, goal: Goal) {
        if self.goal.as_ref() != Some(&goal) {
            self.goal = Some(goal);
            if self.finished() {
                self.new_goal = true;
            }
        }
    }

    /// The goal in force.
    pub fn goal(&self) -> Option<&Goal> {
        self.goal.as_ref()
    }

    pub fn config(&self) -> &AgentConfig {
        &self.cfg
    }

    pub fn workcell(&self) -> &Workcell {
        &self.workcell
    }

    /// The camera the estimator works with.
    pub fn camera(&self) -> &Camera {
        self.estimator.camera()
    }

    /// The estimator's tracks (empty for states perceived elsewhere).
    pub fn tracks(&self) -> &[Track] {
        self.estimator.tracks()
    }

    /// The agent's clock at the last step, seconds.
    pub fn now(&self) -> f64 {
        self.now
    }

    /// The last measured joint positions.
    pub fn joints(&self) -> &Joints {
        &self.joints
    }

    /// Executes the adopted plan as it is from now on: no replanning; the
    /// episode ends when the plan has run or an action fails or a replan
    /// would be needed (the perceived goal check decides its success).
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

    /// The state from the latest capture.
    pub fn latest_state(&self) -> Option<&EnvState> {
        self.latest.as_ref()
    }

    /// The latest camera frame, RGB8 row-major (empty before the first).
    pub fn camera_rgb(&self) -> &[u8] {
        &self.rgb
    }

    /// What the episode has come to so far, as the agent sees it (success
    /// is the perceived goal check).
    pub fn outcome(&self) -> &Outcome {
        &self.outcome
    }

    /// The events of the last call to `start`, `step` or `idle`.
    pub fn step_events(&self) -> &[Event] {
        &self.events
    }

    /// The executed action and how far its motion has come (0–1), while
    /// one runs: (step counting from 1, progress).
    pub fn action_progress(&self) -> Option<(u32, f64)> {
        self.exec
            .progress()
            .map(|p| (self.done.len() as u32 + 1, p))
    }

    /// Waiting for a plan (holding still).
    pub fn waiting(&self) -> bool {
        matches!(self.exec, Exec::Waiting { .. })
    }

    /// The episode is over (or none has started).
    pub fn finished(&self) -> bool {
        matches!(self.exec, Exec::Finished | Exec::Idle)
    }

    /// An episode ran and is over (not: none has started yet, as for an
    /// agent still waiting for its first goal on the goal key).
    pub fn episode_over(&self) -> bool {
        matches!(self.exec, Exec::Finished)
    }

    fn now_ms(&self) -> u64 {
        (self.now.max(0.0) * 1e3).round() as u64
    }

    fn event(&mut self, link: &mut dyn PlanLink, body: EventBody) {
        // Each action's time, start to its end however it ended.
        match &body {
            EventBody::ActionStarted { .. } => self.action_since = Some(self.now),
            EventBody::ActionFinished { .. }
            | EventBody::ActionAborted { .. }
            | EventBody::ActionFailed { .. } => {
                if let Some(since) = self.action_since.take() {
                    let took = (self.now - since).max(0.0);
                    self.outcome.action_s += took;
                    self.outcome.longest_action_s = self.outcome.longest_action_s.max(took);
                }
            }
            _ => {}
        }
        let e = Event {
            v: V1,
            robot: self.cfg.robot.clone(),
            stamp_ms: self.now_ms(),
            body,
        };
        link.publish(Outbound::Event(&e));
        self.events.push(e);
    }

    /// Reads the joint state and the newest capture; returns this tick's
    /// state (the latest capture's when no new one came).
    fn sense(&mut self, io: &mut Io<'_>) -> EnvState {
        match io.driver.joint_state() {
            Ok(js) => {
                self.joints = js.q;
                self.driver_fault = None;
                if let Some(since) = self.holding.take() {
                    let held_ms = ((self.now - since).max(0.0) * 1e3).round() as u64;
                    tracing::info!("the robot is back after {held_ms} ms; going on");
                    self.estimator.request_update();
                    self.event(io.link, EventBody::RobotResumed { held_ms });
                }
            }
            Err(e) => {
                let msg = e.to_string();
                // Logged once per kind of fault (a stale state's age
                // changes every tick).
                let kind = |m: &str| {
                    m.split(|c: char| c.is_ascii_digit())
                        .next()
                        .map(str::to_owned)
                };
                if self.driver_fault.as_deref().map(kind) != Some(kind(&msg)) {
                    tracing::error!("joint state: {msg}");
                }
                self.driver_fault = Some(msg.clone());
                if self.holding.is_none() && !self.finished() {
                    self.holding = Some(self.now);
                    self.event(io.link, EventBody::RobotHolding { reason: msg });
                }
            }
        }
        let robot = Proprioception {
            tcp: arm::tcp(&self.joints),
            grasped: io.driver.grasped(),
        };
        let stamp = self.now_ms();
        match io.camera.next() {
            Some(Capture::State(mut s)) => {
                s.robot = self.cfg.robot.clone();
                s.stamp_ms = stamp;
                self.external = true;
                self.latest = Some(s);
            }
            Some(Capture::Frame(f)) => {
                self.external = false;
                // The arm as it was when the frame was taken.
                let robot = match io.driver.state_at(f.stamp_s) {
                    Some((q, grasped)) => Proprioception {
                        tcp: arm::tcp(&q),
                        grasped,
                    },
                    None => robot,
                };
                if let Err(e) = self.estimator.step(&f.view, &robot, f.stamp_s) {
                    tracing::error!("perception: {e}");
                }
                // Kept for the augmented image only when someone reads
                // images (a frame is ~1 MB: not copied for nothing).
                self.rgb.clear();
                if io.link.wants_images() {
                    self.rgb.extend_from_slice(f.view.rgb);
                }
                self.latest = Some(self.estimator.state(&self.cfg.robot, stamp));
            }
            None => {}
        }
        match &self.latest {
            Some(s) => s.clone(),
            None => self.estimator.state(&self.cfg.robot, stamp),
        }
    }

    /// The state now, without a new capture (after a failure or a stop).
    fn state_now(&mut self) -> EnvState {
        match (&self.latest, self.external) {
            (Some(s), true) => s.clone(),
            _ => self.estimator.state(&self.cfg.robot, self.now_ms()),
        }
    }

    /// Starts an episode at `now`: first perception, then the initial plan
    /// request (after showing a held object the hand hides to the camera).
    /// Without a goal the agent waits for one (`idle`).
    pub fn start(&mut self, now: f64, io: &mut Io<'_>) {
        self.events.clear();
        self.now = now;
        self.started = now;
        let Some(goal) = self.goal.clone() else {
            tracing::info!("robot {}: waiting for a goal", self.cfg.robot);
            self.exec = Exec::Idle;
            return;
        };
        self.event(
            io.link,
            EventBody::EpisodeStarted {
                scenario: Some(self.workcell.name.clone()),
                goal,
            },
        );
        let state = self.sense(io);
        if !self.external && self.estimator.settling() {
            self.exec = Exec::Settling { since: now };
            return;
        }
        self.begin(io, &state);
    }

    /// After the episode: perception goes on, the state is published, and a
    /// new goal (from [`Agent::set_goal`] or the goal key) starts planning
    /// again. For agents that run until stopped.
    pub fn idle(&mut self, now: f64, io: &mut Io<'_>) {
        if !self.finished() {
            self.step(now, io);
            return;
        }
        self.events.clear();
        self.now = now;
        let state = self.tick_common(io);
        if self.new_goal
            && let Some(goal) = self.goal.clone()
        {
            self.new_goal = false;
            self.started = now;
            let reason = if self.seq == 0 {
                self.event(
                    io.link,
                    EventBody::EpisodeStarted {
                        scenario: Some(self.workcell.name.clone()),
                        goal: goal.clone(),
                    },
                );
                Reason::Initial
            } else {
                Reason::Replan
            };
            let found = self.monitor.check(Moment::Tick, &state, &goal);
            self.send_request(io.link, &state, reason, found);
        }
    }

    /// What every tick does: sense, publish the state at its rate, take a
    /// goal put on the goal key.
    fn tick_common(&mut self, io: &mut Io<'_>) -> EnvState {
        self.tick += 1;
        let state = self.sense(io);
        if self
            .tick
            .is_multiple_of(u64::from(self.cfg.state_every.max(1)))
        {
            io.link.publish(Outbound::State(&state));
        }
        if let Some(g) = io.link.goal() {
            self.set_goal(g);
        }
        state
    }

    /// One tick of the hot loop at `now`.
    pub fn step(&mut self, now: f64, io: &mut Io<'_>) {
        self.events.clear();
        if self.finished() {
            return;
        }
        self.now = now;
        let state = self.tick_common(io);
        if self
            .tick
            .is_multiple_of(u64::from(self.cfg.image_every.max(1)))
            && io.link.wants_images()
            && let Some(img) = self.image()
        {
            io.link.publish(Outbound::Image {
                bytes: &img.data.0,
                mime: img.encoding.mime(),
            });
        }
        if now - self.started > self.cfg.max_time_s {
            tracing::warn!(
                "robot {}: episode over its {:.0} s limit",
                self.cfg.robot,
                self.cfg.max_time_s
            );
            self.finish(io.link, false);
            return;
        }
        // Replies that come while not waiting (older requests, re-sent
        // duplicates) are never adopted; they are reported.
        if !self.waiting() {
            while let Some(reply) = io.link.poll() {
                let newest_seq = self.seq;
                self.event(
                    io.link,
                    EventBody::ReplyIgnored {
                        seq: reply.seq,
                        newest_seq,
                        status: reply.status,
                    },
                );
            }
        }
        if let Exec::Settling { since } = self.exec {
            self.settle_step(io, &state, since);
            return;
        }
        if matches!(self.exec, Exec::Inspecting { .. }) {
            self.inspect_step(io, &state);
            return;
        }
        // Φ at this tick.
        let disturbances = self.look(io.link, Moment::Tick, &state);
        self.execute(io, &state, disturbances);
    }

    /// Φ at `moment`; applies the relevance filter.
    fn look(
        &mut self,
        link: &mut dyn PlanLink,
        moment: Moment,
        state: &EnvState,
    ) -> Vec<Disturbance> {
        let Some(goal) = self.goal.clone() else {
            return Vec::new();
        };
        let found = self.monitor.check(moment, state, &goal);
        if found.is_empty() {
            return found;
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
        if !self.cfg.relevance_filter {
            return found;
        }
        let remaining: Vec<Action> = match self.exec.index() {
            Some(i) => self.plan[i.min(self.plan.len())..].to_vec(),
            None => Vec::new(),
        };
        let (keep, skip): (Vec<_>, Vec<_>) = found
            .into_iter()
            .partition(|d| monitor::relevant(d, &remaining, state, &goal));
        if !skip.is_empty() && keep.is_empty() {
            self.outcome.filtered += 1;
        }
        keep
    }

    /// The goal check on the perceived state ([`Goal::verdict`], the rule
    /// the simulator and the evaluation use).
    fn perceived_verdict(&self, state: &EnvState) -> proact_protocol::Verdict {
        let Some(goal) = &self.goal else {
            return proact_protocol::Verdict::CannotJudge;
        };
        goal.verdict(
            state
                .objects
                .iter()
                .map(|o| (o.label.as_str(), o.category(), o.location.container())),
        )
    }

    fn perceived_goal_reached(&self, state: &EnvState) -> bool {
        self.perceived_verdict(state) == proact_protocol::Verdict::Reached
    }

    fn finish(&mut self, link: &mut dyn PlanLink, success: bool) {
        self.outcome.success = success;
        self.outcome.time_s = self.now - self.started;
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

    fn action_failed(&mut self, io: &mut Io<'_>, index: usize, reason: String, state: &EnvState) {
        let action = self.plan[index].clone();
        self.outcome.failed_actions += 1;
        let step = self.done.len() as u32 + 1;
        self.event(
            io.link,
            EventBody::ActionFailed {
                step,
                action: action.clone(),
                reason: reason.clone(),
            },
        );
        // An action the robot could not take because it went away is not
        // an attempt that failed: it is tried again once the robot is back.
        let times = match &self.repeated {
            _ if self.holding.is_some() => self.repeated.as_ref().map_or(0, |(_, n)| *n),
            Some((a, n)) if *a == action => n + 1,
            _ => 1,
        };
        let mut stalled = 0;
        if self.holding.is_none() {
            self.repeated = Some((action.clone(), times));
            match self.stalled.iter_mut().find(|(a, _)| *a == action) {
                Some((_, n)) => {
                    *n += 1;
                    stalled = *n;
                }
                None => {
                    self.stalled.push((action.clone(), 1));
                    stalled = 1;
                }
            }
        }
        // Look again properly before trying anything else: the failure may
        // come from a stale or poor estimate.
        self.estimator.request_update();
        if times > MAX_REPEATED_FAILURES {
            tracing::error!("{action:?} failed {times} times in a row ({reason}); giving up");
            self.finish(io.link, false);
            return;
        }
        if stalled > MAX_REPEATED_FAILURES {
            tracing::error!(
                "{action:?} failed {stalled} times with no action finished between ({reason}); \
                 giving up"
            );
            self.finish(io.link, false);
            return;
        }
        self.failure = Some(ActionFailure { action, reason });
        if self.reobserved() {
            self.after_failure(io.link, index, state, Vec::new());
        } else {
            let settle = self
                .failure
                .as_ref()
                .is_some_and(|f| f.reason == EMPTY_GRASP);
            let wait = if settle {
                // Long enough for the removal test to see the spot empty.
                self.estimator.params.removal_timeout_s + REOBSERVE_S
            } else {
                REOBSERVE_S
            };
            self.exec = Exec::Reobserving {
                index,
                until: self.now + wait,
                settle,
            };
        }
    }

    /// Whether the state is fresh since the last failure: the full update
    /// asked for has run, or states come from outside perception.
    pub(super) fn reobserved(&self) -> bool {
        self.external || !self.estimator.update_pending()
    }

    /// What follows a failed `plan[index]` once it has been looked at again
    /// (`found`: disturbances seen meanwhile).
    pub(super) fn after_failure(
        &mut self,
        link: &mut dyn PlanLink,
        index: usize,
        state: &EnvState,
        found: Vec<Disturbance>,
    ) {
        let mut found = found;
        found.extend(self.look(link, Moment::ActionFailed, state));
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

    fn plan_done(&mut self, link: &mut dyn PlanLink, state: &EnvState) {
        // A fresh full update first: an object added during the last
        // action's final frames has not been through the change-mask test
        // yet. Until it has run, the executor stays between actions (and
        // replans on whatever the update finds).
        if !self.external {
            if !self.end_looked {
                self.end_looked = true;
                self.estimator.request_update();
                return;
            }
            if self.estimator.update_pending() {
                return;
            }
        }
        self.end_looked = false;
        let found = self.look(link, Moment::PlanDone, state);
        let verdict = self.perceived_verdict(state);
        if found.is_empty() && verdict == proact_protocol::Verdict::CannotJudge {
            // A goal given only as text: the plan ran, nothing changed, but
            // nothing can tell whether the instruction is met. Say so, and
            // do not call it a success.
            tracing::info!(
                "robot {}: plan completed; the goal assigns no containers, so whether it \
                 is met cannot be checked",
                self.cfg.robot
            );
            self.outcome.plan_completed = true;
            let body = EventBody::PlanCompleted {
                steps: self.outcome.steps,
                replans: self.outcome.replans,
            };
            self.event(link, body);
            self.finish(link, false);
        } else if found.is_empty() && verdict == proact_protocol::Verdict::Reached {
            self.finish(link, true);
        } else {
            self.send_request(link, state, Reason::Replan, found);
        }
    }
}
