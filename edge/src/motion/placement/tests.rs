use nalgebra::UnitQuaternion;
use proact_protocol::{Location, Object, Pose};

use super::*;
use crate::motion::planner::Aim;
use crate::motion::{Grip, Planner};

/// S1's true state with its objects gone and its first basket resized
/// to `size` around `centre`.
fn empty_basket(centre: [f64; 2], size: [f64; 3]) -> (proact_model::arm::Joints, EnvState) {
    let (w, mut state) = crate::motion::tests::s1();
    state.objects.clear();
    state.containers.truncate(1);
    crate::motion::tests::resize_first_container(&mut state, centre, size);
    (w.q, state)
}

fn pose(p: [f64; 3], yaw_deg: f64) -> Pose {
    let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_deg.to_radians());
    let q = q.quaternion();
    Pose {
        p,
        q: [q.i, q.j, q.k, q.w],
    }
}

/// Puts objects of `labels` (each turned by its yaw in the hand) one by
/// one where the place planned by the real hand's planner lets go of
/// them, resting on the floor, and after each checks with that planner
/// that every object inside can still be picked.
fn fill(centre: [f64; 2], size: [f64; 3], labels: &[(&str, f64)]) {
    let (q, mut state) = empty_basket(centre, size);
    let target = state.containers[0].clone();
    let planner = real_hand();
    for (k, &(label, yaw)) in labels.iter().enumerate() {
        let id = k as u32 + 1;
        hold(&mut state, &q, id, label, yaw);
        let m = planner
            .place(&q, &state, label, hang_of(label), &target)
            .unwrap_or_else(|e| panic!("{label} cannot be placed: {e}"));
        let at_open = proact_model::arm::tcp(&crate::motion::tests::at_grip(&q, &m, Grip::Open));
        let at = at_open.translation.vector;
        let turn = turn_at_release(&q, &m).to_degrees();
        let rest = WALL + half_height(label);
        let o = state.objects.last_mut().expect("just pushed");
        o.pose = pose([at.x, at.y, rest], yaw + turn);
        o.location = Location::Container(target.id.clone());
        state.gripper.holding = None;
        for o in &state.objects {
            if let Err(e) = planner.pick(&m.end, &state, o.id) {
                panic!(
                    "after putting {label} at ({:.3}, {:.3}), {} ({}) at ({:.3}, {:.3}) \
                     cannot be picked: {e}",
                    at.x, at.y, o.id, o.label, o.pose.p[0], o.pose.p[1]
                );
            }
        }
    }
}

/// An object `label` held between the fingers at the TCP of `q`
/// (thin across them), turned `yaw_deg`.
fn hold(state: &mut EnvState, q: &proact_model::arm::Joints, id: u32, label: &str, yaw_deg: f64) {
    let tcp = proact_model::arm::tcp(q).translation.vector;
    state.objects.push(Object {
        id,
        label: label.into(),
        pose: pose([tcp.x, tcp.y, tcp.z], yaw_deg),
        location: Location::Gripper,
        confidence: 1.0,
        category: None,
    });
    state.gripper.holding = Some(id);
}

/// The held object let go at `spot` in `target`, resting on the floor
/// turned `yaw_deg`.
fn let_go(state: &mut EnvState, target: &Container, spot: &Release, yaw_deg: f64) {
    let id = state.gripper.holding.take().expect("something held");
    let o = state
        .objects
        .iter_mut()
        .find(|o| o.id == id)
        .expect("held object");
    o.pose = pose(
        [spot.at.x, spot.at.y, WALL + half_height(&o.label)],
        yaw_deg,
    );
    o.location = Location::Container(target.id.clone());
}

/// How far the hand has turned about the vertical from `q` when `m`
/// opens the gripper, radians.
fn turn_at_release(q: &proact_model::arm::Joints, m: &crate::motion::Motion) -> f64 {
    let at_open = crate::motion::tests::at_grip(q, m, Grip::Open);
    proact_model::arm::wrap(Aim::of(&at_open).yaw - Aim::of(q).yaw)
}

