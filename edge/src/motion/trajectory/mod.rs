//! Joint trajectories: a C¹ spline through dense waypoints, timed
//! time-optimally within the Franka's joint velocity and acceleration
//! limits, made jerk-limited by a moving-average filter, with the
//! controlled stop from any point of it; and the segments of one action's
//! motion.
//!
//! **Timing** is time-optimal path parameterisation (TOPP) by
//! reachability analysis on a grid of the path parameter s (the waypoint
//! index), after Pham & Pham, "A New Approach to Time-Optimal Path
//! Parameterization Based on Reachability Analysis", IEEE T-RO 34(3),
//! 2018. With x = ṡ² and u = s̈ every joint's velocity q'(s)·ṡ and
//! acceleration q'(s)·u + q''(s)·x are linear in (x, u), so at each grid
//! point the admissible set is a polygon: a backward pass finds the
//! largest x from which the rest of the path can still stop at its end
//! (the controllable set), a forward pass accelerates as hard as the
//! constraints allow within it. Each grid interval holds u constant: the
//! raw profile s(t) is piecewise quadratic, bang-bang in acceleration,
//! and (up to the grid) no slower than any profile within the limits — a
//! sharp spot slows only its own stretch of the path.
//!
//! **Jerk** is bounded by filtering the raw joint trajectory with a moving
//! average of window w = 2·max_j(a_j / j_j) (Biagiotti & Melchiorri, "FIR
//! filters for online trajectory planning with time- and frequency-domain
//! specifications", Control Engineering Practice 20(12), 2012): the
//! filtered velocity and acceleration are window means of the raw ones,
//! so they keep the raw bounds exactly, and the filtered jerk is
//! (q̈(t) − q̈(t − w)) / w ≤ 2·a / w = j. The price is w (4 ms for the
//! Franka, whose jerk limits are 500 times its acceleration limits) added
//! to the motion, and a departure from the spline below 1e-5 rad.
//! Positions are the filter's integral, computed exactly: within one grid
//! interval q(s(t)) is a polynomial of degree 6 in t, which 4-point
//! Gauss–Legendre integrates without error.
//!
//! **A stop** keeps the raw profile up to the moment it is asked for and
//! continues it with the hardest deceleration the limits allow along the
//! rest of the path (never past its end); the filter runs on through the
//! switch, so position, velocity and acceleration are continuous and the
//! jerk stays within its limit.

use std::sync::{Arc, OnceLock};

use proact_model::arm::{self, DOF, Joints};

#[cfg(test)]
mod tests;

/// How far past a joint limit a waypoint is taken for rounding, radians.
const LIMIT_SNAP: f64 = 1e-9;

/// Grid points per waypoint interval.
const GRID: usize = 4;

/// The share of the (scaled) velocity and acceleration limits the timing
/// plans with: the constraints hold exactly at the grid points, and the
/// spline's derivatives change a little between them.
const MARGIN: f64 = 0.98;

/// Times a path is slowed where it breaks a limit between grid points.
const REPAIRS: usize = 4;

/// Largest ṡ² (waypoints²/s²) where the path does not move the joints.
const X_CAP: f64 = 1e8;

/// Below this |q'(s)| a joint is taken as not moving along the path.
const STILL: f64 = 1e-9;

/// The constraints at one grid point, for one side of it (the spline's
/// second derivative jumps at waypoints): joint j's acceleration bounds
/// u within [−A_j + c_j·x, A_j + c_j·x], A_j = a_j / |q'_j|,
/// c_j = −q''_j / q'_j; `xmax` is the largest admissible x.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Row {
    big_a: [f64; DOF],
    c: [f64; DOF],
    xmax: f64,
}

impl Row {
    fn new(d: &Joints, e: &Joints, v: &Joints, a: &Joints) -> Self {
        let mut big_a = [f64::INFINITY; DOF];
        let mut c = [0.0; DOF];
        let mut xmax = X_CAP;
        for j in 0..DOF {
            if d[j].abs() > STILL {
                big_a[j] = a[j] / d[j].abs();
                c[j] = -e[j] / d[j];
                xmax = xmax.min((v[j] / d[j]).powi(2));
            } else if e[j].abs() > STILL {
                xmax = xmax.min(a[j] / e[j].abs());
            }
        }
        // Some u fits every joint's bounds: −A_j + c_j·x ≤ A_k + c_k·x.
        for j in 0..DOF {
            for k in 0..DOF {
                if j != k && big_a[j].is_finite() && big_a[k].is_finite() && c[j] > c[k] {
                    xmax = xmax.min((big_a[j] + big_a[k]) / (c[j] - c[k]));
                }
            }
        }
        Self { big_a, c, xmax }
    }
}

