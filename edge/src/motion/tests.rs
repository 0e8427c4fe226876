//! The motion planner's tests: picks, places, lines, collisions along the
//! planned motions (shared helpers used by `placement`'s tests too).

use super::*;
use crate::collision::{HandModel, Scene};
use nalgebra::{Isometry3, Vector3};
use planner::Aim;
use proact_model::arm::{self, DOF, Joints};
use proact_model::pose::pose_of as model_pose;
use proact_protocol::EnvState;

#[test]
fn a_stop_decelerates_within_the_limit() {
    let q0 = arm::ready();
    let mut q1 = q0;
    q1[0] += 1.0;
    q1[3] += 0.5;
    let points: Vec<Joints> = (0..=50)
        .map(|k| std::array::from_fn(|j| q0[j] + (q1[j] - q0[j]) * k as f64 / 50.0))
        .collect();
    let path = JointPath::timed(points, 0.5);
    let t = path.duration() / 2.0;
    let stop = path.stopping_from(t);
    assert_eq!(stop.at(0.0).0, path.at(t).0, "starts where the motion was");
    assert!(stop.duration() > 0.0 && stop.duration() < path.duration() / 2.0);
    let (end, v) = stop.at(stop.duration());
    assert!(v.iter().all(|v| v.abs() < 1e-9));
    assert!(end[0] < q1[0], "stops before the end");
}

/// Makes this test process's arm the Panda: for regression data recorded
/// on the Panda description (its joint angles are outside the FR3's
/// limits, or at the Panda's). One process per test (`cargo nextest`,
/// `scripts/test.sh`) lets a test choose its arm.
fn on_the_panda() {
    arm::select(proact_model::robot::Robot::panda().clone())
        .expect("a test choosing its arm runs in a process of its own (cargo nextest)");
}

/// S1's initial world and its true state.
/// S1's world and its true state (shared with `placement`'s tests).
pub(super) fn s1() -> (proact_sim::world::World, EnvState) {
    let p =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/scenarios/S1.toml");
    let s = proact_sim::scenario::Scenario::load(&p).expect("S1");
    let w = proact_sim::world::World::new(&s, 30.0);
    let state = w.truth(&proact_protocol::RobotId::new("r1").expect("id"), 0);
    (w, state)
}

/// An upright `label` standing on the table at `p`, perceived for sure.
fn on_table(id: u32, label: &str, p: [f64; 3]) -> proact_protocol::Object {
    proact_protocol::Object {
        id,
        label: label.into(),
        pose: proact_protocol::Pose {
            p,
            q: [0.0, 0.0, 0.0, 1.0],
        },
        location: proact_protocol::Location::Table,
        confidence: 1.0,
        category: None,
    }
}

/// `state`'s first container moved to `centre` and sized `size`
/// (shared with `placement`'s tests).
pub(super) fn resize_first_container(state: &mut EnvState, centre: [f64; 2], size: [f64; 3]) {
    let c = &mut state.containers[0];
    c.min = [centre[0] - size[0] / 2.0, centre[1] - size[1] / 2.0, 0.0];
    c.max = [
        centre[0] + size[0] / 2.0,
        centre[1] + size[1] / 2.0,
        size[2],
    ];
}

#[test]
fn a_ball_perceived_tilted_is_still_picked() {
    // A ball's orientation is arbitrary: its box stays upright, or a
    // tilted box would reach below the table and every lift "collides".
    let (w, mut state) = s1();
    let r = proact_model::objects::object("tennis_ball").map_or(0.033, |k| k.size()[2] / 2.0);
    // A box corner straight down: its box would reach √3 r below the centre.
    let axis = nalgebra::Unit::new_normalize(Vector3::new(1.0, -1.0, 0.0));
    let tilt = nalgebra::UnitQuaternion::from_axis_angle(&axis, (1.0f64 / 3f64.sqrt()).acos());
    let q = tilt.quaternion();
    state.objects.push(proact_protocol::Object {
        id: 99,
        label: "tennis_ball".into(),
        pose: proact_protocol::Pose {
            p: [0.33, 0.22, r],
            q: [q.i, q.j, q.k, q.w],
        },
        location: proact_protocol::Location::Table,
        confidence: 1.0,
        category: None,
    });
    Planner::default()
        .pick(&w.q, &state, 99)
        .expect("the tilted ball is picked");
}

#[test]
fn a_mug_close_in_front_of_the_base_is_picked_from_over_either_basket() {
    // The arm folds over itself there (joint 4 at its limit, joints 1
    // and 3 nearly in line): going up from the grasp the redundant
    // joints swing far for millimetres of TCP travel. A generated
    // scenario failed here on "IK jumped 1.77 rad"; the line is now
    // followed in halved steps.
    let (_, mut state) = s1();
    let q = nalgebra::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 159f64.to_radians());
    let q = q.quaternion();
    state.objects.push(proact_protocol::Object {
        id: 99,
        label: "mug".into(),
        pose: proact_protocol::Pose {
            p: [0.269, -0.027, 0.04],
            q: [q.i, q.j, q.k, q.w],
        },
        location: proact_protocol::Location::Table,
        confidence: 1.0,
        category: None,
    });
    let planner = Planner::default();
    for (x, y) in [(0.6, -0.367), (0.633, 0.376), (0.45, 0.0)] {
        let over = planner::down(Vector3::new(x, y, 0.35), 0.3);
        let q0 = ik::solve(&over, &arm::ready()).expect("start");
        let pick = planner
            .pick(&q0, &state, 99)
            .unwrap_or_else(|e| panic!("from over ({x}, {y}): {e}"));
        for seg in &pick.segments {
            if let Segment::Move(path) = seg {
                for w in path.points.windows(2) {
                    let step = (0..DOF)
                        .map(|j| (w[1][j] - w[0][j]).abs())
                        .fold(0.0, f64::max);
                    assert!(step <= MAX_JOINT_STEP + 1e-9, "{step}");
                }
            }
        }
    }
}

