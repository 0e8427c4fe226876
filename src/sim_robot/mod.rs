//! `proact sim-robot --scenario FILE [--robot ID] [--timeout S]`: the
//! simulator as a separate process that looks like franka_ros2 +
//! realsense2_camera on the ROS 2 graph (contract §8). In real time it
//! publishes `/joint_states` (arm and fingers) at `--rate` (≥ 100 Hz),
//! the colour image (`rgb8`), the aligned depth (`16UC1`, mm) and
//! CameraInfo at `sim.camera.fps`, and `/tf_static` for the camera once
//! (transient local: late joiners query it, as from rmw_zenoh); it serves FollowJointTrajectory
//! (a new goal preempts the running one, cancel holds the arm where it
//! is) and franka_gripper Grasp and Move, executing them in the simulated
//! world. It puts the scenario's goal and goal changes on the robot's goal
//! key, fires the scenario's disturbances (time-based on its clock,
//! action-based from the edge's `action_started` events and their
//! `motion_ms`), and exits 0 when the edge reports `episode_finished` and
//! the goal holds in the simulator's truth, 1 otherwise or on `--timeout`,
//! 2 on bad input.
//!
//! Unless `--no-truth`, it also publishes the renderer's instance buffer
//! (`32SC1`) and the object labels (`{topic}/labels`) for an edge that runs
//! the sim segmenter (`ros2.sim_truth_topic`): perception from pixels is
//! the segmenter's business (`perception.segmenter = "onnx"`), not the
//! simulator's.

mod arm;
mod camera;
mod goals;

use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, mpsc};
use std::time::{Duration, Instant};

use proact_edge::config::Ros2Raw;
use proact_model::arm::{self as kinematics, DOF, Joints};
use proact_model::camera::Camera;
use proact_protocol::{Event, EventBody, Goal, KeySpace, RobotId};
use proact_ros2::keys::Qos;
use proact_ros2::msg::{
    FollowJointTrajectory, FollowJointTrajectoryResult, Grasp, GripperResult, Header, JointState,
    Move, SendGoalResponse, TfMessage, Time, TransformStamped, Uuid, fjt, status,
};
use proact_ros2::node::{ActionServer, Node, Publisher, ServerRequest};
use proact_sim::scenario::Scenario;
use proact_sim::world::{Fired, World};
use zenoh::Wait as _;

use self::arm::Follower;
use self::camera::spawn_camera;
use self::goals::{Cancelled, Goals};
use crate::config::ProactConfig;
use crate::{BAD_INPUT, fail};

/// The camera's optical frame on `/tf_static` and in the image headers.
pub const OPTICAL_FRAME: &str = "camera_color_optical_frame";
/// The default instance-buffer topic (`ros2.sim_truth_topic` on the edge).
pub const TRUTH_TOPIC: &str = "/proact_sim/instance";

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The scenario: a file, or a shipped name (S1–S7).
    #[arg(long, value_name = "FILE")]
    pub scenario: String,
    /// Robot ID whose goal and events keys to use (default edge.robot).
    #[arg(long, value_name = "ID")]
    pub robot: Option<String>,
    /// Give up after this many seconds (exit 1).
    #[arg(long, value_name = "S", default_value_t = 600.0)]
    pub timeout: f64,
    /// Joint states (and simulator ticks) per second, 100–1000.
    #[arg(long, value_name = "HZ", default_value_t = 200.0)]
    pub rate: f64,
    /// Do not publish the instance buffer and labels.
    #[arg(long)]
    pub no_truth: bool,
    /// The instance-buffer topic; labels go on `{topic}/labels`.
    #[arg(long, value_name = "TOPIC", default_value = TRUTH_TOPIC)]
    pub truth_topic: String,
}

