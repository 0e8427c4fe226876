//! Inverse kinematics of the Panda's tool centre point: damped least
//! squares on the geometric Jacobian, inside the joint limits, from a seed
//! (the current configuration), so the solution found is the one nearest it.

use nalgebra::{Isometry3, Matrix6, SMatrix, Vector3, Vector6};

use crate::arm::{self, DOF, Joints};

/// Position tolerance of a solution, metres.
pub const POSITION_TOLERANCE: f64 = 1e-4;
/// Orientation tolerance of a solution, radians.
pub const ORIENTATION_TOLERANCE: f64 = 1e-3;

const MAX_ITERATIONS: usize = 200;
/// Iterations over which a search must improve by 1 % to go on.
const STALL: usize = 25;
const DAMPING: f64 = 0.05;
/// The largest joint step per iteration, radians.
const MAX_STEP: f64 = 0.3;

/// Why no configuration reaches the pose.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error(
    "no IK solution within the joint limits: closest {position_error:.4} m and {orientation_error:.4} rad away"
)]
pub struct NoSolution {
    pub position_error: f64,
    pub orientation_error: f64,
}

/// The geometric Jacobian of the TCP (rows: linear x y z, angular x y z).
pub fn jacobian(q: &Joints) -> SMatrix<f64, 6, DOF> {
    let frames = arm::link_frames(q);
    let tcp = frames[DOF] * arm::tcp_from_flange();
    let p = tcp.translation.vector;
    let mut j = SMatrix::<f64, 6, DOF>::zeros();
    for i in 0..DOF {
        let z = frames[i].rotation * Vector3::z();
        let o = frames[i].translation.vector;
        let v = z.cross(&(p - o));
        for r in 0..3 {
            j[(r, i)] = v[r];
            j[(r + 3, i)] = z[r];
        }
    }
    j
}

/// The 6-vector from `current` to `target`: position difference and the
/// rotation vector of `target · current⁻¹`.
fn pose_error(target: &Isometry3<f64>, current: &Isometry3<f64>) -> Vector6<f64> {
    let dp = target.translation.vector - current.translation.vector;
    let dr = (target.rotation * current.rotation.inverse()).scaled_axis();
    Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

/// Restart offsets tried when the search from the seed itself fails (near a
/// singularity or a limit): deterministic, so solutions are repeatable.
const RESTARTS: [[f64; DOF]; 4] = [
    [0.2, -0.2, 0.2, 0.3, -0.3, 0.3, -0.3],
    [-0.3, 0.3, -0.3, -0.3, 0.4, -0.4, 0.4],
    [0.5, 0.1, -0.5, 0.4, 0.6, 0.2, -0.6],
    [-0.6, -0.3, 0.6, -0.5, -0.6, -0.3, 0.6],
];

/// The ready pose and a folded one (elbow and wrist bent further, for a
/// target close to the base) turned to face `target`, the wrist turned to
/// each of [`WRIST_TURNS`]: starts for a target that the seed's posture
/// cannot reach (joint 7 near a limit, the arm folded under itself).
fn facing(target: &Isometry3<f64>) -> impl Iterator<Item = Joints> {
    let p = target.translation.vector;
    let base =
        p.y.atan2(p.x)
            .clamp(arm::limits().q_min[0], arm::limits().q_max[0]);
    [(arm::ready()[3], arm::ready()[5]), (-2.7, 2.5), (-3.0, 3.0)]
        .into_iter()
        .flat_map(move |(elbow, wrist)| {
            WRIST_TURNS.into_iter().map(move |w| {
                let mut q = arm::ready();
                q[0] = base;
                q[3] = elbow;
                q[5] = wrist;
                q[6] = w;
                q
            })
        })
}

/// Joint 7 angles of the [`facing`] starts, radians.
const WRIST_TURNS: [f64; 5] = [-2.5, -1.5, 0.0, 1.5, 2.5];

/// A configuration whose TCP is at `target`: the one found from `seed` (the
/// current configuration), else the solution nearest the seed among a few
/// deterministic restarts around it and the ready pose; failing those, the
/// first found from the ready and folded poses turned to face the target,
/// the wrist turned five ways.
pub fn solve(target: &Isometry3<f64>, seed: &Joints) -> Result<Joints, NoSolution> {
    let mut closest = match search(target, seed) {
        Ok(q) => return Ok(q),
        Err(e) => e,
    };
    let mut best: Option<(f64, Joints)> = None;
    let starts = RESTARTS
        .iter()
        .map(|d| {
            let mut q = *seed;
            for i in 0..DOF {
                q[i] += d[i];
            }
            q
        })
        .chain(std::iter::once(arm::ready()));
    let keep_closest = |e: NoSolution, closest: &mut NoSolution| {
        if e.position_error + e.orientation_error
            < closest.position_error + closest.orientation_error
        {
            *closest = e;
        }
    };
    for start in starts {
        match search(target, &start) {
            Ok(q) => {
                let d: f64 = (0..DOF).map(|i| (q[i] - seed[i]).powi(2)).sum();
                if best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, q));
                }
            }
            Err(e) => keep_closest(e, &mut closest),
        }
    }
    if let Some((_, q)) = best {
        return Ok(q);
    }
    // Nothing near the seed: the first of the postures facing the target.
    for start in facing(target) {
        match search(target, &start) {
            Ok(q) => return Ok(q),
            Err(e) => keep_closest(e, &mut closest),
        }
    }
    Err(closest)
}