#[test]
fn a_small_basket_keeps_every_object_pickable() {
    // Generated scenario G3-0004's basket: a mug was put in its middle
    // and a tennis ball beside it, where the fingers closing across
    // the mug would touch the ball; the mug could not be taken out. (An
    // apple after them leaves the ball to no way down for a real hand
    // wherever it goes: 21 × 23 cm of floor holds two of these.)
    fill(
        [0.553, -0.434],
        [0.226, 0.246, 0.093],
        &[("mug", 134.0), ("tennis_ball", -82.0)],
    );
}

#[test]
fn crowded_baskets_of_every_kind_keep_their_objects_pickable() {
    // A 24 × 20 cm basket holds three of these for a real hand (its body
    // is 20.4 cm long): a tennis ball after them leaves two of the four
    // to no grasp wherever it goes.
    fill(
        [0.45, 0.3],
        [0.24, 0.2, 0.1],
        &[("cube", 30.0), ("baseball", 0.0), ("cube", -70.0)],
    );
    fill(
        [0.5, -0.3],
        [0.27, 0.19, 0.09],
        &[
            ("mustard_bottle", -139.0),
            ("sugar_box", 167.0),
            ("apple", 0.0),
        ],
    );
}

#[test]
fn a_banana_held_across_a_narrow_basket_is_turned_to_lie_along_it() {
    // Generated scenario G7-0497: a banana held across the only free
    // side of a basket fitted nowhere clear and was let go onto what
    // was inside. Here the basket is 12 cm wide inside and the banana
    // 19 cm long, held along y: only turned a quarter does it fit.
    // With the fingers alone: a real hand's 20.4 cm body fits a banana in
    // a basket 12 cm wide inside neither way (the generator lays out no
    // such basket).
    let (q, mut state) = empty_basket([0.5, 0.0], [0.3, 0.14, 0.1]);
    let target = state.containers[0].clone();
    hold(&mut state, &q, 1, "banana", 90.0);
    let spot = release_spots(&fingers(&state, &target, "banana"), 0.3, None)[0];
    assert!(
        (spot.turn.abs() - std::f64::consts::FRAC_PI_2).abs() < 1e-9,
        "turned by {}",
        spot.turn
    );
    // The hand lets go a quarter turn (or three) from where it was.
    let planner = Planner::default().fingers_only();
    let m = planner
        .place(&q, &state, "banana", hang_of("banana"), &target)
        .expect("places");
    let turned = turn_at_release(&q, &m);
    assert!(
        (turned.abs() - std::f64::consts::FRAC_PI_2).abs() < 0.02,
        "the hand turned {:.1}°",
        turned.to_degrees()
    );
    // Lying along the basket it can be picked again.
    let_go(&mut state, &target, &spot, 90.0 + spot.turn.to_degrees());
    planner
        .pick(&q, &state, 1)
        .expect("picked from along the basket");
}

#[test]
fn a_banana_goes_where_the_real_hands_body_fits_around_it() {
    // Generated G6262-0007: a banana held at 10° let go in a 23.9 × 22.1
    // cm basket. By the finger boxes it fits lying as it hangs, across
    // the basket's 20.5 cm of floor; the 20.4 cm hand body closing across
    // it then meets both walls at every tilt, and the banana could not be
    // taken out again. Checked in 3-D, the spot leaves it pickable.
    let (q, mut state) = empty_basket([0.573, 0.332], [0.239, 0.221, 0.109]);
    let target = state.containers[0].clone();
    hold(&mut state, &q, 1, "banana", 10.0);
    let planner = real_hand();
    // The finger boxes' spot: the real hand cannot pick it there.
    let blind = release_spots(&fingers(&state, &target, "banana"), 0.3, None)[0];
    let mut there = state.clone();
    let_go(&mut there, &target, &blind, 10.0 + blind.turn.to_degrees());
    assert!(
        planner.pick(&q, &there, 1).is_err(),
        "the fingers' spot {blind:?} leaves it pickable"
    );
    // The described hand's first spot does, and the place goes there.
    let first = release_spots(&Ask::new(&state, &target, "banana"), 0.3, None)[0];
    assert!(
        planner
            .spoiled_picks(&q, &state, &target, &first)
            .is_empty()
    );
    let m = planner
        .place(&q, &state, "banana", hang_of("banana"), &target)
        .expect("places");
    let at_open = proact_model::arm::tcp(&crate::motion::tests::at_grip(&q, &m, Grip::Open));
    let spot = Release {
        at: Vector3::new(at_open.translation.x, at_open.translation.y, 0.0),
        turn: turn_at_release(&q, &m),
        clear: true,
    };
    assert!(
        (spot.at - first.at).xy().norm() < 0.01,
        "{spot:?} {first:?}"
    );
    let_go(&mut state, &target, &spot, 10.0 + spot.turn.to_degrees());
    planner
        .pick(&m.end, &state, 1)
        .expect("picked again by the real hand");
}