pub fn command(config: &ProactConfig, args: &Args) -> ExitCode {
    let scenario = match crate::demo::load_scenario(&args.scenario) {
        Ok(s) => s,
        Err(e) => return fail(BAD_INPUT, &format!("--scenario {e:#}")),
    };
    if !(args.timeout.is_finite() && args.timeout > 0.0) {
        return fail(
            BAD_INPUT,
            &format!("--timeout {}: expected seconds > 0", args.timeout),
        );
    }
    if !(100.0..=1000.0).contains(&args.rate) {
        return fail(
            BAD_INPUT,
            &format!(
                "--rate {}: expected 100 to 1000 joint states a second",
                args.rate
            ),
        );
    }
    if !args.no_truth && proact_ros2::keys::strip(&args.truth_topic).is_empty() {
        return fail(
            BAD_INPUT,
            &format!("--truth-topic {:?}: expected a ROS name", args.truth_topic),
        );
    }
    let robot = match &args.robot {
        Some(r) => match RobotId::new(r.clone()) {
            Ok(r) => r,
            Err(e) => return fail(BAD_INPUT, &format!("--robot {r:?}: {e}")),
        },
        None => config.edge.robot.clone(),
    };
    let rt = match crate::runtime() {
        Ok(rt) => rt,
        Err(e) => return fail(1, &e),
    };
    // Timestamping on, as in rmw_zenoh's session config.
    let opened = rt.block_on(async {
        let mut c = config.edge.zenoh.to_zenoh_config()?;
        c.insert_json5("timestamping/enabled", "true")
            .map_err(|e| zenoh::Error::from(e.to_string()))?;
        zenoh::open(c).await
    });
    let session = match opened {
        Ok(s) => s,
        Err(e) => return fail(1, &format!("cannot open the Zenoh session: {e}")),
    };
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    rt.spawn(async move {
        let Ok(mut term) =
            tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        else {
            return;
        };
        tokio::select! {
            _ = tokio::signal::ctrl_c() => {}
            _ = term.recv() => {}
        }
        flag.store(true, Ordering::SeqCst);
    });
    let code = match SimRobot::new(config, args, &scenario, robot, &session) {
        Ok(mut r) => r.run(args.timeout, &stop),
        Err(e) => fail(1, &e),
    };
    rt.block_on(async {
        let _ = session.close().await;
    });
    code
}

/// A gripper command being executed.
#[derive(Debug, Clone, Copy)]
struct HandMotion {
    id: Uuid,
    /// Grasp (with its width window) or Move.
    grasp: Option<(f64, f64)>,
    from: f64,
    to: f64,
    duration: f64,
    t: f64,
}

/// The world, its servers and its publishers.
struct SimRobot {
    world: World,
    scenario: String,
    session: zenoh::Session,
    keys: KeySpace,
    robot: RobotId,
    ros: Ros2Raw,
    names: Vec<String>,
    fingers: [String; 2],
    /// Holds the node's liveliness token.
    _node: Arc<Node>,
    joints: Publisher<JointState>,
    tf: Publisher<TfMessage>,
    arm_server: ActionServer<FollowJointTrajectory>,
    grasp_server: ActionServer<Grasp>,
    move_server: ActionServer<Move>,
    arm: Goals<FollowJointTrajectoryResult>,
    following: Option<(Uuid, Follower, f64)>,
    dq: Joints,
    grasps: Goals<GripperResult>,
    moves: Goals<GripperResult>,
    hand: Option<HandMotion>,
    camera: Camera,
    /// World snapshots to the camera thread (taken on drop: the thread
    /// then ends, and is joined before the session closes).
    frames: Option<mpsc::SyncSender<(World, Time)>>,
    camera_thread: Option<std::thread::JoinHandle<()>>,
    frame_period: f64,
    next_frame: f64,
    frames_skipped: u64,
    events: mpsc::Receiver<Event>,
    operator_goals: mpsc::Receiver<Goal>,
    _subs: Vec<zenoh::pubsub::Subscriber<()>>,
    /// Goals this process put (they come back on its own subscriber).
    own_goals: Vec<Goal>,
    /// The edge has shown that it has the goal in force.
    goal_acked: bool,
    /// The action in progress: step, when it started, its motion length.
    action: Option<(u32, f64, f64)>,
    started: u32,
    finished: u32,
    fired: usize,
    /// Trajectory goals: run to their end, preempted by a newer goal,
    /// cancelled mid-motion, rejected or aborted by the robot's checks.
    trajectories: [u32; 4],
    edge_seen: bool,
    /// Set when the edge reported `episode_finished`: when, and whether
    /// the goal holds in the truth.
    ended: Option<(f64, bool)>,
}