#[test]
fn no_link_passes_through_a_tall_bottle_beside_the_object_picked() {
    // Issue 16: a tall object between the arm and its target is gone
    // around or the pick refused, never passed through (generated
    // G1-0070: link 4 through a mustard bottle on the way down). Every
    // millisecond of every planned pick (the timed trajectory, not only
    // the checked waypoints), no link touches the bottle's hull: the
    // planning margin covers the way between them.
    let (_, base) = s1();
    let mut planned = 0;
    for (cx, cy) in [(0.35, -0.3), (0.55, 0.0), (0.3, 0.25), (0.65, -0.35)] {
        for k in 0..8 {
            let a = f64::from(k) * std::f64::consts::FRAC_PI_4;
            let bottle = [cx + 0.1 * a.cos(), cy + 0.1 * a.sin(), 0.095];
            let mut state = base.clone();
            state.containers.clear();
            state.objects = vec![
                on_table(1, "cube", [cx, cy, 0.025]),
                on_table(2, "mustard_bottle", bottle),
            ];
            let Ok(m) = Planner::default().pick(&arm::ready(), &state, 1) else {
                continue;
            };
            planned += 1;
            let only_bottle = EnvState {
                objects: vec![state.objects[1].clone()],
                ..state.clone()
            };
            let scene = Scene::from_state(&only_bottle, &[]).with_link_margin(0.0);
            for (si, seg) in m.segments.iter().enumerate() {
                let Segment::Move(path) = seg else { continue };
                let n = (path.duration() * 1e3).ceil() as usize;
                for i in 0..=n {
                    let q = path.state(i as f64 * 1e-3).q;
                    if let Some(hit) = scene.collision(&q, crate::collision::Hand::Open(0.0)) {
                        assert!(
                            !hit.starts_with("link"),
                            "cube at ({cx}, {cy}), bottle at {bottle:?}: seg {si} t {i} of {n} ms: {hit}"
                        );
                    }
                }
            }
        }
    }
    assert!(
        planned >= 24,
        "most picks beside a bottle plan: {planned} of 32"
    );
}

#[test]
fn a_neighbour_perceived_millimetres_in_the_fingers_way_is_passed_only_with_pose_tolerance() {
    // A cube boxed in by four baseballs whose perceived boxes reach to
    // within 3.9 cm of its centre: every grasp's fingers (4.2 cm out
    // even pre-shaped) would go 2.5 mm into one. Off by the poses'
    // error, the tolerant planner passes them; 6.5 mm in, it refuses.
    let boxed_in = |d: f64| {
        let (_, mut state) = s1();
        state.objects.clear();
        state.objects.push(on_table(1, "cube", [0.5, -0.2, 0.025]));
        for (k, (dx, dy)) in [(d, 0.0), (-d, 0.0), (0.0, d), (0.0, -d)]
            .iter()
            .enumerate()
        {
            let id = k as u32 + 2;
            state
                .objects
                .push(on_table(id, "baseball", [0.5 + dx, -0.2 + dy, 0.0365]));
        }
        state
    };
    let q = arm::ready();
    let plain = Planner::default();
    let tolerant = plain.tolerant();
    assert_eq!(tolerant.params.pose_tolerance, 0.004);
    let close = boxed_in(0.0365 + 0.039);
    let refused = plain.pick(&q, &close, 1);
    assert!(
        matches!(&refused, Err(e) if e.hits_perceived_object()),
        "{refused:?}"
    );
    tolerant.pick(&q, &close, 1).expect("within the pose error");
    let closer = boxed_in(0.0365 + 0.035);
    let refused = tolerant.pick(&q, &closer, 1);
    assert!(
        matches!(&refused, Err(e) if e.hits_perceived_object()),
        "6.5 mm in is more than the pose error: {refused:?}"
    );
    // Clear of them, both plan.
    let apart = boxed_in(0.0365 + 0.045);
    plain.pick(&q, &apart, 1).expect("room for the fingers");
}