/// Distinct configurations whose TCP is at `target` (no two within
/// [`DISTINCT`] rad in every joint), nearest `seed` first: what the search
/// finds from the seed, the restarts around it, the ready pose and every
/// `facing` start. For planning a motion backwards from its goal, where
/// the solution nearest the current configuration may be on a branch that
/// cannot move on from there.
pub fn solutions(target: &Isometry3<f64>, seed: &Joints) -> Vec<Joints> {
    let restarts = RESTARTS.iter().map(|d| {
        let mut q = *seed;
        for i in 0..DOF {
            q[i] += d[i];
        }
        q
    });
    let starts = std::iter::once(*seed)
        .chain(restarts)
        .chain(std::iter::once(arm::ready()))
        .chain(facing(target));
    let mut found: Vec<(f64, Joints)> = Vec::new();
    for start in starts {
        let Ok(q) = search(target, &start) else {
            continue;
        };
        let apart = |p: &Joints| (0..DOF).any(|i| (p[i] - q[i]).abs() > DISTINCT);
        if found.iter().all(|(_, p)| apart(p)) {
            let d: f64 = (0..DOF).map(|i| (q[i] - seed[i]).powi(2)).sum();
            found.push((d, q));
        }
    }
    found.sort_by(|a, b| a.0.total_cmp(&b.0));
    found.into_iter().map(|(_, q)| q).collect()
}

/// Joint distance beyond which two solutions of [`solutions`] count as
/// different, radians.
pub const DISTINCT: f64 = 0.2;

fn search(target: &Isometry3<f64>, seed: &Joints) -> Result<Joints, NoSolution> {
    let mut q = clamp(*seed);
    let mut best = (f64::INFINITY, f64::INFINITY);
    // The best error STALL iterations ago: a search that has not improved
    // on it by 1 % since is stuck (against a limit, at a singularity).
    let mut mark = f64::INFINITY;
    for it in 0..MAX_ITERATIONS {
        let e = pose_error(target, &arm::tcp(&q));
        let (ep, eo) = (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm());
        if ep + eo < best.0 + best.1 {
            best = (ep, eo);
        }
        if it % STALL == 0 {
            if it > 0 && best.0 + best.1 > 0.99 * mark {
                break;
            }
            mark = best.0 + best.1;
        }
        if ep < POSITION_TOLERANCE && eo < ORIENTATION_TOLERANCE {
            return Ok(q);
        }
        let mut j = jacobian(&q);
        // A joint pinned at a limit cannot help: take it out of this step.
        let g = j.transpose() * e;
        for i in 0..DOF {
            let pinned = (q[i] <= arm::limits().q_min[i] && g[i] < 0.0)
                || (q[i] >= arm::limits().q_max[i] && g[i] > 0.0);
            if pinned {
                j.column_mut(i).fill(0.0);
            }
        }
        // Damping fades as the error shrinks: robust far away, fast near.
        let lambda = DAMPING * (10.0 * (ep + eo)).min(1.0);
        let jjt: Matrix6<f64> = j * j.transpose() + Matrix6::identity() * (lambda * lambda + 1e-9);
        let Some(x) = jjt.lu().solve(&e) else {
            break;
        };
        let dq = j.transpose() * x;
        let scale = (MAX_STEP / dq.amax()).min(1.0);
        for i in 0..DOF {
            q[i] += dq[i] * scale;
        }
        q = clamp(q);
    }
    Err(NoSolution {
        position_error: best.0,
        orientation_error: best.1,
    })
}