impl SimRobot {
    fn new(
        config: &ProactConfig,
        args: &Args,
        scenario: &Scenario,
        robot: RobotId,
        session: &zenoh::Session,
    ) -> Result<Self, String> {
        let ros = config.edge.ros2.clone();
        let sim = &config.edge.sim;
        let node =
            Node::new(session, ros.node("franka_sim")).map_err(|e| format!("ROS 2 node: {e}"))?;
        let e = |what: &str, e: proact_ros2::node::Ros2Error| format!("{what}: {e}");
        let joints = node
            .publisher::<JointState>(&ros.joint_states_topic, Qos::DEFAULT)
            .map_err(|x| e(&ros.joint_states_topic, x))?;
        let tf = node
            .publisher::<TfMessage>("/tf_static", Qos::LATCHED)
            .map_err(|x| e("/tf_static", x))?;
        let arm_server = node
            .action_server::<FollowJointTrajectory>(&ros.trajectory_action)
            .map_err(|x| e(&ros.trajectory_action, x))?;
        let grasp_server = node
            .action_server::<Grasp>(&ros.grasp_action)
            .map_err(|x| e(&ros.grasp_action, x))?;
        let move_server = node
            .action_server::<Move>(&ros.move_action)
            .map_err(|x| e(&ros.move_action, x))?;
        let camera = scenario.workcell().camera.camera(sim.camera.camera());
        let truth = (!args.no_truth).then(|| args.truth_topic.clone());
        let (frames, rx) = mpsc::sync_channel(1);
        let camera_thread =
            spawn_camera(&node, &ros, camera, truth, sim.depth_noise_m, sim.seed, rx)?;
        let keys = config.edge.keys.clone();
        let (tx, events) = mpsc::channel();
        let events_key = keys.events(&robot);
        let sub_events = session
            .declare_subscriber(&events_key)
            .callback(
                move |s| match serde_json::from_slice::<Event>(&s.payload().to_bytes()) {
                    Ok(ev) => {
                        let _ = tx.send(ev);
                    }
                    Err(e) => tracing::warn!("an event that does not parse: {e}"),
                },
            )
            .wait()
            .map_err(|x| format!("cannot subscribe to {events_key}: {x}"))?;
        let (tx, operator_goals) = mpsc::channel();
        let goal_key = keys.goal(&robot);
        let sub_goals = session
            .declare_subscriber(&goal_key)
            .callback(
                move |s| match serde_json::from_slice::<Goal>(&s.payload().to_bytes()) {
                    Ok(g) => {
                        let _ = tx.send(g);
                    }
                    Err(e) => tracing::warn!("a goal that does not parse: {e}"),
                },
            )
            .wait()
            .map_err(|x| format!("cannot subscribe to {goal_key}: {x}"))?;
        Ok(Self {
            world: World::new(scenario, args.rate),
            scenario: scenario.name.clone(),
            session: session.clone(),
            keys,
            robot,
            names: ros.joint_names(),
            fingers: ros.finger_names(),
            ros,
            _node: node,
            joints,
            tf,
            arm_server,
            grasp_server,
            move_server,
            arm: Goals::default(),
            following: None,
            dq: [0.0; DOF],
            grasps: Goals::default(),
            moves: Goals::default(),
            hand: None,
            camera,
            frames: Some(frames),
            camera_thread: Some(camera_thread),
            frame_period: 1.0 / sim.camera.fps,
            next_frame: 0.0,
            frames_skipped: 0,
            events,
            operator_goals,
            _subs: vec![sub_events, sub_goals],
            own_goals: Vec::new(),
            goal_acked: false,
            action: None,
            started: 0,
            finished: 0,
            fired: 0,
            trajectories: [0; 4],
            edge_seen: false,
            ended: None,
        })
    }

