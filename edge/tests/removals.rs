//! The state estimator's removals on rendered frames of simulated episodes:
//! an object or container reported gone only once its place is seen empty
//! for the removal timeout — never while the arm, the hand or a wall hides
//! it — and an object that left the hand believed only where a detection
//! confirms it. Identities are checked against the simulator's ground truth.

mod rig;

use std::path::PathBuf;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use proact_edge::perception::estimator::{EstimatorParams, Seen};
use proact_edge::perception::segment::ErrorModel;
use proact_model::{arm, objects};
use proact_sim::scenario::Scenario;
use proact_sim::world::Fired;
use rig::{Cmd, Rig, line, pick_place, place_only, scenario};

#[test]
fn s5_the_removed_ball_is_reported_after_the_timeout_and_occlusion_removes_nothing() {
    let params = EstimatorParams {
        removal_timeout_s: 0.5,
        ..EstimatorParams::default()
    };
    let mut rig = Rig::new(&scenario("S5"), params, ErrorModel::default());
    rig.idle(2);
    let ball = rig
        .est
        .tracks()
        .iter()
        .find(|t| t.label() == "tennis_ball")
        .map(|t| t.id)
        .expect("ball tracked");
    let mut q = rig.world.q;
    let place = place_only(&mut q, rig.bin("white_basket"));
    rig.run(&place, 1);
    rig.idle(30);
    let (gone, _) = *rig
        .fired
        .iter()
        .find(|(_, f)| matches!(f, Fired::Removed { .. }))
        .expect("the ball was removed");
    let reported = *rig.removed_at.get(&ball).expect("reported removed");
    let dt = (reported - gone) as f64 / 30.0;
    assert!(
        (0.5 - 1e-9..=0.5 + 2.0 / 30.0).contains(&dt),
        "removed {dt:.3} s after it went (timeout 0.5 s)"
    );
    assert_eq!(rig.removed_at.len(), 1, "only the ball");
}

#[test]
fn an_object_whose_camera_side_is_behind_a_basket_wall_is_reported_removed_from_its_top() {
    // The camera looks from the front of the table (x = 1.2 m, high); a
    // cube just behind a basket (robot side) shows its top but not its
    // front face, which the basket's wall hides. The removal test must
    // judge it from the top (found in a generated scenario: the grasp
    // closed on nothing four times, the removal never reported).
    let params = EstimatorParams {
        removal_timeout_s: 0.5,
        ..EstimatorParams::default()
    };
    let text = r#"
name = "behind-the-wall"
goal = { text = "Put the cubes into the red basket.", assign = { cube = "red_basket" } }
[[container]]
id = "red_basket"
kind = "basket"
color = [200, 40, 40]
center = [0.56, 0.0]
size = [0.26, 0.26, 0.114]
[[object]]
kind = "cube"
at = [0.35, 0.07]
yaw_deg = 99
[[object]]
kind = "cube"
at = [0.35, -0.35]
[[disturbance]]
when = { time_s = 0.5 }
remove = { object = 1 }
"#;
    let s = Scenario::parse(text, std::path::Path::new("behind-the-wall.toml")).expect("valid");
    let mut rig = Rig::new(&s, params, ErrorModel::default());
    rig.idle(45);
    let (gone, _) = *rig
        .fired
        .iter()
        .find(|(_, f)| matches!(f, Fired::Removed { uid: 1 }))
        .expect("the cube was removed");
    let cube = rig
        .ids
        .iter()
        .find(|(_, uid)| **uid == 1)
        .map(|(id, _)| *id)
        .expect("the cube behind the wall was tracked");
    let reported = *rig
        .removed_at
        .get(&cube)
        .expect("the cube behind the wall was reported removed");
    let dt = (reported - gone) as f64 / 30.0;
    assert!(
        (0.5 - 1e-9..=0.5 + 2.0 / 30.0).contains(&dt),
        "removed {dt:.3} s after it went (timeout 0.5 s)"
    );
    assert_eq!(rig.removed_at.len(), 1, "only that cube");
}

