//! The hardware-free agent on fake ports, no simulator: a fake robot
//! driver that follows trajectories on a shared clock and can be told to
//! refuse, fault or grasp nothing; a scripted camera that hands over the
//! scene the test writes; a work cell from a workcell file. The executor's
//! answers to each fault, and a controlled stop within the deceleration
//! bound when the scene changes mid-motion.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use proact_edge::agent::{Agent, AgentConfig, Outbound, PlanLink};
use proact_edge::camera::{CameraSource, Capture};
use proact_edge::driver::{DriverError, GripStatus, JointState, MotionStatus, RobotDriver};
use proact_edge::monitor::MonitorMode;
use proact_edge::motion::{Grip, JointPath, MotionParams};
use proact_edge::perception::augment::Encoding;
use proact_edge::perception::estimator::EstimatorParams;
use proact_edge::perception::segment::{Detection, FrameView, SegmentError, Segmenter};
use proact_edge::runner::{self, Clock, HardwareCell, Pacing, Until};
use proact_model::Workcell;
use proact_model::arm::{self, DOF, Joints};
use proact_model::camera::Camera;
use proact_protocol::{
    Action, EnvState, Event, EventBody, Goal, Gripper, Location, Object, PlanReply, PlanRequest,
    Pose, RobotId, Strategy, V1,
};

const DT: f64 = 1.0 / 30.0;

const CELL: &str = r#"
name = "bench-cell"

[[container]]
id = "red_basket"
kind = "basket"
center = [0.45, 0.40]

[[container]]
id = "white_basket"
kind = "basket"
center = [0.45, -0.40]

[camera]
eye = [1.2, 0.0, 0.95]
target = [0.45, 0.0, 0.0]
"#;

/// A clock the test moves.
#[derive(Debug, Clone, Default)]
struct Shared(Arc<Mutex<f64>>);

impl Shared {
    fn get(&self) -> f64 {
        *self.0.lock().expect("clock")
    }
    fn advance(&self, dt: f64) {
        *self.0.lock().expect("clock") += dt;
    }
}

impl Clock for Shared {
    fn now(&self) -> f64 {
        self.get()
    }
}

/// What the fake arm is told to do wrong.
#[derive(Debug, Clone, Copy, Default)]
struct Faults {
    /// Refuse the n-th trajectory (from 1).
    refuse_follow: Option<usize>,
    /// A fault this many seconds into the first trajectory.
    fault_after_s: Option<f64>,
    /// Closing the gripper catches nothing.
    grasp_nothing: bool,
}

/// What happened to the fake arm.
#[derive(Debug, Default)]
struct Log {
    followed: Vec<(f64, Arc<JointPath>)>,
    stops: Vec<(f64, Arc<JointPath>)>,
    grips: Vec<Grip>,
}

/// A position-controlled arm whose trajectory runs on the shared clock.
#[derive(Debug)]
struct FakeArm {
    clock: Shared,
    faults: Faults,
    rest: Joints,
    path: Option<(f64, Arc<JointPath>)>,
    grip: Option<(f64, Grip)>,
    grip_read: bool,
    grasped: bool,
    log: Arc<Mutex<Log>>,
}

impl FakeArm {
    fn new(clock: Shared, faults: Faults, log: Arc<Mutex<Log>>) -> Self {
        Self {
            clock,
            faults,
            rest: arm::ready(),
            path: None,
            grip: None,
            grip_read: true,
            grasped: false,
            log,
        }
    }

    /// Seconds into the trajectory, and whether it has ended.
    fn progress(&self) -> Option<(f64, bool, &Arc<JointPath>)> {
        let (t0, p) = self.path.as_ref()?;
        let t = self.clock.get() - t0;
        Some((t.min(p.duration()), t >= p.duration(), p))
    }

    fn q(&self) -> Joints {
        match self.progress() {
            Some((t, _, p)) => p.at(t).0,
            None => self.rest,
        }
    }
}

impl RobotDriver for FakeArm {
    fn joint_state(&self) -> Result<JointState, DriverError> {
        Ok(JointState {
            q: self.q(),
            stamp_s: self.clock.get(),
        })
    }