#[test]
fn the_other_turns_of_the_hand_are_offered_after_the_ranked_one() {
    let (q, mut state) = empty_basket([0.5, 0.0], [0.3, 0.26, 0.1]);
    let target = state.containers[0].clone();
    hold(&mut state, &q, 1, "banana", 0.0);
    let ask = Ask::new(&state, &target, "banana");
    let first = release_spots(&ask, 0.3, None)[0];
    let others = release_spots_turned(&ask, 0.3, None, first.turn);
    assert!(!others.is_empty());
    assert!(
        others.iter().all(|s| (s.turn - first.turn).abs() > 1e-9),
        "{others:?}"
    );
    // A banana in the hand is tried as it hangs, a quarter and an eighth
    // either way turned: every turn but the first is offered.
    let turns: std::collections::BTreeSet<i64> = others
        .iter()
        .map(|s| (s.turn.to_degrees() * 10.0).round() as i64)
        .collect();
    assert_eq!(
        turns.len(),
        release_turns(&state, "banana").len() - 1,
        "{turns:?}"
    );
}

#[test]
fn a_banana_longer_than_a_square_basket_is_wide_lies_across_its_diagonal() {
    // A 20 × 20 cm basket: 18.4 cm of floor between the walls, less
    // than the banana's 19 cm either way; across the diagonal (26 cm)
    // it fits, and can be picked again from there.
    let (q, mut state) = empty_basket([0.5, 0.0], [0.2, 0.2, 0.1]);
    let target = state.containers[0].clone();
    hold(&mut state, &q, 1, "banana", 0.0);
    let spot = release_spots(&Ask::new(&state, &target, "banana"), 0.3, None)[0];
    assert!(
        (spot.turn.abs() - std::f64::consts::FRAC_PI_4).abs() < 1e-9,
        "turned by {:.1}°",
        spot.turn.to_degrees()
    );
    let planner = real_hand();
    let m = planner
        .place(&q, &state, "banana", hang_of("banana"), &target)
        .expect("places");
    let turned = turn_at_release(&q, &m);
    assert!(
        (proact_model::arm::wrap(2.0 * (turned - spot.turn))).abs() < 0.04,
        "the hand turned {:.1}° (or half a turn more), not {:.1}°",
        turned.to_degrees(),
        spot.turn.to_degrees()
    );
    let_go(&mut state, &target, &spot, spot.turn.to_degrees());
    planner
        .pick(&q, &state, 1)
        .expect("picked from across the basket");
}

#[test]
fn a_banana_held_askew_lies_square_with_the_basket_beside_two_balls() {
    // Generated scenario G7-0554 after its goal change: two baseballs
    // along one long side of a 30 × 19 cm basket, a banana held at
    // −70°. Turned as it hangs, a quarter or an eighth it fits nowhere
    // clear (it was let go over the balls, which then could not be
    // picked); lying along the basket it fits the strip beside them.
    let (q, mut state) = empty_basket([0.421, 0.48], [0.297, 0.189, 0.115]);
    let target = state.containers[0].clone();
    for (id, x) in [(1, 0.371), (2, 0.495)] {
        state.objects.push(Object {
            id,
            label: "baseball".into(),
            pose: pose([x, 0.525, WALL + half_height("baseball")], 0.0),
            location: Location::Container(target.id.clone()),
            confidence: 1.0,
            category: None,
        });
    }
    hold(&mut state, &q, 3, "banana", -70.0);
    // The 2-D model of the fingers this case was found with; the
    // described hand's body fits the banana nowhere in the strip beside
    // the balls (it is 20.4 cm long, the basket 17.3 cm wide inside).
    let planner = Planner::default().fingers_only();
    let m = planner
        .place(&q, &state, "banana", hang_of("banana"), &target)
        .expect("places");
    let at_open = proact_model::arm::tcp(&crate::motion::tests::at_grip(&q, &m, Grip::Open));
    let spot = Release {
        at: Vector3::new(at_open.translation.x, at_open.translation.y, 0.0),
        turn: turn_at_release(&q, &m),
        clear: true,
    };
    let lies = proact_model::arm::wrap(2.0 * (-70f64.to_radians() + spot.turn)) / 2.0;
    assert!(
        lies.abs() < 0.02,
        "lies at {:.1}° (turned {:.1}°)",
        lies.to_degrees(),
        spot.turn.to_degrees()
    );
    let_go(&mut state, &target, &spot, -70.0 + spot.turn.to_degrees());
    for o in &state.objects {
        if let Err(e) = planner.pick(&q, &state, o.id) {
            panic!(
                "with the banana at ({:.3}, {:.3}), {} ({}) cannot be picked: {e}",
                spot.at.x, spot.at.y, o.id, o.label
            );
        }
    }
}

