//! IK covers the reachable workspace: every top-down grasp pose on a dense
//! grid of the usable table, at grasp heights and finger yaws, that the
//! reach rule (`reach::reachable`, what the scenario validator asks)
//! accepts is solved from the ready pose, at yaws halfway between those the
//! rule samples. A parallel gripper grasps the same way at `yaw` and
//! `yaw + π`, so a pose counts as solved when either is.
//!
//! Speed is a benchmark (`cargo bench -p proact-model --bench ik_grid`:
//! per-pose percentiles), not asserted here.

use proact_model::{arm, ik, reach};

#[test]
fn every_reachable_grasp_pose_on_the_usable_table_is_solved() {
    let mut tried = 0;
    let mut failed = Vec::new();
    for (x, y, z, yaw) in reach::grasp_grid(0.04, 0.05) {
        if !reach::reachable(x, y, z) {
            continue;
        }
        tried += 1;
        let mut seed = arm::ready();
        seed[0] = y
            .atan2(x)
            .clamp(arm::limits().q_min[0], arm::limits().q_max[0]);
        let solved = [yaw, yaw + std::f64::consts::PI].iter().any(|&a| {
            let target = reach::top_down(x, y, z, a);
            match ik::solve(&target, &seed) {
                Ok(q) => {
                    // A solution is a solution: within the limits and on
                    // the pose.
                    let inside = (0..arm::DOF)
                        .all(|j| (arm::limits().q_min[j]..=arm::limits().q_max[j]).contains(&q[j]));
                    let err = (arm::tcp(&q).translation.vector - target.translation.vector).norm();
                    inside && err <= ik::POSITION_TOLERANCE * 1.01
                }
                Err(_) => false,
            }
        });
        if !solved {
            failed.push((x, y, z, yaw.to_degrees()));
        }
    }
    assert!(tried >= 2000, "only {tried} reachable poses on the grid");
    eprintln!("{tried} reachable grasp poses, all solved");
    assert!(
        failed.is_empty(),
        "{} of {tried} reachable grasp poses not solved (x, y, z, yaw°): {:?}",
        failed.len(),
        &failed[..failed.len().min(20)]
    );
}