/// The timing grid of a path: the constraints at every grid point (its
/// left and right side, and the middle of the interval after it) and the
/// controllable set's upper bound.
#[derive(Debug, Clone, PartialEq)]
struct Grid {
    rows: Vec<[Row; 3]>,
    beta: Vec<f64>,
    /// The speed and acceleration limits it plans with.
    v: Joints,
    a: Joints,
}

/// The bounds on u over one grid interval of length `ds` from the
/// constraints at its start, middle and end (at distance h along it,
/// x_h = x + 2·h·u): u ≥ p + r·x for every `lower` line, u ≤ p + r·x for
/// every `upper` one.
struct Span {
    lower: [(f64, f64); 3 * DOF],
    upper: [(f64, f64); 3 * DOF + 3],
    nl: usize,
    nu: usize,
    /// A bound on x alone, where a constraint does not involve u.
    xcap: f64,
}

impl Span {
    fn new(rows: [&Row; 3], ds: f64) -> Self {
        let mut sp = Self {
            lower: [(0.0, 0.0); 3 * DOF],
            upper: [(0.0, 0.0); 3 * DOF + 3],
            nl: 0,
            nu: 0,
            xcap: f64::INFINITY,
        };
        for (row, h) in rows.into_iter().zip([0.0, ds / 2.0, ds]) {
            if h > 0.0 {
                // The speed limit there: x + 2·h·u ≤ xmax.
                sp.push_upper(row.xmax / (2.0 * h), -1.0 / (2.0 * h));
            } else {
                sp.xcap = sp.xcap.min(row.xmax);
            }
            for j in 0..DOF {
                if !row.big_a[j].is_finite() {
                    continue;
                }
                // −A + c·(x + 2·h·u) ≤ u ≤ A + c·(x + 2·h·u).
                let (big_a, c) = (row.big_a[j], row.c[j]);
                let k = 1.0 - 2.0 * h * c;
                if k.abs() < 1e-9 {
                    // Then u drops out: −A + c·x ≤ 0 ≤ A + c·x.
                    sp.xcap = sp.xcap.min(big_a / c.abs());
                    continue;
                }
                let (lo, hi) = ((-big_a / k, c / k), (big_a / k, c / k));
                if k > 0.0 {
                    sp.push_lower(lo.0, lo.1);
                    sp.push_upper(hi.0, hi.1);
                } else {
                    sp.push_lower(hi.0, hi.1);
                    sp.push_upper(lo.0, lo.1);
                }
            }
        }
        sp
    }

    fn push_lower(&mut self, p: f64, r: f64) {
        self.lower[self.nl] = (p, r);
        self.nl += 1;
    }

    fn push_upper(&mut self, p: f64, r: f64) {
        self.upper[self.nu] = (p, r);
        self.nu += 1;
    }

    /// The hardest deceleration and acceleration at x.
    fn lo(&self, x: f64) -> f64 {
        self.lower[..self.nl]
            .iter()
            .map(|(p, r)| p + r * x)
            .fold(f64::NEG_INFINITY, f64::max)
    }

    fn hi(&self, x: f64) -> f64 {
        self.upper[..self.nu]
            .iter()
            .map(|(p, r)| p + r * x)
            .fold(f64::INFINITY, f64::min)
    }

