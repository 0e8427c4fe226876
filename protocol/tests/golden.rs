//! Hand-written JSON files in `tests/data/` decode to the values they mean,
//! and every message survives encode → decode unchanged.

use std::collections::BTreeMap;

use proact_protocol::*;

fn data(name: &str) -> Vec<u8> {
    let path = format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn golden<M: Message + PartialEq + std::fmt::Debug>(name: &str) -> M {
    let msg: M = decode(&data(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
    let again: M = decode(&encode(&msg).expect("encodes")).expect("re-decodes");
    assert_eq!(msg, again, "{name} round trip");
    msg
}

fn rid(s: &str) -> RobotId {
    RobotId::new(s).expect("robot id")
}

fn cid(s: &str) -> ContainerId {
    ContainerId::new(s).expect("container id")
}

fn sort_goal() -> Goal {
    Goal {
        v: V1,
        text:
            "Sort the objects: shape items into the red_basket, food items into the white_basket."
                .into(),
        assign: Some(BTreeMap::from([
            ("shape".into(), cid("red_basket")),
            ("food".into(), cid("white_basket")),
        ])),
    }
}

fn baskets() -> Vec<Container> {
    vec![
        Container {
            id: cid("red_basket"),
            label: "basket".into(),
            min: [0.32, 0.29, 0.0],
            max: [0.58, 0.51, 0.1],
        },
        Container {
            id: cid("white_basket"),
            label: "basket".into(),
            min: [0.32, -0.51, 0.0],
            max: [0.58, -0.29, 0.1],
        },
    ]
}

#[test]
#[allow(clippy::approx_constant)] // 0.7071068 is the literal in the golden file
fn env_state() {
    let s: EnvState = golden("env_state.json");
    assert_eq!(
        s,
        EnvState {
            v: V1,
            robot: rid("r1"),
            seq: 42,
            stamp_ms: 12500,
            objects: vec![
                Object {
                    id: 1,
                    label: "tennis_ball".into(),
                    pose: Pose::at([0.35, 0.05, 0.033]),
                    location: Location::Table,
                    confidence: 0.93,
                    category: None,
                },
                Object {
                    id: 2,
                    label: "banana".into(),
                    pose: Pose {
                        p: [0.42, 0.0, 0.3],
                        q: [0.0, 0.0, 0.7071068, 0.7071068],
                    },
                    location: Location::Gripper,
                    confidence: 0.88,
                    category: None,
                },
                Object {
                    id: 3,
                    label: "cube".into(),
                    pose: Pose::at([0.45, 0.4, 0.055]),
                    location: Location::Container(cid("red_basket")),
                    confidence: 1.0,
                    category: None,
                },
            ],
            containers: baskets(),
            gripper: Gripper { holding: Some(2) },
        }
    );
    assert!(
        s.container("red_basket")
            .is_some_and(|c| c.contains(s.objects[2].pose.p))
    );
}

#[test]
fn goals() {
    let g: Goal = golden("goal.json");
    assert_eq!(g, sort_goal());
    assert_eq!(g.target_for("shape"), Some(&cid("red_basket")));
    assert_eq!(g.target_for("toy"), None);
    let t: Goal = golden("goal_text_only.json");
    assert_eq!(t, Goal::new("Put the fruit away."));
    assert_eq!(t.target_for("food"), None);
}

#[test]
fn plan() {
    let p: Plan = golden("plan.json");
    assert_eq!(
        p,
        Plan {
            v: V1,
            robot: rid("r1"),
            seq: 3,
            actions: vec![
                Action::Place {
                    object: 2,
                    target: cid("white_basket")
                },
                Action::Pick { object: 1 },
                Action::Place {
                    object: 1,
                    target: cid("red_basket")
                },
            ],
        }
    );
    assert_eq!(p.actions[0].to_string(), "place(2, white_basket)");
    assert_eq!(p.actions[1].to_string(), "pick(1)");
}

#[test]
fn plan_request() {
    let r: PlanRequest = golden("plan_request.json");
    assert_eq!(r.robot, rid("r1"));
    assert_eq!(r.request_id, "r1-0003");
    assert_eq!(r.seq, 3);
    assert_eq!(r.reason, Reason::Replan);
    assert_eq!(
        r.disturbances,
        vec![
            Disturbance {
                kind: DisturbanceKind::ObjectAdded,
                object: Some(3),
                container: None,
            },
            Disturbance {
                kind: DisturbanceKind::ObjectRemoved,
                object: Some(4),
                container: None,
            },
        ]
    );
    assert_eq!(r.goal, sort_goal());
    assert_eq!(r.state.containers, baskets());
    assert_eq!(r.state.gripper.holding, None);
    let image = r.image.as_ref().expect("image");
    assert_eq!(image.encoding, ImageEncoding::Png);
    assert_eq!(image.data.0, b"\x89PNG\r\n\x1a\n");
    assert_eq!(r.done.len(), 2);
    assert_eq!(r.strategy, Some(Strategy::Proact));
    assert_eq!(r.deadline_ms, Some(30000));
    assert_eq!(r.failure, None);
}

#[test]
fn plan_replies() {
    let ok: PlanReply = golden("plan_reply_ok.json");
    assert_eq!(ok.status, ReplyStatus::Ok);
    assert_eq!(
        ok.plan,
        vec![
            Action::Pick { object: 3 },
            Action::Place {
                object: 3,
                target: cid("red_basket")
            }
        ]
    );
    assert_eq!(
        (ok.backend.as_str(), ok.model, ok.attempts),
        ("builtin", None, 1)
    );
    assert!((ok.latency_ms - 0.42).abs() < 1e-12);

    let err: PlanReply = golden("plan_reply_error.json");
    assert_eq!(err.status, ReplyStatus::Error);
    assert_eq!(
        err.error,
        Some(ReplyError {
            code: ErrorCode::InvalidPlan,
            message: "attempt 3: object 9 is not in the state".into(),
            retry_after_ms: None,
        })
    );
    assert_eq!(err.model.as_deref(), Some("gpt-4o"));

    let sup: PlanReply = golden("plan_reply_superseded.json");
    assert_eq!(
        (sup.status, sup.seq, sup.attempts),
        (ReplyStatus::Superseded, 2, 0)
    );
}

#[test]
fn events() {
    let d: Event = golden("event_disturbance.json");
    assert_eq!(
        d,
        Event {
            v: V1,
            robot: rid("r1"),
            stamp_ms: 8000,
            body: EventBody::Disturbance {
                disturbance: DisturbanceKind::ObjectRemoved,
                object: Some(4),
                container: None,
            },
        }
    );
    assert_eq!(d.body.kind(), "disturbance");
    let s: Event = golden("event_action_started.json");
    assert_eq!(
        s.body,
        EventBody::ActionStarted {
            step: 3,
            action: Action::Place {
                object: 1,
                target: cid("red_basket")
            },
            motion_ms: None,
        }
    );
    let f: Event = golden("event_episode_finished.json");
    assert_eq!(
        f.body,
        EventBody::EpisodeFinished {
            success: true,
            steps: 8,
            replans: 1,
            wasted_actions: 0
        }
    );
}

#[test]
fn stats() {
    let s: Stats = golden("stats.json");
    assert_eq!(s.instance, InstanceId::new("planner-a").expect("id"));
    assert_eq!((s.requests, s.superseded, s.robots), (10, 2, 3));
    assert_eq!(
        s.latency_ms,
        Some(Latency {
            p50: 0.3,
            p99: 1.2,
            max: 1.4
        })
    );
}

#[test]
fn every_event_kind_round_trips() {
    let a = Action::Pick { object: 1 };
    let bodies = vec![
        EventBody::EpisodeStarted {
            scenario: Some("S7".into()),
            goal: sort_goal(),
        },
        EventBody::Disturbance {
            disturbance: DisturbanceKind::GoalChanged,
            object: None,
            container: None,
        },
        EventBody::ReplanRequested {
            request_id: "r1-1".into(),
            seq: 1,
            reason: Reason::Initial,
            disturbances: vec![],
        },
        EventBody::PlanAdopted {
            seq: 1,
            actions: vec![a.clone()],
            backend: "builtin".into(),
            latency_ms: 0.2,
        },
        EventBody::ReplyIgnored {
            seq: 1,
            newest_seq: 2,
            status: ReplyStatus::Ok,
        },
        EventBody::PlanFailed {
            seq: 2,
            code: ErrorCode::Overloaded,
            message: String::new(),
        },
        EventBody::PlannerUnreachable {
            seq: 2,
            waited_ms: 5000,
        },
        EventBody::ActionStarted {
            step: 1,
            action: a.clone(),
            motion_ms: Some(5400),
        },
        EventBody::ActionFinished {
            step: 1,
            action: a.clone(),
        },
        EventBody::ActionAborted {
            step: 2,
            action: a.clone(),
            reason: "target container removed".into(),
        },
        EventBody::ActionFailed {
            step: 2,
            action: a,
            reason: "no IK solution".into(),
        },
        EventBody::EpisodeFinished {
            success: false,
            steps: 3,
            replans: 2,
            wasted_actions: 1,
        },
    ];
    for body in bodies {
        let kind = body.kind();
        let e = Event {
            v: V1,
            robot: rid("r1"),
            stamp_ms: 5,
            body,
        };
        let bytes = encode(&e).expect("encodes");
        let json: serde_json::Value = serde_json::from_slice(&bytes).expect("json");
        assert_eq!(json["kind"], kind, "kind field of {kind}");
        assert_eq!(json["v"], 1);
        assert_eq!(decode::<Event>(&bytes).expect("decodes"), e);
    }
}

#[test]
fn encode_refuses_invalid_messages() {
    let mut s: EnvState = decode(&data("env_state.json")).expect("golden");
    s.objects[0].pose.p[0] = f64::NAN;
    let err = encode(&s).expect_err("NaN must not be encoded");
    assert_eq!(err.field, "objects[0].pose.p[0]");
}