    fn follow(&mut self, path: Arc<JointPath>) -> Result<(), DriverError> {
        let n = self.log.lock().expect("log").followed.len() + 1;
        if self.faults.refuse_follow == Some(n) {
            return Err(DriverError::Rejected(
                "goal rejected by the controller".into(),
            ));
        }
        self.rest = self.q();
        self.log
            .lock()
            .expect("log")
            .followed
            .push((self.clock.get(), path.clone()));
        self.path = Some((self.clock.get(), path));
        Ok(())
    }

    fn motion_status(&mut self) -> Result<MotionStatus, DriverError> {
        let first = self.log.lock().expect("log").followed.len() == 1;
        match self.progress() {
            Some((t, _, _)) if first && self.faults.fault_after_s.is_some_and(|f| t >= f) => {
                // The arm halts where it is.
                self.rest = self.q();
                self.path = None;
                Err(DriverError::Fault(
                    "cartesian_reflex: contact detected".into(),
                ))
            }
            Some((_, true, _)) => Ok(MotionStatus::Done),
            Some((t, false, _)) => Ok(MotionStatus::Following { t }),
            None => Ok(MotionStatus::Idle),
        }
    }

    fn stop(&mut self, stop: Arc<JointPath>) -> Result<(), DriverError> {
        self.log
            .lock()
            .expect("log")
            .stops
            .push((self.clock.get(), stop.clone()));
        self.path = Some((self.clock.get(), stop));
        Ok(())
    }

    fn grip(&mut self, g: Grip) -> Result<(), DriverError> {
        self.log.lock().expect("log").grips.push(g);
        self.grip = Some((self.clock.get(), g));
        self.grip_read = false;
        Ok(())
    }

    fn grip_status(&mut self) -> Result<GripStatus, DriverError> {
        let Some((t0, g)) = self.grip else {
            return Ok(GripStatus::Idle);
        };
        if self.clock.get() - t0 < 0.3 {
            return Ok(GripStatus::Moving);
        }
        if self.grip_read {
            return Ok(GripStatus::Idle);
        }
        self.grip_read = true;
        self.grasped = g == Grip::Close && !self.faults.grasp_nothing;
        Ok(GripStatus::Done {
            grasped: self.grasped,
        })
    }

    fn grasped(&self) -> bool {
        self.grasped
    }
}

/// Hands over whatever scene the test has written, every tick.
#[derive(Debug)]
struct Scripted(Arc<Mutex<EnvState>>);

impl CameraSource for Scripted {
    fn next(&mut self) -> Option<Capture<'_>> {
        Some(Capture::State(self.0.lock().expect("scene").clone()))
    }
}

/// Never used: the scripted camera hands over states, not frames.
#[derive(Debug)]
struct NoSegmenter;

impl Segmenter for NoSegmenter {
    fn segment(&mut self, _frame: &FrameView<'_>) -> Result<Vec<Detection>, SegmentError> {
        Err(SegmentError::Backend("no frames in this test".into()))
    }
}

/// The builtin planner answering at once; requests and events kept.
#[derive(Default)]
struct Planner {
    replies: VecDeque<PlanReply>,
    requests: Vec<PlanRequest>,
    events: Vec<Event>,
    /// After a failed pick, that object's pick and place go last: a
    /// planner that tries something else first.
    failed_last: bool,
}

impl PlanLink for Planner {
    fn request(&mut self, req: &PlanRequest) {
        self.requests.push(req.clone());
        let mut plan = proact_cloud::builtin::plan(&req.state, &req.goal).expect("plannable");
        let failed = req.failure.as_ref().map(|f| &f.action);
        if let Some(i) = plan
            .iter()
            .position(|a| self.failed_last && Some(a) == failed)
        {
            let pair: Vec<Action> = plan.drain(i..(i + 2).min(plan.len())).collect();
            plan.extend(pair);
        }
        self.replies.push_back(proact_cloud::reply::planned(
            req,
            proact_cloud::reply::Answerer::BUILTIN,
            0.0,
            1,
            Ok(plan),
        ));
    }
    fn poll(&mut self) -> Option<PlanReply> {
        self.replies.pop_front()
    }
    fn publish(&mut self, out: Outbound<'_>) {
        if let Outbound::Event(e) = out {
            self.events.push(e.clone());
        }
    }
}

