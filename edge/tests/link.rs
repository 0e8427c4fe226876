//! The edge agent and a planner over real Zenoh sessions on loopback: the
//! agent's requests go out as `get`s through `ZenohLink`; a test planner
//! holds the first request back until the second arrives, answers the
//! second, then the first. The agent adopts only the reply to its newest
//! request and ignores the stale one.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use proact_edge::agent::{AgentConfig, Outbound, PlanLink};
use proact_edge::link::ZenohLink;
use proact_edge::monitor::MonitorMode;
use proact_edge::motion::MotionParams;
use proact_edge::perception::augment::Encoding;
use proact_edge::perception::estimator::EstimatorParams;
use proact_edge::runner::Cell;
use proact_edge::sim::{RigConfig, SimRig};
use proact_model::camera::Camera;
use proact_protocol::{
    Event, EventBody, KeySpace, PlanReply, PlanRequest, RobotId, Strategy, decode, encode,
};
use proact_sim::scenario::Scenario;

#[allow(dead_code)]
mod common;
use common::{free_port, peer_config as config};

/// Keeps the events while passing everything to the Zenoh link.
struct Recording {
    inner: ZenohLink,
    events: Arc<Mutex<Vec<Event>>>,
}

impl PlanLink for Recording {
    fn request(&mut self, req: &PlanRequest) {
        self.inner.request(req);
    }
    fn poll(&mut self) -> Option<PlanReply> {
        self.inner.poll()
    }
    fn publish(&mut self, out: Outbound<'_>) {
        if let Outbound::Event(e) = out {
            self.events.lock().expect("lock").push(e.clone());
        }
        self.inner.publish(out);
    }
}

fn reply_to(req: &PlanRequest) -> PlanReply {
    let by = proact_cloud::reply::Answerer {
        backend: "test",
        model: None,
    };
    let plan = proact_cloud::builtin::plan(&req.state, &req.goal).expect("plannable");
    proact_cloud::reply::planned(req, by, 1.0, 1, Ok(plan))
}

#[test]
fn a_stale_reply_is_ignored_and_the_newest_adopted() {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let keys = KeySpace::new("proact").expect("prefix");
    let robot = RobotId::new("r1").expect("id");

    // The test planner: holds seq 1 until seq 2 comes, then answers 2, then 1.
    let planner = rt.block_on(async {
        tokio::time::timeout(
            Duration::from_secs(10),
            zenoh::open(config(&endpoint, true)),
        )
        .await
        .expect("in time")
        .expect("planner session")
    });
    let queryable = rt
        .block_on(async {
            planner
                .declare_queryable(keys.planner_plan_queryable())
                .complete(true)
                .await
        })
        .expect("queryable");
    let token = rt
        .block_on(async {
            planner
                .liveliness()
                .declare_token(
                    keys.planner_alive(
                        &proact_protocol::InstanceId::new("test-planner").expect("id"),
                    ),
                )
                .await
        })
        .expect("token");
    let answered = Arc::new(Mutex::new(Vec::<u64>::new()));
    let order = answered.clone();
    rt.spawn(async move {
        let mut held: Option<(zenoh::query::Query, PlanRequest)> = None;
        while let Ok(q) = queryable.recv_async().await {
            let Some(payload) = q.payload() else { continue };
            let Ok(req) = decode::<PlanRequest>(&payload.to_bytes()) else {
                continue;
            };
            if req.seq == 1 && held.is_none() {
                held = Some((q, req));
                continue;
            }
            let key = q.key_expr().clone();
            let _ = q
                .reply(key, encode(&reply_to(&req)).expect("encodes"))
                .await;
            order.lock().expect("lock").push(req.seq);
            if let Some((old, old_req)) = held.take() {
                let key = old.key_expr().clone();
                let _ = old
                    .reply(key, encode(&reply_to(&old_req)).expect("encodes"))
                    .await;
                order.lock().expect("lock").push(old_req.seq);
            }
        }
    });

    // The edge: S1 plus an apple that appears while the first plan is out.
    let edge = rt.block_on(async {
        tokio::time::timeout(
            Duration::from_secs(10),
            zenoh::open(config(&endpoint, false)),
        )
        .await
        .expect("in time")
        .expect("edge session")
    });
    std::thread::sleep(Duration::from_millis(300));
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/scenarios/S1.toml");
    let text = std::fs::read_to_string(&p).expect("S1")
        + "\n[[disturbance]]\nwhen = { time_s = 0.5 }\nadd = { kind = \"apple\", at = [0.66, 0.18] }\n";
    let scenario = Scenario::parse(&text, &p).expect("valid");
    let cfg = AgentConfig {
        robot: robot.clone(),
        monitor: MonitorMode::Continuous,
        relevance_filter: false,
        strategy: Strategy::Proact,
        perception: EstimatorParams::default(),
        motion: MotionParams::default(),
        camera: Camera::default_tabletop(),
        tick_hz: 30.0,
        image: Encoding::Jpeg { quality: 70 },
        retry: (5.0, 10.0),
        planner_timeout_s: 60.0,
        state_every: 3,
        image_every: 30,
        max_time_s: 300.0,
    };
    let events = Arc::new(Mutex::new(Vec::new()));
    let mut link = Recording {
        inner: ZenohLink::spawn(rt.handle(), edge.clone(), keys, robot, 64),
        events: events.clone(),
    };
    let seen = Instant::now();
    while link.inner.planners_alive() == 0 {
        assert!(
            seen.elapsed() < Duration::from_secs(10),
            "the planner's liveliness token is seen"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut rig = SimRig::new(
        cfg,
        RigConfig::default(),
        &scenario,
        SimRig::perfect_detector(0),
    );
    rig.start(&mut link);
    let deadline = Instant::now() + Duration::from_secs(120);
    while !rig.agent().finished() {
        assert!(Instant::now() < deadline, "the episode ends in time");
        rig.step(&mut link);
        if rig.agent().waiting() {
            std::thread::sleep(Duration::from_millis(3));
        }
    }
    let outcome = rig.outcome();
    assert!(outcome.success, "{outcome:?}");
    let events = events.lock().expect("lock").clone();
    let adopted: Vec<u64> = events
        .iter()
        .filter_map(|e| match &e.body {
            EventBody::PlanAdopted { seq, .. } => Some(*seq),
            _ => None,
        })
        .collect();
    let ignored: Vec<(u64, u64)> = events
        .iter()
        .filter_map(|e| match &e.body {
            EventBody::ReplyIgnored {
                seq, newest_seq, ..
            } => Some((*seq, *newest_seq)),
            _ => None,
        })
        .collect();
    assert_eq!(
        answered.lock().expect("lock")[..2],
        [2, 1],
        "the planner answered 2 first, then 1"
    );
    assert_eq!(
        adopted.first(),
        Some(&2),
        "the first plan adopted is the newest: {adopted:?}"
    );
    assert!(
        !adopted.contains(&1),
        "the stale plan is never adopted: {adopted:?}"
    );
    assert!(
        ignored.contains(&(1, 2)),
        "the stale reply is reported: {ignored:?}"
    );
    // The planner goes away: its token with it.
    drop(token);
    let gone = Instant::now();
    while link.inner.planners_alive() != 0 {
        assert!(
            gone.elapsed() < Duration::from_secs(10),
            "the planner's departure is seen"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    link.inner.stop();
    rt.block_on(async {
        let _ = edge.close().await;
        let _ = planner.close().await;
    });
}