#[test]
fn a_container_taken_away_leaves_the_state_after_the_timeout_with_its_contents() {
    let params = EstimatorParams {
        removal_timeout_s: 0.5,
        ..EstimatorParams::default()
    };
    let text = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/scenarios/S3.toml"),
    )
    .expect("S3")
        + "\n[[disturbance]]\nwhen = { time_s = 0.5 }\nremove = { container = \"red_basket\" }\n";
    let s = Scenario::parse(&text, std::path::Path::new("S3-red.toml")).expect("valid");
    let mut rig = Rig::new(&s, params, ErrorModel::default());
    rig.idle(3);
    let inside: Vec<u32> = rig
        .est
        .state(&rig.robot, 0)
        .objects
        .iter()
        .filter(|o| {
            o.location
                .container()
                .is_some_and(|c| c.as_str() == "red_basket")
        })
        .map(|o| o.id)
        .collect();
    assert!(
        !inside.is_empty(),
        "S3 starts with shapes in the red basket"
    );
    rig.idle(60);
    let (gone, _) = rig
        .fired
        .iter()
        .find(|(_, f)| matches!(f, Fired::ContainerRemoved { .. }))
        .cloned()
        .expect("fired");
    let at = *rig
        .containers_removed_at
        .get("red_basket")
        .expect("reported removed");
    let dt = (at - gone) as f64 / 30.0;
    assert!(
        (0.5 - 1e-9..=0.5 + 2.0 / 30.0).contains(&dt),
        "removed {dt:.3} s after it went (timeout 0.5 s)"
    );
    assert_eq!(rig.containers_removed_at.len(), 1, "the white basket stays");
    let state = rig.est.state(&rig.robot, 0);
    assert_eq!(
        state
            .containers
            .iter()
            .map(|c| c.id.as_str())
            .collect::<Vec<_>>(),
        ["white_basket"]
    );
    for id in inside {
        assert!(rig.removed_at.contains_key(&id), "object {id} went with it");
    }
}

#[test]
fn an_object_hidden_by_the_hand_for_longer_than_the_timeout_is_kept() {
    let params = EstimatorParams {
        removal_timeout_s: 0.5,
        ..EstimatorParams::default()
    };
    let mut rig = Rig::new(&scenario("S1"), params, ErrorModel::default());
    rig.idle(2);
    let mut q = rig.world.q;
    // The hand between the camera and the ball, for three times the timeout.
    let ball = rig.centre_of("tennis_ball");
    let eye = Vector3::new(1.2, 0.0, 0.95);
    // The TCP is between the fingertips; the hand body is ~8 cm above it.
    let shield = ball + (eye - ball).normalize() * 0.18 - Vector3::new(0.0, 0.0, 0.08);
    let mut cmds = Vec::new();
    let from = arm::tcp(&q).translation.vector;
    line(&mut q, from, shield, &mut cmds);
    rig.run(&cmds, 1);
    rig.idle(45);
    let id = rig
        .est
        .tracks()
        .iter()
        .find(|t| t.label() == "tennis_ball")
        .expect("kept")
        .id;
    assert!(
        rig.occluded_frames.get(&id).copied().unwrap_or(0) > 30,
        "the hand hid it for a while: {:?}",
        rig.occluded_frames
    );
    assert!(rig.removed_at.is_empty(), "occlusion removed nothing");
    assert!(rig.containers_removed_at.is_empty(), "no container either");
    // The hand moves away: seen again under the same ID.
    let mut back = Vec::new();
    line(&mut q, shield, Vector3::new(0.45, 0.0, 0.45), &mut back);
    rig.run(&back, 2);
    rig.idle(3);
    let t = rig
        .est
        .tracks()
        .iter()
        .find(|t| t.id == id)
        .expect("same ID");
    assert_eq!(t.seen, Seen::Detected);
}

