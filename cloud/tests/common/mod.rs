//! Fixtures shared by the planner's tests.
#![allow(dead_code)]

use std::collections::BTreeMap;

use proact_protocol::{
    Action, Base64Bytes, Container, ContainerId, Disturbance, DisturbanceKind, EnvState, Goal,
    Gripper, ImageData, ImageEncoding, Location, Object, PlanRequest, Pose, Reason, RobotId,
    Strategy, V1,
};

pub fn cid(s: &str) -> ContainerId {
    ContainerId::new(s).expect("valid container id")
}

/// A state with the paper's two baskets and `objects` as (id, label, location).
pub fn state(objects: &[(u32, &str, &str)]) -> EnvState {
    let mut holding = None;
    EnvState {
        v: V1,
        robot: RobotId::new("r1").expect("valid"),
        seq: 7,
        stamp_ms: 4200,
        objects: objects
            .iter()
            .enumerate()
            .map(|(i, &(id, label, loc))| Object {
                id,
                label: label.into(),
                pose: Pose::at([0.30 + 0.05 * i as f64, -0.1 + 0.04 * i as f64, 0.03]),
                location: match loc {
                    "table" => Location::Table,
                    "gripper" => {
                        holding = Some(id);
                        Location::Gripper
                    }
                    c => Location::Container(cid(c)),
                },
                confidence: 0.95,
            })
            .collect(),
        containers: vec![
            Container {
                id: cid("red_basket"),
                label: "basket".into(),
                min: [0.329, 0.37, 0.0],
                max: [0.59, 0.6, 0.1],
            },
            Container {
                id: cid("white_basket"),
                label: "basket".into(),
                min: [0.329, -0.6, 0.0],
                max: [0.59, -0.37, 0.1],
            },
        ],
        gripper: Gripper { holding },
    }
}

pub fn sort_goal() -> Goal {
    Goal {
        v: V1,
        text: "Sort out objects to shape or kitchen items: shape items into the red_basket, \
               food items into the white_basket."
            .into(),
        assign: Some(BTreeMap::from([
            ("shape".into(), cid("red_basket")),
            ("food".into(), cid("white_basket")),
        ])),
    }
}

pub fn request(state: EnvState, reason: Reason, strategy: Strategy) -> PlanRequest {
    PlanRequest {
        v: V1,
        robot: state.robot.clone(),
        request_id: "r1-0001".into(),
        seq: 1,
        reason,
        disturbances: vec![],
        goal: sort_goal(),
        state,
        image: Some(ImageData {
            encoding: ImageEncoding::Jpeg,
            data: Base64Bytes(vec![0xff, 0xd8, 0xff, 0xd9]),
        }),
        done: vec![],
        strategy: Some(strategy),
        deadline_ms: None,
        failure: None,
    }
}

/// The S2 moment: a second cube was added while sorting; the first cube and
/// nothing else is in the red basket.
pub fn s2_replan(strategy: Strategy) -> PlanRequest {
    let s = state(&[
        (1, "cube", "red_basket"),
        (2, "banana", "table"),
        (3, "tennis_ball", "table"),
        (4, "mustard_bottle", "table"),
        (5, "cube", "table"),
    ]);
    let mut r = request(s, Reason::Replan, strategy);
    r.seq = 2;
    r.request_id = "r1-0002".into();
    r.disturbances = vec![Disturbance {
        kind: DisturbanceKind::ObjectAdded,
        object: Some(5),
    }];
    r.done = vec![
        Action::Pick { object: 1 },
        Action::Place {
            object: 1,
            target: cid("red_basket"),
        },
    ];
    r
}
