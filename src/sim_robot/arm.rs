//! The simulated arm controller, as ros2_control's joint trajectory
//! controller behaves for a FollowJointTrajectory goal: the goal names the
//! arm's joints in any order, its points are interpolated (cubic where
//! the points carry velocities, else linear), a first point later than
//! t = 0 is reached from where the arm is, and the Franka's limits are
//! enforced as the robot would: a trajectory that leaves the joint ranges,
//! moves faster than the velocity limits or starts away from the arm is
//! aborted, not followed.

use proact_model::arm::{self, DOF, Joints};
use proact_ros2::msg::JointTrajectory;

/// A trajectory the controller refuses outright (the goal is rejected).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct Rejected(pub String);

/// Tolerances of the checks, as a controller with the robot's reflexes
/// would apply them.
const START_GAP: f64 = 0.05;
const POSITION_SLACK: f64 = 1e-3;
const VELOCITY_SLACK: f64 = 1.05;

/// A trajectory being followed: times and the arm's seven positions (and
/// velocities when given) in controller order.
#[derive(Debug, Clone, PartialEq)]
pub struct Follower {
    times: Vec<f64>,
    q: Vec<Joints>,
    dq: Option<Vec<Joints>>,
}

/// Why a trajectory that was accepted cannot be followed.
pub type Abort = String;

impl Follower {
    /// The trajectory of `goal` for joints `names` (the controller's order)
    /// from configuration `now`. `Err(Rejected)`: the goal is malformed;
    /// `Ok(Err(why))`: accepted, but the robot would stop at once (limits).
    pub fn new(
        goal: &JointTrajectory,
        names: &[String],
        now: &Joints,
    ) -> Result<Result<Self, Abort>, Rejected> {
        let mut index = [0usize; DOF];
        for (j, want) in names.iter().enumerate().take(DOF) {
            index[j] = goal
                .joint_names
                .iter()
                .position(|n| n == want)
                .ok_or_else(|| {
                    Rejected(format!(
                        "the goal does not name joint {want} (it names {})",
                        goal.joint_names.join(", ")
                    ))
                })?;
        }
        if goal.points.is_empty() {
            return Err(Rejected("the trajectory has no points".into()));
        }
        let n = goal.joint_names.len();
        let mut times = Vec::with_capacity(goal.points.len() + 1);
        let mut q = Vec::with_capacity(goal.points.len() + 1);
        let mut dq = Vec::with_capacity(goal.points.len() + 1);
        let mut with_velocities = true;
        for (k, p) in goal.points.iter().enumerate() {
            if p.positions.len() != n {
                return Err(Rejected(format!(
                    "point {k} has {} positions for {n} joints",
                    p.positions.len()
                )));
            }
            if !p.velocities.is_empty() && p.velocities.len() != n {
                return Err(Rejected(format!(
                    "point {k} has {} velocities for {n} joints",
                    p.velocities.len()
                )));
            }
            let t = p.time_from_start.as_secs_f64();
            if !t.is_finite() || times.last().is_some_and(|&last| t <= last) {
                return Err(Rejected(format!(
                    "point {k}: time_from_start {t:.4} s does not increase"
                )));
            }
            let pick = |v: &[f64]| -> Joints { std::array::from_fn(|j| v[index[j]]) };
            let pos = pick(&p.positions);
            if pos.iter().any(|x| !x.is_finite()) {
                return Err(Rejected(format!(
                    "point {k} has a position that is not finite"
                )));
            }
            with_velocities &= !p.velocities.is_empty();
            let vel = if p.velocities.is_empty() {
                [0.0; DOF]
            } else {
                pick(&p.velocities)
            };
            if vel.iter().any(|x| !x.is_finite()) {
                return Err(Rejected(format!(
                    "point {k} has a velocity that is not finite"
                )));
            }
            if k == 0 && t > 0.0 {
                // Reached from where the arm is, at rest.
                times.push(0.0);
                q.push(*now);
                dq.push([0.0; DOF]);
            }
            times.push(t);
            q.push(pos);
            dq.push(vel);
        }
        let f = Self {
            times,
            q,
            dq: with_velocities.then_some(dq),
        };
        Ok(f.check(now).map(|()| f))
    }