#[test]
fn a_cube_grasped_close_in_front_of_the_base_is_carried_over_a_basket_wall_beside_it() {
    // Generated scenario G7-0004, as the executor had it: a pick
    // stopped just after the fingers closed on a cube 24 cm in front
    // of the base (a change seen). The arm cannot rise straight up
    // there (the forearm folds onto the upper arm), and from as high
    // as it got the straight line over the basket carried the cube
    // through the wall: refused four times. The joint-space move over
    // it is clear.
    let (_, mut state) = s1();
    state.objects.clear();
    state.containers.truncate(1);
    resize_first_container(&mut state, [0.487, -0.15], [0.283, 0.249, 0.098]);
    let yawed = |p: [f64; 3], yaw: f64| {
        let q = nalgebra::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
        let q = q.quaternion();
        proact_protocol::Pose {
            p,
            q: [q.i, q.j, q.k, q.w],
        }
    };
    let target = state.containers[0].clone();
    state.objects.push(proact_protocol::Object {
        id: 6,
        label: "cube".into(),
        pose: yawed([0.4162, -0.2114, 0.033], 2.204),
        location: proact_protocol::Location::Container(target.id.clone()),
        confidence: 1.0,
        category: None,
    });
    state.objects.push(proact_protocol::Object {
        id: 2,
        label: "cube".into(),
        pose: yawed([0.239, -0.017, 0.0252], 0.436),
        location: proact_protocol::Location::Gripper,
        confidence: 1.0,
        category: None,
    });
    state.gripper.holding = Some(2);
    let q: Joints = [
        -1.890_009, -0.371_261, 2.283_240, -2.935_171, 1.719_079, 2.860_321, 0.623_560,
    ];
    let planner = Planner::default();
    let m = planner
        .place(&q, &state, "cube", hang_of("cube"), &target)
        .expect("carried into the basket");
    // Every sample clear of the wall with the cube in the hand.
    let scene = Scene::from_state(&state, &[2]);
    let held = crate::collision::Held {
        half: crate::collision::half_extents("cube"),
        in_tcp: arm::tcp(&q).inverse() * crate::isometry(&state.objects[1].pose),
    };
    for seg in &m.segments {
        match seg {
            Segment::Move(path) => {
                for p in &path.points[1..] {
                    assert_eq!(
                        scene.collision(p, crate::collision::Hand::Holding(&held)),
                        None,
                        "at {:?}",
                        arm::tcp(p).translation.vector
                    );
                }
            }
            Segment::Grip(Grip::Open) => break,
            Segment::Grip(_) => {}
        }
    }
}

#[test]
fn a_place_from_a_pick_stopped_right_after_the_grasp_lifts_the_object_off_the_table() {
    // Generated G7-0084, as the executor had it: a removal elsewhere
    // stopped the pick of a baseball 25 cm in front of the base as the
    // fingers closed; the ball still stood on the table in the hand and
    // the place's straight rise was refused ("the held object would hit
    // the table") four times. Recorded on the Panda.
    on_the_panda();
    let state: EnvState = serde_json::from_str(
        r#"{"v":1,"robot":"r1","seq":184,"stamp_ms":12133,"objects":[{"id":1,"label":"mug","pose":{"p":[0.5866110184836066,-0.4630156388950267,0.0480000501102866],"q":[-0.0002913128208538383,-0.00023384019811321596,-0.5365725707219595,0.8438540968700872]},"location":"red_basket","confidence":0.9210864},{"id":2,"label":"baseball","pose":{"p":[0.25304747542462863,-0.026046378561671253,0.0482195659294577],"q":[-0.07928715740616346,-0.15462105896947106,0.019697502180148093,0.9845902107991277]},"location":"gripper","confidence":0.91935354},{"id":3,"label":"sugar_box","pose":{"p":[0.4079618895754017,-0.09608324375797603,0.08745979500004723],"q":[-0.0009727595608577777,-0.0006382509886798845,-0.8387609950286725,0.5444985212037076]},"location":"table","confidence":0.9210807},{"id":5,"label":"mustard_bottle","pose":{"p":[0.6449851258281402,-0.16701752942358095,0.09497455118044547],"q":[0.00048378340324829294,0.00006506930296753738,0.9401276392460075,-0.34082221706533855]},"location":"table","confidence":0.92268264}],"containers":[{"id":"red_basket","label":"basket","min":[0.41050000000000003,-0.56,0.0],"max":[0.6575,-0.366,0.087]},{"id":"white_basket","label":"basket","min":[0.21750000000000003,0.308,0.0],"max":[0.4545,0.546,0.09]}],"gripper":{"holding":2}}"#,
    )
    .expect("state");
    let q: Joints = [
        -2.0262260987750653,
        -0.06201887949603411,
        2.2184727937759843,
        -3.0672462957744973,
        0.9345011646929121,
        3.0803194333346293,
        1.5493819519425396,
    ];
    let target = state.container("white_basket").expect("basket").clone();
    let m = Planner::default()
        .place(&q, &state, "baseball", hang_of("baseball"), &target)
        .expect("lifted off the table and carried to the basket");
    // It rises first: the TCP goes straight up from where it closed.
    let Some(Segment::Move(first)) = m.segments.first() else {
        panic!("a move first");
    };
    let (a, b) = (arm::tcp(&first.points[0]), arm::tcp(&first.points[1]));
    assert!(b.translation.z > a.translation.z, "up, off the table");
}

