use std::path::PathBuf;

use proact_protocol::encode;

use super::*;
use proact_model::ik;

fn scenario(name: &str) -> Scenario {
    let p =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../config/scenarios/{name}.toml"));
    Scenario::load(&p).expect("valid scenario")
}

fn down_at(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

fn move_tcp(w: &mut World, target: Isometry3<f64>) {
    let q = ik::solve(&target, &w.q).expect("reachable");
    w.set_joints(q);
}

#[test]
fn the_initial_world_matches_the_scenario() {
    let w = World::new(&scenario("S5"), 30.0);
    let truth = w.truth(&RobotId::new("r1").expect("id"), 0);
    assert!(encode(&truth).is_ok(), "a valid EnvState");
    assert_eq!(truth.gripper.holding, Some(2), "the banana is held");
    assert_eq!(
        truth.objects[0].location,
        Location::Container(ContainerId::new("red_basket").expect("id"))
    );
    let cube = &truth.objects[0];
    assert!(
        truth.containers[0].min[0] < cube.pose.p[0] && cube.pose.p[0] < truth.containers[0].max[0]
    );
    assert!(!w.goal_reached());
}

#[test]
fn objects_laid_into_a_basket_near_the_edge_of_reach_are_within_reach() {
    // G7-0248's red basket: its centre 0.75 m out, its far corner
    // 0.93 m; the second slot of the 2 × 2 grid (0.648, 0.515) is
    // beyond a top-down hand (the arm reaches ~0.80 m there).
    let text = r#"
name = "far-basket"
goal = { text = "Put the shape items into the red_basket.", assign = { "shape" = "red_basket" } }

[[container]]
id = "red_basket"
kind = "basket"
color = [200, 40, 40]
center = [0.576, 0.473]
size = [0.288, 0.213, 0.1]

[[object]]
kind = "baseball"
at = "red_basket"

[[object]]
kind = "tennis_ball"
at = "red_basket"

[[object]]
kind = "cube"
at = "red_basket"

[[object]]
kind = "cube"
at = "red_basket"

[[disturbance]]
when = { time_s = 0.1 }
add = { kind = "cube", at = "red_basket" }
"#;
    let s = Scenario::parse(text, std::path::Path::new("far-basket.toml")).expect("valid");
    let mut w = World::new(&s, 30.0);
    for _ in 0..10 {
        w.tick();
    }
    assert_eq!(w.objects.len(), 5, "the cube was added");
    let c = &w.containers[0];
    let (lo, hi) = (
        [c.center[0] - c.size[0] / 2.0, c.center[1] - c.size[1] / 2.0],
        [c.center[0] + c.size[0] / 2.0, c.center[1] + c.size[1] / 2.0],
    );
    let mut spots = Vec::new();
    for o in &w.objects {
        let p = o.pose.translation.vector;
        assert!(
            lo[0] < p.x && p.x < hi[0] && lo[1] < p.y && p.y < hi[1],
            "{} at ({:.3}, {:.3}) is in the basket",
            o.kind.label,
            p.x,
            p.y
        );
        let grasp = c.kind.wall + o.kind.size()[2] - reach::GRASP_BELOW_TOP;
        assert!(
            reach::reachable(p.x, p.y, grasp) && reach::reachable(p.x, p.y, c.size[2]),
            "{} at ({:.3}, {:.3}) is out of reach ({:.3} m out)",
            o.kind.label,
            p.x,
            p.y,
            p.x.hypot(p.y)
        );
        spots.push((p.x, p.y));
    }
    // Pulled in, the slots stay apart.
    for (a, pa) in spots.iter().enumerate() {
        for pb in &spots[a + 1..] {
            assert!((pa.0 - pb.0).hypot(pa.1 - pb.1) > 0.03, "{pa:?} and {pb:?}");
        }
    }
}

#[test]
fn pick_and_place_into_a_basket() {
    let mut w = World::new(&scenario("S1"), 30.0);
    let cube = w.objects[0].clone();
    let c = cube.pose.translation.vector;
    move_tcp(&mut w, down_at(c.x, c.y, c.z + 0.10));
    assert_eq!(
        w.close_gripper(),
        None,
        "too high: nothing between the fingers"
    );
    w.open_gripper();
    move_tcp(&mut w, down_at(c.x, c.y, c.z));
    assert_eq!(w.close_gripper(), Some(cube.uid));
    move_tcp(&mut w, down_at(c.x, c.y, 0.25));
    let held = w.object(cube.uid).expect("present");
    assert!(
        (held.pose.translation.vector.z - (0.25)).abs() < 1e-3,
        "moves with the TCP"
    );
    // Over the red basket, release: it ends inside it.
    move_tcp(&mut w, down_at(0.45, 0.40, 0.25));
    let (uid, at) = w.open_gripper().expect("released");
    assert_eq!((uid, at), (cube.uid, Where::In(0)));
    let rest = w.object(uid).expect("present").pose.translation.vector;
    let red = &w.containers[0];
    assert!((rest.x - red.center[0]).abs() < red.size[0] / 2.0);
    assert!(
        (rest.z - (red.kind.wall + 0.025)).abs() < 1e-9,
        "resting on the floor"
    );
    // Released over the table: it lands on the table.
    let c2 = w.objects[1].pose.translation.vector;
    move_tcp(&mut w, down_at(c2.x, c2.y, c2.z));
    assert!(w.close_gripper().is_some());
    move_tcp(&mut w, down_at(0.60, 0.0, 0.20));
    assert_eq!(w.open_gripper().map(|r| r.1), Some(Where::Table));
}

#[test]
fn disturbances_fire_at_their_moment() {
    let mut w = World::new(&scenario("S7"), 30.0);
    assert_eq!(w.objects.len(), 4);
    w.set_action(1, 0.4);
    assert!(w.tick().is_empty());
    w.set_action(1, 0.5);
    assert_eq!(w.tick(), vec![Fired::Added { uid: 5 }]);
    assert_eq!(w.objects.len(), 5);
    w.set_action(3, 0.6);
    assert_eq!(w.tick(), vec![Fired::GoalChanged]);
    assert_eq!(
        w.goal.target_for_label("banana").map(|c| c.as_str()),
        Some("red_basket")
    );
    assert!(w.all_fired());
    assert!(w.tick().is_empty(), "each fires once");

    let mut s5 = World::new(&scenario("S5"), 30.0);
    s5.set_action(1, 0.5);
    assert_eq!(s5.tick(), vec![Fired::Removed { uid: 3 }]);
    assert!(s5.objects.iter().all(|o| o.kind.label != "tennis_ball"));
}

#[test]
fn time_disturbances_follow_the_fixed_clock_and_runs_repeat() {
    let text = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/scenarios/S1.toml"),
    )
    .expect("S1")
        + "\n[[disturbance]]\nwhen = { time_s = 1.0 }\nadd = { kind = \"apple\", at = [0.65, 0.20] }\n";
    let s = Scenario::parse(&text, std::path::Path::new("S1+.toml")).expect("valid");
    let run = || {
        let mut w = World::new(&s, 30.0);
        let mut fired_at = None;
        for _ in 0..60 {
            if !w.tick().is_empty() {
                fired_at = Some(w.tick);
            }
        }
        (fired_at, w.truth(&RobotId::new("r").expect("id"), 0))
    };
    let (a, ta) = run();
    let (b, tb) = run();
    assert_eq!(a, Some(30), "1 s at 30 Hz");
    assert_eq!((a, ta), (b, tb), "deterministic");
}

