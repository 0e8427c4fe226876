//! The edge agent's closed loop on the simulator with the builtin planner
//! in process (the Zenoh path is tested in `link.rs`): every scenario
//! reaches its goal, and the monitor modes differ where the paper says.

mod refusals;
mod support;

use std::collections::VecDeque;
use std::path::PathBuf;

use proact_edge::agent::{Outbound, PlanLink};
use proact_edge::monitor::MonitorMode;
use proact_edge::runner::Cell;
use proact_edge::sim::{RigConfig, SimRig};
use proact_protocol::{Event, PlanReply, PlanRequest};
use proact_sim::scenario::Scenario;
use support::{Instant, config, rig, s1_pick, s1_with, scenario};
#[test]
fn continuous_monitoring_sorts_every_scenario_without_waste() {
    for name in ["S1", "S2", "S3", "S4", "S5", "S6", "S7"] {
        let s = scenario(name);
        let mut agent = rig(config(MonitorMode::Continuous), &s);
        let mut link = Instant::default();
        let o = agent.run(&mut link);
        let kinds: Vec<&str> = link.events.iter().map(|e| e.body.kind()).collect();
        eprintln!("{name}: {o:?}");
        assert!(o.success, "{name}: {o:?}\n{kinds:?}");
        assert_eq!(o.wasted_actions, 0, "{name}: {o:?}");
        assert_eq!(kinds.last(), Some(&"episode_finished"));
        if name == "S5" {
            // The banana starts in the gripper, hidden by the hand; the
            // agent shows it to the camera and the first plan places it.
            let first = link.first_plan();
            assert!(
                matches!(
                    first.as_deref(),
                    Some([proact_protocol::Action::Place { .. }, ..])
                ),
                "S5 starts by placing the held banana: {first:?}"
            );
        }
        if !s.disturbances.is_empty() {
            assert!(o.replans >= 1, "{name}: replanned");
            assert!(kinds.contains(&"disturbance"), "{name}");
        }
    }
}

#[test]
fn reactive_modes_waste_actions_where_the_paper_says_and_still_finish() {
    // S5: the tennis ball is taken away while the banana is being placed.
    // Continuous monitoring sees it go and never picks it; the reactive
    // baselines go for the ball and find out by failing.
    let s = scenario("S5");
    for mode in [MonitorMode::PostExecution, MonitorMode::OnFailure] {
        let mut agent = rig(config(mode), &s);
        let mut link = Instant::default();
        let o = agent.run(&mut link);
        eprintln!("{mode}: {o:?}");
        assert!(o.success, "{mode}: {o:?}");
        assert!(o.wasted_actions >= 1, "{mode} wastes an action: {o:?}");
    }
    let mut agent = rig(config(MonitorMode::PreAction), &s);
    let o = agent.run(&mut Instant::default());
    assert!(o.success, "pre-action: {o:?}");
}

/// The planner service's answers: a request that fails validation (a goal
/// naming a container the state no longer has) gets `bad_request`; an
/// operator's goal is handed over once the robot has stopped.
#[derive(Default)]
struct Service {
    replies: VecDeque<PlanReply>,
    events: Vec<Event>,
    /// Put on the goal key once the robot says it cannot go on with the
    /// goal (`goal_blocked`) or the planner has refused a request.
    operator: Option<proact_protocol::Goal>,
}