    /// The real-time loop until the episode is judged, the timeout or a
    /// signal.
    fn run(&mut self, timeout: f64, stop: &AtomicBool) -> ExitCode {
        let dt = 1.0 / self.world.tick_hz;
        eprintln!(
            "proact sim-robot: {} as robot {} on ROS domain {} ({} joints at {:.0} Hz, camera \
             {}×{} at {:.0} fps); waiting for the edge",
            self.scenario,
            self.robot,
            self.ros.domain_id,
            self.ros.joint_prefix,
            self.world.tick_hz,
            self.camera.width,
            self.camera.height,
            1.0 / self.frame_period
        );
        let t0 = Instant::now();
        let mut tick: u64 = 0;
        let mut last_periodic = f64::NEG_INFINITY;
        // Once, as static_transform_publisher does: late joiners get it
        // from the publisher's cache (transient local).
        self.publish_tf();
        loop {
            if stop.load(Ordering::SeqCst) {
                eprintln!("proact sim-robot: stopped");
                return ExitCode::from(1);
            }
            self.serve();
            self.take_events();
            self.take_operator_goals();
            for f in self.world.tick() {
                self.report(&f);
            }
            self.advance(dt);
            if let Some((step, at, motion)) = self.action {
                let p = ((self.world.time - at) / motion.max(1e-3)).min(1.0);
                self.world.set_action(step, p);
            }
            self.publish_joints();
            if self.world.time + 1e-9 >= self.next_frame {
                self.next_frame += self.frame_period;
                let sent = self
                    .frames
                    .as_ref()
                    .is_some_and(|f| f.try_send((self.world.clone(), Time::now())).is_ok());
                if !sent {
                    self.frames_skipped += 1;
                }
            }
            if self.world.time - last_periodic >= 1.0 {
                last_periodic = self.world.time;
                if !self.goal_acked {
                    self.put_goal();
                }
            }
            if let Some((at, success)) = self.ended
                && self.world.time - at > 0.5
            {
                return self.summary(success);
            }
            if self.world.time > timeout {
                eprintln!(
                    "proact sim-robot: timed out after {timeout:.0} s ({} actions started, {} \
                     finished; {})",
                    self.started,
                    self.finished,
                    if self.edge_seen {
                        "the edge was running"
                    } else {
                        "no event from the edge"
                    }
                );
                return ExitCode::from(1);
            }
            tick += 1;
            let due = t0 + Duration::from_secs_f64(tick as f64 * dt);
            let now = Instant::now();
            if let Some(rest) = due.checked_duration_since(now) {
                std::thread::sleep(rest);
            }
        }
    }

    fn summary(&self, success: bool) -> ExitCode {
        eprintln!(
            "proact sim-robot: {}: the edge finished; the goal {} in the simulator's truth \
             ({} actions started, {} finished, {} disturbances fired, {:.1} s; trajectories: {} \
             done, {} preempted, {} cancelled, {} refused; {} camera frames skipped)",
            self.scenario,
            if success { "holds" } else { "does NOT hold" },
            self.started,
            self.finished,
            self.fired,
            self.world.time,
            self.trajectories[0],
            self.trajectories[1],
            self.trajectories[2],
            self.trajectories[3],
            self.frames_skipped
        );
        ExitCode::from(if success { 0 } else { 1 })
    }

    fn report(&mut self, f: &Fired) {
        self.fired += 1;
        let t = self.world.time;
        match f {
            Fired::Added { uid } => {
                let label = self.world.object(*uid).map_or("?", |o| o.kind.label);
                eprintln!("proact sim-robot: {t:.1} s: object {uid} ({label}) added");
            }
            Fired::Removed { uid } => {
                eprintln!("proact sim-robot: {t:.1} s: object {uid} removed");
            }
            Fired::ContainerRemoved { id, objects } => {
                eprintln!(
                    "proact sim-robot: {t:.1} s: container {id} removed with {} objects",
                    objects.len()
                );
            }
            Fired::GoalChanged => {
                eprintln!(
                    "proact sim-robot: {t:.1} s: goal changed: {}",
                    self.world.goal.text
                );
                self.goal_acked = false;
                self.put_goal();
            }
        }
    }