/// S1's world with a baseball added to its red basket halfway through
/// action 1, and the red basket's index.
fn s1_adding_a_baseball_to_the_red_basket() -> (World, usize) {
    let text = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/scenarios/S1.toml"),
    )
    .expect("S1")
        + "\n[[disturbance]]\nwhen = { action = 1, progress = 0.5 }\n\
           add = { kind = \"baseball\", at = \"red_basket\" }\n";
    let s = Scenario::parse(&text, std::path::Path::new("S1-add.toml")).expect("valid");
    let w = World::new(&s, 30.0);
    let red = w
        .containers
        .iter()
        .position(|c| c.id.as_str() == "red_basket")
        .expect("red");
    (w, red)
}

#[test]
fn an_object_added_to_a_basket_goes_where_there_is_room() {
    let (mut w, red) = s1_adding_a_baseball_to_the_red_basket();
    // The robot has put the cube down where the next slot in order is
    // (not where slot 0 is): the ball goes to the opposite corner, not
    // onto the cube.
    let cube_kind = proact_model::objects::object("cube").expect("cube");
    let ball_kind = proact_model::objects::object("baseball").expect("baseball");
    let (x, y) = w.slot(red, 1, cube_kind, 0.0);
    let cube = w
        .objects
        .iter_mut()
        .find(|o| o.kind.label == "cube")
        .expect("cube");
    cube.at = Where::In(red);
    cube.pose.translation.vector.x = x;
    cube.pose.translation.vector.y = y;
    w.set_action(1, 0.5);
    assert_eq!(w.tick().len(), 1, "the ball is added");
    let ball = w.objects.last().expect("ball").pose.translation.vector;
    let (x0, y0) = w.slot(red, 0, ball_kind, 0.0);
    assert!(
        (ball.x - x0).abs() < 1e-9 && (ball.y - y0).abs() < 1e-9,
        "{ball:?} is not at slot 0 ({x0}, {y0})"
    );
}