fn object(id: u32, label: &str, p: [f64; 3]) -> Object {
    Object {
        id,
        label: label.into(),
        pose: Pose {
            p,
            q: [0.0, 0.0, 0.0, 1.0],
        },
        location: Location::Table,
        confidence: 1.0,
        category: None,
    }
}

struct Run {
    cell: HardwareCell,
    link: Planner,
    clock: Shared,
    scene: Arc<Mutex<EnvState>>,
    log: Arc<Mutex<Log>>,
}

fn setup(faults: Faults) -> Run {
    setup_with(faults, MotionParams::default())
}

fn setup_with(faults: Faults, motion: MotionParams) -> Run {
    let workcell = Workcell::parse(CELL, std::path::Path::new("bench-cell.toml")).expect("valid");
    let robot = RobotId::new("r1").expect("id");
    let cfg = AgentConfig {
        robot: robot.clone(),
        monitor: MonitorMode::Continuous,
        relevance_filter: false,
        strategy: Strategy::Proact,
        perception: EstimatorParams::default(),
        motion,
        camera: Camera::default_tabletop(),
        tick_hz: 1.0 / DT,
        image: Encoding::Jpeg { quality: 80 },
        retry: (0.25, 4.0),
        planner_timeout_s: 30.0,
        state_every: 3,
        image_every: 1_000_000,
        max_time_s: 120.0,
    };
    let mut agent = Agent::new(cfg, &workcell, Box::new(NoSegmenter));
    let goal: Goal = proact_protocol::decode(
        br#"{"v":1,"text":"Shapes into the red basket.","assign":{"shape":"red_basket"}}"#,
    )
    .expect("goal");
    agent.set_goal(goal);
    let scene = Arc::new(Mutex::new(EnvState {
        v: V1,
        robot,
        seq: 1,
        stamp_ms: 0,
        objects: vec![object(1, "cube", [0.45, 0.0, 0.025])],
        containers: workcell.container_states(),
        gripper: Gripper { holding: None },
    }));
    let clock = Shared::default();
    let log = Arc::new(Mutex::new(Log::default()));
    let cell = HardwareCell {
        agent,
        driver: Box::new(FakeArm::new(clock.clone(), faults, log.clone())),
        camera: Box::new(Scripted(scene.clone())),
        clock: Box::new(clock.clone()),
    };
    Run {
        cell,
        link: Planner::default(),
        clock,
        scene,
        log,
    }
}

impl Run {
    /// Runs until `stop` says so (or the episode ends, or 60 s pass);
    /// `script` may change the scene each tick.
    fn run(
        &mut self,
        mut script: impl FnMut(f64, &Log, &mut EnvState),
        stop: impl Fn(&Planner) -> bool,
    ) {
        let flag = Arc::new(AtomicBool::new(false));
        let until = Until::EpisodeEndOr(flag.clone());
        let (clock, scene, log) = (self.clock.clone(), self.scene.clone(), self.log.clone());
        runner::run(
            &mut self.cell,
            &mut self.link,
            Pacing::Fastest,
            &until,
            |_, link| {
                clock.advance(DT);
                script(
                    clock.get(),
                    &log.lock().expect("log"),
                    &mut scene.lock().expect("scene"),
                );
                if stop(link) || clock.get() > 60.0 {
                    flag.store(true, Ordering::SeqCst);
                }
            },
        );
    }

    fn kinds(&self) -> Vec<&'static str> {
        self.link.events.iter().map(|e| e.body.kind()).collect()
    }
}

fn failed_with(link: &Planner) -> Option<String> {
    link.events.iter().find_map(|e| match &e.body {
        EventBody::ActionFailed { reason, .. } => Some(reason.clone()),
        _ => None,
    })
}

#[test]
fn a_pick_the_driver_refuses_fails_the_action_and_asks_again_with_the_failure() {
    let mut r = setup(Faults {
        refuse_follow: Some(1),
        ..Faults::default()
    });
    r.run(|_, _, _| {}, |l| l.requests.len() >= 2);
    let reason = failed_with(&r.link).expect("an action_failed event");
    assert!(
        reason.contains("refused") && reason.contains("goal rejected by the controller"),
        "{reason}"
    );
    let again = &r.link.requests[1];
    let failure = again
        .failure
        .as_ref()
        .expect("the replan carries the failure");
    assert_eq!(failure.action, Action::Pick { object: 1 });
    assert!(
        r.log.lock().expect("log").followed.is_empty(),
        "nothing moved"
    );
}

