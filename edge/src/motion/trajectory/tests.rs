use super::*;

/// Deterministic numbers in [0, 1) for test paths.
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn mid() -> Joints {
    std::array::from_fn(|j| (arm::limits().q_min[j] + arm::limits().q_max[j]) / 2.0)
}

/// `n + 1` evenly spaced waypoints on the joint-space line `a` → `b`.
fn line(a: Joints, b: Joints, n: usize) -> Vec<Joints> {
    (0..=n)
        .map(|k| std::array::from_fn(|j| a[j] + (b[j] - a[j]) * k as f64 / n as f64))
        .collect()
}

/// Samples every millisecond and checks velocity, acceleration and jerk
/// by finite differences against `scale` × the limits; the path starts
/// at its first waypoint and ends at rest on its last.
fn assert_within_limits(path: &JointPath, scale: f64, what: &str) {
    let h = 1e-3;
    let d = path.duration();
    let steps = (d / h).ceil() as usize + 3;
    let q: Vec<Joints> = (0..=steps).map(|k| path.at(k as f64 * h).0).collect();
    let first = path.points[0];
    let last = *path.points.last().expect("waypoints");
    for j in 0..DOF {
        assert!((q[0][j] - first[j]).abs() < 1e-9, "{what}: starts off");
        assert!((q[steps][j] - last[j]).abs() < 1e-6, "{what}: ends off");
    }
    let end = path.state(d);
    assert!(end.dq.iter().all(|v| v.abs() < 1e-9), "{what}: not at rest");
    let mut worst = [0.0f64; 3];
    for k in 0..steps {
        let lim = arm::limits();
        // Joint j indexes the samples and three limit arrays.
        #[allow(clippy::needless_range_loop)]
        for j in 0..DOF {
            let v = (q[k + 1][j] - q[k][j]) / h;
            worst[0] = worst[0].max(v.abs() / (lim.dq_max[j] * scale));
            if k >= 1 {
                let a = (q[k + 1][j] - 2.0 * q[k][j] + q[k - 1][j]) / (h * h);
                worst[1] = worst[1].max(a.abs() / (lim.ddq_max[j] * scale));
            }
            if k >= 2 {
                let jerk =
                    (q[k + 1][j] - 3.0 * q[k][j] + 3.0 * q[k - 1][j] - q[k - 2][j]) / (h * h * h);
                worst[2] = worst[2].max(jerk.abs() / (lim.dddq_max[j] * scale));
            }
        }
    }
    assert!(
        worst.iter().all(|&r| r <= 1.0 + 1e-3),
        "{what}: velocity, acceleration, jerk at {worst:?} of the limits"
    );
}

/// The time-optimal rest-to-rest move of `dist` for one joint within
/// speed `v`, acceleration `a` and jerk `j` (the double-S profile).
fn double_s(dist: f64, v: f64, a: f64, j: f64) -> f64 {
    // Acceleration phase to full speed: jerk ramps of a / j, or shorter.
    let ta = if v * j >= a * a {
        a / j + v / a
    } else {
        2.0 * (v / j).sqrt()
    };
    if dist >= v * ta {
        return 2.0 * ta + (dist - v * ta) / v;
    }
    // No cruise: the peak speed is below v.
    let tj = a / j;
    let ta = (tj + (tj * tj + 4.0 * dist / a).sqrt()) / 2.0;
    if ta >= 2.0 * tj {
        return 2.0 * ta;
    }
    4.0 * (dist / (2.0 * j)).cbrt()
}

#[test]
fn waypoints_an_ulp_past_a_limit_are_on_it_and_further_ones_are_kept() {
    let (mut q, mut far) = (mid(), mid());
    q[6] = arm::limits().q_min[6] - 1e-13;
    far[6] = arm::limits().q_min[6] - 1e-3;
    let p = JointPath::timed(vec![mid(), q, far], 1.0);
    assert_eq!(p.points[1][6], arm::limits().q_min[6]);
    assert_eq!(arm::limit_violation(&p.points[1]), None);
    assert_eq!(p.points[2][6], arm::limits().q_min[6] - 1e-3);
}

#[test]
fn a_path_that_does_not_move_takes_no_time() {
    for points in [vec![], vec![mid()], vec![mid(), mid(), mid()]] {
        let p = JointPath::timed(points, 0.5);
        assert_eq!(p.duration(), 0.0);
        assert_eq!(p.stopping_from(0.0).duration(), 0.0);
    }
}