#[test]
fn the_first_object_in_a_roomy_basket_goes_to_its_middle() {
    let (_, mut state) = empty_basket([0.5, 0.3], [0.4, 0.4, 0.1]);
    let target = state.containers[0].clone();
    state.objects.push(Object {
        id: 1,
        label: "tennis_ball".into(),
        pose: pose([0.4, 0.0, 0.3], 0.0),
        location: Location::Gripper,
        confidence: 1.0,
        category: None,
    });
    state.gripper.holding = Some(1);
    let at = release_spots(&Ask::new(&state, &target, "tennis_ball"), 0.3, None)[0].at;
    assert!(
        (at.x - 0.5).abs() < 0.06 && (at.y - 0.3).abs() < 0.06,
        "{at:?}"
    );
}

#[test]
fn a_basket_at_the_side_of_the_reach_keeps_a_reachable_spot_for_the_next_object() {
    // Generated G7-0282, as the executor had it: the banana went into a
    // basket 0.4 m to the side beside an apple, leaving room only beyond
    // the hand; the tennis ball after it had no reachable spot and was
    // dropped onto the banana, which could not be picked again.
    let mut state: EnvState = serde_json::from_str(r#"{"v":1,"robot":"r1","seq":302,"stamp_ms":20000,"objects":[{"id":1,"label":"apple","pose":{"p":[0.525018042179101,0.38604829956563985,0.045432705128551513],"q":[0.040674641530654185,-0.12788143619512787,-0.0966996114563458,0.9862256825682525]},"location":"white_basket","confidence":0.9206066},{"id":2,"label":"tennis_ball","pose":{"p":[0.5543626564674953,-0.14635175078273027,0.040616974332170076],"q":[-0.026099132391761204,-0.14093936809440602,-0.27683383331954237,0.9501673318627382]},"location":"red_basket","confidence":0.923164},{"id":3,"label":"banana","pose":{"p":[0.6248586762658053,0.1651575251291605,0.2991146271731645],"q":[-0.0036745048032902168,0.0013074976320267846,-0.4619906294373693,0.8868762296828436]},"location":"gripper","confidence":0.91740423}],"containers":[{"id":"red_basket","label":"basket","min":[0.45899999999999996,-0.192,0.0],"max":[0.749,0.0020000000000000018,0.101]},{"id":"white_basket","label":"basket","min":[0.4745,0.28450000000000003,0.0],"max":[0.7195,0.5215000000000001,0.081]},{"id":"green_basket","label":"basket","min":[0.3445,-0.5415,0.0],"max":[0.5954999999999999,-0.3005,0.116]}],"gripper":{"holding":3}}"#).expect("state");
    let target = state.container("white_basket").expect("basket").clone();
    let banana = release_spots(&Ask::new(&state, &target, "banana"), 0.3, None)[0];
    let_go(
        &mut state,
        &target,
        &banana,
        -55.0 + banana.turn.to_degrees(),
    );
    // The ball from the other basket into the hand, then here.
    let ball = state
        .objects
        .iter_mut()
        .find(|o| o.label == "tennis_ball")
        .expect("ball");
    ball.location = Location::Gripper;
    state.gripper.holding = Some(ball.id);
    let spot = release_spots(&Ask::new(&state, &target, "tennis_ball"), 0.3, None)[0];
    assert!(
        proact_model::reach::reachable(spot.at.x, spot.at.y, 0.3),
        "the ball goes to ({:.3}, {:.3}), beyond the hand",
        spot.at.x,
        spot.at.y
    );
    let_go(&mut state, &target, &spot, 0.0);
    let (q, _) = empty_basket([0.5, 0.0], [0.2, 0.2, 0.1]);
    for o in &state.objects {
        if o.location.container() == Some(&target.id) {
            real_hand()
                .pick(&q, &state, o.id)
                .unwrap_or_else(|e| panic!("{} cannot be picked: {e}", o.label));
        }
    }
}

/// The shortcut of [`Reach`] (a container whose corners the hand reaches,
/// beyond [`SURE_INNER`], is reached everywhere inside) agrees with the
/// reach rule itself at every point of a grid inside containers of three
/// sizes placed all over the table at three carry heights; and a
/// container at the edge of the reach is asked spot by spot.
#[test]
fn a_container_reached_at_its_corners_is_reached_everywhere_inside() {
    let mut whole = 0;
    let mut checked = 0;
    for size in [[0.20, 0.20], [0.28, 0.25], [0.36, 0.30]] {
        for cx in [0.35, 0.45, 0.55, 0.65] {
            for cy in [-0.45, -0.3, -0.15, 0.0, 0.15, 0.3, 0.45] {
                let (_, state) = empty_basket([cx, cy], [size[0], size[1], 0.1]);
                let target = &state.containers[0];
                for carry in [0.30, 0.40, 0.48] {
                    let reach = Reach::new(target, carry);
                    let Some((lo, hi)) = reach.whole else {
                        continue;
                    };
                    whole += 1;
                    for i in 0..=4 {
                        for j in 0..=4 {
                            let x = lo.x + (hi.x - lo.x) * f64::from(i) / 4.0;
                            let y = lo.y + (hi.y - lo.y) * f64::from(j) / 4.0;
                            checked += 1;
                            assert!(
                                proact_model::reach::reachable(x, y, carry),
                                "({x:.3}, {y:.3}) at {carry} m in a {size:?} container at \
                                 ({cx}, {cy}) is taken as reached but is not"
                            );
                        }
                    }
                }
            }
        }
    }
    // Containers well inside the reach are reached whole (67 of the 252);
    // those towards the table's far corners (1.0 m away) are not: the
    // test covers both.
    assert!(whole > 40 && whole < 200, "{whole} of 252 reached whole");
    assert!(checked == whole * 25);
    let (_, state) = empty_basket([0.65, 0.45], [0.36, 0.30, 0.1]);
    let edge = Reach::new(&state.containers[0], 0.48);
    assert!(
        edge.whole.is_none(),
        "a container past the reach is asked spot by spot"
    );
    assert!(edge.at(&Vector2::new(0.50, 0.32)));
    assert!(!edge.at(&Vector2::new(0.80, 0.55)));
}

#[test]
fn a_release_spot_where_the_wrist_would_hit_a_tall_neighbour_gives_way_to_the_next() {
    // Generated G7-0099: a tennis ball let go beside a mustard bottle,
    // where the 2-D model saw the fingers' room around it but not the
    // wrist (link 7) above them: every way down to it hit the bottle.
    // Here a cube after a ball, beside a bottle 4 cm off a basket's
    // centre: the 2-D model's first spot is such a one; the place goes
    // to one where it stays pickable. With the 2-D model of the fingers
    // and the planner's checks of the fingers alone (the described hand's
    // grasps are checked in 3-D by the ranking itself).
    let (q, mut state) = empty_basket([0.566, -0.281], [0.281, 0.231, 0.114]);
    let target = state.containers[0].clone();
    let planner = Planner::default().fingers_only();
    state.objects.push(Object {
        id: 1,
        label: "mustard_bottle".into(),
        pose: pose([0.526, -0.281, WALL + half_height("mustard_bottle")], 22.0),
        location: Location::Container(target.id.clone()),
        confidence: 1.0,
        category: None,
    });
    hold(&mut state, &q, 2, "tennis_ball", 0.0);
    let first = release_spots(&fingers(&state, &target, "tennis_ball"), 0.3, None)[0];
    let_go(&mut state, &target, &first, 0.0);
    hold(&mut state, &q, 3, "cube", 0.0);
    let spots = release_spots(&fingers(&state, &target, "cube"), 0.3, None);
    assert!(spots.len() > 1, "alternatives offered: {spots:?}");
    // The first spot spoils the cube's own pick.
    let mut there = state.clone();
    let_go(&mut there, &target, &spots[0], spots[0].turn.to_degrees());
    let refused = planner.pick(&q, &there, 3);
    assert!(
        matches!(&refused, Err(e) if e.hits_perceived_object()),
        "the 2-D model's first spot at {:?}: {refused:?}",
        spots[0].at
    );
    assert_eq!(
        planner.spoiled_picks(&q, &state, &target, &spots[0]),
        vec![3]
    );
    // The place goes elsewhere, and everything inside stays pickable.
    let m = planner
        .place(&q, &state, "cube", hang_of("cube"), &target)
        .expect("place plans");
    let at_open = proact_model::arm::tcp(&crate::motion::tests::at_grip(&q, &m, Grip::Open));
    let landed = Release {
        at: Vector3::new(at_open.translation.x, at_open.translation.y, 0.0),
        turn: turn_at_release(&q, &m),
        clear: true,
    };
    assert!(
        (landed.at - spots[0].at).xy().norm() > 0.01,
        "not the first spot {:?}: {:?}",
        spots[0].at,
        landed.at
    );
    let_go(&mut state, &target, &landed, landed.turn.to_degrees());
    for o in &state.objects {
        if let Err(e) = planner.pick(&m.end, &state, o.id) {
            panic!(
                "{} ({}) cannot be picked after the place: {e}",
                o.id, o.label
            );
        }
    }
}

/// The planner with the described hand and no fallback to the fingers
/// alone: what a real Franka Hand can pick.
fn real_hand() -> Planner {
    Planner::new(crate::motion::MotionParams {
        hand: HandModel::Described,
        hand_fallback: false,
        ..crate::motion::MotionParams::default()
    })
}

/// A release asked for with the 2-D model of the fingers alone.
fn fingers<'a>(state: &'a EnvState, target: &'a Container, label: &'a str) -> Ask<'a> {
    Ask {
        hand: HandModel::FingersOnly,
        ..Ask::new(state, target, label)
    }
}