    fn put_goal(&mut self) {
        let goal = self.world.goal.clone();
        let key = self.keys.goal(&self.robot);
        let payload = match serde_json::to_vec(&goal) {
            Ok(p) => p,
            Err(e) => {
                tracing::error!("cannot encode the goal: {e}");
                return;
            }
        };
        if !self.own_goals.contains(&goal) {
            self.own_goals.push(goal);
        }
        if let Err(e) = self
            .session
            .put(&key, payload)
            .encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
            .wait()
        {
            tracing::warn!("cannot put the goal on {key}: {e}");
        }
    }

    /// The edge's events: its progress through actions, the goal it has,
    /// the end of the episode.
    fn take_events(&mut self) {
        while let Ok(ev) = self.events.try_recv() {
            if !self.edge_seen {
                self.edge_seen = true;
                eprintln!(
                    "proact sim-robot: the edge of robot {} is running",
                    ev.robot
                );
            }
            let now = self.world.time;
            match ev.body {
                EventBody::EpisodeStarted { goal, .. } if goal == self.world.goal => {
                    self.goal_acked = true;
                }
                EventBody::Disturbance {
                    disturbance: proact_protocol::DisturbanceKind::GoalChanged,
                    ..
                } => {
                    self.goal_acked = true;
                }
                EventBody::ActionStarted {
                    step, motion_ms, ..
                } => {
                    self.started += 1;
                    // Without the motion's length, progress runs over 10 s.
                    let motion = motion_ms.map_or(10.0, |ms| ms as f64 * 1e-3);
                    self.action = Some((step, now, motion));
                    self.world.set_action(step, 0.0);
                }
                EventBody::ActionFinished { step, .. } => {
                    self.finished += 1;
                    self.action = None;
                    self.world.set_action(step, 1.0);
                }
                // An action that ends early ends the moment of its
                // disturbances too (as the in-process rig does).
                EventBody::ActionAborted { step, .. } | EventBody::ActionFailed { step, .. } => {
                    self.action = None;
                    self.world.set_action(step, 1.0);
                }
                EventBody::EpisodeFinished { .. } if self.ended.is_none() => {
                    self.ended = Some((now, self.world.goal_reached()));
                }
                _ => {}
            }
        }
    }

    /// An operator's goal on the goal key is the goal in force.
    fn take_operator_goals(&mut self) {
        while let Ok(g) = self.operator_goals.try_recv() {
            if g != self.world.goal && !self.own_goals.contains(&g) {
                eprintln!("proact sim-robot: an operator's goal: {}", g.text);
                self.world.goal = g;
            }
        }
    }