impl PlanLink for Service {
    fn request(&mut self, req: &PlanRequest) {
        use proact_protocol::Validate as _;
        let answer = req.validate().map_err(|e| e.to_string()).and_then(|()| {
            proact_cloud::builtin::plan(&req.state, &req.goal).map_err(|e| e.to_string())
        });
        let answer = answer.map_err(|m| (proact_protocol::ErrorCode::BadRequest, m));
        self.replies.push_back(proact_cloud::reply::planned(
            req,
            proact_cloud::reply::Answerer::BUILTIN,
            0.0,
            1,
            answer,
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
    fn goal(&mut self) -> Option<proact_protocol::Goal> {
        let refused = self
            .events
            .iter()
            .any(|e| matches!(e.body.kind(), "plan_failed" | "goal_blocked"));
        if refused { self.operator.take() } else { None }
    }
}

#[test]
fn the_target_container_taken_away_mid_place_stops_the_robot_without_placing() {
    use proact_protocol::{Action, EventBody};
    // S1, and while the first object is carried to the red basket, the
    // basket is taken away. The robot must stop with the object in hand,
    // ask for a plan, hold while the goal names a basket that is gone, and
    // finish once the operator sends everything to the white basket.
    let text = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/scenarios/S1.toml"),
    )
    .expect("S1")
        + "\n[[disturbance]]\nwhen = { action = 2, progress = 0.3 }\nremove = { container = \"red_basket\" }\n";
    let s = Scenario::parse(&text, std::path::Path::new("S1-red-gone.toml")).expect("valid");
    let mut agent = rig(config(MonitorMode::Continuous), &s);
    let mut link = Service {
        operator: Some(
            proact_protocol::decode(
                br#"{"v":1,"text":"Everything into the white basket.","assign":{"*":"white_basket"}}"#,
            )
            .expect("goal"),
        ),
        ..Service::default()
    };
    let o = agent.run(&mut link);
    let kinds: Vec<&str> = link.events.iter().map(|e| e.body.kind()).collect();
    // The first plan's second action places into the red basket.
    let first = link
        .events
        .iter()
        .find_map(|e| match &e.body {
            EventBody::PlanAdopted { actions, .. } => Some(actions.clone()),
            _ => None,
        })
        .expect("a plan");
    let Some(Action::Place { object, target }) = first.get(1) else {
        panic!("second action is a place: {first:?}");
    };
    assert_eq!(target.as_str(), "red_basket", "{first:?}");
    // It was seen to go, and that place was aborted, never finished.
    assert!(
        link.events.iter().any(|e| matches!(&e.body,
            EventBody::Disturbance { disturbance: proact_protocol::DisturbanceKind::ContainerRemoved, container: Some(c), .. }
                if c.as_str() == "red_basket")),
        "{kinds:?}"
    );
    let aborted = link.events.iter().position(|e| {
        matches!(&e.body, EventBody::ActionAborted { action: Action::Place { target, .. }, .. }
            if target.as_str() == "red_basket")
    });
    assert!(aborted.is_some(), "the place was stopped: {kinds:?}");
    assert!(
        !link.events.iter().any(|e| matches!(&e.body,
            EventBody::ActionFinished { action: Action::Place { target, .. }, .. }
                if target.as_str() == "red_basket")),
        "nothing was placed into the red basket: {kinds:?}"
    );
    // While the goal named the missing basket, the robot held and asked
    // nothing (a planner could only refuse it); the operator's goal then let
    // it finish.
    assert!(kinds.contains(&"goal_blocked"), "{kinds:?}");
    assert!(!kinds.contains(&"plan_failed"), "{kinds:?}");
    assert!(o.success, "{o:?}\n{kinds:?}");
    assert_eq!(o.aborted_actions, 1, "{o:?}");
    let placed_later = link.events.iter().skip(aborted.unwrap_or(0)).any(|e| {
        matches!(&e.body, EventBody::ActionFinished { action: Action::Place { object: p, target }, .. }
            if p == object && target.as_str() == "white_basket")
    });
    assert!(
        placed_later,
        "the carried object went to the white basket: {kinds:?}"
    );
}

/// No planner answers; `alive` is what the link knows of planners.
struct Silent {
    alive: Option<usize>,
    events: Vec<Event>,
    requests: u32,
}

impl PlanLink for Silent {
    fn request(&mut self, _req: &PlanRequest) {
        self.requests += 1;
    }
    fn poll(&mut self) -> Option<PlanReply> {
        None
    }
    fn publish(&mut self, out: Outbound<'_>) {
        if let Outbound::Event(e) = out {
            self.events.push(e.clone());
        }
    }
    fn planners_alive(&self) -> Option<usize> {
        self.alive
    }
}

#[test]
fn without_a_planner_the_robot_holds_retries_and_reports_unreachable() {
    use proact_protocol::EventBody;
    let s = scenario("S1");
    // (what the link knows, when planner_unreachable is due)
    for (alive, due_s) in [(None, 5.0), (Some(1), 5.0), (Some(0), 1.0)] {
        let mut cfg = config(MonitorMode::Continuous);
        cfg.planner_timeout_s = 5.0;
        let mut agent = rig(cfg, &s);
        let mut link = Silent {
            alive,
            events: Vec::new(),
            requests: 0,
        };
        agent.start(&mut link);
        let q0 = agent.world().q;
        // Due from the first request (sent once the initial scene is
        // taken, perception.initial_frames).
        let mut asked = (link.requests > 0).then_some(agent.world().time);
        let mut reported = None;
        for _ in 0..(8 * 30) {
            agent.step(&mut link);
            if asked.is_none() && link.requests > 0 {
                asked = Some(agent.world().time);
            }
            if reported.is_none()
                && link
                    .events
                    .iter()
                    .any(|e| matches!(e.body, EventBody::PlannerUnreachable { .. }))
            {
                reported = Some(agent.world().time);
            }
        }
        let at = reported.expect("planner_unreachable reported") - asked.expect("asked");
        assert!(
            (due_s - 0.1..=due_s + 0.1).contains(&at),
            "{alive:?}: reported {at:.2} s after the first request, due at {due_s} s"
        );
        assert!(agent.agent().waiting(), "still waiting, holding");
        assert_eq!(agent.world().q, q0, "{alive:?}: the arm did not move");
        assert!(link.requests >= 3, "{alive:?}: retried ({})", link.requests);
        let once = link
            .events
            .iter()
            .filter(|e| e.body.kind() == "planner_unreachable")
            .count();
        assert_eq!(once, 1, "reported once per request");
    }
}

#[test]
fn a_planner_coming_back_gets_the_waiting_request_at_once() {
    // Backoff at its 4 s maximum: without the liveliness cue the next
    // re-send would be seconds away.
    let s = scenario("S1");
    let mut cfg = config(MonitorMode::Continuous);
    cfg.retry = (4.0, 4.0);
    let mut agent = rig(cfg, &s);
    let mut link = Silent {
        alive: Some(0),
        events: Vec::new(),
        requests: 0,
    };
    agent.start(&mut link);
    for _ in 0..30 {
        agent.step(&mut link);
    }
    assert_eq!(
        link.requests, 1,
        "one request, no planner to re-send to yet"
    );
    link.alive = Some(1);
    agent.step(&mut link);
    assert_eq!(link.requests, 2, "re-sent on the tick the planner came up");
    for _ in 0..30 {
        agent.step(&mut link);
    }
    assert_eq!(link.requests, 2, "then the backoff again");
    assert!(agent.agent().waiting());
}

/// A segmenter that counts the frames it sees.
#[derive(Debug)]
struct Counting {
    inner: proact_edge::perception::segment::SimSegmenter,
    frames: std::sync::Arc<std::sync::atomic::AtomicUsize>,
}

impl proact_edge::perception::segment::Segmenter for Counting {
    fn segment(
        &mut self,
        frame: &proact_edge::perception::segment::FrameView<'_>,
    ) -> Result<
        Vec<proact_edge::perception::segment::Detection>,
        proact_edge::perception::segment::SegmentError,
    > {
        self.frames
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        self.inner.segment(frame)
    }
}

#[test]
fn the_next_episode_keeps_the_configured_segmenter() {
    // Fleets and soaks run episode after episode on one rig: every one
    // must see through the configured segmenter (an ONNX session, a noisy
    // detector), not a default one.
    use proact_edge::perception::segment::{ErrorModel, SimSegmenter};
    use std::sync::atomic::{AtomicUsize, Ordering};
    let frames = std::sync::Arc::new(AtomicUsize::new(0));
    let seg = Counting {
        inner: SimSegmenter::new(ErrorModel::default(), 60, 0),
        frames: frames.clone(),
    };
    let s1 = scenario("S1");
    let mut r = SimRig::new(
        config(MonitorMode::Continuous),
        RigConfig::default(),
        &s1,
        Box::new(seg),
    );
    assert!(r.run(&mut Instant::default()).success);
    let first = frames.load(Ordering::Relaxed);
    assert!(first > 10, "{first} frames");
    let mut r = r.next_episode(&scenario("S3"));
    let o = r.run(&mut Instant::default());
    assert!(o.success, "{o:?}");
    let second = frames.load(Ordering::Relaxed) - first;
    assert!(
        second > 10,
        "the second episode's frames went through the same segmenter ({second})"
    );
    assert_eq!(r.scenario().name, "S3");
}

#[test]
fn an_object_held_at_the_start_is_shown_to_the_camera_before_the_first_plan() {
    // The hand hides what it holds at the ready pose: the agent moves it
    // into view first (an executor state, on the simulated arm like any
    // motion), then asks for its first plan with the object as held.
    let text = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/scenarios/S1.toml"),
    )
    .expect("S1")
        + "\n[[object]]\nkind = \"tennis_ball\"\nat = \"gripper\"\n";
    let s = Scenario::parse(&text, std::path::Path::new("S1-held.toml")).expect("valid");
    let mut rig = rig(config(MonitorMode::Continuous), &s);
    let mut link = Instant::default();
    let o = rig.run(&mut link);
    assert!(o.success, "{o:?}");
    let asked_ms = link
        .events
        .iter()
        .find(|e| e.body.kind() == "replan_requested")
        .map(|e| e.stamp_ms)
        .expect("a request");
    assert!(
        asked_ms >= 300,
        "the arm moved to show the object before planning (asked at {asked_ms} ms)"
    );
    let first = link.first_plan().expect("a plan");
    // Held and seen: the first plan places it without picking it.
    assert!(
        matches!(first.first(), Some(proact_protocol::Action::Place { .. })),
        "{first:?}"
    );
}

/// The builtin planner, except that its first answer picks an object that
/// does not exist; requests kept.
#[derive(Default)]
struct FirstAnswerBad {
    inner: Instant,
    requests: Vec<PlanRequest>,
}

impl PlanLink for FirstAnswerBad {
    fn request(&mut self, req: &PlanRequest) {
        self.requests.push(req.clone());
        if self.requests.len() == 1 {
            self.inner.replies.push_back(proact_cloud::reply::planned(
                req,
                proact_cloud::reply::Answerer::BUILTIN,
                0.0,
                1,
                Ok(vec![proact_protocol::Action::Pick { object: 999 }]),
            ));
        } else {
            self.inner.request(req);
        }
    }
    fn poll(&mut self) -> Option<PlanReply> {
        self.inner.poll()
    }
    fn publish(&mut self, out: Outbound<'_>) {
        self.inner.publish(out);
    }
}

#[test]
fn a_failed_action_is_looked_at_again_before_the_replan() {
    let s = scenario("S1");
    let mut agent = rig(config(MonitorMode::Continuous), &s);
    let mut link = FirstAnswerBad::default();
    let outcome = agent.run(&mut link);
    assert!(outcome.success, "{outcome:?}");
    let failed = link
        .inner
        .events
        .iter()
        .find(|e| e.body.kind() == "action_failed")
        .expect("the bad pick failed");
    let replan = &link.requests[1];
    assert!(replan.failure.is_some(), "the replan carries the failure");
    // Not the estimate the failure came from: the state of a later frame,
    // after the full update the failure asked for (within a second).
    assert!(
        replan.state.stamp_ms > failed.stamp_ms && replan.state.stamp_ms <= failed.stamp_ms + 1000,
        "failed at {} ms, replan state of {} ms",
        failed.stamp_ms,
        replan.state.stamp_ms
    );
}

#[test]
fn an_object_added_during_the_last_actions_final_frames_is_sorted_before_the_end() {
    // S1's plan has eight actions; a ball appears as the last one ends.
    // The edge must look again before it judges the goal (found in a
    // generated scenario: the episode ended "reached" with the ball on the
    // table).
    let text = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/scenarios/S1.toml"),
    )
    .expect("S1")
        + "\n[[disturbance]]\nwhen = { action = 8, progress = 1.0 }\n\
           add = { kind = \"tennis_ball\", at = [0.62, 0.16] }\n";
    let s = Scenario::parse(&text, std::path::Path::new("S1-late.toml")).expect("valid");
    let mut agent = rig(config(MonitorMode::Continuous), &s);
    let mut link = Instant::default();
    let outcome = agent.run(&mut link);
    // The world's goal counts the ball: success means it was sorted.
    assert!(outcome.success, "{outcome:?}");
    assert_eq!(outcome.wasted_actions, 0, "{outcome:?}");
}