    /// The largest x at the start from which some admissible u arrives
    /// at the end with x₁ ≤ `next`, at most `cap`. The admissible x are
    /// where g(x) = min(upper) − max(lower) ≥ 0, g concave and g(0) ≥ 0:
    /// Newton's method on g from the right, which on a piecewise-linear
    /// concave function ends in a few exact steps.
    fn controllable(&self, ds: f64, next: f64, cap: f64) -> f64 {
        let mut sp = Self { ..*self };
        sp.push_upper(next / (2.0 * ds), -1.0 / (2.0 * ds));
        let mut x = cap.min(self.xcap);
        for _ in 0..64 {
            let (mut lo, mut hi) = ((f64::NEG_INFINITY, 0.0, 0.0), (f64::INFINITY, 0.0, 0.0));
            for &(p, r) in &sp.lower[..sp.nl] {
                let v = p + r * x;
                if v > lo.0 {
                    lo = (v, p, r);
                }
            }
            for &(p, r) in &sp.upper[..sp.nu] {
                let v = p + r * x;
                if v < hi.0 {
                    hi = (v, p, r);
                }
            }
            if lo.0 <= hi.0 + 1e-12 * (1.0 + hi.0.abs()) {
                return x;
            }
            // The active lines cross where g's root is at the latest.
            let (slope, gap) = (lo.2 - hi.2, hi.1 - lo.1);
            if slope <= 0.0 {
                return 0.0;
            }
            let next_x = gap / slope;
            if next_x >= x {
                return x.max(0.0);
            }
            x = next_x;
        }
        x
    }
}

/// One piece of the raw path-parameter profile:
/// s(τ) = s + v·(τ − t) + ½·u·(τ − t)² for τ in [t, t + dur].
#[derive(Debug, Clone, Copy, PartialEq)]
struct Piece {
    t: f64,
    s: f64,
    v: f64,
    u: f64,
    dur: f64,
}

impl Piece {
    fn end(&self) -> f64 {
        self.t + self.dur
    }

    fn at(&self, tau: f64) -> (f64, f64) {
        let h = (tau - self.t).clamp(0.0, self.dur);
        (
            self.s + self.v * h + 0.5 * self.u * h * h,
            (self.v + self.u * h).max(0.0),
        )
    }

    /// The piece from (s, x) to (s + ds, x1), x = ṡ².
    fn between(t: f64, s: f64, x0: f64, ds: f64, x1: f64) -> Self {
        let (v0, v1) = (x0.max(0.0).sqrt(), x1.max(0.0).sqrt());
        let dur = if v0 + v1 > 0.0 {
            2.0 * ds / (v0 + v1)
        } else {
            0.0
        };
        Self {
            t,
            s,
            v: v0,
            u: if ds > 0.0 {
                (x1 - x0) / (2.0 * ds)
            } else {
                0.0
            },
            dur,
        }
    }
}

/// Gauss–Legendre nodes and weights on [−1, 1], exact to degree 7.
const GAUSS: [(f64, f64); 4] = [
    (-0.861_136_311_594_052_6, 0.347_854_845_137_453_9),
    (-0.339_981_043_584_856_3, 0.652_145_154_862_546_1),
    (0.339_981_043_584_856_3, 0.652_145_154_862_546_1),
    (0.861_136_311_594_052_6, 0.347_854_845_137_453_9),
];

/// A joint trajectory: the spline through `points`, its raw time-optimal
/// profile and the jerk-limiting filter. The timing is computed when it is
/// first needed: a planner builds and checks many candidate paths, and
/// only the ones it keeps are ever timed.
#[derive(Debug, Clone, PartialEq)]
pub struct JointPath {
    pub points: Vec<Joints>,
    /// The share of the Franka's limits it is timed for.
    scale: f64,
    timing: OnceLock<Timing>,
}

/// A path's timing. Time 0 is the raw clock's `t0` (a stop's history is
/// kept before it for the filter).
#[derive(Debug, Clone, PartialEq)]
struct Timing {
    grid: Arc<Grid>,
    pieces: Vec<Piece>,
    /// Raw time of the path's t = 0.
    t0: f64,
    /// The filter window, seconds (0 for a path that does not move).
    window: f64,
}

/// Position, velocity and acceleration of every joint at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointSample {
    pub q: Joints,
    pub dq: Joints,
    pub ddq: Joints,
}