#[test]
fn trajectories_keep_velocity_acceleration_and_jerk_within_the_limits() {
    let mut rng = Lcg(7);
    let m = mid();
    let mut far = m;
    far[0] += 1.4;
    far[3] -= 0.9;
    far[5] += 0.6;
    let mut corner = m;
    corner[0] += 0.8;
    let mut after = corner;
    after[1] += 0.7;
    let mut paths = vec![
        ("straight", line(m, far, 12)),
        ("corner", {
            let mut p = line(m, corner, 8);
            p.extend(line(corner, after, 8).into_iter().skip(1));
            p
        }),
        ("uneven spacing", {
            let mut p = line(m, corner, 4);
            p.extend(line(corner, after, 64).into_iter().skip(1));
            p.push(after);
            p.extend(line(after, far, 3).into_iter().skip(1));
            p
        }),
    ];
    for k in 0..6 {
        // Smooth curves: a few sinusoids per joint, sampled densely.
        let (amp, freq, phase): (Vec<f64>, Vec<f64>, Vec<f64>) = (0..DOF)
            .map(|_| {
                (
                    0.2 + rng.next() * 0.6,
                    0.5 + rng.next() * 3.0,
                    rng.next() * 6.0,
                )
            })
            .fold((vec![], vec![], vec![]), |mut acc, (a, f, p)| {
                acc.0.push(a);
                acc.1.push(f);
                acc.2.push(p);
                acc
            });
        let n = 20 + k * 15;
        let p: Vec<Joints> = (0..=n)
            .map(|i| {
                let u = i as f64 / n as f64;
                std::array::from_fn(|j| {
                    let span = (arm::limits().q_max[j] - arm::limits().q_min[j]) / 4.0;
                    m[j] + span.min(amp[j])
                        * ((freq[j] * u * std::f64::consts::TAU + phase[j]).sin() - phase[j].sin())
                })
            })
            .collect();
        paths.push(("smooth", p));
    }
    for scale in [0.5, 1.0] {
        for (what, points) in &paths {
            let path = JointPath::timed(points.clone(), scale);
            assert_within_limits(&path, scale, &format!("{what} at {scale}"));
            // Stops from anywhere along it, too.
            for f in [0.1, 0.35, 0.5, 0.8, 0.999] {
                let t = path.duration() * f;
                let stop = path.stopping_from(t);
                let (a, b) = (path.state(t), stop.state(0.0));
                for j in 0..DOF {
                    assert!((a.q[j] - b.q[j]).abs() < 1e-12, "{what}: the stop jumps");
                    assert!((a.dq[j] - b.dq[j]).abs() < 1e-9, "{what}: speed jumps");
                    assert!(
                        (a.ddq[j] - b.ddq[j]).abs() < 1e-6,
                        "{what}: acceleration jumps"
                    );
                }
                assert_within_limits_from(&path, &stop, t, scale, &format!("{what} stop at {f}"));
            }
        }
    }
}

/// `path` until `t`, then `stop`, checked as one sampled trajectory.
fn assert_within_limits_from(path: &JointPath, stop: &JointPath, t: f64, scale: f64, what: &str) {
    let h = 1e-3;
    let d = t + stop.duration();
    let q = |tau: f64| {
        if tau < t {
            path.at(tau).0
        } else {
            stop.at(tau - t).0
        }
    };
    let steps = (d / h).ceil() as usize + 3;
    let qs: Vec<Joints> = (0..=steps).map(|k| q(k as f64 * h)).collect();
    for k in 2..steps {
        let lim = arm::limits();
        // Joint j indexes the samples and three limit arrays.
        #[allow(clippy::needless_range_loop)]
        for j in 0..DOF {
            let v = (qs[k + 1][j] - qs[k][j]) / h;
            let a = (qs[k + 1][j] - 2.0 * qs[k][j] + qs[k - 1][j]) / (h * h);
            let jerk =
                (qs[k + 1][j] - 3.0 * qs[k][j] + 3.0 * qs[k - 1][j] - qs[k - 2][j]) / (h * h * h);
            assert!(
                v.abs() <= lim.dq_max[j] * scale * (1.0 + 1e-3),
                "{what}: joint {j} at {v} rad/s"
            );
            assert!(
                a.abs() <= lim.ddq_max[j] * scale * (1.0 + 1e-3),
                "{what}: joint {j} at {a} rad/s²"
            );
            assert!(
                jerk.abs() <= lim.dddq_max[j] * scale * (1.0 + 1e-3),
                "{what}: joint {j} at {jerk} rad/s³"
            );
        }
    }
    assert!(
        stop.state(stop.duration())
            .dq
            .iter()
            .all(|v| v.abs() < 1e-9),
        "{what}: not at rest"
    );
}

#[test]
fn point_to_point_moves_take_within_a_fifth_of_the_time_optimal_bound() {
    let scale = 0.5;
    for (joint, dist) in [(0, 2.0), (1, 0.05), (3, 0.6), (6, 4.0), (5, 0.002)] {
        let (a, mut b) = (mid(), mid());
        b[joint] += dist;
        let n = ((dist / 0.2).ceil() as usize).max(1);
        let path = JointPath::timed(line(a, b, n), scale);
        let best = double_s(
            dist,
            arm::limits().dq_max[joint] * scale,
            arm::limits().ddq_max[joint] * scale,
            arm::limits().dddq_max[joint] * scale,
        );
        let took = path.duration();
        assert!(
            took >= best * 0.999 && took <= best * 1.2,
            "joint {joint} over {dist} rad: {took:.4} s, the optimum {best:.4} s"
        );
    }
    // Several joints at once: the slowest joint's optimum bounds it.
    let (a, mut b) = (mid(), mid());
    b[0] += 1.5;
    b[1] -= 0.5;
    b[4] += 2.0;
    let path = JointPath::timed(line(a, b, 12), scale);
    let best = (0..DOF)
        .map(|j| {
            double_s(
                (b[j] - a[j]).abs(),
                arm::limits().dq_max[j] * scale,
                arm::limits().ddq_max[j] * scale,
                arm::limits().dddq_max[j] * scale,
            )
        })
        .fold(0.0, f64::max);
    let took = path.duration();
    assert!(
        took >= best * 0.999 && took <= best * 1.2,
        "{took:.4} s vs {best:.4} s"
    );
}