/// Four baseballs around (x, y) as perception reports them, each box
/// 2.5 mm into where the fingers go around a cube there; IDs from `id`.
fn box_in(scene: &mut EnvState, x: f64, y: f64, id: u32) {
    let d = 0.0365 + 0.039;
    for (k, (dx, dy)) in [(d, 0.0), (-d, 0.0), (0.0, d), (0.0, -d)]
        .iter()
        .enumerate()
    {
        scene
            .objects
            .push(object(id + k as u32, "baseball", [x + dx, y + dy, 0.0365]));
    }
}

/// A cube boxed in by four baseballs ([`box_in`]): the count of pick
/// refusals before a pick runs (or the episode ends), and whether it ran.
fn boxed_in_pick(motion: MotionParams) -> (usize, bool) {
    let mut r = setup_with(Faults::default(), motion);
    let goal: Goal = proact_protocol::decode(
        br#"{"v":1,"text":"The cube into the red basket.","assign":{"cube":"red_basket"}}"#,
    )
    .expect("goal");
    r.cell.agent.set_goal(goal);
    box_in(&mut r.scene.lock().expect("scene"), 0.45, 0.0, 2);
    r.run(
        |_, _, _| {},
        |l| {
            l.events
                .iter()
                .any(|e| matches!(e.body, EventBody::ActionFinished { .. }))
        },
    );
    let refusals = r
        .link
        .events
        .iter()
        .filter(|e| {
            matches!(&e.body, EventBody::ActionFailed { reason, .. }
                if reason.contains("would hit object"))
        })
        .count();
    let picked = r.log.lock().expect("log").grips.contains(&Grip::Close);
    (refusals, picked)
}

#[test]
fn a_refusal_a_fresh_look_repeats_is_retried_within_the_pose_tolerance() {
    // Issue 16: a false collision from pose error must not end the
    // episode after four identical refusals. Twice refused (the second
    // after a fresh look), the third try may come 4 mm into the perceived
    // boxes, and the pick runs.
    assert_eq!(boxed_in_pick(MotionParams::default()), (2, true));
    // Without the tolerance, four refusals and the episode ends.
    let strict = MotionParams {
        pose_tolerance: 0.0,
        ..MotionParams::default()
    };
    assert_eq!(boxed_in_pick(strict), (4, false));
}

#[test]
fn a_fault_mid_motion_fails_the_action_and_the_robot_holds_for_a_new_plan() {
    let mut r = setup(Faults {
        fault_after_s: Some(0.4),
        ..Faults::default()
    });
    r.run(|_, _, _| {}, |l| l.requests.len() >= 2);
    let reason = failed_with(&r.link).expect("an action_failed event");
    assert!(
        reason.contains("robot fault") && reason.contains("contact detected"),
        "{reason}"
    );
    let kinds = r.kinds();
    let failed = kinds.iter().position(|k| *k == "action_failed");
    let asked = kinds.iter().rposition(|k| *k == "replan_requested");
    assert!(failed < asked, "{kinds:?}");
    assert_eq!(
        r.link.requests[1]
            .failure
            .as_ref()
            .map(|f| f.action.clone()),
        Some(Action::Pick { object: 1 })
    );
}

#[test]
fn a_gripper_that_closes_on_nothing_fails_the_pick() {
    let mut r = setup(Faults {
        grasp_nothing: true,
        ..Faults::default()
    });
    r.run(|_, _, _| {}, |l| failed_with(l).is_some());
    let reason = failed_with(&r.link).expect("an action_failed event");
    assert_eq!(reason, "grasp failed: nothing between the fingers");
    let log = r.log.lock().expect("log");
    // Opened again and risen out of the camera's way (the lift) before the
    // failure is reported: the re-observation sees the spot.
    assert_eq!(log.grips, vec![Grip::Close, Grip::Open]);
    let last = log.followed.last().expect("moved");
    let top = arm::tcp(last.1.points.last().expect("points"));
    let low = log
        .followed
        .iter()
        .flat_map(|p| p.1.points.iter())
        .map(|q| arm::tcp(q).translation.vector.z)
        .fold(f64::INFINITY, f64::min);
    let top = top.translation.vector.z;
    assert!(top > low + 0.1, "rose from {low} to {top}");
    drop(log);
    assert!(
        !r.kinds().contains(&"action_finished"),
        "the pick did not finish"
    );
}