impl JointPath {
    /// A path through `points` (a C¹ Hermite spline in the waypoint index
    /// s, tangents by central differences), timed as fast as `scale` ×
    /// the Franka's joint velocity, acceleration and jerk limits allow.
    pub fn timed(points: Vec<Joints>, scale: f64) -> Self {
        // Interpolation (a + (b − a)·t) can land an ulp past a limit that
        // an endpoint sits on; such a waypoint is the limit itself. Anything
        // further out is left for the limit guard to refuse.
        let points: Vec<Joints> = points
            .into_iter()
            .map(|q| {
                std::array::from_fn(|j| {
                    let (lo, hi) = (arm::limits().q_min[j], arm::limits().q_max[j]);
                    if q[j] < lo && q[j] > lo - LIMIT_SNAP {
                        lo
                    } else if q[j] > hi && q[j] < hi + LIMIT_SNAP {
                        hi
                    } else {
                        q[j]
                    }
                })
            })
            .collect();
        let scale = if scale.is_finite() && scale > 0.0 {
            scale
        } else {
            1.0
        };
        Self {
            points,
            scale,
            timing: OnceLock::new(),
        }
    }

    fn tm(&self) -> &Timing {
        self.timing.get_or_init(|| self.time_optimal())
    }

    /// The time-optimal, jerk-limited timing of the spline.
    fn time_optimal(&self) -> Timing {
        let (path, scale) = (self, self.scale);
        let mut timing = Timing {
            grid: Arc::new(Grid {
                rows: Vec::new(),
                beta: Vec::new(),
                v: [0.0; DOF],
                a: [0.0; DOF],
            }),
            pieces: Vec::new(),
            t0: 0.0,
            window: 0.0,
        };
        let n = path.points.len();
        let moves = path
            .points
            .windows(2)
            .any(|w| (0..DOF).any(|j| (w[1][j] - w[0][j]).abs() > 1e-12));
        if n < 2 || !moves {
            return timing;
        }
        let v: Joints = std::array::from_fn(|j| arm::limits().dq_max[j] * scale * MARGIN);
        let a: Joints = std::array::from_fn(|j| arm::limits().ddq_max[j] * scale * MARGIN);
        let intervals = n - 1;
        let m = intervals * GRID;
        let ds = 1.0 / GRID as f64;
        let rows: Vec<[Row; 3]> = (0..=m)
            .map(|g| {
                let (i, k) = (g / GRID, g % GRID);
                let (right, mid) = if i < intervals {
                    (
                        path.eval_in(i, k as f64 * ds),
                        path.eval_in(i, (k as f64 + 0.5) * ds),
                    )
                } else {
                    let end = path.eval_in(intervals - 1, 1.0);
                    (end, end)
                };
                let left = if k == 0 && i > 0 {
                    path.eval_in(i - 1, 1.0)
                } else {
                    right
                };
                [left, right, mid].map(|(_, d, e)| Row::new(&d, &e, &v, &a))
            })
            .collect();
        let limit: Joints = std::array::from_fn(|j| arm::limits().ddq_max[j] * scale);
        let speed: Joints = std::array::from_fn(|j| arm::limits().dq_max[j] * scale);
        let mut caps = vec![X_CAP; m + 1];
        let spans: Vec<Span> = (0..m)
            .map(|g| Span::new([&rows[g][1], &rows[g][2], &rows[g + 1][0]], ds))
            .collect();
        let (mut beta, mut pieces) = (Vec::new(), Vec::new());
        for _ in 0..REPAIRS {
            (beta, pieces) = Self::profile(&rows, &spans, &caps, ds);
            // Between the constraint points the spline's derivatives
            // change: where a joint's speed or acceleration at a quarter
            // point breaks its limit, that stretch is slowed and timed
            // again.
            let mut repaired = false;
            for (g, p) in pieces.iter().enumerate() {
                let x0 = p.v * p.v;
                let mut worst = 0.0f64;
                for f in [0.25, 0.75] {
                    let (_, d, e) = path.eval_in(g / GRID, ((g % GRID) as f64 + f) * ds);
                    let x = x0 + 2.0 * p.u * f * ds;
                    for j in 0..DOF {
                        // Both as a factor on ṡ²: speed goes with its root.
                        worst = worst
                            .max((d[j] * p.u + e[j] * x).abs() / limit[j])
                            .max(d[j] * d[j] * x / (speed[j] * speed[j]));
                    }
                }
                if worst > 1.0 {
                    let x1 = x0 + 2.0 * p.u * ds;
                    caps[g] = caps[g].min(x0 * MARGIN / worst);
                    caps[g + 1] = caps[g + 1].min(x1 * MARGIN / worst);
                    repaired = true;
                }
            }
            if !repaired {
                break;
            }
        }
        timing.grid = Arc::new(Grid { rows, beta, v, a });
        timing.pieces = pieces;
        timing.window = (0..DOF)
            .map(|j| 2.0 * arm::limits().ddq_max[j] / arm::limits().dddq_max[j])
            .fold(0.0, f64::max);
        timing
    }