#[test]
fn an_object_added_behind_the_hand_during_the_last_place_is_seen_before_the_end() {
    // Generated scenario G7-0943: a sugar box added (and the goal changed)
    // as the last place ends, at a spot the hand over the green basket
    // hides from the camera. The episode ended there, "reached" as
    // perceived, the box never seen. The arm goes out of the camera's way
    // before the end look.
    let text = r#"
name = "G7-0943"
description = "3 objects, 3 baskets, 4 disturbances (generated)"
goal = { text = "Put the shape items into the white_basket, the food items into the red_basket.", assign = { "shape" = "white_basket", "food" = "red_basket" } }

[[container]]
id = "red_basket"
kind = "basket"
color = [200, 40, 40]
center = [0.397, -0.401]
size = [0.288, 0.234, 0.101]

[[container]]
id = "white_basket"
kind = "basket"
color = [235, 235, 235]
center = [0.382, 0.36]
size = [0.209, 0.225, 0.098]

[[container]]
id = "green_basket"
kind = "basket"
color = [50, 160, 70]
center = [0.672, -0.13]
size = [0.208, 0.233, 0.114]

[[object]]
kind = "mug"
at = [0.418, -0.02]
yaw_deg = -83

[[object]]
kind = "cube"
at = [0.508, 0.049]
yaw_deg = -102

[[object]]
kind = "cube"
at = [0.44, -0.145]
yaw_deg = 58

[[disturbance]]
when = { action = 3, progress = 0.88 }
goal = { text = "Put the shape items into the green_basket, the food items into the red_basket, every baseball into the red_basket.", assign = { "shape" = "green_basket", "food" = "red_basket", "baseball" = "red_basket" } }

[[disturbance]]
when = { action = 3, progress = 0.01 }
add = { kind = "cube", at = "green_basket", yaw_deg = 65 }

[[disturbance]]
when = { action = 6, progress = 0.94 }
goal = { text = "Put the shape items into the green_basket, the food items into the red_basket.", assign = { "shape" = "green_basket", "food" = "red_basket" } }

[[disturbance]]
when = { action = 6, progress = 0.94 }
add = { kind = "sugar_box", at = [0.341, -0.138], yaw_deg = -113 }
"#;
    let s = Scenario::parse(text, std::path::Path::new("behind-the-hand.toml")).expect("valid");
    let mut agent = rig(config(MonitorMode::Continuous), &s);
    let mut link = Instant::default();
    let outcome = agent.run(&mut link);
    // The world's goal counts the box: success means it was sorted.
    assert!(outcome.success, "{outcome:?}");
    assert_eq!(outcome.wasted_actions, 0, "{outcome:?}");
}