/// [`Floor::hides`] for `label` standing upright at `(x, y)` in the basket
/// of `state`, seen from `eye`.
fn hidden_at(state: &EnvState, label: &str, x: f64, y: f64, eye: [f64; 3]) -> f64 {
    let target = state.containers[0].clone();
    let floor = Floor::new(state, &target, 1.0, HandModel::default());
    let item = floor
        .item(label, &UnitQuaternion::identity())
        .moved_to(Vector2::new(x, y));
    floor.hides(&item, &Vector3::from(eye), &target)
}

#[test]
fn what_a_tall_object_hides_from_the_camera_and_what_it_does_not() {
    let (_, state) = empty_basket([0.5, 0.0], [0.3, 0.26, 0.1]);
    // The default camera: in front of the table, 0.95 m up.
    let eye = [1.2, 0.0, 0.95];
    for x in [0.40, 0.5, 0.6] {
        // A mustard bottle (19 cm, above the 10 cm rim) hides more than
        // two small objects' worth of floor or table wherever it stands.
        let bottle = hidden_at(&state, "mustard_bottle", x, 0.0, eye);
        assert!(bottle > 2.0 * HIDDEN_STEP, "x {x}: {bottle}");
        // A 5 cm cube hides less than a cube's footprint.
        let cube = hidden_at(&state, "cube", x, 0.0, eye);
        assert!(cube < HIDDEN_STEP, "x {x}: {cube}");
        // Seen from straight above, nothing beyond its own footprint.
        let above = hidden_at(&state, "mustard_bottle", x, 0.0, [x, 0.0, 1.5]);
        assert!(above < 1e-9, "x {x}: {above}");
    }
    // Seen from higher up the same camera line, the shadow is shorter.
    let high = hidden_at(&state, "mustard_bottle", 0.6, 0.0, [1.2, 0.0, 1.6]);
    assert!(high < hidden_at(&state, "mustard_bottle", 0.6, 0.0, eye));
}

