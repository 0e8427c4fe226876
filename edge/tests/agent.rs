//! The edge agent's closed loop on the simulator with the builtin planner
//! in process (the Zenoh path is tested in `link.rs`): every scenario
//! reaches its goal, and the monitor modes differ where the paper says.

use std::collections::VecDeque;
use std::path::PathBuf;

use proact_edge::agent::{Agent, AgentConfig, Outbound, PlanLink};
use proact_edge::monitor::MonitorMode;
use proact_edge::motion::MotionParams;
use proact_edge::perception::augment::Encoding;
use proact_edge::perception::estimator::EstimatorParams;
use proact_protocol::{Event, PlanReply, PlanRequest, ReplyStatus, RobotId, Strategy, V1};
use proact_sim::camera::Camera;
use proact_sim::scenario::Scenario;

fn scenario(name: &str) -> Scenario {
    let p =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../config/scenarios/{name}.toml"));
    Scenario::load(&p).expect("valid scenario")
}

/// The builtin planner answering at once; events kept.
#[derive(Default)]
struct Instant {
    replies: VecDeque<PlanReply>,
    events: Vec<Event>,
}

impl PlanLink for Instant {
    fn request(&mut self, req: &PlanRequest) {
        let plan = proact_cloud::builtin::plan(&req.state, &req.goal).expect("plannable");
        self.replies.push_back(PlanReply {
            v: V1,
            robot: req.robot.clone(),
            request_id: req.request_id.clone(),
            seq: req.seq,
            status: ReplyStatus::Ok,
            plan,
            backend: "builtin".into(),
            model: None,
            latency_ms: 0.0,
            attempts: 1,
            error: None,
        });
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

fn config(mode: MonitorMode) -> AgentConfig {
    AgentConfig {
        robot: RobotId::new("r1").expect("id"),
        monitor: mode,
        relevance_filter: false,
        strategy: Strategy::Proact,
        perception: EstimatorParams::default(),
        motion: MotionParams::default(),
        camera: Camera::default_tabletop(),
        tick_hz: 30.0,
        depth_noise_m: 0.0,
        seed: 0,
        image: Encoding::Jpeg { quality: 80 },
        retry: (0.25, 4.0),
        planner_timeout_s: 30.0,
        state_every: 3,
        image_every: 1_000_000,
        max_time_s: 300.0,
    }
}

#[test]
fn continuous_monitoring_sorts_every_scenario_without_waste() {
    for name in ["S1", "S2", "S3", "S4", "S5", "S6", "S7"] {
        let s = scenario(name);
        let mut agent = Agent::new(config(MonitorMode::Continuous), &s);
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
            let first = link.events.iter().find_map(|e| match &e.body {
                proact_protocol::EventBody::PlanAdopted { actions, .. } => Some(actions.clone()),
                _ => None,
            });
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
        let mut agent = Agent::new(config(mode), &s);
        let mut link = Instant::default();
        let o = agent.run(&mut link);
        eprintln!("{mode}: {o:?}");
        assert!(o.success, "{mode}: {o:?}");
        assert!(o.wasted_actions >= 1, "{mode} wastes an action: {o:?}");
    }
    let mut agent = Agent::new(config(MonitorMode::PreAction), &s);
    let o = agent.run(&mut Instant::default());
    assert!(o.success, "pre-action: {o:?}");
}