/// A model that reads the text of a goal the agent cannot check: it plans
/// with `meaning` (what the text says, as containers).
struct Reader {
    meaning: proact_protocol::Goal,
    inner: Instant,
}

impl PlanLink for Reader {
    fn request(&mut self, req: &PlanRequest) {
        let mut req = req.clone();
        req.goal = self.meaning.clone();
        self.inner.request(&req);
    }
    fn poll(&mut self) -> Option<PlanReply> {
        self.inner.poll()
    }
    fn publish(&mut self, out: Outbound<'_>) {
        self.inner.publish(out);
    }
}

#[test]
fn a_text_only_goal_ends_in_plan_completed_never_in_success() {
    let mut s = scenario("S1");
    let meaning = s.goal.clone();
    s.goal.assign = None;
    let mut rig = rig(config(MonitorMode::Continuous), &s);
    let mut link = Reader {
        meaning,
        inner: Instant::default(),
    };
    let o = rig.run(&mut link);
    let kinds: Vec<&str> = link.inner.events.iter().map(|e| e.body.kind()).collect();
    let done = kinds.iter().position(|k| *k == "plan_completed");
    assert!(done.is_some(), "{kinds:?}");
    assert_eq!(kinds.last(), Some(&"episode_finished"), "{kinds:?}");
    assert!(o.plan_completed && !o.success, "{o:?}");
    // The plan did run: every object is where the text says, yet nothing
    // called it a success (the simulator's truth cannot judge it either).
    assert_eq!(o.steps, 8, "{o:?}");
    assert!(!rig.world().goal_reached());
}

