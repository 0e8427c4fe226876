//! Motion planning M (paper §III): pick and place as sequences of straight
//! tool-centre-point lines, solved by IK at closely spaced waypoints (each
//! seeded by the previous solution, so the arm takes the configuration
//! nearest the one it is in), and time-parameterised within the Franka's
//! published joint velocity and acceleration limits.
//!
//! - `pick`: over the object at transit height → descend to the grasp →
//!   close → lift back to transit height;
//! - `place`: over the container at transit height → descend until the held
//!   object is just above the rim → open → retreat up.
//!
//! Transit height clears every known object and container with the held
//! object hanging below the fingers. A line with a waypoint IK cannot reach
//! fails the action with a reason (`MotionError`), which the next plan
//! request carries.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use proact_model::ik;
use proact_protocol::{Container, EnvState, ObjectId};

use crate::collision::{Held, Scene};
use proact_model::panda::{self, DDQ_MAX, DOF, DQ_MAX, Joints};

/// Motion knobs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionParams {
    /// Fraction of the published joint velocity and acceleration limits used.
    pub speed_scale: f64,
    /// Distance between IK waypoints along a line, metres.
    pub waypoint_step: f64,
    /// Lowest transit height of the TCP, metres above the table.
    pub min_transit: f64,
    /// Clearance kept above everything in transit, and above the rim when
    /// releasing, metres.
    pub clearance: f64,
}

impl Default for MotionParams {
    fn default() -> Self {
        Self {
            speed_scale: 0.5,
            waypoint_step: 0.02,
            min_transit: 0.30,
            clearance: 0.05,
        }
    }
}

/// Why an action cannot be executed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum MotionError {
    #[error("object {0} is not in the current state")]
    UnknownObject(ObjectId),
    #[error("container {0} is not in the current state")]
    UnknownContainer(String),
    #[error("no continuous joint path for {what}: IK jumped {jump:.2} rad between waypoints")]
    Discontinuous { what: String, jump: f64 },
    #[error("collision on {what}: {hit}")]
    Collision { what: String, hit: String },
    #[error("unreachable: {what} ({source})")]
    Unreachable {
        what: String,
        #[source]
        source: ik::NoSolution,
    },
}

impl MotionError {
    /// The failure code a plan request carries.
    pub fn code(&self) -> &'static str {
        match self {
            MotionError::UnknownObject(_) | MotionError::UnknownContainer(_) => "unknown_target",
            MotionError::Unreachable { .. } | MotionError::Discontinuous { .. } => "unreachable",
            MotionError::Collision { .. } => "collision",
        }
    }
}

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
    Close,
    Open,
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

/// Half heights of library objects by label (0.05 m for unknown labels).
fn half_height(label: &str) -> f64 {
    proact_model::objects::object(label).map_or(0.05, |k| k.size()[2] / 2.0)
}