    /// The time-optimal profile on the grid within `caps` on ṡ²: the
    /// controllable set's bound and the pieces from rest to rest.
    fn profile(rows: &[[Row; 3]], spans: &[Span], caps: &[f64], ds: f64) -> (Vec<f64>, Vec<Piece>) {
        let m = rows.len() - 1;
        // Backward: the largest ṡ² at each grid point from which the
        // hardest deceleration still comes to rest at the end.
        let mut beta = vec![0.0; m + 1];
        for g in (0..m).rev() {
            let cap = rows[g][0].xmax.min(rows[g][1].xmax).min(caps[g]);
            beta[g] = spans[g].controllable(ds, beta[g + 1], cap).max(0.0);
        }
        // Forward: from rest, as hard as the limits allow within that set.
        let mut pieces = Vec::with_capacity(m);
        let (mut t, mut x) = (0.0, 0.0);
        for g in 0..m {
            let mut next = (x + 2.0 * ds * spans[g].hi(x)).min(beta[g + 1]).max(0.0);
            if g + 1 < m && next <= 0.0 && x <= 0.0 {
                // Never stall inside the path (a degenerate constraint).
                next = 1e-12;
            }
            let p = Piece::between(t, g as f64 * ds, x, ds, next);
            t = p.end();
            x = next;
            pieces.push(p);
        }
        (beta, pieces)
    }

    /// Position, first and second derivative in s of the spline on
    /// waypoint interval `i` at fraction `f` of it.
    fn eval_in(&self, i: usize, f: f64) -> (Joints, Joints, Joints) {
        let n = self.points.len();
        if n == 0 {
            return (arm::ready(), [0.0; DOF], [0.0; DOF]);
        }
        if n == 1 {
            return (self.points[0], [0.0; DOF], [0.0; DOF]);
        }
        let i = i.min(n - 2);
        let p = |k: usize| self.points[k];
        // Tangents: central differences inside, one-sided at the ends.
        let tangent = |k: usize| -> Joints {
            let (a, b) = if k == 0 {
                (p(0), p(1))
            } else if k == n - 1 {
                (p(n - 2), p(n - 1))
            } else {
                (p(k - 1), p(k + 1))
            };
            let h = if k == 0 || k == n - 1 { 1.0 } else { 0.5 };
            std::array::from_fn(|j| (b[j] - a[j]) * h)
        };
        let (p0, p1, m0, m1) = (p(i), p(i + 1), tangent(i), tangent(i + 1));
        let (f2, f3) = (f * f, f * f * f);
        let h = [
            2.0 * f3 - 3.0 * f2 + 1.0,
            f3 - 2.0 * f2 + f,
            -2.0 * f3 + 3.0 * f2,
            f3 - f2,
        ];
        let dh = [
            6.0 * f2 - 6.0 * f,
            3.0 * f2 - 4.0 * f + 1.0,
            -6.0 * f2 + 6.0 * f,
            3.0 * f2 - 2.0 * f,
        ];
        let ddh = [
            12.0 * f - 6.0,
            6.0 * f - 4.0,
            -12.0 * f + 6.0,
            6.0 * f - 2.0,
        ];
        let mix = |w: [f64; 4]| -> Joints {
            std::array::from_fn(|j| w[0] * p0[j] + w[1] * m0[j] + w[2] * p1[j] + w[3] * m1[j])
        };
        (mix(h), mix(dh), mix(ddh))
    }

    /// The spline and its first derivative in s at `s`.
    fn eval(&self, s: f64) -> (Joints, Joints) {
        let last = self.points.len().saturating_sub(1) as f64;
        let s = s.clamp(0.0, last.max(0.0));
        let i = (s.floor() as usize).min(self.points.len().saturating_sub(2));
        let (q, dq, _) = self.eval_in(i, s - i as f64);
        (q, dq)
    }

    /// Configuration at path position `s` (waypoint units). The spline
    /// may overshoot a waypoint that sits at a joint limit; it is held at
    /// the limit there (every waypoint itself is inside).
    pub fn sample_s(&self, s: f64) -> Joints {
        let q = self.eval(s).0;
        std::array::from_fn(|j| q[j].clamp(arm::limits().q_min[j], arm::limits().q_max[j]))
    }

