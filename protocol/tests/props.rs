//! Property tests: `decode` never panics, whatever the bytes; generated valid
//! messages survive encode → decode unchanged.

use proact_protocol::{
    Action, Container, ContainerId, EnvState, Event, Goal, Gripper, Location, Object, Plan,
    PlanReply, PlanRequest, Pose, RobotId, Stats, V1, decode, encode,
};
use proptest::prelude::*;

fn golden_bytes() -> Vec<Vec<u8>> {
    let dir = format!("{}/tests/data", env!("CARGO_MANIFEST_DIR"));
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .expect("data dir")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    files.sort();
    files
        .iter()
        .map(|p| std::fs::read(p).expect("read golden"))
        .collect()
}

/// Runs every decoder over `bytes`; any outcome but a panic is fine.
fn decode_all(bytes: &[u8]) {
    let _ = decode::<EnvState>(bytes);
    let _ = decode::<Goal>(bytes);
    let _ = decode::<Plan>(bytes);
    let _ = decode::<PlanRequest>(bytes);
    let _ = decode::<PlanReply>(bytes);
    let _ = decode::<Event>(bytes);
    let _ = decode::<Stats>(bytes);
}

fn action() -> impl Strategy<Value = Action> {
    prop_oneof![
        (0u32..20).prop_map(|object| Action::Pick { object }),
        (
            0u32..20,
            prop::sample::select(vec!["red_basket", "white_basket"])
        )
            .prop_map(|(object, t)| Action::Place {
                object,
                target: ContainerId::new(t).expect("valid")
            }),
    ]
}

fn unit_quaternion() -> impl Strategy<Value = [f64; 4]> {
    (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0, 0.1f64..1.0).prop_map(|(x, y, z, w)| {
        let n = (x * x + y * y + z * z + w * w).sqrt();
        [x / n, y / n, z / n, w / n]
    })
}

fn env_state() -> impl Strategy<Value = EnvState> {
    let object = (
        prop::sample::select(vec!["cube", "banana", "tennis_ball", "mug"]),
        prop::array::uniform3(-1.0f64..1.0),
        unit_quaternion(),
        prop::sample::select(vec!["table", "red_basket", "white_basket"]),
        0.0f32..=1.0,
    );
    (
        prop::collection::vec(object, 0..8),
        any::<u64>(),
        any::<u64>(),
        any::<bool>(),
    )
        .prop_map(|(objects, seq, stamp_ms, hold_first)| {
            let mut objects: Vec<Object> = objects
                .into_iter()
                .enumerate()
                .map(|(i, (label, p, q, loc, confidence))| Object {
                    id: i as u32 + 1,
                    label: label.into(),
                    pose: Pose { p, q },
                    location: match loc {
                        "table" => Location::Table,
                        c => Location::Container(ContainerId::new(c).expect("valid")),
                    },
                    confidence,
                    category: (i % 3 == 2).then(|| "lab_kind".to_owned()),
                })
                .collect();
            let holding = match objects.first_mut() {
                Some(o) if hold_first => {
                    o.location = Location::Gripper;
                    Some(o.id)
                }
                _ => None,
            };
            EnvState {
                v: V1,
                robot: RobotId::new("r1").expect("valid"),
                seq,
                stamp_ms,
                objects,
                containers: ["red_basket", "white_basket"]
                    .iter()
                    .enumerate()
                    .map(|(i, id)| Container {
                        id: ContainerId::new(*id).expect("valid"),
                        label: "basket".into(),
                        min: [0.3, i as f64 - 0.5, 0.0],
                        max: [0.6, i as f64 - 0.3, 0.1],
                    })
                    .collect(),
                gripper: Gripper { holding },
            }
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    #[test]
    fn decode_never_panics_on_arbitrary_bytes(bytes in prop::collection::vec(any::<u8>(), 0..512)) {
        decode_all(&bytes);
    }

    #[test]
    fn decode_never_panics_on_mutated_messages(
        which in any::<prop::sample::Index>(),
        edits in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8),
        cut in any::<prop::sample::Index>(),
    ) {
        let all = golden_bytes();
        let mut bytes = which.get(&all).clone();
        for (at, b) in edits {
            let i = at.index(bytes.len());
            bytes[i] = b;
        }
        decode_all(&bytes);
        let end = cut.index(bytes.len() + 1);
        decode_all(&bytes[..end]);
    }

    #[test]
    fn env_states_round_trip(s in env_state()) {
        let bytes = encode(&s).expect("valid states encode");
        prop_assert_eq!(decode::<EnvState>(&bytes).expect("and decode"), s);
    }

    #[test]
    fn plans_round_trip(actions in prop::collection::vec(action(), 0..40), seq in any::<u64>()) {
        let p = Plan { v: V1, robot: RobotId::new("robot-7").expect("valid"), seq, actions };
        let bytes = encode(&p).expect("encodes");
        prop_assert_eq!(decode::<Plan>(&bytes).expect("decodes"), p);
    }

    #[test]
    fn robot_ids_parse_iff_they_match_the_contract_pattern(s in "\\PC{0,70}") {
        let expected = !s.is_empty()
            && s.len() <= 64
            && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        prop_assert_eq!(RobotId::new(s.as_str()).is_ok(), expected);
    }
}