/// Plans every request at once, after checking it is one a planner would
/// take (it never names a container the state does not have).
struct Checked(Instant);

impl PlanLink for Checked {
    fn request(&mut self, req: &PlanRequest) {
        use proact_protocol::Validate as _;
        if let Err(e) = req.validate() {
            panic!("a request the planner would refuse was sent: {e}");
        }
        self.0.request(req);
    }
    fn poll(&mut self) -> Option<PlanReply> {
        self.0.poll()
    }
    fn publish(&mut self, out: Outbound<'_>) {
        self.0.publish(out);
    }
}

#[test]
fn a_goal_naming_a_basket_taken_away_holds_until_the_new_goal() {
    // Generated G1-0021: the red basket is taken away at 3.1 s and the
    // operator's new goal comes 2.8 s later. The goal in force names the
    // basket, so no plan can be asked for: the robot holds (goal_blocked)
    // instead of being refused three times and giving up.
    let text = r#"
name = "basket gone, goal later"
goal = { text = "Put everything into the red_basket.", assign = { "*" = "red_basket" } }

[[container]]
id = "red_basket"
kind = "basket"
color = [200, 40, 40]
center = [0.45, 0.3]
size = [0.24, 0.24, 0.1]

[[container]]
id = "white_basket"
kind = "basket"
color = [235, 235, 235]
center = [0.45, -0.3]
size = [0.24, 0.24, 0.1]

[[object]]
kind = "cube"
at = [0.6, 0.0]

[[object]]
kind = "banana"
at = [0.35, 0.05]

[[disturbance]]
when = { time_s = 3.1 }
remove = { container = "red_basket" }

[[disturbance]]
when = { time_s = 5.9 }
goal = { text = "Put everything into the white_basket.", assign = { "*" = "white_basket" } }
"#;
    let s = Scenario::parse(text, std::path::Path::new("gone.toml")).expect("valid");
    let mut rig = rig(config(MonitorMode::Continuous), &s);
    let mut link = Checked(Instant::default());
    let o = rig.run(&mut link);
    let events = &link.0.events;
    let kinds: Vec<&str> = events.iter().map(|e| e.body.kind()).collect();
    let blocked = kinds.iter().position(|k| *k == "goal_blocked");
    assert!(blocked.is_some(), "{kinds:?}");
    assert!(!kinds.contains(&"plan_failed"), "{kinds:?}");
    assert_eq!(kinds.iter().filter(|k| **k == "goal_blocked").count(), 1);
    // Nothing is asked between the block and the new goal.
    let goal_seen = events.iter().position(|e| {
        matches!(
            e.body,
            proact_protocol::EventBody::Disturbance {
                disturbance: proact_protocol::DisturbanceKind::GoalChanged,
                ..
            }
        )
    });
    let (Some(b), Some(g)) = (blocked, goal_seen) else {
        panic!("{kinds:?}");
    };
    assert!(b < g, "{kinds:?}");
    assert!(!kinds[b..g].contains(&"replan_requested"), "{kinds:?}");
    assert!(o.success, "{o:?}");
    assert!(rig.world().goal_reached());
}

