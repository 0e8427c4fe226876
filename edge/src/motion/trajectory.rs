//! Joint trajectories: a C¹ spline through dense waypoints with a
//! trapezoidal speed profile within the Franka's limits, the controlled
//! stop from any point of it, and the segments of one action's motion.

use proact_model::panda::{self, DDQ_MAX, DOF, DQ_MAX, Joints};

/// A trapezoidal speed profile along a path of length `length` (path
/// units), starting at speed `v0`, cruising at most at `vmax`, with
/// acceleration and deceleration `a`, ending at rest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Profile {
    pub length: f64,
    pub v0: f64,
    pub vmax: f64,
    pub a: f64,
}

impl Profile {
    /// Peak speed, the accelerating / cruising / decelerating durations.
    fn phases(&self) -> (f64, f64, f64, f64) {
        let (l, v0, a) = (self.length.max(0.0), self.v0.max(0.0), self.a.max(1e-12));
        // Peak speed if there were no cruise: v0 → vp → 0 covers L.
        let vp = ((2.0 * a * l + v0 * v0) / 2.0)
            .sqrt()
            .min(self.vmax.max(v0));
        let t1 = (vp - v0) / a;
        let d1 = (vp * vp - v0 * v0) / (2.0 * a);
        let d3 = vp * vp / (2.0 * a);
        let d2 = (l - d1 - d3).max(0.0);
        let t2 = if vp > 0.0 { d2 / vp } else { 0.0 };
        (vp, t1, t2, vp / a)
    }

    pub fn duration(&self) -> f64 {
        let (_, t1, t2, t3) = self.phases();
        t1 + t2 + t3
    }

    /// Position and speed along the path at time `t`.
    pub fn at(&self, t: f64) -> (f64, f64) {
        let (vp, t1, t2, t3) = self.phases();
        let (v0, a) = (self.v0.max(0.0), self.a.max(1e-12));
        let t = t.clamp(0.0, t1 + t2 + t3);
        if t <= t1 {
            (v0 * t + 0.5 * a * t * t, v0 + a * t)
        } else if t <= t1 + t2 {
            let d1 = v0 * t1 + 0.5 * a * t1 * t1;
            (d1 + vp * (t - t1), vp)
        } else {
            let d12 = v0 * t1 + 0.5 * a * t1 * t1 + vp * t2;
            let u = t - t1 - t2;
            (
                (d12 + vp * u - 0.5 * a * u * u).min(self.length),
                (vp - a * u).max(0.0),
            )
        }
    }
}

/// How far past a joint limit a waypoint is taken for rounding, radians.
const LIMIT_SNAP: f64 = 1e-9;

/// A joint path through dense waypoints, linear between them, with its
/// speed profile in waypoint-index units.
#[derive(Debug, Clone, PartialEq)]
pub struct JointPath {
    pub points: Vec<Joints>,
    pub profile: Profile,
    /// Start of the path's sub-range (for a stop part-way along).
    pub offset: f64,
}