    /// The robot's own checks: start, joint ranges, velocities.
    fn check(&self, now: &Joints) -> Result<(), Abort> {
        for (j, (a, b)) in self.q[0].iter().zip(now).enumerate() {
            let gap = (a - b).abs();
            if gap > START_GAP {
                return Err(format!(
                    "the trajectory starts {gap:.3} rad away from where joint {} is",
                    j + 1
                ));
            }
        }
        for (k, q) in self.q.iter().enumerate() {
            let lim = arm::limits();
            for (j, &qj) in q.iter().enumerate() {
                if qj < lim.q_min[j] - POSITION_SLACK || qj > lim.q_max[j] + POSITION_SLACK {
                    return Err(format!(
                        "point {k}: joint {} at {:.4} rad is outside [{:.4}, {:.4}] \
                         (joint position limits violation)",
                        j + 1,
                        qj,
                        lim.q_min[j],
                        lim.q_max[j]
                    ));
                }
            }
        }
        for k in 1..self.q.len() {
            let h = self.times[k] - self.times[k - 1];
            for (j, limit) in arm::limits().dq_max.iter().enumerate() {
                let v = (self.q[k][j] - self.q[k - 1][j]).abs() / h;
                if v > limit * VELOCITY_SLACK {
                    return Err(format!(
                        "joint {} would move at {v:.3} rad/s near t = {:.3} s, above its limit \
                         {:.3} rad/s (joint velocity violation)",
                        j + 1,
                        self.times[k],
                        limit
                    ));
                }
            }
        }
        Ok(())
    }

    /// The trajectory's length, seconds.
    pub fn duration(&self) -> f64 {
        self.times.last().copied().unwrap_or(0.0)
    }