    /// Raw time at which the raw profile comes to rest.
    fn raw_end(&self) -> f64 {
        self.tm().pieces.last().map_or(self.tm().t0, Piece::end)
    }

    /// The raw profile at raw time `tau`: s and ṡ.
    fn raw(&self, tau: f64) -> (f64, f64) {
        let Some(first) = self.tm().pieces.first() else {
            return (0.0, 0.0);
        };
        if tau < first.t {
            return (first.s, 0.0);
        }
        let i = self.tm().pieces.partition_point(|p| p.t <= tau).max(1) - 1;
        let p = &self.tm().pieces[i];
        if tau >= p.end() && i + 1 == self.tm().pieces.len() {
            return (p.at(p.end()).0, 0.0);
        }
        p.at(tau)
    }

    fn raw_q(&self, tau: f64) -> Joints {
        self.sample_s(self.raw(tau).0)
    }

    fn raw_dq(&self, tau: f64) -> Joints {
        let (s, sd) = self.raw(tau);
        let d = self.eval(s).1;
        std::array::from_fn(|j| d[j] * sd)
    }

    /// The filtered position at raw time `tt`: the raw trajectory's mean
    /// over [tt − w, tt], integrated piece by piece.
    fn filtered(&self, tt: f64) -> Joints {
        let w = self.tm().window;
        if w <= 0.0 || self.tm().pieces.is_empty() {
            return self.raw_q(tt);
        }
        let (a, b) = (tt - w, tt);
        let mut sum = [0.0; DOF];
        let mut add = |q: Joints, weight: f64| {
            for j in 0..DOF {
                sum[j] += q[j] * weight;
            }
        };
        let first = self.tm().pieces[0].t;
        if a < first {
            add(self.raw_q(first - 1.0), b.min(first) - a);
        }
        let end = self.raw_end();
        if b > end {
            add(self.raw_q(end + 1.0), b - a.max(end));
        }
        let start = self.tm().pieces.partition_point(|p| p.end() <= a);
        for p in self.tm().pieces[start..].iter().take_while(|p| p.t < b) {
            let (lo, hi) = (a.max(p.t), b.min(p.end()));
            if hi <= lo {
                continue;
            }
            let (mid, half) = ((lo + hi) / 2.0, (hi - lo) / 2.0);
            for (x, wt) in GAUSS {
                add(self.sample_s(p.at(mid + half * x).0), wt * half);
            }
        }
        // A mean of configurations within the limits is within them; the
        // rounding of the weights can put it an ulp outside.
        std::array::from_fn(|j| (sum[j] / w).clamp(arm::limits().q_min[j], arm::limits().q_max[j]))
    }

    /// Seconds the trajectory takes, to rest at its end.
    pub fn duration(&self) -> f64 {
        if self.tm().pieces.is_empty() {
            return 0.0;
        }
        (self.raw_end() + self.tm().window - self.tm().t0).max(0.0)
    }

    /// Position, velocity and acceleration of every joint `t` seconds in.
    pub fn state(&self, t: f64) -> JointSample {
        let tt = self.tm().t0 + t.clamp(0.0, self.duration());
        let w = self.tm().window;
        if w <= 0.0 || self.tm().pieces.is_empty() {
            return JointSample {
                q: self.raw_q(tt),
                dq: [0.0; DOF],
                ddq: [0.0; DOF],
            };
        }
        let (q1, q0) = (self.raw_q(tt), self.raw_q(tt - w));
        let (v1, v0) = (self.raw_dq(tt), self.raw_dq(tt - w));
        JointSample {
            q: self.filtered(tt),
            dq: std::array::from_fn(|j| (q1[j] - q0[j]) / w),
            ddq: std::array::from_fn(|j| (v1[j] - v0[j]) / w),
        }
    }

    /// Configuration and joint velocities `t` seconds in.
    pub fn at(&self, t: f64) -> (Joints, Joints) {
        let s = self.state(t);
        (s.q, s.dq)
    }