#[test]
fn a_scene_change_mid_motion_stops_the_arm_within_its_deceleration_limit() {
    let mut r = setup(Faults::default());
    let mut added = false;
    r.run(
        |_now, log, scene| {
            // 0.5 s into the pick's first trajectory, someone puts a ball down.
            if !added
                && let Some((t0, _)) = log.followed.first()
                && _now - t0 > 0.5
            {
                scene
                    .objects
                    .push(object(2, "tennis_ball", [0.35, 0.25, 0.033]));
                scene.seq += 1;
                added = true;
            }
        },
        |l| l.requests.len() >= 2,
    );
    let kinds = r.kinds();
    assert!(kinds.contains(&"disturbance"), "{kinds:?}");
    assert!(kinds.contains(&"action_aborted"), "{kinds:?}");
    let log = r.log.lock().expect("log");
    let (stopped_at, stop) = log.stops.first().expect("a controlled stop");
    let (started_at, path) = log.followed.first().expect("the pick moved");
    // The stop continues the path from where the arm was, at rest at its end.
    let t = stopped_at - started_at;
    let from = path.at(t).0;
    let start = stop.at(0.0).0;
    for j in 0..DOF {
        assert!(
            (from[j] - start[j]).abs() < 1e-6,
            "joint {j} jumps at the stop"
        );
    }
    assert!(
        stop.at(stop.duration()).1.iter().all(|v| v.abs() < 1e-9),
        "at rest at the end"
    );
    // Joint accelerations along the stop stay within the Franka's limits.
    let h = 0.004;
    let mut k = 1.0;
    while k * h < stop.duration() - h {
        let (a, b, c) = (
            stop.at((k - 1.0) * h).0,
            stop.at(k * h).0,
            stop.at((k + 1.0) * h).0,
        );
        for j in 0..DOF {
            let acc = (a[j] - 2.0 * b[j] + c[j]) / (h * h);
            assert!(
                acc.abs() <= arm::limits().ddq_max[j] * 1.05,
                "joint {j} decelerates at {acc:.2} rad/s² (limit {})",
                arm::limits().ddq_max[j]
            );
        }
        k += 1.0;
    }
    // The replan went out once the arm was at rest, not before.
    let asked = r.link.requests[1].state.stamp_ms as f64 / 1e3;
    assert!(
        asked + 1e-3 >= stopped_at + stop.duration(),
        "asked at {asked:.3} s, the stop ended at {:.3} s",
        stopped_at + stop.duration()
    );
    assert_eq!(
        r.link.requests[1].disturbances.len(),
        1,
        "{:?}",
        r.link.requests[1].disturbances
    );
}

#[test]
fn a_workcell_driven_agent_runs_its_plan_to_the_end_on_fake_ports() {
    // The scripted camera follows what the arm does: the cube rides in the
    // gripper after a grasp and lands in the basket on release.
    let mut r = setup(Faults::default());
    r.run(
        |now, log, scene| {
            let grips = log.grips.len();
            let cube = &mut scene.objects[0];
            match grips {
                1 => {
                    // Held: it moves with the hand.
                    let q = log
                        .followed
                        .last()
                        .map_or(arm::ready(), |(t0, p)| p.at(now - t0).0);
                    let tcp = arm::tcp(&q).translation.vector;
                    // Its bottom `hang_of` below the TCP; a 5 cm cube.
                    let hang = proact_edge::motion::hang_of("cube");
                    cube.pose.p = [tcp.x, tcp.y, tcp.z - hang + 0.025];
                    cube.location = Location::Gripper;
                    scene.gripper.holding = Some(1);
                }
                2 => {
                    cube.location = Location::Container(
                        proact_protocol::ContainerId::new("red_basket").expect("id"),
                    );
                    cube.pose.p = [0.45, 0.40, 0.04];
                    scene.gripper.holding = None;
                }
                _ => {}
            }
        },
        |_| false,
    );
    let kinds = r.kinds();
    assert_eq!(
        kinds.iter().filter(|k| **k == "action_finished").count(),
        2,
        "{kinds:?} {:?}",
        failed_with(&r.link)
    );
    let o = r.cell.agent.outcome();
    assert!(o.success, "{o:?} {kinds:?}");
    assert_eq!(o.steps, 2);
    assert_eq!(
        r.cell.agent.workcell().name,
        "bench-cell",
        "the work cell's fixtures are the agent's"
    );
    let started = r
        .link
        .events
        .iter()
        .find_map(|e| match &e.body {
            EventBody::EpisodeStarted { scenario, .. } => scenario.clone(),
            _ => None,
        })
        .expect("episode_started");
    assert_eq!(started, "bench-cell");
    let log = r.log.lock().expect("log");
    assert_eq!(log.grips, vec![Grip::Close, Grip::Open]);
    assert!(
        log.followed.len() >= 4,
        "pick and place trajectories went to the driver"
    );
}