    /// Answers the action servers' requests.
    fn serve(&mut self) {
        let mut arm_changed = false;
        while let Some(r) = self.arm_server.try_recv() {
            arm_changed = true;
            match r {
                Ok(ServerRequest::Goal { id, goal, reply }) => {
                    match Follower::new(&goal.trajectory, &self.names, &self.world.q) {
                        Err(rejected) => {
                            tracing::warn!("trajectory goal rejected: {rejected}");
                            reply.send(&SendGoalResponse {
                                accepted: false,
                                stamp: Time::now(),
                            });
                            self.trajectories[3] += 1;
                        }
                        Ok(follow) => {
                            reply.send(&SendGoalResponse {
                                accepted: true,
                                stamp: Time::now(),
                            });
                            if let Some(old) = self.arm.accept(id) {
                                self.following = None;
                                self.trajectories[1] += 1;
                                self.arm.end(
                                    old,
                                    status::CANCELED,
                                    FollowJointTrajectoryResult {
                                        error_code: fjt::SUCCESSFUL,
                                        error_string: "Current goal cancelled due to new \
                                                       incoming action."
                                            .into(),
                                    },
                                );
                            }
                            match follow {
                                Ok(f) => self.following = Some((id, f, 0.0)),
                                Err(why) => {
                                    tracing::warn!("trajectory aborted: {why}");
                                    self.trajectories[3] += 1;
                                    self.arm.end(
                                        id,
                                        status::ABORTED,
                                        FollowJointTrajectoryResult {
                                            error_code: fjt::PATH_TOLERANCE_VIOLATED,
                                            error_string: why,
                                        },
                                    );
                                }
                            }
                        }
                    }
                }
                Ok(ServerRequest::Cancel { info, reply }) => {
                    if let Cancelled::Active(id) = self.arm.cancel(info, reply) {
                        // Hold where the arm is.
                        self.following = None;
                        self.trajectories[2] += 1;
                        self.dq = [0.0; DOF];
                        self.arm.end(
                            id,
                            status::CANCELED,
                            FollowJointTrajectoryResult {
                                error_code: fjt::SUCCESSFUL,
                                error_string: "cancelled; holding position".into(),
                            },
                        );
                    }
                }
                Ok(ServerRequest::Result { id, reply }) => self.arm.result(id, reply),
                Err(why) => tracing::warn!("{why}"),
            }
        }
        if arm_changed {
            self.arm_server.publish_status(&self.arm.status());
        }
        let mut hand_changed = false;
        while let Some(r) = self.grasp_server.try_recv() {
            hand_changed = true;
            match r {
                Ok(ServerRequest::Goal { id, goal, reply }) => {
                    let ok = (0.0..=kinematics::max_opening()).contains(&goal.width)
                        && goal.speed > 0.0
                        && goal.force > 0.0
                        && goal.epsilon_inner >= 0.0
                        && goal.epsilon_outer >= 0.0;
                    reply.send(&SendGoalResponse {
                        accepted: ok,
                        stamp: Time::now(),
                    });
                    if ok {
                        self.grasps.accept(id);
                        self.start_hand(
                            id,
                            Some((
                                goal.width - goal.epsilon_inner,
                                goal.width + goal.epsilon_outer,
                            )),
                            goal.width,
                            goal.speed,
                        );
                    }
                }
                Ok(ServerRequest::Cancel { info, reply }) => {
                    if let Cancelled::Active(id) = self.grasps.cancel(info, reply) {
                        self.hand = None;
                        self.grasps.end(id, status::CANCELED, cancelled());
                    }
                }
                Ok(ServerRequest::Result { id, reply }) => self.grasps.result(id, reply),
                Err(why) => tracing::warn!("{why}"),
            }
        }
        while let Some(r) = self.move_server.try_recv() {
            hand_changed = true;
            match r {
                Ok(ServerRequest::Goal { id, goal, reply }) => {
                    let ok =
                        (0.0..=kinematics::max_opening()).contains(&goal.width) && goal.speed > 0.0;
                    reply.send(&SendGoalResponse {
                        accepted: ok,
                        stamp: Time::now(),
                    });
                    if ok {
                        self.moves.accept(id);
                        self.start_hand(id, None, goal.width, goal.speed);
                    }
                }
                Ok(ServerRequest::Cancel { info, reply }) => {
                    if let Cancelled::Active(id) = self.moves.cancel(info, reply) {
                        self.hand = None;
                        self.moves.end(id, status::CANCELED, cancelled());
                    }
                }
                Ok(ServerRequest::Result { id, reply }) => self.moves.result(id, reply),
                Err(why) => tracing::warn!("{why}"),
            }
        }
        if hand_changed {
            self.grasp_server.publish_status(&self.grasps.status());
            self.move_server.publish_status(&self.moves.status());
        }
    }

    /// Starts a gripper motion; one in progress is aborted (the hand does
    /// one thing at a time).
    fn start_hand(&mut self, id: Uuid, grasp: Option<(f64, f64)>, width: f64, speed: f64) {
        if let Some(old) = self.hand.take() {
            let preempted = GripperResult {
                success: false,
                error: "preempted by a new gripper goal".into(),
            };
            let goals = if old.grasp.is_some() {
                &mut self.grasps
            } else {
                &mut self.moves
            };
            goals.end(old.id, status::ABORTED, preempted);
        }
        let from = self.world.gripper_width;
        // A grasp closes until the fingers meet the object or each other.
        let to = if grasp.is_some() { 0.0 } else { width };
        self.hand = Some(HandMotion {
            id,
            grasp,
            from,
            to,
            duration: ((from - to).abs() / speed).clamp(0.05, 5.0),
            t: 0.0,
        });
    }

