//! What the camera sees of the work cell's known geometry, which is never a
//! new object whatever a detector calls it: a container's walls (the
//! containers are fixtures of the cell, their bounds from configuration)
//! and the robot's own hand and the link it is mounted on (their pose from
//! the arm's kinematics). The learned model takes basket corners for
//! apples, and the white hand, or the flange link above it where a tilted
//! grasp turns it towards the camera, for a ball; the estimator refuses
//! such detections before fitting a pose (docs/perception.md).

use nalgebra::Point3;
use proact_model::arm;
use proact_model::robot::Role;
use proact_protocol::Container;

use crate::perception::estimator::Proprioception;

/// The share of a detection's points that, on a container's walls or on
/// the hand, make it the wall or the hand.
pub const ON_SHARE: f64 = 0.6;

/// How far from a container wall's surface (depth noise, the wall not
/// quite where the container's bounds say) a point still lies on it.
pub const ON_WALL_M: f64 = 0.006;

/// The hand in the TCP frame (z towards the fingertips, y along the
/// fingers' travel), from the robot description: the bounds of its body
/// with the last arm link (fixed to it by the flange), and of the fingers
/// opened wide, with [`ON_HAND_M`] to spare.
fn hand_body() -> ([f64; 3], [f64; 3]) {
    static B: std::sync::LazyLock<([f64; 3], [f64; 3])> = std::sync::LazyLock::new(|| {
        arm::robot().bounds_in_tcp(
            |r| r == Role::Hand || r == Role::Link(7),
            arm::max_opening(),
        )
    });
    *B
}

fn fingers() -> ([f64; 3], [f64; 3]) {
    static B: std::sync::LazyLock<([f64; 3], [f64; 3])> = std::sync::LazyLock::new(|| {
        arm::robot().bounds_in_tcp(|r| r == Role::Finger, arm::max_opening())
    });
    *B
}
/// How far outside the hand's boxes a point still lies on it.
pub const ON_HAND_M: f64 = 0.01;

/// Whether most of `points` lie on the hand: in its body, or between and on
/// the fingers while they hold nothing (an object between closed fingers
/// is the held one, the estimator's in-hand case).
pub fn on_the_hand(points: &[Point3<f64>], robot: &Proprioception) -> bool {
    if points.is_empty() {
        return false;
    }
    let to_tcp = robot.tcp.inverse();
    let within = |q: &Point3<f64>, (lo, hi): ([f64; 3], [f64; 3])| {
        (0..3).all(|k| q[k] >= lo[k] - ON_HAND_M && q[k] <= hi[k] + ON_HAND_M)
    };
    let on = points
        .iter()
        .filter(|p| {
            let q = to_tcp * **p;
            within(&q, hand_body()) || !robot.grasped && within(&q, fingers())
        })
        .count();
    on as f64 >= ON_SHARE * points.len() as f64
}

/// The container whose walls (each [`crate::collision::WALL`] thick, inside
/// its bounds, grown by [`ON_WALL_M`]) hold at least [`ON_SHARE`] of
/// `points`. A real object's visible surface is its own: where it touches a
/// wall, only the points along the contact lie on it.
pub fn on_a_wall<'a>(points: &[Point3<f64>], containers: &'a [Container]) -> Option<&'a Container> {
    if points.is_empty() {
        return None;
    }
    let w = crate::collision::WALL;
    containers.iter().find(|c| {
        let (lo, hi) = (c.min, c.max);
        let on = points
            .iter()
            .filter(|p| {
                let inside = (0..3).all(|k| p[k] >= lo[k] - ON_WALL_M && p[k] <= hi[k] + ON_WALL_M);
                inside
                    && (0..2)
                        .any(|k| p[k] <= lo[k] + w + ON_WALL_M || p[k] >= hi[k] - w - ON_WALL_M)
            })
            .count();
        on as f64 >= ON_SHARE * points.len() as f64
    })
}

#[cfg(test)]
mod tests {
    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

    use super::*;