fn clamp(mut q: Joints) -> Joints {
    let l = arm::limits();
    for (i, v) in q.iter_mut().enumerate() {
        *v = v.clamp(l.q_min[i], l.q_max[i]);
    }
    q
}

#[cfg(test)]
mod tests {
    use nalgebra::{Translation3, UnitQuaternion};
    use proptest::prelude::*;

    use super::*;
    use crate::arm;

    fn within_limits() -> impl Strategy<Value = Joints> {
        let margin = 0.15;
        let ranges: Vec<_> = (0..DOF)
            .map(|i| (arm::limits().q_min[i] + margin)..(arm::limits().q_max[i] - margin))
            .collect();
        ranges.prop_map(|v| {
            let mut q = [0.0; DOF];
            q.copy_from_slice(&v);
            q
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

        /// FK ∘ IK: from a seed near a reachable configuration, IK finds a
        /// configuration with the same TCP pose.
        #[test]
        fn fk_of_ik_round_trips(q in within_limits(), noise in prop::array::uniform7(-0.25f64..0.25)) {
            let target = arm::tcp(&q);
            let mut seed = q;
            for i in 0..DOF {
                seed[i] += noise[i];
            }
            let found = solve(&target, &seed).expect("reachable pose");
            let e = pose_error(&target, &arm::tcp(&found));
            prop_assert!(e.fixed_rows::<3>(0).norm() < POSITION_TOLERANCE);
            prop_assert!(e.fixed_rows::<3>(3).norm() < ORIENTATION_TOLERANCE);
            prop_assert_eq!(arm::limit_violation(&found), None);
        }
    }

    #[test]
    fn a_top_down_grasp_over_the_table_from_ready() {
        let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        for (x, y, z) in [
            (0.45, 0.0, 0.10),
            (0.35, 0.15, 0.05),
            (0.55, -0.20, 0.20),
            (0.45, 0.40, 0.20),
        ] {
            let target = Isometry3::from_parts(Translation3::new(x, y, z), down);
            let q =
                solve(&target, &arm::ready()).unwrap_or_else(|e| panic!("({x}, {y}, {z}): {e}"));
            assert!(
                (arm::tcp(&q).translation.vector - Vector3::new(x, y, z)).norm()
                    < POSITION_TOLERANCE
            );
        }
    }

    #[test]
    fn solutions_are_distinct_reach_the_pose_and_start_nearest_the_seed() {
        let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let target = Isometry3::from_parts(Translation3::new(0.5, 0.2, 0.1), down);
        let all = solutions(&target, &arm::ready());
        assert!(all.len() >= 2, "{} solutions", all.len());
        let dist = |q: &Joints| {
            (0..DOF)
                .map(|i| (q[i] - arm::ready()[i]).powi(2))
                .sum::<f64>()
        };
        for (k, q) in all.iter().enumerate() {
            let e = pose_error(&target, &arm::tcp(q));
            assert!(e.fixed_rows::<3>(0).norm() < POSITION_TOLERANCE);
            assert!(e.fixed_rows::<3>(3).norm() < ORIENTATION_TOLERANCE);
            assert_eq!(arm::limit_violation(q), None);
            for p in &all[..k] {
                assert!((0..DOF).any(|i| (p[i] - q[i]).abs() > DISTINCT));
                assert!(dist(p) <= dist(q));
            }
        }
        assert!(solutions(&Isometry3::translation(1.5, 0.0, 0.3), &arm::ready()).is_empty());
    }

    #[test]
    fn out_of_reach_is_refused() {
        let target = Isometry3::translation(1.5, 0.0, 0.3);
        let e = solve(&target, &arm::ready()).expect_err("beyond reach");
        assert!(e.position_error > 0.4, "{e}");
    }

    #[test]
    fn the_jacobian_matches_finite_differences() {
        let q = [0.3, -0.5, 0.2, -2.0, 0.4, 1.8, 0.6];
        let j = jacobian(&q);
        let h = 1e-6;
        for i in 0..DOF {
            let mut qp = q;
            qp[i] += h;
            let d = pose_error(&arm::tcp(&qp), &arm::tcp(&q)) / h;
            for r in 0..6 {
                assert!(
                    (d[r] - j[(r, i)]).abs() < 1e-4,
                    "J[{r},{i}] = {} vs {}",
                    j[(r, i)],
                    d[r]
                );
            }
        }
    }
}