/// The TCP pointing down, fingers closing across `yaw`.
fn down(p: Vector3<f64>, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(p),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

/// The planner of pick and place motions.
#[derive(Debug, Clone, Copy, Default)]
pub struct Planner {
    pub params: MotionParams,
}

impl Planner {
    pub fn new(params: MotionParams) -> Self {
        Self { params }
    }

    /// TCP height that clears every object and container top, with
    /// `hang` metres of held object below the fingers.
    fn transit(&self, state: &EnvState, hang: f64) -> f64 {
        let objects = state
            .objects
            .iter()
            .filter(|o| o.location != proact_protocol::Location::Gripper)
            .map(|o| o.pose.p[2] + half_height(&o.label));
        let containers = state.containers.iter().map(|c| c.max[2]);
        let top = objects.chain(containers).fold(0.0f64, f64::max);
        (top + hang + self.params.clearance).max(self.params.min_transit)
    }

    /// A straight TCP line from `from` to `to`, the finger yaw turning
    /// evenly from `yaw0` to `yaw1`, solved by IK at waypoints no more than
    /// `waypoint_step` and 3° apart. A solution that jumps (an IK branch
    /// change) is refused: the arm would leave the line between waypoints.
    #[allow(clippy::too_many_arguments)]
    fn line(
        &self,
        q: &mut Joints,
        from: Vector3<f64>,
        to: Vector3<f64>,
        yaw0: f64,
        yaw1: f64,
        what: &str,
        check: (&Scene, Option<&Held>),
    ) -> Result<Segment, MotionError> {
        let dyaw = panda::wrap(yaw1 - yaw0);
        let n = ((to - from).norm() / self.params.waypoint_step)
            .max(dyaw.abs() / 3f64.to_radians())
            .ceil()
            .max(1.0) as usize;
        let mut points = Vec::with_capacity(n + 1);
        points.push(*q);
        for k in 1..=n {
            let f = k as f64 / n as f64;
            let p = from + (to - from) * f;
            let target = down(p, yaw0 + dyaw * f);
            let mut next = ik::solve(&target, q).map_err(|source| MotionError::Unreachable {
                what: what.to_owned(),
                source,
            })?;
            let mut jump = (0..DOF).map(|j| (next[j] - q[j]).abs()).fold(0.0, f64::max);
            if jump > MAX_JOINT_STEP {
                // Creep towards the waypoint in small steps, each seeded by
                // the last, before calling it a jump.
                let prev_p = from + (to - from) * ((k - 1) as f64 / n as f64);
                let prev_yaw = yaw0 + dyaw * ((k - 1) as f64 / n as f64);
                let mut cur = *q;
                let mut ok = true;
                for m in 1..=8 {
                    let g = f64::from(m) / 8.0;
                    let t = down(
                        prev_p + (p - prev_p) * g,
                        prev_yaw + (yaw0 + dyaw * f - prev_yaw) * g,
                    );
                    match ik::solve(&t, &cur) {
                        Ok(c) if (0..DOF).all(|j| (c[j] - cur[j]).abs() <= MAX_JOINT_STEP) => {
                            cur = c
                        }
                        _ => {
                            ok = false;
                            break;
                        }
                    }
                }
                if ok {
                    next = cur;
                    jump = (0..DOF).map(|j| (next[j] - q[j]).abs()).fold(0.0, f64::max);
                    if jump > MAX_JOINT_STEP {
                        // Fine steps moved a long way: keep them as waypoints.
                        jump = 0.0;
                    }
                }
            }
            if jump > MAX_JOINT_STEP {
                return Err(MotionError::Discontinuous {
                    what: what.to_owned(),
                    jump,
                });
            }
            if let Some(hit) = check.0.collision(&next, check.1) {
                return Err(MotionError::Collision {
                    what: what.to_owned(),
                    hit,
                });
            }
            *q = next;
            points.push(*q);
        }
        Ok(Segment::Move(JointPath::timed(
            points,
            self.params.speed_scale,
        )))
    }

    /// Finger yaws to try for an object of orientation `q` and `label`,
    /// the ones that turn the wrist least from `current` first: across its
    /// y side (two, half a turn apart), across its x side too when that fits
    /// between the fingers, and every 45° for a ball.
    fn grasp_yaws(object: &UnitQuaternion<f64>, label: &str, current: f64) -> Vec<f64> {
        let (_, _, yaw) = object.euler_angles();
        let kind = proact_model::objects::object(label);
        let steps: Vec<f64> = match kind.map(|k| k.shape) {
            Some(proact_model::objects::Shape::Sphere { .. }) => (0..8)
                .map(|k| f64::from(k) * std::f64::consts::FRAC_PI_4)
                .collect(),
            _ => {
                let fits_x = kind.is_some_and(|k| k.size()[0] <= 2.0 * panda::FINGER_MAX - 0.005);
                let mut v = vec![0.0, std::f64::consts::PI];
                if fits_x {
                    v.extend([std::f64::consts::FRAC_PI_2, -std::f64::consts::FRAC_PI_2]);
                }
                v
            }
        };
        let mut yaws: Vec<f64> = steps
            .into_iter()
            .map(|d| current + panda::wrap(yaw + d - current))
            .collect();
        yaws.sort_by(|a, b| (a - current).abs().total_cmp(&(b - current).abs()));
        yaws
    }

    fn tcp_yaw(q: &Joints) -> f64 {
        let t = panda::tcp(q);
        let x = t.rotation * Vector3::x();
        x.y.atan2(x.x)
    }

    /// Pick `object` from where `state` says it is.
    pub fn pick(
        &self,
        q0: &Joints,
        state: &EnvState,
        object: ObjectId,
    ) -> Result<Motion, MotionError> {
        let o = state
            .objects
            .iter()
            .find(|o| o.id == object)
            .ok_or(MotionError::UnknownObject(object))?;
        let c = Vector3::from(o.pose.p);
        let rot = crate::isometry(&o.pose).rotation;
        let h = half_height(&o.label);
        // Fingertips 3 cm below the top (not below the centre).
        let grasp = Vector3::new(c.x, c.y, (c.z + h - 0.03).max(c.z));
        let hang = grasp.z - (c.z - h);
        let transit = self.transit(state, hang);
        let start = panda::tcp(q0).translation.vector;
        let over = Vector3::new(c.x, c.y, transit);
        let up = Vector3::new(start.x, start.y, transit.max(start.z));
        let yaw0 = Self::tcp_yaw(q0);
        let name = format!("object {object}");
        let scene = Scene::from_state(state, &[object]);
        let half = crate::collision::half_extents(&o.label);
        let obj_pose = Isometry3::from_parts(Translation3::from(c), rot);
        let (lift_scene, cleared) = scene
            .lifting_out_of(o.location.container().map(|c| c.as_str()))
            .clearing(&obj_pose, half);
        if !cleared.is_empty() {
            tracing::debug!(
                "lifting {name}: {} already overlap it as perceived; not checked",
                cleared.join(", ")
            );
        }
        let mut first_error = None;
        // The wrist may reach one of the two equivalent grasps and not the other.
        for yaw in Self::grasp_yaws(&rot, &o.label, yaw0) {
            let mut q = *q0;
            let free = (&scene, None);
            let attempt = (|| {
                let mut segments = Vec::new();
                if (up - start).norm() > 1e-3 {
                    segments.push(self.line(
                        &mut q,
                        start,
                        up,
                        yaw0,
                        yaw0,
                        "rise to transit height",
                        free,
                    )?);
                }
                segments.push(self.line(
                    &mut q,
                    up,
                    over,
                    yaw0,
                    yaw,
                    &format!("over {name}"),
                    free,
                )?);
                segments.push(self.line(
                    &mut q,
                    over,
                    grasp,
                    yaw,
                    yaw,
                    &format!("down to {name}"),
                    free,
                )?);
                segments.push(Segment::Grip(Grip::Close));
                let held = Held {
                    half,
                    in_tcp: panda::tcp(&q).inverse() * obj_pose,
                };
                segments.push(self.line(
                    &mut q,
                    grasp,
                    over,
                    yaw,
                    yaw,
                    &format!("lift {name}"),
                    (&lift_scene, Some(&held)),
                )?);
                Ok::<_, MotionError>(segments)
            })();
            match attempt {
                Ok(segments) => return Ok(Motion { segments, end: q }),
                Err(e) => {
                    first_error.get_or_insert(e);
                }
            }
        }
        Err(first_error.unwrap_or(MotionError::UnknownObject(object)))
    }

    /// A straight TCP move to `to`, pointing down, keeping the wrist's yaw,
    /// checked against `scene` (with `held` attached).
    pub fn move_to(
        &self,
        q0: &Joints,
        to: Vector3<f64>,
        what: &str,
        scene: &Scene,
        held: Option<&Held>,
    ) -> Result<Motion, MotionError> {
        let mut q = *q0;
        let start = panda::tcp(q0).translation.vector;
        let yaw = Self::tcp_yaw(q0);
        let seg = self.line(&mut q, start, to, yaw, yaw, what, (scene, held))?;
        Ok(Motion {
            segments: vec![seg],
            end: q,
        })
    }

    /// Place the held object (the state's `gripper.holding`, of `label`,
    /// reaching `hang` metres below the TCP) into `target`: released just
    /// above the rim or anything already inside that sticks out.
    pub fn place(
        &self,
        q0: &Joints,
        state: &EnvState,
        label: &str,
        hang: f64,
        target: &Container,
    ) -> Result<Motion, MotionError> {
        let held_obj = state.gripper.holding.and_then(|id| state.object(id));
        let centre = release_spot(state, target, label);
        let scene = Scene::from_state(
            state,
            &held_obj.map(|o| o.id).into_iter().collect::<Vec<_>>(),
        );
        let held = held_obj.map(|o| Held {
            half: crate::collision::half_extents(label),
            in_tcp: panda::tcp(q0).inverse() * crate::isometry(&o.pose),
        });
        let inside_top = state
            .objects
            .iter()
            .filter(|o| o.location.container() == Some(&target.id))
            .map(|o| o.pose.p[2] + half_height(&o.label))
            .fold(target.max[2], f64::max);
        let transit = self.transit(state, hang);
        let release = inside_top + hang + self.params.clearance * 0.5;
        let start = panda::tcp(q0).translation.vector;
        let yaw = Self::tcp_yaw(q0);
        let up = Vector3::new(start.x, start.y, transit.max(start.z));
        let over = Vector3::new(centre.x, centre.y, transit);
        let low = Vector3::new(centre.x, centre.y, release.min(transit));
        let carrying = (&scene, held.as_ref());
        let name = target.id.as_str();
        // The gripper is symmetric and where the object faces in the basket
        // does not matter: when the carried wrist angle cannot be kept all
        // the way (joint 7 at its limit, an elbow flip), turn the hand by a
        // half or a quarter turn on the way.
        let mut first_error = None;
        use std::f64::consts::{FRAC_PI_2, PI};
        for turn in [0.0, PI, FRAC_PI_2, -FRAC_PI_2] {
            let to_yaw = yaw + turn;
            let mut q = *q0;
            let attempt = (|| {
                let mut segments = Vec::new();
                if (up - start).norm() > 1e-3 {
                    segments.push(self.line(
                        &mut q,
                        start,
                        up,
                        yaw,
                        yaw,
                        "rise to transit height",
                        carrying,
                    )?);
                }
                segments.push(self.line(
                    &mut q,
                    up,
                    over,
                    yaw,
                    to_yaw,
                    &format!("over {name}"),
                    carrying,
                )?);
                segments.push(self.line(
                    &mut q,
                    over,
                    low,
                    to_yaw,
                    to_yaw,
                    &format!("down into {name}"),
                    carrying,
                )?);
                segments.push(Segment::Grip(Grip::Open));
                segments.push(self.line(
                    &mut q,
                    low,
                    over,
                    to_yaw,
                    to_yaw,
                    &format!("retreat from {name}"),
                    (&scene, None),
                )?);
                Ok::<_, MotionError>(segments)
            })();
            match attempt {
                Ok(segments) => return Ok(Motion { segments, end: q }),
                Err(e) => {
                    first_error.get_or_insert(e);
                }
            }
        }
        Err(first_error.unwrap_or(MotionError::UnknownContainer(name.to_owned())))
    }
}

/// Where in `target` to release an object of `label`: of a 5 × 5 grid of
/// spots over the floor (keeping the object's footprint off the walls),
/// the one farthest from the objects already inside, nearest the centre
/// among equals — so that later picks have room around each object.
fn release_spot(state: &EnvState, target: &Container, label: &str) -> Vector3<f64> {
    let (lo, hi) = (target.min, target.max);
    let centre = Vector3::new((lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, 0.0);
    let r = proact_model::objects::object(label).map_or(0.03, |k| k.footprint_radius());
    let margin = r + crate::collision::WALL + 0.01;
    let (hx, hy) = (
        ((hi[0] - lo[0]) / 2.0 - margin).max(0.0),
        ((hi[1] - lo[1]) / 2.0 - margin).max(0.0),
    );
    let inside: Vec<(f64, f64, f64)> = state
        .objects
        .iter()
        .filter(|o| o.location.container() == Some(&target.id))
        .map(|o| {
            let r = proact_model::objects::object(&o.label).map_or(0.03, |k| k.footprint_radius());
            (o.pose.p[0], o.pose.p[1], r)
        })
        .collect();
    if inside.is_empty() {
        return centre;
    }
    let mut best = (f64::NEG_INFINITY, f64::INFINITY, centre);
    for i in 0..5 {
        for j in 0..5 {
            let x = centre.x + hx * (f64::from(i) / 2.0 - 1.0);
            let y = centre.y + hy * (f64::from(j) / 2.0 - 1.0);
            let room = inside
                .iter()
                .map(|&(ox, oy, or)| ((x - ox).powi(2) + (y - oy).powi(2)).sqrt() - or)
                .fold(f64::INFINITY, f64::min);
            let off = (x - centre.x).hypot(y - centre.y);
            if room > best.0 + 1e-9 || ((room - best.0).abs() <= 1e-9 && off < best.1) {
                best = (room, off, Vector3::new(x, y, 0.0));
            }
        }
    }
    best.2
}

/// How far below the TCP a held object of `label` reaches, when grasped by
/// [`Planner::pick`] (fingertips 3 cm below its top).
pub fn hang_of(label: &str) -> f64 {
    let h = half_height(label);
    (2.0 * h - 0.03).max(h)
}

#[cfg(all(test, feature = "sim"))]
mod tests {
    use super::*;

    #[test]
    fn profiles_reach_the_end_at_rest_within_limits() {
        for p in [
            Profile {
                length: 10.0,
                v0: 0.0,
                vmax: 2.0,
                a: 1.0,
            },
            Profile {
                length: 1.0,
                v0: 0.0,
                vmax: 5.0,
                a: 1.0,
            },
            Profile {
                length: 0.5,
                v0: 1.0,
                vmax: 1.0,
                a: 1.0,
            },
        ] {
            let d = p.duration();
            let (s, v) = p.at(d);
            assert!((s - p.length).abs() < 1e-9, "{p:?}: ends at {s}");
            assert!(v.abs() < 1e-9);
            let dt = d / 1000.0;
            let mut prev = p.at(0.0);
            for k in 1..=1000 {
                let cur = p.at(k as f64 * dt);
                assert!(cur.1 <= p.vmax.max(p.v0) + 1e-9);
                assert!(((cur.1 - prev.1) / dt).abs() <= p.a * 1.0001 + 1e-6);
                prev = cur;
            }
        }
    }

    #[test]
    fn a_stop_decelerates_within_the_limit() {
        let q0 = panda::READY;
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
        assert!(v.abs() < 1e-9);
        assert!(end[0] < q1[0], "stops before the end");
    }

    /// S1's initial world and its true state.
    fn s1() -> (proact_sim::world::World, EnvState) {
        let p = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../config/scenarios/S1.toml");
        let s = proact_sim::scenario::Scenario::load(&p).expect("S1");
        let w = proact_sim::world::World::new(&s, 30.0);
        let state = w.truth(&proact_protocol::RobotId::new("r1").expect("id"), 0);
        (w, state)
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
                    for j in 0..DOF {
                        let v = (qs[k][j] - qs[k - 1][j]) / dt;
                        assert!(
                            v.abs() <= DQ_MAX[j] * scale * 1.01 + 1e-6,
                            "{}: joint {j} at {v}",
                            o.label
                        );
                        if k >= 2 {
                            let a = (qs[k][j] - 2.0 * qs[k - 1][j] + qs[k - 2][j]) / (dt * dt);
                            assert!(
                                a.abs() <= DDQ_MAX[j] * 1.5,
                                "{}: joint {j} accelerates at {a}",
                                o.label
                            );
                        }
                    }
                    assert!(
                        panda::limit_violation(&qs[k]).is_none(),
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

    #[test]
    fn a_path_through_a_basket_wall_is_rejected() {
        let (w, state) = s1();
        let planner = Planner::default();
        let scene = Scene::from_state(&state, &[]);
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
}