#[test]
fn a_place_from_a_pick_stopped_during_its_lift_rises_out_of_the_basket_it_came_from() {
    // Generated G7-0580, as the executor had it: the goal changed while
    // the apple was being lifted out of white_basket, and changed back;
    // the place into white_basket from there, the apple still below the
    // rim, was refused four times ("the held object would hit the wall
    // of white_basket" on the rise).
    let state: EnvState = serde_json::from_str(
        r#"{"v":1,"robot":"r1","seq":396,"stamp_ms":26133,"objects":[{"id":1,"label":"cube","pose":{"p":[0.29157029153724157,0.392196155988504,0.03303664260942771],"q":[-0.0007288148865177286,0.000160942686645581,0.7507682358096024,0.6605652874816004]},"location":"red_basket","confidence":0.9210056},{"id":2,"label":"apple","pose":{"p":[0.5795515552570406,0.09101451103557809,0.04543554313977591],"q":[0.033036246114685724,-0.1389262694660308,-0.03743145823610176,0.9890434692313678]},"location":"gripper","confidence":0.9181055},{"id":3,"label":"tennis_ball","pose":{"p":[0.4969512132000302,0.22002437966439897,0.032620186420249525],"q":[-0.049712671820845454,-0.15457081421313681,-0.16679165498315196,0.9725312629843327]},"location":"table","confidence":0.92119265},{"id":4,"label":"sugar_box","pose":{"p":[0.33486783980750606,0.030976834219418742,0.08746511590015454],"q":[0.0005710885471303828,0.0013781431258048523,0.9981817260450611,0.06025791540618134]},"location":"table","confidence":0.9195472}],"containers":[{"id":"red_basket","label":"basket","min":[0.23400000000000004,0.3155,0.0],"max":[0.448,0.5405,0.091]},{"id":"white_basket","label":"basket","min":[0.4865,-0.0655,0.0],"max":[0.7575000000000001,0.1415,0.117]},{"id":"green_basket","label":"basket","min":[0.269,-0.4115,0.0],"max":[0.541,-0.1745,0.092]}],"gripper":{"holding":2}}"#,
    )
    .expect("state");
    let q: Joints = [
        -0.8142035446280139,
        0.9690876952123207,
        1.0105155237193297,
        -1.9801944568601724,
        -1.1120582491686095,
        2.248758986682638,
        0.9102532658458569,
    ];
    let target = state.container("white_basket").expect("basket").clone();
    let label = state.object(2).expect("held").label.clone();
    let m = Planner::default()
        .place(&q, &state, &label, hang_of(&label), &target)
        .expect("lifted out of the basket and put back");
    let Some(Segment::Move(first)) = m.segments.first() else {
        panic!("a move first");
    };
    let (a, b) = (arm::tcp(&first.points[0]), arm::tcp(&first.points[1]));
    assert!(b.translation.z > a.translation.z, "up, out of the basket");
}

#[test]
fn an_object_perceived_a_millimetre_into_the_table_is_lifted_off_it() {
    // Generated G7-0563, as the executor had it: a banana whose box was
    // perceived 0.6 mm into the table; its lift was refused ("the held
    // object would hit the table") four times.
    let state: EnvState = serde_json::from_str(
        r#"{"v":1,"robot":"r1","seq":841,"stamp_ms":55933,"objects":[{"id":1,"label":"mustard_bottle","pose":{"p":[0.686134516247507,0.31700284878205537,0.10297377464522776],"q":[0.000045764837057436634,0.00011606686420021465,0.7540780838919696,0.6567847652221224]},"location":"white_basket","confidence":0.9205123},{"id":2,"label":"baseball","pose":{"p":[0.43971930984880186,-0.11990513187799656,0.044438018911832605],"q":[-0.04567198817942598,-0.24762104069008184,0.08962563495658828,0.9636208462159414]},"location":"red_basket","confidence":0.9176926},{"id":3,"label":"cube","pose":{"p":[0.42243954469140627,-0.0032324585877684677,0.03297995671600968],"q":[0.0010832032016034642,-0.0002385369472941396,0.7926081434838851,0.6097303507731747]},"location":"red_basket","confidence":0.922023},{"id":4,"label":"mug","pose":{"p":[0.5665533646837314,0.3129123900819044,0.047943729630408806],"q":[0.0004266241523238079,0.0009709275210323197,0.3142514071447234,0.9493392061845665]},"location":"white_basket","confidence":0.9178075},{"id":5,"label":"baseball","pose":{"p":[0.32133075242437625,0.015479705075329532,0.04446934836091471],"q":[-0.09270032898232158,-0.1509047548889755,0.0464870640822545,0.9830937680768203]},"location":"red_basket","confidence":0.9197588},{"id":6,"label":"cube","pose":{"p":[0.2749432681846577,-0.06396510499314141,0.03301773141630857],"q":[0.0013391396744498812,-0.002361843239951179,-0.42981337996869895,0.9029136651980214]},"location":"red_basket","confidence":0.9182142},{"id":7,"label":"cube","pose":{"p":[0.32135304979432505,-0.1239122613284336,0.032954916204410836],"q":[0.0010044984317245963,0.002226371352514198,0.5953372085956228,0.8034722411602492]},"location":"red_basket","confidence":0.92023474},{"id":8,"label":"banana","pose":{"p":[0.41195777791207755,0.44653658023566883,0.017872966184551822],"q":[-0.12002641078163759,-0.1170636743323201,0.9798777438933457,0.10830218783192547]},"location":"table","confidence":0.91985536}],"containers":[{"id":"red_basket","label":"basket","min":[0.20299999999999999,-0.188,0.0],"max":[0.489,0.06,0.108]},{"id":"white_basket","label":"basket","min":[0.489,0.2375,0.0],"max":[0.735,0.4885,0.085]}],"gripper":{"holding":null}}"#,
    )
    .expect("state");
    let q: Joints = [
        0.19601338501649315,
        -0.7939360257604442,
        -0.12618268185370934,
        -2.3549323734683276,
        -0.08986715438886127,
        1.5650105641239065,
        0.020025377161860997,
    ];
    Planner::default()
        .pick(&q, &state, 8)
        .expect("picked and lifted off the table");
}