    /// The controlled stop from `t` seconds in: the same motion until then,
    /// then the hardest deceleration the limits allow along the rest of the
    /// path, to rest (at the path's end at the latest).
    pub fn stopping_from(&self, t: f64) -> JointPath {
        JointPath {
            points: self.points.clone(),
            scale: self.scale,
            timing: OnceLock::from(self.stop_timing(t)),
        }
    }

    fn stop_timing(&self, t: f64) -> Timing {
        let tt = self.tm().t0 + t.clamp(0.0, self.duration());
        let w = self.tm().window;
        let mut stop = Timing {
            grid: Arc::clone(&self.tm().grid),
            pieces: Vec::new(),
            t0: tt,
            window: w,
        };
        // The history the filter still reads.
        for p in &self.tm().pieces {
            if p.end() > tt - w - 1e-12 && p.t < tt {
                let mut p = *p;
                p.dur = p.dur.min(tt - p.t);
                stop.pieces.push(p);
            }
        }
        if tt >= self.raw_end() || self.tm().grid.rows.is_empty() {
            // At rest already, in the filter's tail or after it.
            if stop.pieces.is_empty() {
                stop.pieces.extend(self.tm().pieces.last().copied());
            }
            return stop;
        }
        let (s0, v0) = self.raw(tt);
        let ds = 1.0 / GRID as f64;
        let m = self.tm().grid.rows.len() - 1;
        let (mut s, mut x, mut at) = (s0, v0 * v0, tt);
        let mut g = ((s / ds).floor() as usize).min(m - 1);
        loop {
            let s1 = (g + 1) as f64 * ds;
            let len = s1 - s;
            if len > 1e-12 {
                let rows = &self.tm().grid.rows;
                let span = if (s - g as f64 * ds).abs() > 1e-12 {
                    // Part-way into a grid interval: its constraints where
                    // the stop starts and half-way to the interval's end.
                    let (i, f) = (g / GRID, s - (g / GRID) as f64);
                    let row = |f: f64| {
                        let (_, d, e) = self.eval_in(i, f);
                        Row::new(&d, &e, &self.tm().grid.v, &self.tm().grid.a)
                    };
                    let (here, half) = (row(f), row(f + len / 2.0));
                    Span::new([&here, &half, &rows[g + 1][0]], len)
                } else {
                    Span::new([&rows[g][1], &rows[g][2], &rows[g + 1][0]], len)
                };
                let lo = span.lo(x);
                let x1 = x + 2.0 * len * lo;
                if x1 <= 0.0 || g + 1 == m {
                    let d = if x <= 0.0 {
                        0.0
                    } else if lo < 0.0 {
                        (x / (-2.0 * lo)).min(len)
                    } else {
                        len
                    };
                    stop.pieces.push(Piece::between(at, s, x, d, 0.0));
                    break;
                }
                let x1 = x1.min(self.tm().grid.beta[g + 1]);
                let p = Piece::between(at, s, x, len, x1);
                at = p.end();
                stop.pieces.push(p);
                (s, x) = (s1, x1);
            }
            g += 1;
            if g >= m {
                break;
            }
        }
        stop
    }
}

/// Gripper commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Grip {
    /// Close on whatever is between the fingers.
    Close,
    /// Open all the way (releasing what is held).
    Open,
    /// Open or close to `mm` millimetres between the fingers, holding
    /// nothing: the pre-grasp opening when fully open fingers would touch
    /// a neighbour on the way down.
    Preshape { mm: u16 },
}

/// One part of an action's motion.
#[derive(Debug, Clone, PartialEq)]
pub enum Segment {
    Move(JointPath),
    Grip(Grip),
}

/// The motion of one action.
#[derive(Debug, Clone, PartialEq)]
pub struct Motion {
    pub segments: Vec<Segment>,
    /// The configuration it ends in.
    pub end: Joints,
}

impl Segment {
    /// Seconds this part of the motion takes.
    pub fn duration(&self) -> f64 {
        match self {
            Segment::Move(p) => p.duration(),
            Segment::Grip(_) => GRIP_TIME,
        }
    }
}

impl Motion {
    pub fn duration(&self) -> f64 {
        self.segments.iter().map(Segment::duration).sum()
    }
}

/// Largest joint change between neighbouring waypoints, radians.
pub const MAX_JOINT_STEP: f64 = 0.25;

/// Seconds a gripper command takes.
pub const GRIP_TIME: f64 = 0.3;