#[test]
fn a_tall_object_is_released_where_it_hides_the_least_from_the_camera() {
    // A cube at the basket's far side: by room alone the bottle goes to
    // the near side, farthest from it, where its shadow covers the floor
    // between them.
    let (_, mut state) = empty_basket([0.5, 0.0], [0.3, 0.26, 0.1]);
    let target = state.containers[0].clone();
    state.objects.push(Object {
        id: 1,
        label: "cube".into(),
        pose: pose([0.40, 0.0, WALL + 0.025], 0.0),
        location: Location::Container(target.id.clone()),
        confidence: 1.0,
        category: None,
    });
    state.objects.push(Object {
        id: 2,
        label: "mustard_bottle".into(),
        pose: pose([0.4, 0.3, 0.3], 0.0),
        location: Location::Gripper,
        confidence: 1.0,
        category: None,
    });
    state.gripper.holding = Some(2);
    let eye = Vector3::new(1.2, 0.0, 0.95);
    let blind = release_spots(&Ask::new(&state, &target, "mustard_bottle"), 0.3, None)[0].at;
    let seeing = release_spots(
        &Ask::new(&state, &target, "mustard_bottle"),
        0.3,
        Some(&eye),
    )[0]
    .at;
    state.objects.truncate(1);
    let (h_blind, h_seeing) = (
        hidden_at(&state, "mustard_bottle", blind.x, blind.y, eye.into()),
        hidden_at(&state, "mustard_bottle", seeing.x, seeing.y, eye.into()),
    );
    assert!(
        h_seeing < h_blind,
        "at ({:.3}, {:.3}) {:.0} cm² hidden, by room alone ({:.3}, {:.3}) {:.0} cm²",
        seeing.x,
        seeing.y,
        h_seeing * 1e4,
        blind.x,
        blind.y,
        h_blind * 1e4
    );
}