#[test]
fn an_object_added_to_a_basket_keeps_clear_of_the_hand_over_it() {
    // G2-0086: a baseball put into a basket where the hand was letting go
    // of a sugar box, which landed on it and hid it for good.
    let (mut w, red) = s1_adding_a_baseball_to_the_red_basket();
    // An empty basket: the ball would go to slot 0, where the hand is.
    let ball_kind = proact_model::objects::object("baseball").expect("baseball");
    let (x0, y0) = w.slot(red, 0, ball_kind, 0.0);
    let rim = w.containers[red].size[2];
    move_tcp(&mut w, down_at(x0, y0, rim + 0.1));
    w.set_action(1, 0.5);
    assert_eq!(w.tick().len(), 1, "the ball is added");
    let ball = w.objects.last().expect("ball").pose.translation.vector;
    let ball_r = w.objects.last().expect("ball").kind.outline_radius();
    let apart = (ball.x - x0).hypot(ball.y - y0);
    assert!(
        apart >= HAND_RADIUS + ball_r - 1e-9,
        "the ball at ({:.3}, {:.3}) is {apart:.3} m from the hand at slot 0",
        ball.x,
        ball.y
    );
}

#[test]
fn objects_are_added_to_a_basket_only_where_they_fit_inside_and_apart() {
    let (mut w, red) = s1_adding_a_baseball_to_the_red_basket();
    let baseball = proact_model::objects::object("baseball").expect("a kind");
    let before = w.objects.len();
    let mut added = 0;
    while w.add_if_room(red, baseball, 0.0).is_some() {
        added += 1;
        assert!(added < 50, "the basket is never full");
    }
    assert!(added >= 2, "{added} balls fit in S1's red basket");
    assert_eq!(
        w.objects.len(),
        before + added,
        "a refused add adds nothing"
    );
    let c = &w.containers[red];
    let inside: Vec<&SimObject> = w
        .objects
        .iter()
        .filter(|o| o.at == Where::In(red))
        .collect();
    for (k, o) in inside.iter().enumerate() {
        let p = o.pose.translation.vector;
        let r = o.kind.outline_radius();
        for a in 0..2 {
            assert!(
                (p[a] - c.center[a]).abs() + r <= c.size[a] / 2.0 - c.kind.wall + 1e-9,
                "{} past the wall",
                o.kind.label
            );
        }
        assert!(
            (p.z - (c.kind.wall + o.kind.size()[2] / 2.0)).abs() < 1e-9,
            "on the floor"
        );
        for q in &inside[k + 1..] {
            let d = (p.xy() - q.pose.translation.vector.xy()).norm();
            assert!(d >= r + q.kind.outline_radius() - 1e-9, "{d:.3} m apart");
        }
    }
    assert_eq!(w.add_if_room(99, baseball, 0.0), None, "no such container");
}

#[test]
fn an_object_added_where_no_slot_has_room_goes_into_nothing() {
    // G3-0026: a baseball in the middle of a small basket leaves no
    // slot room for an apple (every slot is 5.6 cm from the centre; the
    // two radii add up to 7.4 cm).
    let text = r#"
name = "small basket"
goal = { text = "Put the food items into the red_basket.", assign = { "food" = "red_basket" } }

[[container]]
id = "red_basket"
kind = "basket"
color = [200, 40, 40]
center = [0.382, 0.377]
size = [0.218, 0.189, 0.109]

[[object]]
kind = "baseball"
at = [0.258, 0.544]

[[disturbance]]
when = { action = 1, progress = 0.5 }
add = { kind = "apple", at = "red_basket" }
"#;
    let s = Scenario::parse(text, std::path::Path::new("small.toml")).expect("valid");
    let mut w = World::new(&s, 30.0);
    let ball = w
        .objects
        .iter_mut()
        .find(|o| o.kind.label == "baseball")
        .expect("ball");
    ball.at = Where::In(0);
    ball.pose.translation.vector.x = 0.382;
    ball.pose.translation.vector.y = 0.377;
    let ball = (ball.pose.translation.vector, ball.kind.outline_radius());
    w.set_action(1, 0.5);
    assert_eq!(w.tick().len(), 1, "the apple is added");
    let apple = w.objects.last().expect("apple");
    let p = apple.pose.translation.vector;
    let r = apple.kind.outline_radius();
    let gap = (p.xy() - ball.0.xy()).norm() - r - ball.1;
    assert!(gap >= 0.0, "the apple is {gap:.4} m into the ball at {p:?}");
    let c = &w.containers[0];
    for k in 0..2 {
        let inside = c.size[k] / 2.0 - c.kind.wall - r - (p[k] - c.center[k]).abs();
        assert!(inside >= -1e-9, "axis {k}: {inside:.4} m through the wall");
    }
}