#[test]
fn a_stop_from_full_speed_takes_the_jerk_limited_time() {
    let scale = 0.5;
    let (mut a, mut b) = (mid(), mid());
    a[0] -= 1.4;
    b[0] += 1.4;
    let path = JointPath::timed(line(a, b, 15), scale);
    let t = path.duration() / 2.0;
    let v = path.state(t).dq[0];
    let (vmax, amax, jmax) = (
        arm::limits().dq_max[0] * scale,
        arm::limits().ddq_max[0] * scale,
        arm::limits().dddq_max[0] * scale,
    );
    assert!(v >= vmax * 0.97, "cruising at {v}, the limit {vmax}");
    let stop = path.stopping_from(t);
    // The fastest stop from v within the limits: v / a + a / j.
    let best = v / amax + amax / jmax;
    assert!(
        stop.duration() >= best * 0.999 && stop.duration() <= best * 1.05,
        "stops in {:.4} s, the bound {best:.4} s",
        stop.duration()
    );
    let end = stop.state(stop.duration()).q[0];
    assert!(end < b[0], "before the end of the path");
    assert_within_limits_from(&path, &stop, t, scale, "the stop");
}

#[test]
fn a_sharp_spot_slows_only_its_own_stretch() {
    // A long line on joint 0 with a tight wiggle of joint 5 in the middle:
    // the line either side still reaches full speed.
    let scale = 0.5;
    let m = mid();
    let mut points = Vec::new();
    for k in 0..=60 {
        let mut q = m;
        q[0] += -1.4 + 2.8 * k as f64 / 60.0;
        if (29..=31).contains(&k) {
            q[5] += 0.2 * if k == 30 { 1.0 } else { 0.5 };
        }
        points.push(q);
    }
    let path = JointPath::timed(points, scale);
    let fastest = (0..(path.duration() * 1000.0) as usize)
        .map(|k| path.state(k as f64 * 1e-3).dq[0])
        .fold(0.0, f64::max);
    assert!(
        fastest >= arm::limits().dq_max[0] * scale * 0.97,
        "the line tops out at {fastest} rad/s"
    );
    assert_within_limits(&path, scale, "wiggle");
}

#[test]
fn stopping_a_stop_or_a_finished_path_is_at_rest() {
    let (a, mut b) = (mid(), mid());
    b[2] += 1.0;
    let path = JointPath::timed(line(a, b, 5), 0.5);
    let stop = path.stopping_from(path.duration() * 0.4);
    let again = stop.stopping_from(stop.duration() * 0.3);
    assert!(again.duration() <= stop.duration());
    assert_eq!(again.state(0.0).q, stop.state(stop.duration() * 0.3).q);
    let done = path.stopping_from(path.duration() + 1.0);
    assert_eq!(done.duration(), 0.0);
    assert!((done.at(0.0).0[2] - b[2]).abs() < 1e-9);
    let tail = path.stopping_from(path.duration() - 0.001);
    assert!(tail.duration() <= 0.001 + 1e-9);
    assert_eq!(tail.at(0.0).0, path.at(path.duration() - 0.001).0);
}

#[test]
fn the_controllable_bound_is_the_largest_x_with_an_admissible_u() {
    // Newton's method on the concave gap against every pair of lines.
    let mut rng = Lcg(11);
    let (v, a): (Joints, Joints) = (arm::limits().dq_max, arm::limits().ddq_max);
    for _ in 0..500 {
        let mut row = || {
            let d: Joints = std::array::from_fn(|_| rng.next() * 2.0 - 1.0);
            let e: Joints = std::array::from_fn(|_| (rng.next() * 2.0 - 1.0) * 3.0);
            Row::new(&d, &e, &v, &a)
        };
        let (r0, r1, r2) = (row(), row(), row());
        let ds = 0.25;
        let span = Span::new([&r0, &r1, &r2], ds);
        let next = rng.next() * 10.0;
        let cap = r0.xmax;
        let x = span.controllable(ds, next, cap);
        let mut brute = Span { ..span };
        brute.push_upper(next / (2.0 * ds), -1.0 / (2.0 * ds));
        let mut best = cap.min(span.xcap);
        for &(pl, rl) in &brute.lower[..brute.nl] {
            for &(pu, ru) in &brute.upper[..brute.nu] {
                if rl > ru {
                    best = best.min((pu - pl) / (rl - ru));
                }
            }
        }
        assert!(
            (x - best.max(0.0)).abs() <= 1e-9 * (1.0 + best.abs()),
            "Newton {x}, every pair {best}"
        );
    }
}