#[test]
fn a_pick_waits_for_the_verdict_on_an_object_whose_place_looks_empty() {
    use proact_protocol::{Action, EventBody};
    // Generated G3-0005: an object taken away a moment before its pick
    // begins. Φ needs the removal timeout (1 s of an empty place) to report
    // it; the robot used to reach for it meanwhile — a wasted action. It
    // now holds off a pick whose object's place looks empty until
    // perception decides.
    let (object, label) = s1_pick(2);
    let s = s1_with(
        &format!("when = {{ action = 2, progress = 0.97 }}\nremove = {{ kind = \"{label}\" }}"),
        "S1-taken.toml",
    );
    let mut second = rig(config(MonitorMode::Continuous), &s);
    let mut link = Instant::default();
    let o = second.run(&mut link);
    let kinds: Vec<&str> = link.events.iter().map(|e| e.body.kind()).collect();
    assert!(o.success, "{o:?}\n{kinds:?}");
    assert_eq!(o.wasted_actions, 0, "reached for the {label}: {kinds:?}");
    assert_eq!(o.missed_detections, 0, "{o:?}");
    // It was never started on: the next pick after the removal is another.
    let picked = link.events.iter().any(|e| {
        matches!(&e.body, EventBody::ActionStarted { action: Action::Pick { object: p }, step, .. }
            if *p == object && *step == 3)
    });
    assert!(!picked, "{kinds:?}");
}

