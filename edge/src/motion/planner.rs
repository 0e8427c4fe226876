//! The planner of pick and place motions: straight TCP lines solved by IK
//! at closely spaced waypoints (each seeded by the previous solution),
//! transit heights that clear everything known, collision checks against
//! the perceived scene.

use nalgebra::{Isometry3, Vector3};
use proact_model::arm::{self, DOF, Joints};
use proact_model::ik;
use proact_protocol::EnvState;

use super::trajectory::{JointPath, MAX_JOINT_STEP, Motion, Segment};
use super::{MotionError, MotionParams};
use crate::collision::{Hand, HandModel, Held, Scene};

/// Half heights of library objects by label (0.05 m for unknown labels).
pub(crate) fn half_height(label: &str) -> f64 {
    proact_model::objects::object(label).map_or(0.05, |k| k.size()[2] / 2.0)
}

pub use proact_model::grasp::PRESHAPE_MARGIN;

/// How far beside the TCP a held object's centre is trusted to hang (a
/// grasp off its centre, see `pick::MAX_OFF_CENTRE`), metres: farther is
/// taken for a perception error and the hand goes over the spot itself.
pub(super) const MAX_HANG_ASIDE: f64 = 0.03;

/// How much lower each try of a rise goes where the arm cannot follow the
/// line up to transit height, metres.
const RISE_STEP: f64 = 0.04;

/// Largest joint change between the samples of a joint-space move,
/// radians (1.6 cm of TCP travel for the base joint at full reach).
const JOINT_SAMPLE: f64 = 0.02;

/// How many times a waypoint step may be halved to follow a steep stretch
/// of a line (a 2 cm step down to 0.3 mm).
const BISECTIONS: u32 = 6;

/// The largest joint difference between `a` and `b`, radians.
pub(super) fn max_step(a: &Joints, b: &Joints) -> f64 {
    (0..DOF).map(|j| (a[j] - b[j]).abs()).fold(0.0, f64::max)
}

/// How far the hand may tilt from pointing down on a joint-space move.
const MAX_TILT: f64 = 30.0 * std::f64::consts::PI / 180.0;

/// How far it may tilt where the TCP is at or above the transit height
/// (nothing stands that high; every sample is still collision-checked):
/// room for the wrist to swing over from one IK branch to another.
const HIGH_TILT: f64 = 60.0 * std::f64::consts::PI / 180.0;

/// Where the hand points: the fingers closing across `yaw` (the TCP's x
/// axis turned `yaw` about the vertical), the approach tilted `tilt` from
/// straight down about that x axis — the finger axis leaning out of the
/// horizontal, so that one end of the hand body rises (over a basket's
/// wall) and the other comes down.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aim {
    pub yaw: f64,
    pub tilt: f64,
}

impl Aim {
    /// Pointing straight down.
    pub fn level(yaw: f64) -> Self {
        Self { yaw, tilt: 0.0 }
    }

    /// The TCP frame at `p`.
    pub fn frame(self, p: Vector3<f64>) -> Isometry3<f64> {
        proact_model::grasp::tcp_frame(p, self.yaw, self.tilt)
    }

    /// The aim of the TCP at `q` (its x axis taken as level).
    pub fn of(q: &Joints) -> Self {
        let r = arm::tcp(q).rotation;
        let x = r * Vector3::x();
        let y = r * Vector3::y();
        Self {
            yaw: x.y.atan2(x.x),
            tilt: (-y.z).clamp(-1.0, 1.0).asin(),
        }
    }

    /// The aim `f` of the way from `self` to `to` (the yaw the short way
    /// round).
    pub fn lerp(self, to: Aim, f: f64) -> Self {
        Self {
            yaw: self.yaw + arm::wrap(to.yaw - self.yaw) * f,
            tilt: self.tilt + (to.tilt - self.tilt) * f,
        }
    }

    /// The larger of the yaw and the tilt turn from `self` to `to`, radians.
    pub fn turn_to(self, to: Aim) -> f64 {
        arm::wrap(to.yaw - self.yaw)
            .abs()
            .max((to.tilt - self.tilt).abs())
    }
}