    /// Moves the arm and the hand on by `dt`.
    fn advance(&mut self, dt: f64) {
        if let Some((id, f, t)) = &mut self.following {
            *t += dt;
            let (q, dq) = f.at(*t);
            self.world.set_joints(q);
            self.dq = dq;
            if *t >= f.duration() {
                let id = *id;
                self.following = None;
                self.trajectories[0] += 1;
                self.dq = [0.0; DOF];
                self.arm.end(
                    id,
                    status::SUCCEEDED,
                    FollowJointTrajectoryResult {
                        error_code: fjt::SUCCESSFUL,
                        error_string: String::new(),
                    },
                );
                self.arm_server.publish_status(&self.arm.status());
            }
        }
        let Some(h) = &mut self.hand else { return };
        h.t += dt;
        let s = (h.t / h.duration).min(1.0);
        let h = *h;
        // The fingers' width changes at the end of the stroke, as in the
        // in-process simulator (the camera sees the same scenes).
        if s < 1.0 {
            return;
        }
        self.hand = None;
        match h.grasp {
            Some((min, max)) => {
                let caught = self.world.close_gripper().is_some();
                let width = self.world.gripper_width;
                let ok = caught && (min..=max).contains(&width);
                if !caught {
                    // As the simulated hand of `proact demo`: empty fingers
                    // open again.
                    self.world.open_gripper();
                }
                let result = GripperResult {
                    success: ok,
                    error: if ok {
                        String::new()
                    } else if caught {
                        format!("grasped at {width:.4} m, outside [{min:.4}, {max:.4}]")
                    } else {
                        "the fingers closed on nothing".into()
                    },
                };
                let st = if ok {
                    status::SUCCEEDED
                } else {
                    status::ABORTED
                };
                self.grasps.end(h.id, st, result);
                self.grasp_server.publish_status(&self.grasps.status());
            }
            None => {
                if h.to > h.from + 1e-4 || self.world.held().is_some() {
                    self.world.open_gripper();
                }
                self.world.gripper_width = h.to;
                self.moves.end(
                    h.id,
                    status::SUCCEEDED,
                    GripperResult {
                        success: true,
                        error: String::new(),
                    },
                );
                self.move_server.publish_status(&self.moves.status());
            }
        }
    }

    fn publish_joints(&self) {
        let finger = self.world.gripper_width / 2.0;
        let mut name: Vec<String> = self.names.clone();
        name.extend(self.fingers.iter().cloned());
        let mut position = self.world.q.to_vec();
        position.extend([finger, finger]);
        let mut velocity = self.dq.to_vec();
        velocity.extend([0.0, 0.0]);
        let m = JointState {
            header: Header {
                stamp: Time::now(),
                frame_id: String::new(),
            },
            name,
            position,
            velocity,
            effort: vec![0.0; DOF + 2],
        };
        if let Err(e) = self.joints.put(&m) {
            tracing::warn!("cannot publish joint states: {e}");
        }
    }

    fn publish_tf(&self) {
        let p = self.camera.base_from_camera;
        let t = p.translation.vector;
        let r = p.rotation.coords; // (i, j, k, w)
        let m = TfMessage {
            transforms: vec![TransformStamped {
                header: Header {
                    stamp: Time::now(),
                    frame_id: self.ros.base_frame(),
                },
                child_frame_id: OPTICAL_FRAME.into(),
                translation: [t.x, t.y, t.z],
                rotation: [r.x, r.y, r.z, r.w],
            }],
        };
        if let Err(e) = self.tf.put(&m) {
            tracing::warn!("cannot publish /tf_static: {e}");
        }
    }
}

impl Drop for SimRobot {
    fn drop(&mut self) {
        self.frames = None;
        if let Some(t) = self.camera_thread.take() {
            let _ = t.join();
        }
    }
}

fn cancelled() -> GripperResult {
    GripperResult {
        success: false,
        error: "cancelled".into(),
    }
}