#[test]
fn a_removed_container_goes_with_its_contents() {
    let text = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/scenarios/S1.toml"),
    )
    .expect("S1")
        + "\n[[disturbance]]\nwhen = { action = 1, progress = 0.5 }\nremove = { container = \"red_basket\" }\n";
    let s = Scenario::parse(&text, std::path::Path::new("S1-red.toml")).expect("valid");
    let mut w = World::new(&s, 30.0);
    let red = w
        .containers
        .iter()
        .position(|c| c.id.as_str() == "red_basket")
        .expect("red");
    let cube = w
        .objects
        .iter()
        .find(|o| o.kind.label == "cube")
        .expect("cube")
        .uid;
    w.objects
        .iter_mut()
        .find(|o| o.uid == cube)
        .expect("cube")
        .at = Where::In(red);
    let before = w.objects.len();
    w.set_action(1, 0.5);
    let fired = w.tick();
    assert_eq!(
        fired,
        vec![Fired::ContainerRemoved {
            id: ContainerId::new("red_basket").expect("id"),
            objects: vec![cube],
        }]
    );
    assert_eq!(w.objects.len(), before - 1, "the cube went with it");
    let truth = w.truth(&RobotId::new("r").expect("id"), 0);
    assert!(
        truth
            .containers
            .iter()
            .all(|c| c.id.as_str() != "red_basket")
    );
    assert!(!w.goal_reached(), "shape items can no longer reach it");
    // Something released where it stood falls onto the table.
    let ball = w
        .objects
        .iter()
        .position(|o| o.kind.label != "cube")
        .expect("one");
    let c = &w.containers[red];
    let p = Isometry3::translation(c.center[0], c.center[1], 0.2);
    w.objects[ball].pose = p;
    w.objects[ball].at = Where::Held;
    w.held = Some((w.objects[ball].uid, Isometry3::identity()));
    assert_eq!(w.open_gripper().map(|(_, at)| at), Some(Where::Table));
}

#[test]
fn the_goal_check_follows_the_goal_in_force() {
    let mut w = World::new(&scenario("S3"), 30.0);
    // Only the mustard bottle is out of place.
    assert!(!w.goal_reached());
    let m = w
        .objects
        .iter()
        .position(|o| o.kind.label == "mustard_bottle")
        .expect("mustard");
    w.objects[m].at = Where::In(1);
    assert!(w.goal_reached());
}

#[test]
fn an_add_into_a_container_taken_away_first_lands_on_the_table_where_it_stood() {
    // File order (add, then remove) is what the validator checks; the
    // removal's time trigger fires before the add's action trigger.
    let text = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/scenarios/S1.toml"),
    )
    .expect("S1")
        + "\n[[disturbance]]\nwhen = { action = 3, progress = 0.2 }\n\
           add = { kind = \"baseball\", at = \"white_basket\" }\n\
           \n[[disturbance]]\nwhen = { time_s = 1.0 }\nremove = { container = \"white_basket\" }\n\
           \n[[disturbance]]\nwhen = { time_s = 1.5 }\n\
           goal = { text = \"Everything into the red basket.\", assign = { \"*\" = \"red_basket\" } }\n";
    let s = Scenario::parse(&text, std::path::Path::new("S1-late-add.toml")).expect("valid");
    let mut w = World::new(&s, 30.0);
    let mut fired = Vec::new();
    while w.time < 2.0 {
        fired.extend(w.tick());
    }
    assert!(
        matches!(fired[0], Fired::ContainerRemoved { .. }),
        "{fired:?}"
    );
    w.set_action(3, 0.2);
    let added = w.fire_due();
    let [Fired::Added { uid }] = added[..] else {
        panic!("one add: {added:?}");
    };
    let o = w.object(uid).expect("added");
    assert_eq!(o.at, Where::Table, "not into a container that is gone");
    let p = o.pose.translation.vector;
    assert!(
        (p.z - o.kind.size()[2] / 2.0).abs() < 1e-9,
        "on the table: z {}",
        p.z
    );
    let c = w
        .containers
        .iter()
        .find(|c| c.id.as_str() == "white_basket")
        .expect("white");
    for k in 0..2 {
        assert!(
            (p[k] - c.center[k]).abs() <= c.size[k] / 2.0,
            "where it stood"
        );
    }
    let truth = w.truth(&RobotId::new("r1").expect("id"), 0);
    assert!(
        encode(&truth).is_ok(),
        "the truth names no container that is gone"
    );
    assert!(!w.goal_reached(), "the baseball still wants the red basket");
}