/// The TCP pointing down, fingers closing across `yaw`.
pub(super) fn down(p: Vector3<f64>, yaw: f64) -> Isometry3<f64> {
    Aim::level(yaw).frame(p)
}

/// The planner of pick and place motions.
#[derive(Debug, Clone, Copy, Default)]
pub struct Planner {
    pub params: MotionParams,
    /// How far into a perceived object's box a plan may go, metres
    /// ([`Planner::tolerant`]); 0 for every first try.
    object_slack: f64,
    /// What of the hand its checks see.
    pub(super) hand: HandModel,
}

impl Planner {
    pub fn new(params: MotionParams) -> Self {
        Self {
            params,
            object_slack: 0.0,
            hand: params.hand,
        }
    }

    /// The same planner allowed [`MotionParams::pose_tolerance`] into the
    /// boxes of perceived objects: for a try after a fresh look repeated a
    /// refusal for a collision with one, which the estimated poses' error
    /// may explain.
    pub fn tolerant(&self) -> Self {
        Self {
            object_slack: self.params.pose_tolerance,
            ..*self
        }
    }

    /// The same planner checking the fingers alone, no hand body
    /// ([`MotionParams::hand_fallback`]).
    pub fn fingers_only(&self) -> Self {
        Self {
            hand: HandModel::FingersOnly,
            ..*self
        }
    }

    /// `plan` with this planner; where it fails and
    /// [`MotionParams::hand_fallback`] is on, with [`Planner::fingers_only`]
    /// (warned: the hand body may touch what it could not clear).
    pub(super) fn with_fallback<T>(
        &self,
        what: &str,
        plan: impl Fn(&Planner) -> Result<T, MotionError>,
    ) -> Result<T, MotionError> {
        let first = plan(self);
        match first {
            Err(e) if self.params.hand_fallback && self.hand == HandModel::Described => {
                match plan(&self.fingers_only()) {
                    Ok(t) => {
                        tracing::warn!(
                            "{what}: no way clears the hand body ({e}); planned with the \
                             fingers alone (motion.hand_fallback): the hand may touch it"
                        );
                        Ok(t)
                    }
                    Err(_) => Err(e),
                }
            }
            other => other,
        }
    }

    /// The scene of `state` without `ignore`, with this planner's slack.
    pub(super) fn scene(&self, state: &EnvState, ignore: &[proact_protocol::ObjectId]) -> Scene {
        let scene = Scene::from_state(state, ignore)
            .with_link_margin(self.params.link_margin)
            .with_hand_model(self.hand);
        if self.object_slack > 0.0 {
            scene.with_object_slack(self.object_slack)
        } else {
            scene
        }
    }

    /// TCP height that clears every object and container top, with
    /// `hang` metres of held object below the fingers.
    pub(super) fn transit(&self, state: &EnvState, hang: f64) -> f64 {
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
    pub(super) fn line(
        &self,
        q: &mut Joints,
        from: Vector3<f64>,
        to: Vector3<f64>,
        aim0: Aim,
        aim1: Aim,
        what: &str,
        check: (&Scene, Hand),
    ) -> Result<Segment, MotionError> {
        let points = self.line_points(q, from, to, aim0, aim1, what, check)?;
        Ok(Segment::Move(JointPath::timed(
            points,
            self.params.speed_scale,
        )))
    }

    /// The waypoints of [`Planner::line`], the first one `q`.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn line_points(
        &self,
        q: &mut Joints,
        from: Vector3<f64>,
        to: Vector3<f64>,
        aim0: Aim,
        aim1: Aim,
        what: &str,
        check: (&Scene, Hand),
    ) -> Result<Vec<Joints>, MotionError> {
        let n = ((to - from).norm() / self.params.waypoint_step)
            .max(aim0.turn_to(aim1) / 3f64.to_radians())
            .ceil()
            .max(1.0) as usize;
        let mut points = Vec::with_capacity(n + 1);
        points.push(*q);
        for k in 1..=n {
            let f = k as f64 / n as f64;
            let p = from + (to - from) * f;
            let target = aim0.lerp(aim1, f).frame(p);
            let next = ik::solve(&target, q).map_err(|source| MotionError::Unreachable {
                what: what.to_owned(),
                source,
            })?;
            let mut steps = vec![next];
            let jump = max_step(&next, q);
            if jump > MAX_JOINT_STEP {
                // A steep stretch (near a singularity the redundant joints
                // swing far for a small TCP move) or a branch change: follow
                // it in halved steps, each seeded by the last, before
                // calling it a jump.
                let g = (k - 1) as f64 / n as f64;
                let a = (from + (to - from) * g, aim0.lerp(aim1, g));
                steps =
                    Self::bisect(q, a, (p, aim0.lerp(aim1, f)), BISECTIONS).ok_or_else(|| {
                        MotionError::Discontinuous {
                            what: what.to_owned(),
                            jump,
                        }
                    })?;
            }
            for next in steps {
                if let Some(hit) = check.0.collision_between(q, &next, check.1) {
                    return Err(MotionError::Collision {
                        what: what.to_owned(),
                        hit,
                    });
                }
                *q = next;
                points.push(next);
            }
        }
        Ok(points)
    }