#[test]
fn a_tall_neighbour_beside_the_only_grasp_gets_a_narrow_pre_grasp_opening() {
    // Two sugar boxes side by side along their narrow (4.5 cm) side,
    // 2 cm apart: too long across x for the hand, so the fingers must
    // close across y, and fully open (4.5 cm out from the centre) they
    // would come down on the neighbour.
    let (w, mut state) = s1();
    let sugar = |id, y: f64| proact_protocol::Object {
        id,
        label: "sugar_box".into(),
        pose: proact_protocol::Pose {
            p: [0.5, y, 0.0875],
            q: [0.0, 0.0, 0.0, 1.0],
        },
        location: proact_protocol::Location::Table,
        confidence: 1.0,
        category: None,
    };
    state.objects = vec![sugar(1, 0.0), sugar(2, 0.065)];
    // The fingers-only model (`motion.hand = "fingers"`), what the fallback plans with.
    let planner = Planner::default().fingers_only();
    let pick = planner.pick(&w.q, &state, 1).expect("a narrow grasp plans");
    let preshape: Vec<_> = pick
        .segments
        .iter()
        .filter_map(|s| match s {
            Segment::Grip(Grip::Preshape { mm }) => Some(*mm),
            _ => None,
        })
        .collect();
    // 4.5 cm of box and the margin on each side.
    let want = ((0.045 + 2.0 * planner::PRESHAPE_MARGIN) * 1e3).round() as u16;
    assert_eq!(preshape, vec![want], "{:?}", pick.segments);
    // The neighbour 3 cm further away: fully open fingers fit.
    state.objects[1].pose.p[1] = 0.095;
    let pick = planner.pick(&w.q, &state, 1).expect("plans");
    assert!(
        !pick
            .segments
            .iter()
            .any(|s| matches!(s, Segment::Grip(Grip::Preshape { .. }))),
        "{:?}",
        pick.segments
    );
    // Closer than the fingers' thickness and the margin: no grasp.
    state.objects[1].pose.p[1] = 0.052;
    let err = planner
        .pick(&w.q, &state, 1)
        .expect_err("no room for a finger");
    assert_eq!(err.code(), "collision", "{err}");
}

#[test]
fn pick_and_place_motions_stay_within_the_joint_limits() {
    let (w, state) = s1();
    let planner = Planner::default();
    let scale = planner.params.speed_scale;
    for o in &state.objects {
        let pick = planner.pick(&w.q, &state, o.id).expect("pick plans");
        let bin = &state.containers[0];
        let place = planner
            .place(&pick.end, &state, &o.label, hang_of(&o.label), bin)
            .expect("place plans");
        for seg in pick.segments.iter().chain(&place.segments) {
            let Segment::Move(path) = seg else { continue };
            let dt = 1e-3;
            let steps = (path.duration() / dt).ceil() as usize;
            let qs: Vec<Joints> = (0..=steps).map(|k| path.at(k as f64 * dt).0).collect();
            for k in 1..qs.len() {
                let lim = arm::limits();
                // Joint j indexes the samples and three limit arrays.
                #[allow(clippy::needless_range_loop)]
                for j in 0..DOF {
                    // Finite differences at 1 kHz within the scaled
                    // velocity, acceleration and jerk limits.
                    let v = (qs[k][j] - qs[k - 1][j]) / dt;
                    assert!(
                        v.abs() <= lim.dq_max[j] * scale * 1.001,
                        "{}: joint {j} at {v}",
                        o.label
                    );
                    if k >= 2 {
                        let a = (qs[k][j] - 2.0 * qs[k - 1][j] + qs[k - 2][j]) / (dt * dt);
                        assert!(
                            a.abs() <= lim.ddq_max[j] * scale * 1.001,
                            "{}: joint {j} accelerates at {a}",
                            o.label
                        );
                    }
                    if k >= 3 {
                        let jerk = (qs[k][j] - 3.0 * qs[k - 1][j] + 3.0 * qs[k - 2][j]
                            - qs[k - 3][j])
                            / (dt * dt * dt);
                        assert!(
                            jerk.abs() <= lim.dddq_max[j] * scale * 1.001,
                            "{}: joint {j} jerks at {jerk}",
                            o.label
                        );
                    }
                }
                assert!(
                    arm::limit_violation(&qs[k]).is_none(),
                    "{}: inside the joint limits",
                    o.label
                );
            }
        }
        assert!(
            pick.duration() < 10.0,
            "{}: a pick takes {:.1} s",
            o.label,
            pick.duration()
        );
    }
}