    fn basket() -> Container {
        Container {
            id: "red_basket".parse().expect("id"),
            label: "basket".into(),
            min: [0.2, 0.0, 0.0],
            max: [0.44, 0.24, 0.09],
        }
    }

    /// A grid of points on the plane `x = x0` over y, z in the ranges.
    fn plane_x(x0: f64, y: (f64, f64), z: (f64, f64)) -> Vec<Point3<f64>> {
        let mut out = Vec::new();
        for i in 0..=10 {
            for j in 0..=10 {
                let yy = y.0 + (y.1 - y.0) * f64::from(i) / 10.0;
                let zz = z.0 + (z.1 - z.0) * f64::from(j) / 10.0;
                out.push(Point3::new(x0, yy, zz));
            }
        }
        out
    }

    /// Points on a sphere of radius `r` at `c`, the half facing −x (the
    /// camera's side).
    fn ball(c: Point3<f64>, r: f64) -> Vec<Point3<f64>> {
        let mut out = Vec::new();
        for i in 0..12 {
            for j in 0..12 {
                let th = std::f64::consts::PI * (f64::from(i) + 0.5) / 12.0;
                let ph = std::f64::consts::PI * (f64::from(j) + 0.5) / 12.0;
                out.push(Point3::new(
                    c.x - r * th.sin() * ph.sin(),
                    c.y + r * th.sin() * ph.cos(),
                    c.z + r * th.cos(),
                ));
            }
        }
        out
    }

    #[test]
    fn points_on_a_container_wall_are_the_wall_and_an_object_beside_it_is_not() {
        let c = [basket()];
        // The inside face of the far wall (x = 0.44 − 8 mm), a corner's
        // worth, and its outer face.
        let inner = plane_x(0.432, (0.17, 0.23), (0.02, 0.08));
        assert!(on_a_wall(&inner, &c).is_some());
        assert!(on_a_wall(&plane_x(0.441, (0.17, 0.23), (0.02, 0.08)), &c).is_some());
        // A ball of 3.7 cm radius on the floor, touching that wall: its
        // visible surface is its own.
        let touching = ball(Point3::new(0.432 - 0.037, 0.12, 0.045), 0.037);
        assert!(on_a_wall(&touching, &c).is_none());
        // In the middle of the basket, and out on the table.
        assert!(on_a_wall(&ball(Point3::new(0.32, 0.12, 0.045), 0.037), &c).is_none());
        assert!(on_a_wall(&plane_x(0.6, (0.0, 0.2), (0.0, 0.05)), &c).is_none());
        assert!(on_a_wall(&[], &c).is_none());
    }

    #[test]
    fn points_on_the_hand_are_the_robot_and_a_held_object_is_not() {
        // Fingers down over (0.5, 0, 0.2): the TCP frame's z points down.
        let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let tcp = Isometry3::from_parts(Translation3::new(0.5, 0.0, 0.2), down);
        let open = Proprioception {
            tcp,
            grasped: false,
        };
        // The hand body 7 cm above the TCP, seen from the side.
        let body = plane_x(0.47, (-0.08, 0.08), (0.255, 0.29));
        assert!(on_the_hand(&body, &open));
        // Between the open fingers, and the same while they hold something
        // (the held object's, not the robot's).
        let between = ball(Point3::new(0.5, 0.0, 0.215), 0.02);
        assert!(on_the_hand(&between, &open));
        let closed = Proprioception { tcp, grasped: true };
        assert!(!on_the_hand(&between, &closed));
        assert!(on_the_hand(&body, &closed), "the body is the body");
        // The flange link above the hand body (8 to 20 cm above the TCP).
        let flange = ball(Point3::new(0.5, 0.0, 0.2 + 0.14), 0.03);
        assert!(on_the_hand(&flange, &open));
        // A ball on the table under the hand.
        assert!(!on_the_hand(
            &ball(Point3::new(0.5, 0.0, 0.037), 0.037),
            &open
        ));
    }
}