#[test]
fn a_small_object_is_released_where_the_camera_sees_it_over_the_walls() {
    // Generated G7-0453's green basket: 12 cm deep, its near wall (towards
    // the camera) at x 0.405; a mug at its far side. By room alone the
    // cube goes to the near side, where the wall hides its top.
    let (_, mut state) = empty_basket([0.305, -0.162], [0.201, 0.223, 0.118]);
    let target = state.containers[0].clone();
    state.objects.push(Object {
        id: 1,
        label: "mug".into(),
        pose: pose([0.262, -0.196, WALL + half_height("mug")], 0.0),
        location: Location::Container(target.id.clone()),
        confidence: 1.0,
        category: None,
    });
    state.objects.push(Object {
        id: 2,
        label: "cube".into(),
        pose: pose([0.4, 0.3, 0.3], 34.0),
        location: Location::Gripper,
        confidence: 1.0,
        category: None,
    });
    state.gripper.holding = Some(2);
    let eye = Vector3::new(1.2, 0.0, 0.95);
    let floor = Floor::new(&state, &target, 1.0, HandModel::default());
    let cube_at = |at: Vector3<f64>| {
        floor
            .item("cube", &UnitQuaternion::identity())
            .moved_to(Vector2::new(at.x, at.y))
    };
    let blind = release_spots(&Ask::new(&state, &target, "cube"), 0.3, None)[0].at;
    assert!(
        floor.out_of_sight(&cube_at(blind), &eye, &target),
        "by room alone at ({:.3}, {:.3}): the test needs a spot the wall hides",
        blind.x,
        blind.y
    );
    let seeing = release_spots(&Ask::new(&state, &target, "cube"), 0.3, Some(&eye))[0].at;
    assert!(
        !floor.out_of_sight(&cube_at(seeing), &eye, &target),
        "at ({:.3}, {:.3}) the wall hides the cube's top",
        seeing.x,
        seeing.y
    );
    // A mustard bottle stands above the rim: seen anywhere; and seen from
    // straight above, a cube is seen anywhere too.
    for x in [0.24, 0.30, 0.37] {
        let at = Vector2::new(x, -0.12);
        let bottle = floor
            .item("mustard_bottle", &UnitQuaternion::identity())
            .moved_to(at);
        assert!(!floor.out_of_sight(&bottle, &eye, &target), "x {x}");
        let cube = floor.item("cube", &UnitQuaternion::identity()).moved_to(at);
        assert!(
            !floor.out_of_sight(&cube, &Vector3::new(x, -0.12, 1.5), &target),
            "x {x}"
        );
    }
}