#[test]
fn a_transit_from_a_folded_over_branch_swings_the_wrist_over_up_high() {
    // Where a generated scenario's pick left the arm (joints 1 and 3
    // nearly opposite, the arm folded over itself), holding at transit
    // height: no IK branch near it reaches over the basket, and every
    // straight joint line to one tilts the hand just past 30° well above
    // the transit height ("IK jumped 5.79 rad", four times). Up there
    // the wrist may swing over (up to 60°), every sample still checked.
    let (_, state) = s1();
    let scene = Scene::from_state(&state, &[]);
    let a: Joints = [-2.4085, -0.9439, 2.6708, -0.7857, 0.3780, 1.6668, -2.0361];
    let b: Joints = [-0.1985, 0.3656, -0.7182, -1.4902, 0.2421, 1.7652, -0.2302];
    let (from, to) = (
        arm::tcp(&a).translation.vector,
        arm::tcp(&b).translation.vector,
    );
    let mut q = a;
    let planner = Planner::default();
    let Segment::Move(path) = planner
        .travel(
            &mut q,
            from,
            to,
            Aim::of(&a),
            Aim::of(&b),
            "over the basket",
            (&scene, crate::collision::Hand::open()),
        )
        .expect("a way over")
    else {
        panic!("a move");
    };
    assert!((arm::tcp(&q).translation.vector - to).norm() < 1e-3);
    let low = from.z.min(to.z) - planner.params.clearance * 0.5;
    for p in &path.points {
        let t = arm::tcp(p);
        let tilt = (t.rotation * Vector3::z()).dot(&-Vector3::z()).acos();
        assert!(t.translation.vector.z >= low - 1e-9);
        assert!(tilt <= 60f64.to_radians() + 1e-9, "{}°", tilt.to_degrees());
        assert!(scene.collision(p, crate::collision::Hand::open()).is_none());
    }
}

#[test]
fn unreachable_targets_fail_with_a_reason() {
    let (w, mut state) = s1();
    state.objects[0].pose.p = [2.5, 0.0, 0.03];
    let err = Planner::default()
        .pick(&w.q, &state, state.objects[0].id)
        .expect_err("too far");
    assert_eq!(err.code(), "unreachable");
    assert!(err.to_string().contains("object"), "{err}");
    assert!(matches!(
        Planner::default().pick(&w.q, &state, 999),
        Err(MotionError::UnknownObject(999))
    ));
}

/// S1 with its first basket moved to `centre`, sized `size`, and its
/// first object (a cube, of `label`) on the table at `at` turned by
/// `yaw_deg`.
fn beside_a_basket(
    centre: [f64; 2],
    size: [f64; 3],
    label: &str,
    at: [f64; 2],
    yaw_deg: f64,
) -> (proact_sim::world::World, EnvState) {
    let (w, mut state) = s1();
    resize_first_container(&mut state, centre, size);
    state.objects.truncate(1);
    let o = &mut state.objects[0];
    o.label = label.into();
    o.location = proact_protocol::Location::Table;
    let q = nalgebra::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_deg.to_radians());
    let q = q.quaternion();
    o.pose = proact_protocol::Pose {
        p: [at[0], at[1], planner::half_height(label)],
        q: [q.i, q.j, q.k, q.w],
    };
    (w, state)
}

#[test]
fn a_cube_beside_a_tall_basket_wall_is_grasped_higher_up() {
    // Generated scenario G2-0054: a cube 1.5 cm from a 11.5 cm basket
    // wall. Fingertips 3 cm below its top put the wrist below the rim,
    // 4 cm from the wall: every grasp was refused.
    let (w, state) = beside_a_basket(
        [0.417, -0.239],
        [0.263, 0.231, 0.115],
        "cube",
        [0.589, -0.161],
        99.0,
    );
    // The fingers-only model (`motion.hand = "fingers"`), what the fallback plans with.
    let m = Planner::default()
        .fingers_only()
        .pick(&w.q, &state, state.objects[0].id)
        .expect("picked from higher up");
    let lowest = m
        .segments
        .iter()
        .filter_map(|s| match s {
            Segment::Move(p) => Some(p),
            _ => None,
        })
        .flat_map(|p| p.points.iter().map(|q| arm::tcp(q).translation.z))
        .fold(f64::INFINITY, f64::min);
    let top = 2.0 * planner::half_height("cube");
    assert!(
        (lowest - (top - pick::GRASP_DEPTHS[1])).abs() < 2e-3,
        "fingertips down to {lowest:.4} m"
    );
}

/// The joints where `m` first does `grip` (shared with `placement`'s
/// tests).
pub(super) fn at_grip(q0: &Joints, m: &Motion, grip: Grip) -> Joints {
    let mut q = *q0;
    for s in &m.segments {
        match s {
            Segment::Move(p) => q = *p.points.last().expect("a path has points"),
            Segment::Grip(g) if *g == grip => return q,
            Segment::Grip(_) => {}
        }
    }
    panic!("the motion never does {grip:?}");
}

#[test]
fn a_cube_turned_against_a_basket_wall_is_grasped_off_its_centre() {
    // Generated scenario G7-0397: a cube 6 mm (at its corner) from an
    // 11.9 cm basket wall, turned 25° to it. At every grasp yaw and
    // depth on its centre line the wrist (link 7) would touch the wall;
    // closing along the faces 2 cm farther from the wall it does not.
    let (w, state) = beside_a_basket(
        [0.538, 0.113],
        [0.282, 0.253, 0.119],
        "cube",
        [0.562, -0.053],
        65.0,
    );
    // The fingers-only model (`motion.hand = "fingers"`), what the fallback plans with.
    let planner = Planner::default().fingers_only();
    let m = planner
        .pick(&w.q, &state, state.objects[0].id)
        .expect("picked off its centre");
    let tcp = arm::tcp(&at_grip(&w.q, &m, Grip::Close)).translation.vector;
    let c = Vector3::from(state.objects[0].pose.p);
    let off = (tcp - c).xy();
    assert!(
        off.norm() > 0.01 && off.norm() <= pick::MAX_OFF_CENTRE + 1e-9,
        "closed {:.4} m off centre",
        off.norm()
    );
    assert!(off.y < 0.0, "away from the wall (at larger y): {off:?}");
    // Along the faces the fingers close on: across them (the hand's
    // y) the grasp stays centred.
    let across = arm::tcp(&at_grip(&w.q, &m, Grip::Close)).rotation * Vector3::y();
    assert!(off.dot(&across.xy()).abs() < 1e-6, "{off:?} vs {across:?}");
}