impl JointPath {
    /// A path through `points` (a C¹ Catmull–Rom spline in the waypoint
    /// index s) at the fastest uniform speed and acceleration that keep
    /// every joint within `scale` × its limits: |q'(s)|·ṡ ≤ v, and
    /// |q'(s)|·s̈ + |q''(s)|·ṡ² ≤ a, half of a for each term.
    pub fn timed(points: Vec<Joints>, scale: f64) -> Self {
        // Interpolation (a + (b − a)·t) can land an ulp past a limit that
        // an endpoint sits on; such a waypoint is the limit itself. Anything
        // further out is left for the limit guard to refuse.
        let points = points
            .into_iter()
            .map(|q| {
                std::array::from_fn(|j| {
                    let (lo, hi) = (panda::Q_MIN[j], panda::Q_MAX[j]);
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
        let mut path = Self {
            points,
            profile: Profile {
                length: 0.0,
                v0: 0.0,
                vmax: 1.0,
                a: 1.0,
            },
            offset: 0.0,
        };
        let n = path.points.len();
        path.profile.length = n.saturating_sub(1) as f64;
        let (mut d1, mut d2) = ([0.0f64; DOF], [0.0f64; DOF]);
        for i in 0..n.saturating_sub(1) {
            for k in 0..=8 {
                let s = i as f64 + f64::from(k) / 8.0;
                let (_, v, a) = path.eval(s);
                for j in 0..DOF {
                    d1[j] = d1[j].max(v[j].abs());
                    d2[j] = d2[j].max(a[j].abs());
                }
            }
        }
        let (mut vs, mut as_) = (f64::INFINITY, f64::INFINITY);
        for j in 0..DOF {
            let (vmax, amax) = (DQ_MAX[j] * scale, DDQ_MAX[j] * scale);
            if d1[j] > 1e-12 {
                vs = vs.min(vmax / d1[j]);
                as_ = as_.min(0.5 * amax / d1[j]);
            }
            if d2[j] > 1e-12 {
                vs = vs.min((0.5 * amax / d2[j]).sqrt());
            }
        }
        path.profile.vmax = if vs.is_finite() { vs } else { 1.0 };
        path.profile.a = if as_.is_finite() { as_ } else { 1.0 };
        path
    }

    /// Position, first and second derivative in s of the spline at `s`.
    fn eval(&self, s: f64) -> (Joints, Joints, Joints) {
        let n = self.points.len();
        if n == 0 {
            return (panda::READY, [0.0; DOF], [0.0; DOF]);
        }
        if n == 1 {
            return (self.points[0], [0.0; DOF], [0.0; DOF]);
        }
        let s = s.clamp(0.0, (n - 1) as f64);
        let i = (s.floor() as usize).min(n - 2);
        let f = s - i as f64;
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

    pub fn duration(&self) -> f64 {
        self.profile.duration()
    }

    /// Configuration at path position `s` (waypoint units). The spline
    /// may overshoot a waypoint that sits at a joint limit; it is held at
    /// the limit there (every waypoint itself is inside).
    pub fn sample_s(&self, s: f64) -> Joints {
        let q = self.eval(s).0;
        std::array::from_fn(|j| q[j].clamp(panda::Q_MIN[j], panda::Q_MAX[j]))
    }

    /// Configuration and path speed at time `t` into the path.
    pub fn at(&self, t: f64) -> (Joints, f64) {
        let (s, v) = self.profile.at(t);
        (self.sample_s(self.offset + s), v)
    }

    /// The controlled stop from time `t`: the rest of the path decelerating
    /// at the profile's (limit-respecting) rate until at rest.
    pub fn stopping_from(&self, t: f64) -> JointPath {
        let (s, v) = self.profile.at(t);
        let a = self.profile.a;
        let remaining = self.profile.length - s;
        let length = (v * v / (2.0 * a)).min(remaining.max(0.0));
        JointPath {
            points: self.points.clone(),
            profile: Profile {
                length,
                v0: v,
                vmax: v,
                a,
            },
            offset: self.offset + s,
        }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn waypoints_an_ulp_past_a_limit_are_on_it_and_further_ones_are_kept() {
        let mid: Joints = std::array::from_fn(|j| (panda::Q_MIN[j] + panda::Q_MAX[j]) / 2.0);
        let (mut q, mut far) = (mid, mid);
        q[6] = panda::Q_MIN[6] - 1e-13;
        far[6] = panda::Q_MIN[6] - 1e-3;
        let p = JointPath::timed(vec![mid, q, far], 1.0);
        assert_eq!(p.points[1][6], panda::Q_MIN[6]);
        assert_eq!(panda::limit_violation(&p.points[1]), None);
        assert_eq!(p.points[2][6], panda::Q_MIN[6] - 1e-3);
    }
}