#[test]
fn a_bottle_hanging_from_the_fingertips_at_the_start_is_the_held_object() {
    // Generated G1-0017: the hand starts holding a mustard bottle whose
    // centre hangs 12 cm below the TCP (its box 3 cm below): farther than
    // the bottle's reach from its centre. It was tracked as a free object
    // in mid-air, the motion to show it collided with itself, then it was
    // "removed" and found again under a new ID (two false reports, a
    // wasted action).
    let text = r#"
name = "G1-0017"
description = "6 objects, 2 baskets, 0 disturbances (generated)"
goal = { text = "Put the shape items into the white_basket, the food items into the red_basket, every mug into the white_basket.", assign = { "shape" = "white_basket", "food" = "red_basket", "mug" = "white_basket" } }

[[container]]
id = "red_basket"
kind = "basket"
color = [200, 40, 40]
center = [0.662, 0.177]
size = [0.253, 0.234, 0.107]

[[container]]
id = "white_basket"
kind = "basket"
color = [235, 235, 235]
center = [0.63, -0.374]
size = [0.272, 0.202, 0.1]

[[object]]
kind = "sugar_box"
at = [0.37, -0.443]
yaw_deg = 129

[[object]]
kind = "mug"
at = [0.352, -0.054]
yaw_deg = -35

[[object]]
kind = "mustard_bottle"
at = [0.46, -0.129]
yaw_deg = 155

[[object]]
kind = "mustard_bottle"
at = "gripper"
yaw_deg = -33

[[object]]
kind = "tennis_ball"
at = [0.362, 0.545]
yaw_deg = -178

[[object]]
kind = "mustard_bottle"
at = [0.467, 0.212]
yaw_deg = 179
"#;
    let s = Scenario::parse(text, std::path::Path::new("G1-0017.toml")).expect("valid");
    let mut rig = rig(config(MonitorMode::Continuous), &s);
    let mut link = Instant::default();
    let o = rig.run(&mut link);
    let kinds: Vec<&str> = link.events.iter().map(|e| e.body.kind()).collect();
    assert!(o.success, "{o:?}\n{kinds:?}");
    assert_eq!(
        (o.false_detections, o.wasted_actions),
        (0, 0),
        "{o:?}\n{kinds:?}"
    );
}