#[test]
fn an_object_put_down_where_a_wall_hides_it_is_kept() {
    // Generated scenario G7-0124: a banana put into a basket right behind
    // a mustard bottle (as the camera sees it). Believed only once a
    // detection confirmed it, it was removed a second after the release,
    // while the arm went out of the camera's way. Here it lies along the
    // basket's near wall, which hides it. Put down by the hand opening (the
    // agent says so), it is kept while hidden; taken from the hand there,
    // it leaves the state (as in the next test).
    let text = r#"
name = "put down behind the wall"
goal = { text = "Put the food items into the white_basket.", assign = { "food" = "white_basket" } }

[[container]]
id = "white_basket"
kind = "basket"
color = [235, 235, 235]
center = [0.643, 0.126]
size = [0.285, 0.206, 0.118]

[[object]]
kind = "banana"
at = [0.45, -0.35]
yaw_deg = 90
"#;
    let s = Scenario::parse(text, std::path::Path::new("put-down.toml")).expect("valid");
    let run = |told: bool| {
        let mut rig = Rig::new(&s, EstimatorParams::default(), ErrorModel::default());
        rig.idle(3);
        let mut q = rig.world.q;
        // Along the near wall (the camera looks from x = 1.2 m).
        let spot = Vector3::new(0.752, 0.126, 0.0);
        let (pick, place) = pick_place(&mut q, rig.centre_of("banana"), spot);
        rig.run(&pick, 1);
        let open = place
            .iter()
            .position(|c| matches!(c, Cmd::Open))
            .expect("a release");
        rig.run(&place[..open], 2);
        if told {
            rig.est.letting_go();
        }
        rig.run(&place[open..], 2);
        rig.idle(60);
        let state = rig.est.state(&rig.robot, 0);
        state.objects.iter().any(|o| o.label == "banana")
    };
    assert!(
        !run(false),
        "taken from the hand, it leaves (the test's premise)"
    );
    assert!(run(true), "put down, it is kept while hidden");
}

#[test]
fn an_object_taken_from_the_hand_over_a_hidden_spot_leaves_the_state() {
    // Generated scenario G1-0048: a person took an apple from the gripper
    // while the hand was over a spot right behind a basket's far wall (as
    // the camera sees it). The estimator let it "fall" there; hidden, with
    // the wall's depth where its surface would be, that prediction stood for
    // good and every replan picked it. Unconfirmed by any detection, it
    // leaves the state after the removal timeout.
    let text = r#"
name = "taken from the hand"
goal = { text = "Put the apple into the white_basket.", assign = { "apple" = "white_basket" } }

[[container]]
id = "white_basket"
kind = "basket"
color = [235, 235, 235]
center = [0.45, -0.35]
size = [0.24, 0.25, 0.11]

[[object]]
kind = "apple"
at = [0.45, 0.1]

[[object]]
kind = "cube"
at = [0.6, 0.25]

[[disturbance]]
when = { action = 2, progress = 0.8 }
remove = { kind = "apple" }
"#;
    let s = Scenario::parse(text, std::path::Path::new("taken.toml")).expect("valid");
    let mut rig = Rig::new(&s, EstimatorParams::default(), ErrorModel::default());
    rig.idle(3);
    assert_eq!(rig.est.tracks().len(), 2);
    let apple = rig
        .est
        .tracks()
        .iter()
        .find(|t| t.label() == "apple")
        .map(|t| t.id)
        .expect("the apple is tracked");
    let mut q = rig.world.q;
    // 4 cm behind the far wall (x = 0.33), hidden by it.
    let spot = Vector3::new(0.29, -0.35, 0.0);
    let (pick, place) = pick_place(&mut q, rig.centre_of("apple"), spot);
    rig.run(&pick, 1);
    rig.run(&place, 2);
    assert_eq!(rig.fired.len(), 1, "the apple was taken");
    rig.idle(45);
    let taken_at = rig.fired[0].0;
    let removed = rig.removed_at.get(&apple).copied();
    assert!(
        removed.is_some_and(|f| f > taken_at && f <= taken_at + 75),
        "taken at frame {taken_at}, removed at {removed:?}: {:?}",
        rig.est.state(&rig.robot, 0).objects
    );
    assert_eq!(rig.est.tracks().len(), 1, "the cube stays, nothing new");
}