    /// The configurations from `q` (at TCP position and yaw `a`) to `b`
    /// along the straight line, none more than [`MAX_JOINT_STEP`] from the
    /// one before, halving the line up to `depth` times; `None` where even
    /// the finest step jumps (a branch change, not a steep stretch).
    fn bisect(
        q: &Joints,
        a: (Vector3<f64>, Aim),
        b: (Vector3<f64>, Aim),
        depth: u32,
    ) -> Option<Vec<Joints>> {
        let end = ik::solve(&b.1.frame(b.0), q).ok()?;
        if max_step(&end, q) <= MAX_JOINT_STEP {
            return Some(vec![end]);
        }
        if depth == 0 {
            return None;
        }
        let mid = ((a.0 + b.0) / 2.0, a.1.lerp(b.1, 0.5));
        let mut left = Self::bisect(q, a, mid, depth - 1)?;
        let at_mid = *left.last()?;
        left.extend(Self::bisect(&at_mid, mid, b, depth - 1)?);
        Some(left)
    }

    /// Up from `start` to `up` (transit height) where the arm is below it:
    /// the straight TCP line, pushed onto `segments`, checked against
    /// `scenes.1` (the scene less what the hand already touches). Where IK
    /// cannot follow that line (out of reach above a far point) the rise
    /// goes as high as it can ([`RISE_STEP`] lower each try), or is left
    /// out, and the travel that follows starts from its top — in joint
    /// space, checked against `scenes.1`. Returns where the travel starts
    /// and what it is checked against.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn rise<'s>(
        &self,
        q: &mut Joints,
        segments: &mut Vec<Segment>,
        start: Vector3<f64>,
        up: Vector3<f64>,
        aim: Aim,
        hand: Hand<'s>,
        scenes: (&'s Scene, &'s Scene),
    ) -> Result<(Vector3<f64>, (&'s Scene, Hand<'s>)), MotionError> {
        if (up - start).norm() <= 1e-3 {
            return Ok((start, (scenes.0, hand)));
        }
        let q0 = *q;
        // A pick stopped just after the grasp leaves the object standing on
        // the table in the hand: the straight rise takes it off the table,
        // which it touches at the start (generated G7-0084: "the held
        // object would hit the table", four times, once the arm stopped
        // that early in the lift).
        let off_table;
        let straight_up = if scenes.1.held_on_table(q, hand) {
            off_table = scenes.1.rising_off_table();
            &off_table
        } else {
            scenes.1
        };
        match self.line(
            q,
            start,
            up,
            aim,
            aim,
            "rise to transit height",
            (straight_up, hand),
        ) {
            Ok(seg) => {
                segments.push(seg);
                Ok((up, (scenes.0, hand)))
            }
            Err(MotionError::Discontinuous { .. } | MotionError::Unreachable { .. }) => {
                // As high as IK follows the line up (a low lift far out:
                // the travel that follows must not sweep what the hand
                // carries through a basket's wall beside it).
                let mut z = up.z - RISE_STEP;
                while z > start.z + 0.01 {
                    *q = q0;
                    let top = Vector3::new(start.x, start.y, z);
                    if let Ok(seg) = self.line(
                        q,
                        start,
                        top,
                        aim,
                        aim,
                        "rise to transit height",
                        (straight_up, hand),
                    ) {
                        segments.push(seg);
                        return Ok((top, (scenes.1, hand)));
                    }
                    z -= RISE_STEP;
                }
                *q = q0;
                Ok((start, (scenes.1, hand)))
            }
            Err(e) => Err(e),
        }
    }

    /// A move at transit height from `from` to `to`, the finger yaw turning
    /// from `yaw0` to `yaw1`: the straight TCP line where IK follows it and
    /// it is clear; where it is not (an IK branch change, a point on the
    /// way out of reach, or — from a low start the arm could not rise
    /// from, close in front of the base — what the hand carries crossing a
    /// basket's wall) a straight line in joint space to an IK solution at `to`,
    /// sampled at most [`JOINT_SAMPLE`] apart in every joint (under 2 cm of
    /// TCP travel), each sample collision-checked, the hand kept above
    /// half the clearance below the lower end and within [`MAX_TILT`] of
    /// pointing down ([`HIGH_TILT`] above the higher end).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn travel(
        &self,
        q: &mut Joints,
        from: Vector3<f64>,
        to: Vector3<f64>,
        aim0: Aim,
        aim1: Aim,
        what: &str,
        check: (&Scene, Hand),
    ) -> Result<Segment, MotionError> {
        let q0 = *q;
        let line_error = match self.line(q, from, to, aim0, aim1, what, check) {
            Ok(seg) => return Ok(seg),
            Err(
                e @ (MotionError::Discontinuous { .. }
                | MotionError::Unreachable { .. }
                | MotionError::Collision { .. }),
            ) => e,
            Err(e) => return Err(e),
        };
        *q = q0;
        let target = aim1.frame(to);
        let mut facing = arm::ready();
        facing[0] =
            to.y.atan2(to.x)
                .clamp(arm::limits().q_min[0], arm::limits().q_max[0]);
        let heights = (
            from.z.min(to.z) - self.params.clearance * 0.5,
            from.z.max(to.z),
        );
        for seed in [q0, facing] {
            let Ok(goal) = ik::solve(&target, &seed) else {
                continue;
            };
            if let Some(points) = Self::joint_line(&q0, &goal, heights, check) {
                *q = goal;
                return Ok(Segment::Move(JointPath::timed(
                    points,
                    self.params.speed_scale,
                )));
            }
        }
        Err(line_error)
    }

    /// The samples of the joint-space line from `a` to `b`, or `None` when
    /// one of them collides, dips below `heights.0` or tilts the hand more
    /// than [`MAX_TILT`] ([`HIGH_TILT`] with the TCP at `heights.1` or
    /// above).
    pub(super) fn joint_line(
        a: &Joints,
        b: &Joints,
        heights: (f64, f64),
        check: (&Scene, Hand),
    ) -> Option<Vec<Joints>> {
        let (floor, high) = heights;
        let span = (0..DOF).map(|j| (b[j] - a[j]).abs()).fold(0.0, f64::max);
        let n = (span / JOINT_SAMPLE).ceil().max(1.0) as usize;
        let mut points = Vec::with_capacity(n + 1);
        points.push(*a);
        for k in 1..=n {
            let f = k as f64 / n as f64;
            let q: Joints = std::array::from_fn(|j| a[j] + (b[j] - a[j]) * f);
            let tcp = arm::tcp(&q);
            let pointing = tcp.rotation * Vector3::z();
            let z = tcp.translation.vector.z;
            let tilt = if z >= high { HIGH_TILT } else { MAX_TILT };
            if z < floor
                || pointing.dot(&-Vector3::z()) < tilt.cos()
                || points
                    .last()
                    .is_some_and(|last| check.0.collision_between(last, &q, check.1).is_some())
            {
                return None;
            }
            points.push(q);
        }
        Some(points)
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
        let start = arm::tcp(q0).translation.vector;
        let aim = Aim::of(q0);
        let hand = held.map_or(Hand::open(), Hand::Holding);
        let seg = self.line(&mut q, start, to, aim, aim, what, (scene, hand))?;
        Ok(Motion {
            segments: vec![seg],
            end: q,
        })
    }
}