#[test]
fn an_object_taken_from_the_hand_during_the_lift_is_not_carried_on_to_its_place() {
    use proact_protocol::{Action, EventBody};
    // Generated G7-0215: a person takes the object out of the hand as the
    // pick lifts it (83 % of the pick). The camera needs a moment to see
    // it gone; the place set off meanwhile with nothing in the hand — a
    // wasted action. The gripper says at once that it is empty: the pick
    // fails, and the new plan leaves the object out.
    let (object, label) = s1_pick(0);
    let s = s1_with(
        &format!("when = {{ action = 1, progress = 0.95 }}\nremove = {{ kind = \"{label}\" }}"),
        "S1-from-the-hand.toml",
    );
    let mut second = rig(config(MonitorMode::Continuous), &s);
    let mut link = Instant::default();
    let o = second.run(&mut link);
    let kinds: Vec<&str> = link.events.iter().map(|e| e.body.kind()).collect();
    assert!(o.success, "{o:?}\n{kinds:?}");
    assert_eq!(o.wasted_actions, 0, "carried the {label} on: {kinds:?}");
    let placed = link.events.iter().any(|e| {
        matches!(&e.body, EventBody::ActionStarted { action: Action::Place { object: p, .. }, .. }
            if *p == object)
    });
    assert!(!placed, "a place of the {label} began: {kinds:?}");
    let failed = link.events.iter().any(|e| {
        matches!(&e.body, EventBody::ActionFailed { action: Action::Pick { object: p }, reason, .. }
            if *p == object && reason.contains("no longer in the hand"))
    });
    assert!(failed, "{kinds:?}");
}

/// A robot whose hand body is `across` metres thick across the fingers
/// (the shipped FR3's is 6.3 cm): what a judge with another hand sees.
fn fr3_with_hand_across(across: f64) -> proact_model::robot::Robot {
    let mut r = proact_model::robot::Robot::fr3().clone();
    for p in r.parts.iter_mut().filter(|p| p.name == "hand") {
        for (_, s) in &mut p.shapes {
            if let proact_model::robot::Shape::Cuboid { half } = s {
                half.x = across / 2.0;
            }
        }
    }
    r
}

#[test]
fn the_contact_judge_fails_an_episode_whose_hand_touches_a_basket() {
    // S6: the planner's own hand (the shipped FR3) picks the cube out of the
    // red basket with no contact. Judged with a hand 30 cm across, the same
    // motions drive it into the basket's walls: contacts are counted, and
    // with sim.contacts_fail the episode has failed.
    let s6 = scenario("S6");
    let mut cfg = config(MonitorMode::Continuous);
    cfg.motion.hand = proact_edge::collision::HandModel::Described;
    let clean = rig(cfg.clone(), &s6).run(&mut Instant::default());
    assert!(clean.success, "{clean:?}");
    assert_eq!(clean.contacts, 0, "{:?}", clean.contact_pairs);
    let judged = |fail: bool| {
        let rc = RigConfig {
            judge_robot: Some(std::sync::Arc::new(fr3_with_hand_across(0.30))),
            contacts_fail: fail,
            ..RigConfig::default()
        };
        SimRig::new(cfg.clone(), rc, &s6, SimRig::perfect_detector(0)).run(&mut Instant::default())
    };
    let reported = judged(false);
    assert!(reported.contacts > 0, "{reported:?}");
    assert!(
        reported
            .contact_pairs
            .keys()
            .any(|p| p.starts_with("hand/")),
        "{:?}",
        reported.contact_pairs
    );
    assert!(reported.success, "contacts reported, not failing");
    let failed = judged(true);
    assert_eq!(failed.contacts, reported.contacts);
    assert!(!failed.success, "a contact fails the episode");
}
