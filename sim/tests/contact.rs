//! The contact judge (contract §12) on hand-set arm poses: it sees the
//! hand driven through a basket wall, the fingers closed on what they hold
//! are no contact, and a more detailed judging robot than the planner's
//! can be given.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use proact_model::arm;
use proact_model::ik;
use proact_model::robot::{Robot, Shape};
use proact_sim::world::World;

/// The TCP at `p`, pointing straight down, the fingers closing along
/// world `x` (`along_x`) or `y`.
fn down(p: [f64; 3], along_x: bool) -> Isometry3<f64> {
    let y = if along_x { Vector3::x() } else { Vector3::y() };
    let z = -Vector3::z();
    let x = y.cross(&z);
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Isometry3::from_parts(
        Translation3::from(Vector3::from(p)),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

fn world(name: &str) -> World {
    let s = proact_sim::builtin(name).expect("builtin");
    World::new(&s, 30.0)
}

fn move_to(w: &mut World, target: &Isometry3<f64>) {
    let q = ik::solve(target, &w.q).expect("reachable");
    w.set_joints(q);
    w.judge_contacts();
}

#[test]
fn the_arm_at_rest_touches_nothing() {
    let mut w = world("S6");
    w.judge_contacts();
    assert_eq!(w.contacts().contacts, 0, "{:?}", w.contacts());
}

#[test]
fn the_hand_driven_into_a_basket_wall_is_a_contact() {
    let mut w = world("S6");
    let red = w.containers[0].clone();
    let wall_x = red.center[0] - red.size[0] / 2.0;
    // Well above the rim: nothing.
    move_to(&mut w, &down([wall_x + 0.04, red.center[1], 0.30], true));
    assert_eq!(w.contacts().contacts, 0, "{:?}", w.contacts());
    // The fingertips 3 cm over the floor, 4 cm inside the wall, the finger
    // axis across it: the 20 cm hand body straddles the 10 cm wall.
    move_to(&mut w, &down([wall_x + 0.04, red.center[1], 0.03], true));
    let log = w.contacts().clone();
    assert!(log.contacts >= 1, "{log:?}");
    assert!(log.pairs.contains_key("hand/red_basket"), "{log:?}");
    assert!(log.deepest_m > 0.01, "{log:?}");
    // Staying in contact counts once; leaving and coming back again.
    move_to(&mut w, &down([wall_x + 0.04, red.center[1], 0.031], true));
    assert_eq!(w.contacts().pairs["hand/red_basket"], 1);
    move_to(&mut w, &down([wall_x + 0.04, red.center[1], 0.30], true));
    move_to(&mut w, &down([wall_x + 0.04, red.center[1], 0.03], true));
    assert_eq!(w.contacts().pairs["hand/red_basket"], 2);
}

#[test]
fn fingers_on_the_object_they_grasp_and_hold_are_no_contact() {
    let mut w = world("S6");
    // the tennis ball on the table
    let ball = w
        .objects
        .iter()
        .find(|o| o.kind.label == "tennis_ball")
        .expect("ball")
        .clone();
    let c = ball.pose.translation.vector;
    move_to(&mut w, &down([c.x, c.y, 0.25], true));
    move_to(&mut w, &down([c.x, c.y, c.z], true));
    assert_eq!(w.grasp_candidate(), Some(ball.uid));
    assert_eq!(w.close_gripper(), Some(ball.uid));
    w.judge_contacts();
    // Lifted, carried over the table: nothing touched.
    move_to(&mut w, &down([c.x, c.y, 0.25], true));
    move_to(&mut w, &down([0.30, 0.15, 0.25], true));
    assert_eq!(w.contacts().contacts, 0, "{:?}", w.contacts());
    // Lowered onto a free spot of the table: the table is what it is put on.
    move_to(&mut w, &down([0.30, 0.15, c.z + 0.0005], true));
    assert_eq!(w.contacts().contacts, 0, "{:?}", w.contacts());
    // Carried through the white basket's wall: the held ball is part of
    // the robot now.
    let white = w.containers[1].clone();
    let wall_y = white.center[1] + white.size[1] / 2.0;
    move_to(&mut w, &down([white.center[0], wall_y, 0.06], true));
    let log = w.contacts();
    assert!(
        log.pairs
            .keys()
            .any(|p| p.starts_with("held/tennis_ball/white_basket")),
        "{log:?}"
    );
}

#[test]
fn a_judging_robot_with_a_bigger_hand_sees_what_the_planner_robot_does_not() {
    let red_pose = |w: &World| {
        let red = &w.containers[0];
        [
            red.center[0] - red.size[0] / 2.0 - 0.09,
            red.center[1],
            0.06,
        ]
    };
    // Beside the wall, outside the basket, the finger axis along the wall:
    // clear with the shipped hand.
    let mut w = world("S6");
    let at = down(red_pose(&w), false);
    move_to(&mut w, &at);
    assert_eq!(w.contacts().contacts, 0, "{:?}", w.contacts());
    // A hand 20 cm deep across the wall does touch it.
    let mut big = arm::robot().clone();
    for p in big.parts.iter_mut().filter(|p| p.name == "hand") {
        for (_, s) in &mut p.shapes {
            if let Shape::Cuboid { half } = s {
                half.x = 0.10;
            }
        }
    }
    let mut w = world("S6");
    w.judge_with(big);
    move_to(&mut w, &at);
    assert!(
        w.contacts().pairs.contains_key("hand/red_basket"),
        "{:?}",
        w.contacts()
    );
    let _ = Robot::panda();
}