#[test]
fn an_object_held_beside_the_tcp_lands_where_a_centred_one_would() {
    // After a grasp off its centre the object hangs beside the TCP:
    // the hand lets go that much the other way, so that the object
    // lands on the spot the release model chose for it.
    let (w, mut state) = s1();
    let planner = Planner::default();
    let id = state.objects[0].id;
    let pick = planner.pick(&w.q, &state, id).expect("pick plans");
    let tcp = arm::tcp(&pick.end);
    let landing = |state: &EnvState| {
        let place = planner
            .place(
                &pick.end,
                state,
                "cube",
                hang_of("cube"),
                &state.containers[1],
            )
            .expect("place plans");
        let at_open = arm::tcp(&at_grip(&pick.end, &place, Grip::Open));
        let held = crate::isometry(&state.objects[0].pose);
        (at_open * (tcp.inverse() * held)).translation.vector
    };
    state.gripper.holding = Some(id);
    state.objects[0].location = proact_protocol::Location::Gripper;
    let centred = Isometry3::from_parts(
        (tcp.translation.vector - Vector3::new(0.0, 0.0, 0.005)).into(),
        tcp.rotation,
    );
    state.objects[0].pose = model_pose(&centred);
    let a = landing(&state);
    let aside = tcp * Isometry3::translation(0.015, 0.0, 0.005);
    state.objects[0].pose = model_pose(&aside);
    let b = landing(&state);
    assert!((a - b).xy().norm() < 1e-3, "{a:?} vs {b:?}");
}

#[test]
fn a_box_lifted_low_far_out_rises_as_high_as_it_can_before_crossing_a_wall() {
    // Generated scenario G7-0939: a sugar box picked from the table 6 cm
    // beyond a basket's wall, far out (0.75 m from the base), with
    // joint 7 at its limit: the lift ended at 0.2 m, the box's bottom
    // below the rim. The line up to transit height could not be
    // followed, and the travel into the basket, starting down there,
    // swept the box through the wall on every try. Recorded on the Panda
    // (its joint 7 limit).
    on_the_panda();
    let (_, mut state) = beside_a_basket(
        [0.441, 0.388],
        [0.227, 0.212, 0.096],
        "sugar_box",
        [0.611, 0.431],
        -107.0,
    );
    let q0: Joints = [1.2241, 1.0587, -1.0390, -1.2073, 0.8848, 1.8121, 2.8973];
    let o = &mut state.objects[0];
    o.pose = proact_protocol::Pose {
        p: [0.6111, 0.4312, 0.1425],
        q: [-0.000132, -0.000122, -0.803498, 0.595308],
    };
    o.location = proact_protocol::Location::Gripper;
    state.gripper.holding = Some(o.id);
    let planner = Planner::default();
    let scene = Scene::from_state(&state, &[state.objects[0].id]);
    let held = crate::collision::Held {
        half: crate::collision::half_extents("sugar_box"),
        in_tcp: arm::tcp(&q0).inverse() * crate::isometry(&state.objects[0].pose),
    };
    let hand = crate::collision::Hand::Holding(&held);
    let start = arm::tcp(&q0).translation.vector;
    let up = Vector3::new(start.x, start.y, 0.393);
    let yaw = Aim::of(&q0);
    let mut q = q0;
    assert!(
        planner
            .line(&mut q, start, up, yaw, yaw, "up", (&scene, hand))
            .is_err(),
        "the line all the way up cannot be followed"
    );
    let (mut q, mut segments) = (q0, Vec::new());
    let (from, _) = planner
        .rise(
            &mut q,
            &mut segments,
            start,
            up,
            yaw,
            hand,
            (&scene, &scene),
        )
        .expect("rises");
    assert!(from.z > start.z + 0.03, "rose to {:.3} m", from.z);
    assert_eq!(segments.len(), 1);
    assert!((arm::tcp(&q).translation.vector - from).norm() < 1e-3);
    // From up there the box crosses the wall into the basket.
    let target = state.containers[0].clone();
    planner
        .place(&q0, &state, "sugar_box", hang_of("sugar_box"), &target)
        .expect("places over the wall");
}

#[test]
fn an_object_perceived_into_a_wall_beside_it_is_still_lifted() {
    // Generated scenario G2-0080: a mug on the table beside a basket,
    // perceived 2 cm towards it, its box into the wall: lifting it
    // straight up was refused ("the held object would hit the wall").
    let (w, state) = beside_a_basket(
        [0.515, 0.053],
        [0.289, 0.212, 0.094],
        "mug",
        [0.319, -0.016],
        168.0,
    );
    let mug = crate::collision::box_pose("mug", &state.objects[0].pose);
    let reach = crate::collision::extent_along(
        &mug.rotation,
        crate::collision::half_extents("mug"),
        &Vector3::x(),
    ) / 2.0;
    assert!(
        mug.translation.x + reach > state.containers[0].min[0] + 0.003,
        "the mug's box reaches into the wall"
    );
    Planner::default()
        .pick(&w.q, &state, state.objects[0].id)
        .expect("lifted");
}

