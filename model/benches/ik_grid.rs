//! IK speed over the grasp grid of the usable table (issue target: p99 ≤
//! 50 µs): every reachable pose of `reach::grasp_grid(0.03, 0.04)` solved
//! from the ready pose turned towards it (the way round that turns the
//! wrist least first, as the motion planner tries grasps), each timed on
//! its own, 5 rounds.
//! Prints count, p50, p90, p99 and max.
//!
//! `cargo bench -p proact-model --bench ik_grid`

#![allow(clippy::print_stdout)] // a report to the terminal

use std::time::Instant;

use proact_model::{arm, ik, reach};

fn main() {
    let poses: Vec<_> = reach::grasp_grid(0.03, 0.04)
        .into_iter()
        .filter(|&(x, y, z, _)| reach::reachable(x, y, z))
        .collect();
    let mut times = Vec::with_capacity(poses.len() * 5);
    let mut unsolved = 0;
    for _ in 0..5 {
        for &(x, y, z, yaw) in &poses {
            let mut seed = arm::ready();
            seed[0] = y
                .atan2(x)
                .clamp(arm::limits().q_min[0], arm::limits().q_max[0]);
            // As the motion planner does: the way round that turns the
            // wrist least from the seed's first.
            let x_axis = arm::tcp(&seed).rotation * nalgebra::Vector3::x();
            let hand = x_axis.y.atan2(x_axis.x);
            let mut ways = [yaw, yaw + std::f64::consts::PI];
            ways.sort_by(|a, b| {
                arm::wrap(a - hand)
                    .abs()
                    .total_cmp(&arm::wrap(b - hand).abs())
            });
            let t0 = Instant::now();
            let ok = ways
                .iter()
                .any(|&a| ik::solve(&reach::top_down(x, y, z, a), &seed).is_ok());
            times.push(t0.elapsed().as_secs_f64() * 1e6);
            if !ok {
                unsolved += 1;
            }
        }
    }
    times.sort_by(f64::total_cmp);
    let at = |p: f64| times[((times.len() - 1) as f64 * p).round() as usize];
    println!(
        "IK over the grasp grid: {} poses x 5, {unsolved} unsolved; p50 {:.1} µs, p90 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
        poses.len(),
        at(0.5),
        at(0.9),
        at(0.99),
        at(1.0)
    );
}