#[test]
fn a_grasp_that_closed_on_nothing_leaves_the_object_to_be_seen_again() {
    // Generated scenario G7-0453: a cube taken from a deep basket as the
    // hand came down for it. The hand hid the spot after each try, the
    // removal was never seen, and the grasp closed on nothing four times.
    // Told that the fingers closed on nothing there, the estimator keeps
    // the cube only if a detection confirms it: hidden under the hand, it
    // leaves the state after the removal timeout.
    let text = r#"
name = "deep"
goal = { text = "Put the cubes into the green basket.", assign = { cube = "green_basket" } }
[[container]]
id = "green_basket"
kind = "basket"
color = [50, 160, 70]
center = [0.305, -0.162]
size = [0.201, 0.223, 0.118]
[[object]]
kind = "cube"
at = "green_basket"
yaw_deg = 13
[[object]]
kind = "cube"
at = [0.6, 0.3]
"#;
    let s = Scenario::parse(text, std::path::Path::new("deep.toml")).expect("valid");
    let run = |missed: bool| {
        let mut rig = Rig::new(&s, EstimatorParams::default(), ErrorModel::default());
        let wall = objects::CONTAINERS[0].wall;
        let spot = Vector3::new(0.347, -0.2106, wall + 0.025);
        rig.world.objects[0].pose = Isometry3::from_parts(
            Translation3::from(spot),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 13f64.to_radians()),
        );
        rig.idle(5);
        let cube = rig
            .ids
            .iter()
            .find(|(_, uid)| **uid == 1)
            .map(|(id, _)| *id)
            .expect("tracked");
        // Down to it; it is taken meanwhile; the fingers close on nothing
        // and the hand stays there, over the spot.
        let mut q = rig.world.q;
        let mut down = Vec::new();
        let start = arm::tcp(&q).translation.vector;
        let low = spot + Vector3::new(0.0, 0.0, 0.03);
        line(&mut q, start, low, &mut down);
        rig.run(&down, 1);
        let uid = rig.world.objects[0].uid;
        rig.world.objects.retain(|o| o.uid != uid);
        rig.run(&[Cmd::Close, Cmd::Open], 1);
        if missed {
            rig.est.grasp_missed(cube);
        }
        rig.idle(60);
        rig.removed_at.contains_key(&cube)
    };
    assert!(!run(false), "hidden by the hand, kept (the test's premise)");
    assert!(run(true), "not confirmed after the missed grasp: removed");
}

#[test]
fn an_object_taken_from_the_hand_over_one_of_its_kind_makes_no_second_track() {
    // Generated scenario G1-0093: a person took a mustard bottle from the
    // hand while it passed right over the other mustard bottle. The taken
    // one was believed to have dropped onto the table below the hand; the
    // other bottle's detection there "confirmed" it: two tracks for one
    // bottle, every pick of either refused ("the fingers would hit object
    // 2 (mustard_bottle)"). A detection the tracked object there explains
    // confirms nothing else.
    let text = r#"
name = "taken over a twin"
goal = { text = "Put the mustard_bottle into the white_basket.", assign = { "mustard_bottle" = "white_basket" } }

[[container]]
id = "white_basket"
kind = "basket"
color = [235, 235, 235]
center = [0.45, 0.4]
size = [0.24, 0.2, 0.08]

[[object]]
kind = "mustard_bottle"
at = [0.5, 0.12]
yaw_deg = 30

[[object]]
kind = "mustard_bottle"
at = [0.38, -0.2]
yaw_deg = 60

[[disturbance]]
when = { action = 2, progress = 0.7 }
remove = { kind = "mustard_bottle" }
"#;
    let s = Scenario::parse(text, std::path::Path::new("twin.toml")).expect("valid");
    let mut rig = Rig::new(&s, EstimatorParams::default(), ErrorModel::default());
    rig.idle(3);
    assert_eq!(rig.est.tracks().len(), 2);
    let mut q = rig.world.q;
    let first = rig
        .world
        .objects
        .iter()
        .find(|o| o.kind.label == "mustard_bottle")
        .map(|o| o.pose.translation.vector)
        .expect("present");
    // Over the other bottle, then down towards it: the first is taken on
    // the way.
    let twin = Vector3::new(0.38, -0.2, 0.0);
    let (pick, place) = pick_place(&mut q, first, twin);
    rig.run(&pick, 1);
    assert!(
        rig.world.held().is_some(),
        "the first bottle is in the hand"
    );
    rig.run(&place, 2);
    assert_eq!(rig.fired.len(), 1, "the bottle was taken from the hand");
    rig.idle(45);
    assert_eq!(
        rig.est.tracks().len(),
        1,
        "one bottle, one track: {:?}",
        rig.est.state(&rig.robot, 0).objects
    );
}