#[test]
fn a_cube_close_in_front_of_the_base_is_come_down_to_from_over_it() {
    // Generated scenario G2-0038: 24 cm in front of the base the hand
    // points down at the table and at transit height but not 10-15 cm
    // up (the forearm folds onto the upper arm), so no straight line
    // down from transit height exists; the descent starts 2.5 cm over
    // the cube, come down to in joint space.
    let (w, mut state) = s1();
    state.objects.truncate(1);
    let o = &mut state.objects[0];
    o.label = "cube".into();
    o.location = proact_protocol::Location::Table;
    let q = nalgebra::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -47f64.to_radians());
    let q = q.quaternion();
    o.pose = proact_protocol::Pose {
        p: [0.244, -0.002, 0.025],
        q: [q.i, q.j, q.k, q.w],
    };
    let id = o.id;
    Planner::default()
        .pick(&w.q, &state, id)
        .expect("picked from a low start");
}

#[test]
fn a_path_through_a_basket_wall_is_rejected() {
    let (w, state) = s1();
    // The fingers-only model (`motion.hand = "fingers"`), what the fallback plans with.
    let planner = Planner::default().fingers_only();
    let scene = Scene::from_state(&state, &[]).with_hand_model(HandModel::FingersOnly);
    let c = &state.containers[0];
    let (cx, cy) = ((c.min[0] + c.max[0]) / 2.0, (c.min[1] + c.max[1]) / 2.0);
    // Down into the basket: free.
    let inside = planner
        .move_to(
            &w.q,
            Vector3::new(cx, cy, 0.06),
            "into the basket",
            &scene,
            None,
        )
        .expect("free");
    // Sideways out through the wall at 6 cm: refused, naming the wall.
    let err = planner
        .move_to(
            &inside.end,
            Vector3::new(c.min[0] - 0.08, cy, 0.06),
            "out through the wall",
            &scene,
            None,
        )
        .expect_err("through the wall");
    assert_eq!(err.code(), "collision");
    assert!(err.to_string().contains("wall of red_basket"), "{err}");
    // Over the rim instead: free.
    let up = planner
        .move_to(&inside.end, Vector3::new(cx, cy, 0.30), "up", &scene, None)
        .expect("free");
    assert!(
        planner
            .move_to(
                &up.end,
                Vector3::new(c.min[0] - 0.08, cy, 0.30),
                "over the rim",
                &scene,
                None
            )
            .is_ok()
    );
}

/// `motion` played on `w` (the true world) at 100 Hz, gripper commands
/// and all, the contact judge watching every sample.
fn play_judged(w: &mut proact_sim::world::World, motion: &Motion) {
    for seg in &motion.segments {
        match seg {
            Segment::Move(path) => {
                let n = (path.duration() * 100.0).ceil().max(1.0) as usize;
                for k in 0..=n {
                    let (q, _) = path.at(path.duration() * k as f64 / n as f64);
                    w.set_joints(q);
                    w.judge_contacts();
                }
            }
            Segment::Grip(Grip::Close) => {
                w.close_gripper();
            }
            Segment::Grip(Grip::Open) => {
                w.open_gripper();
            }
            Segment::Grip(Grip::Preshape { mm }) => {
                w.open_gripper_to(f64::from(*mm) / 1e3);
            }
        }
        w.judge_contacts();
    }
}

#[test]
fn a_cube_6_5_cm_from_a_basket_wall_is_picked_tilted_with_no_contact() {
    // The Franka Hand's body is 20.4 cm long and its lowest part 3.74 cm
    // above the TCP: grasping a 5 cm cube off a 10 cm basket's floor, a
    // level hand's body is below the rim and reaches past the wall 6.5 cm
    // from the cube, at every yaw. A tilted approach lifts that end over
    // the wall.
    let (mut w, _) = s1();
    w.objects.truncate(1);
    let c = w.containers[0].clone();
    let face = c.center[0] + c.size[0] / 2.0 - c.kind.wall;
    let cube = proact_model::objects::object("cube").expect("cube");
    let o = &mut w.objects[0];
    o.kind = cube;
    o.at = proact_sim::world::Where::In(0);
    o.pose = Isometry3::translation(face - 0.065, c.center[1], c.kind.wall + 0.025);
    let uid = o.uid;
    let state = w.truth(&proact_protocol::RobotId::new("r1").expect("id"), 0);
    let id = state.objects[0].id;
    let strict = Planner::new(MotionParams {
        hand: HandModel::Described,
        hand_fallback: false,
        ..MotionParams::default()
    });
    let motion = strict.pick(&w.q, &state, id).expect("picked");
    // The hand at the grasp leans out of the horizontal.
    let close = motion
        .segments
        .iter()
        .position(|s| matches!(s, Segment::Grip(Grip::Close)))
        .expect("a grasp");
    let Segment::Move(down) = &motion.segments[close - 1] else {
        panic!("a descent before the grasp")
    };
    let at_grasp = down.at(down.duration()).0;
    assert!(
        Aim::of(&at_grasp).tilt.abs() > 0.1,
        "{:?}",
        Aim::of(&at_grasp)
    );
    play_judged(&mut w, &motion);
    assert_eq!(w.held(), Some(uid));
    assert_eq!(w.contacts().contacts, 0, "{:?}", w.contacts());
}