    /// Positions and velocities at `t` seconds (held at the ends).
    pub fn at(&self, t: f64) -> (Joints, Joints) {
        let last = self.times.len() - 1;
        if t <= 0.0 {
            return (self.q[0], [0.0; DOF]);
        }
        if t >= self.times[last] {
            return (self.q[last], [0.0; DOF]);
        }
        let k = self.times.partition_point(|&x| x <= t).saturating_sub(1);
        let (t0, t1) = (self.times[k], self.times[k + 1]);
        let h = t1 - t0;
        let s = (t - t0) / h;
        let (a, b) = (&self.q[k], &self.q[k + 1]);
        match &self.dq {
            Some(dq) => {
                // Cubic Hermite: positions and velocities at both ends.
                let (va, vb) = (&dq[k], &dq[k + 1]);
                let (s2, s3) = (s * s, s * s * s);
                let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
                let h10 = s3 - 2.0 * s2 + s;
                let h01 = -2.0 * s3 + 3.0 * s2;
                let h11 = s3 - s2;
                let d00 = 6.0 * s2 - 6.0 * s;
                let d10 = 3.0 * s2 - 4.0 * s + 1.0;
                let d01 = -6.0 * s2 + 6.0 * s;
                let d11 = 3.0 * s2 - 2.0 * s;
                let q = std::array::from_fn(|j| {
                    h00 * a[j] + h10 * h * va[j] + h01 * b[j] + h11 * h * vb[j]
                });
                let v = std::array::from_fn(|j| {
                    (d00 * a[j] + d01 * b[j]) / h + d10 * va[j] + d11 * vb[j]
                });
                (q, v)
            }
            None => (
                std::array::from_fn(|j| a[j] + s * (b[j] - a[j])),
                std::array::from_fn(|j| (b[j] - a[j]) / h),
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use proact_model::arm;
    use proact_ros2::msg::{JointTrajectoryPoint, Time};

    use super::*;

    fn names() -> Vec<String> {
        (1..=7).map(|i| format!("fr3_joint{i}")).collect()
    }

    fn point(q: Joints, v: Option<Joints>, t: f64) -> JointTrajectoryPoint {
        JointTrajectoryPoint {
            positions: q.to_vec(),
            velocities: v.map(|v| v.to_vec()).unwrap_or_default(),
            time_from_start: Time::from_secs_f64(t),
            ..Default::default()
        }
    }

    fn goal(points: Vec<JointTrajectoryPoint>) -> JointTrajectory {
        JointTrajectory {
            joint_names: names(),
            points,
            ..Default::default()
        }
    }

    fn moved(j: usize, by: f64) -> Joints {
        let mut q = arm::ready();
        q[j] += by;
        q
    }

    #[test]
    fn a_trajectory_is_followed_through_its_points_in_any_joint_order() {
        let end = moved(0, 0.5);
        let mut g = goal(vec![point(arm::ready(), None, 0.0), point(end, None, 1.0)]);
        // The goal lists the joints backwards.
        g.joint_names.reverse();
        for p in &mut g.points {
            p.positions.reverse();
        }
        let f = Follower::new(&g, &names(), &arm::ready())
            .expect("accepted")
            .expect("followed");
        assert_eq!(f.duration(), 1.0);
        let (q, v) = f.at(0.5);
        assert!((q[0] - (arm::ready()[0] + 0.25)).abs() < 1e-12, "{q:?}");
        assert!((v[0] - 0.5).abs() < 1e-12);
        assert_eq!(f.at(2.0).0, end);
    }

    #[test]
    fn points_with_velocities_are_interpolated_smoothly_and_hit_every_point() {
        let mid = moved(1, 0.2);
        let end = moved(1, 0.4);
        let mut v = [0.0; DOF];
        v[1] = 0.4;
        let g = goal(vec![
            point(arm::ready(), Some([0.0; DOF]), 0.0),
            point(mid, Some(v), 0.5),
            point(end, Some([0.0; DOF]), 1.0),
        ]);
        let f = Follower::new(&g, &names(), &arm::ready())
            .expect("accepted")
            .expect("followed");
        let (q, dq) = f.at(0.5);
        assert!((q[1] - mid[1]).abs() < 1e-12);
        assert!((dq[1] - 0.4).abs() < 1e-12);
        // Continuous velocity across the knot.
        let before = f.at(0.5 - 1e-6).1[1];
        let after = f.at(0.5 + 1e-6).1[1];
        assert!((before - after).abs() < 1e-4);
        assert_eq!(f.at(1.0).1, [0.0; DOF]);
    }

    #[test]
    fn a_first_point_after_zero_is_reached_from_where_the_arm_is() {
        let end = moved(3, 0.2);
        let g = goal(vec![point(end, None, 1.0)]);
        let f = Follower::new(&g, &names(), &arm::ready())
            .expect("accepted")
            .expect("followed");
        assert_eq!(f.at(0.0).0, arm::ready());
        assert!((f.at(0.5).0[3] - (arm::ready()[3] + 0.1)).abs() < 1e-12);
    }

    #[test]
    fn malformed_goals_are_rejected_naming_what_is_wrong() {
        let mut g = goal(vec![point(arm::ready(), None, 0.0)]);
        g.joint_names[2] = "panda_joint3".into();
        let e = Follower::new(&g, &names(), &arm::ready()).expect_err("rejected");
        assert!(e.0.contains("fr3_joint3"), "{e}");
        let e = Follower::new(&goal(vec![]), &names(), &arm::ready()).expect_err("rejected");
        assert!(e.0.contains("no points"), "{e}");
        let g = goal(vec![
            point(arm::ready(), None, 0.5),
            point(arm::ready(), None, 0.5),
        ]);
        let e = Follower::new(&g, &names(), &arm::ready()).expect_err("rejected");
        assert!(e.0.contains("does not increase"), "{e}");
        let mut g = goal(vec![point(arm::ready(), None, 0.0)]);
        g.points[0].positions.pop();
        let e = Follower::new(&g, &names(), &arm::ready()).expect_err("rejected");
        assert!(e.0.contains("6 positions for 7 joints"), "{e}");
    }

    #[test]
    fn the_robot_aborts_what_breaks_its_limits() {
        // Starts away from the arm.
        let g = goal(vec![point(moved(0, 0.2), None, 0.0)]);
        let why = Follower::new(&g, &names(), &arm::ready())
            .expect("accepted")
            .expect_err("aborted");
        assert!(why.contains("starts 0.200 rad away"), "{why}");
        // Too fast: 1 rad in 0.1 s.
        let g = goal(vec![
            point(arm::ready(), None, 0.0),
            point(moved(0, 1.0), None, 0.1),
        ]);
        let why = Follower::new(&g, &names(), &arm::ready())
            .expect("accepted")
            .expect_err("aborted");
        assert!(why.contains("velocity"), "{why}");
        // Outside joint 4's range (it is at most -0.0698).
        let g = goal(vec![
            point(arm::ready(), None, 0.0),
            point(moved(3, 3.0), None, 10.0),
        ]);
        let why = Follower::new(&g, &names(), &arm::ready())
            .expect("accepted")
            .expect_err("aborted");
        assert!(why.contains("joint 4"), "{why}");
    }
}
