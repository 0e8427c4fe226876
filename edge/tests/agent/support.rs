//! What the closed-loop agent tests share: scenarios, the agent's
//! configuration, a rig around it, and the builtin planner answering at
//! once.
use std::collections::VecDeque;
use std::path::PathBuf;

use proact_edge::agent::{AgentConfig, Outbound, PlanLink};
use proact_edge::monitor::MonitorMode;
use proact_edge::motion::MotionParams;
use proact_edge::perception::augment::Encoding;
use proact_edge::perception::estimator::EstimatorParams;
use proact_edge::sim::{RigConfig, SimRig};
use proact_model::camera::Camera;
use proact_protocol::{Event, PlanReply, PlanRequest, RobotId, Strategy};
use proact_sim::scenario::Scenario;

pub fn scenario(name: &str) -> Scenario {
    let p =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../config/scenarios/{name}.toml"));
    Scenario::load(&p).expect("valid scenario")
}

/// The object of S1's first plan's action `index`, a pick, and its label,
/// as a clean run plans and tracks them.
pub fn s1_pick(index: usize) -> (u32, String) {
    use proact_protocol::Action;
    let mut first = rig(config(MonitorMode::Continuous), &scenario("S1"));
    let mut link = Instant::default();
    assert!(first.run(&mut link).success);
    let plan = link.first_plan().expect("a plan");
    let Some(Action::Pick { object }) = plan.get(index) else {
        panic!("action {} is a pick: {plan:?}", index + 1);
    };
    let label = first
        .agent()
        .latest_state()
        .and_then(|st| st.object(*object))
        .map(|o| o.label.clone())
        .expect("tracked");
    (*object, label)
}

/// S1 with one more disturbance (its TOML body), named `name`.
pub fn s1_with(disturbance: &str, name: &str) -> Scenario {
    let text = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/scenarios/S1.toml"),
    )
    .expect("S1")
        + "\n[[disturbance]]\n"
        + disturbance
        + "\n";
    Scenario::parse(&text, std::path::Path::new(name)).expect("valid")
}

/// The builtin planner answering at once; events kept.
#[derive(Default)]
pub struct Instant {
    pub replies: VecDeque<PlanReply>,
    pub events: Vec<Event>,
}

impl Instant {
    /// The actions of the first plan the agent adopted, if any.
    pub fn first_plan(&self) -> Option<Vec<proact_protocol::Action>> {
        self.events.iter().find_map(|e| match &e.body {
            proact_protocol::EventBody::PlanAdopted { actions, .. } => Some(actions.clone()),
            _ => None,
        })
    }
}

impl PlanLink for Instant {
    fn request(&mut self, req: &PlanRequest) {
        let plan = proact_cloud::builtin::plan(&req.state, &req.goal).expect("plannable");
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

/// The scenario simulated around an agent with a perfect sim detector.
pub fn rig(cfg: AgentConfig, s: &Scenario) -> SimRig {
    SimRig::new(cfg, RigConfig::default(), s, SimRig::perfect_detector(0))
}

pub fn config(mode: MonitorMode) -> AgentConfig {
    AgentConfig {
        robot: RobotId::new("r1").expect("id"),
        monitor: mode,
        relevance_filter: false,
        strategy: Strategy::Proact,
        perception: EstimatorParams::default(),
        motion: MotionParams::default(),
        camera: Camera::default_tabletop(),
        tick_hz: 30.0,
        image: Encoding::Jpeg { quality: 80 },
        retry: (0.25, 4.0),
        planner_timeout_s: 30.0,
        state_every: 3,
        image_every: 1_000_000,
        max_time_s: 300.0,
    }
}