#[test]
fn two_picks_refused_by_turns_end_the_episode_instead_of_taking_turns_for_ever() {
    // Generated G7-0547: pick(4) refused for object 7 in the way, the
    // replan moved 7 first, 7's pick was refused for object 1, the next
    // replan went back to pick(4) … never the same action twice in a row,
    // so the four-in-a-row rule never fired (4,103 actions in 600 s).
    // Counted since an action last finished, the fourth refusal of one
    // of them ends the episode.
    let strict = MotionParams {
        pose_tolerance: 0.0,
        ..MotionParams::default()
    };
    let mut r = setup_with(Faults::default(), strict);
    r.link.failed_last = true;
    let goal: Goal = proact_protocol::decode(
        br#"{"v":1,"text":"Cubes into the red basket.","assign":{"cube":"red_basket"}}"#,
    )
    .expect("goal");
    r.cell.agent.set_goal(goal);
    {
        let mut scene = r.scene.lock().expect("scene");
        scene.objects.push(object(6, "cube", [0.45, -0.25, 0.025]));
        box_in(&mut scene, 0.45, 0.0, 2);
        box_in(&mut scene, 0.45, -0.25, 7);
    }
    r.run(
        |_, _, _| {},
        |l| {
            l.events
                .iter()
                .any(|e| matches!(e.body, EventBody::EpisodeFinished { .. }))
        },
    );
    let refused: Vec<Action> = r
        .link
        .events
        .iter()
        .filter_map(|e| match &e.body {
            EventBody::ActionFailed { action, .. } => Some(action.clone()),
            _ => None,
        })
        .collect();
    let (a, b) = (Action::Pick { object: 1 }, Action::Pick { object: 6 });
    assert!(refused.contains(&a) && refused.contains(&b), "{refused:?}");
    assert!(
        refused.windows(2).all(|w| w[0] != w[1]),
        "by turns: {refused:?}"
    );
    assert_eq!(
        refused.len(),
        7,
        "the fourth of pick(1) ends it: {refused:?}"
    );
    assert!(
        r.link
            .events
            .iter()
            .any(|e| matches!(e.body, EventBody::EpisodeFinished { success: false, .. })),
        "{:?}",
        r.kinds()
    );
}

/// A camera that never delivers anything (unplugged, its driver down).
#[derive(Debug)]
struct Blind;

impl CameraSource for Blind {
    fn next(&mut self) -> Option<Capture<'_>> {
        None
    }
}

#[test]
fn a_camera_that_delivers_no_frames_delays_the_first_plan_by_three_seconds_not_for_ever() {
    // The initial scene is taken over the first frames
    // (perception.initial_frames); with none coming, the agent says so
    // and asks for a plan on what perception has, after 3 s.
    let mut r = setup(Faults::default());
    r.cell.camera = Box::new(Blind);
    r.run(|_, _, _| {}, |l| !l.requests.is_empty());
    assert_eq!(r.link.requests.len(), 1, "the initial request went out");
    let at = r.clock.get();
    assert!((2.9..=3.2).contains(&at), "asked at {at:.2} s");
    assert!(
        r.link.requests[0].state.objects.is_empty(),
        "nothing perceived: {:?}",
        r.link.requests[0].state.objects
    );
    assert_eq!(r.link.requests[0].reason, proact_protocol::Reason::Initial);
}
