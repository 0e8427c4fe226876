//! The planner of pick and place motions: straight TCP lines solved by IK
//! at closely spaced waypoints (each seeded by the previous solution),
//! transit heights that clear everything known, collision checks against
//! the perceived scene.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use proact_model::ik;
use proact_model::panda::{self, DOF, Joints};
use proact_protocol::{Container, EnvState, ObjectId};

use super::placement::release_spot;
use super::trajectory::{Grip, JointPath, MAX_JOINT_STEP, Motion, Segment};
use super::{MotionError, MotionParams};
use crate::collision::{Hand, Held, Scene};

/// Half heights of library objects by label (0.05 m for unknown labels).
pub(crate) fn half_height(label: &str) -> f64 {
    proact_model::objects::object(label).map_or(0.05, |k| k.size()[2] / 2.0)
}

/// Room left on each side of an object between pre-shaped fingers,
/// metres: more than the pose error of a clean estimate and the stroke
/// the grasp needs to centre it.
pub const PRESHAPE_MARGIN: f64 = 0.012;

/// Largest joint change between the samples of a joint-space move,
/// radians (1.6 cm of TCP travel for the base joint at full reach).
const JOINT_SAMPLE: f64 = 0.02;

/// How far the hand may tilt from pointing down on a joint-space move.
const MAX_TILT: f64 = 30.0 * std::f64::consts::PI / 180.0;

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
        check: (&Scene, Hand),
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

    /// A move at transit height from `from` to `to`, the finger yaw turning
    /// from `yaw0` to `yaw1`: the straight TCP line where IK follows it;
    /// where it cannot (an IK branch change, a point on the way out of
    /// reach) a straight line in joint space to an IK solution at `to`,
    /// sampled at most [`JOINT_SAMPLE`] apart in every joint (under 2 cm of
    /// TCP travel), each sample collision-checked, the hand kept above
    /// half the clearance below the lower end and within [`MAX_TILT`] of
    /// pointing down.
    #[allow(clippy::too_many_arguments)]
    fn travel(
        &self,
        q: &mut Joints,
        from: Vector3<f64>,
        to: Vector3<f64>,
        yaw0: f64,
        yaw1: f64,
        what: &str,
        check: (&Scene, Hand),
    ) -> Result<Segment, MotionError> {
        let q0 = *q;
        let line_error = match self.line(q, from, to, yaw0, yaw1, what, check) {
            Ok(seg) => return Ok(seg),
            Err(e @ (MotionError::Discontinuous { .. } | MotionError::Unreachable { .. })) => e,
            Err(e) => return Err(e),
        };
        *q = q0;
        let target = down(to, yaw1);
        let mut facing = panda::READY;
        facing[0] = to.y.atan2(to.x).clamp(panda::Q_MIN[0], panda::Q_MAX[0]);
        let floor = from.z.min(to.z) - self.params.clearance * 0.5;
        for seed in [q0, facing] {
            let Ok(goal) = ik::solve(&target, &seed) else {
                continue;
            };
            if let Some(points) = Self::joint_line(&q0, &goal, floor, check) {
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
    /// one of them collides, dips below `floor` or tilts the hand.
    fn joint_line(
        a: &Joints,
        b: &Joints,
        floor: f64,
        check: (&Scene, Hand),
    ) -> Option<Vec<Joints>> {
        let span = (0..DOF).map(|j| (b[j] - a[j]).abs()).fold(0.0, f64::max);
        let n = (span / JOINT_SAMPLE).ceil().max(1.0) as usize;
        let mut points = Vec::with_capacity(n + 1);
        points.push(*a);
        for k in 1..=n {
            let f = k as f64 / n as f64;
            let q: Joints = std::array::from_fn(|j| a[j] + (b[j] - a[j]) * f);
            let tcp = panda::tcp(&q);
            let pointing = tcp.rotation * Vector3::z();
            if tcp.translation.vector.z < floor
                || pointing.dot(&-Vector3::z()) < MAX_TILT.cos()
                || check.0.collision(&q, check.1).is_some()
            {
                return None;
            }
            points.push(q);
        }
        Some(points)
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

    /// The pre-grasp opening for fingers closing across `yaw` on a box of
    /// half extents `half` at `obj`: its extent between the fingers plus
    /// [`PRESHAPE_MARGIN`] on each side, `None` when that is no narrower
    /// than fully open.
    fn preshape(obj: &Isometry3<f64>, half: [f64; 3], yaw: f64) -> Option<f64> {
        let across = down(Vector3::zeros(), yaw).rotation * Vector3::y();
        let w =
            crate::collision::extent_along(&obj.rotation, half, &across) + 2.0 * PRESHAPE_MARGIN;
        (w < Hand::OPEN.opening() - 0.004).then_some(w)
    }

    /// Pick `object` from where `state` says it is: the grasps that turn
    /// the wrist least first, each with the fingers fully open, then those
    /// with the fingers opened just wide enough (a neighbour or a wall close
    /// beside the object).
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
        let obj_pose = crate::collision::box_pose(&o.label, &o.pose);
        let (lift_scene, cleared) = scene
            .lifting_out_of(o.location.container().map(|c| c.as_str()))
            .clearing(&obj_pose, half);
        if !cleared.is_empty() {
            tracing::debug!(
                "lifting {name}: {} already overlap it as perceived; not checked",
                cleared.join(", ")
            );
        }
        // Stopped part way down to something (a replan mid-motion): rising
        // straight up out of it is the way out.
        let (rise_scene, left) = scene.leaving(q0, Hand::OPEN);
        if !left.is_empty() {
            tracing::debug!("rising from {}: not checked against them", left.join(", "));
        }
        let mut first_error = None;
        // The wrist may reach one of the two equivalent grasps and not the other.
        let yaws = Self::grasp_yaws(&rot, &o.label, yaw0);
        let open = yaws.iter().map(|&y| (y, None));
        let narrow = yaws
            .iter()
            .filter_map(|&y| Self::preshape(&obj_pose, half, y).map(|w| (y, Some(w))));
        for (yaw, preshape) in open.chain(narrow).collect::<Vec<_>>() {
            let mut q = *q0;
            let free = (&scene, Hand::OPEN);
            let rising = (&rise_scene, Hand::OPEN);
            let descending = (&scene, preshape.map_or(Hand::OPEN, Hand::Open));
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
                        rising,
                    )?);
                }
                segments.push(self.travel(
                    &mut q,
                    up,
                    over,
                    yaw0,
                    yaw,
                    &format!("over {name}"),
                    free,
                )?);
                if let Some(w) = preshape {
                    segments.push(Segment::Grip(Grip::Preshape {
                        mm: (w * 1e3).round() as u16,
                    }));
                }
                segments.push(self.line(
                    &mut q,
                    over,
                    grasp,
                    yaw,
                    yaw,
                    &format!("down to {name}"),
                    descending,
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
                    (&lift_scene, Hand::Holding(&held)),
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
        let hand = held.map_or(Hand::OPEN, Hand::Holding);
        let seg = self.line(&mut q, start, to, yaw, yaw, what, (scene, hand))?;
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
        let transit = self.transit(state, hang);
        let centre = release_spot(state, target, label, transit);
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
        let release = inside_top + hang + self.params.clearance * 0.5;
        let start = panda::tcp(q0).translation.vector;
        let yaw = Self::tcp_yaw(q0);
        let up = Vector3::new(start.x, start.y, transit.max(start.z));
        let over = Vector3::new(centre.x, centre.y, transit);
        let low = Vector3::new(centre.x, centre.y, release.min(transit));
        let hand = held.as_ref().map_or(Hand::OPEN, Hand::Holding);
        let carrying = (&scene, hand);
        let (rise_scene, _) = scene.leaving(q0, hand);
        let rising = (&rise_scene, hand);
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
                        rising,
                    )?);
                }
                segments.push(self.travel(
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
                    (&scene, Hand::OPEN),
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
