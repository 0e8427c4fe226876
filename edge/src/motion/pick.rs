//! Picking: over the object, down to the grasp, close, lift — planned
//! forwards from where the arm is and, where that cannot follow the line
//! down (an IK branch change, a joint limit on the way), backwards from the
//! grasp.

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use proact_model::arm::{self, Joints};
use proact_model::ik;
use proact_protocol::{EnvState, ObjectId};

use super::MotionError;
use super::planner::{Aim, PRESHAPE_MARGIN, Planner, down, half_height, max_step};
use super::trajectory::{Grip, JointPath, MAX_JOINT_STEP, Motion, Segment};
use crate::collision::{Hand, HandModel, Held, Scene};

/// How far the "over" point above an object is lowered at a time when the
/// hand cannot point down there at transit height (far out, a tall load),
/// metres.
const OVER_STEP: f64 = 0.04;

/// How far below an object's top the TCP goes ([`proact_model::grasp::DEPTHS`]).
pub const GRASP_DEPTHS: [f64; 4] = proact_model::grasp::DEPTHS;

/// What a pick's attempts share.
struct Pick<'a> {
    q0: Joints,
    start: Vector3<f64>,
    aim0: Aim,
    transit: f64,
    name: String,
    scene: &'a Scene,
    rise_scene: &'a Scene,
    lift_scene: &'a Scene,
    half: [f64; 3],
    obj_pose: Isometry3<f64>,
    /// What earlier ways planned that later ones share.
    memo: std::cell::RefCell<Memo>,
}

/// The parts of a pick that do not depend on the whole way, planned once
/// per [`Planner::pick_from`]: the rise from where the arm is (the same
/// for every way), and each forward travel to a point over the object at
/// a finger yaw (the same for the fully open and the pre-shaped fingers
/// that follow it). Failures are kept too: they fail again.
#[derive(Default)]
struct Memo {
    /// The rise ([`Risen`]).
    rise: Option<Result<Risen, MotionError>>,
    /// Aim, point over the object, and the travel there: the joints at its
    /// end and its segments.
    travels: Vec<(Aim, Vector3<f64>, TravelResult)>,
}

type TravelResult = Result<(Joints, Vec<Segment>), MotionError>;

/// The joints at the top of a rise, its segments, where the travel starts
/// and whether that is checked against the rise scene.
type Risen = (Joints, Vec<Segment>, Vector3<f64>, bool);

/// A way (aim, pre-shaped opening, grasp point, point over it) whose
/// fingers hit something on the way down.
type FingerHit = (Aim, Option<f64>, Vector3<f64>, Vector3<f64>);

/// One way to pick: the finger yaw and the approach's tilt, the
/// pre-shaped opening (none: fully open), where the fingertips close (the
/// object's centre line, or off it along the faces the fingers close on),
/// the point above that the descent starts from, and whether the descent
/// is planned from the grasp up.
#[derive(Debug, Clone, Copy)]
struct Way {
    yaw: f64,
    tilt: f64,
    preshape: Option<f64>,
    grasp: Vector3<f64>,
    over: Vector3<f64>,
    backwards: bool,
}

/// How far off an object's centre a grasp may close along the faces the
/// fingers close on, metres: the 2 cm finger pads keep at least 1.5 cm on
/// the face (their middle 5 mm inside its edge), and no more than 2 cm off
/// so that a long box does not swing in the fingers.
pub const MAX_OFF_CENTRE: f64 = 0.02;

/// How far inside the edge of the face the middle of an off-centre finger
/// pad stays, metres: 1.5 cm of the 2 cm pad on the face.
pub(super) const PAD_INSIDE: f64 = 0.005;

/// Keeps the error a failed pick reports: the first, unless a later one
/// names a perceived object in the way where it does not (a way blocked
/// by a neighbour that a replan can move first, where the first way met a
/// basket wall that stays: generated G7-0547).
fn keep_telling(kept: &mut Option<MotionError>, e: MotionError) {
    match kept {
        Some(k) if k.hits_perceived_object() || !e.hits_perceived_object() => {}
        _ => *kept = Some(e),
    }
}

impl Way {
    fn aim(&self) -> Aim {
        Aim {
            yaw: self.yaw,
            tilt: self.tilt,
        }
    }
}

impl Planner {
    /// Finger yaws to try for an object of orientation `q` and `label`,
    /// the ones that turn the wrist least from `current` first: across its
    /// y side (two, half a turn apart), across its x side too when that fits
    /// between the fingers, and every 45° for a ball.
    pub(super) fn grasp_yaws(object: &UnitQuaternion<f64>, label: &str, current: f64) -> Vec<f64> {
        let (_, _, yaw) = object.euler_angles();
        // An unknown label is taken for a box that does not fit across.
        let steps: Vec<f64> = match proact_model::objects::object(label) {
            Some(k) => proact_model::grasp::yaws(k, 0.0, arm::max_opening()),
            None => vec![0.0, std::f64::consts::PI],
        };
        let mut yaws: Vec<f64> = steps
            .into_iter()
            .map(|d| current + arm::wrap(yaw + d - current))
            .collect();
        yaws.sort_by(|a, b| (a - current).abs().total_cmp(&(b - current).abs()));
        yaws
    }

    /// The pre-grasp opening for fingers closing across `yaw` on a box of
    /// half extents `half` at `obj`: its extent between the fingers plus
    /// [`PRESHAPE_MARGIN`] on each side, `None` when that is no narrower
    /// than fully open.
    pub(super) fn preshape(obj: &Isometry3<f64>, half: [f64; 3], yaw: f64) -> Option<f64> {
        let across = down(Vector3::zeros(), yaw).rotation * Vector3::y();
        let w =
            crate::collision::extent_along(&obj.rotation, half, &across) + 2.0 * PRESHAPE_MARGIN;
        (w < Hand::open().opening() - 0.004).then_some(w)
    }

    /// Pick `object` from where `state` says it is: the grasps that turn
    /// the wrist least first, each with the fingers fully open, then those
    /// with the fingers opened just wide enough (a neighbour or a wall close
    /// beside the object). Each is planned forwards from the arm, then, when
    /// IK cannot follow the line down or up, backwards from the grasp; where
    /// the hand cannot point down over the object at transit height, the
    /// descent starts lower (never below 2.5 cm over the object's top).
    /// All of that with the fingertips 3 cm below the object's top, then,
    /// if none works, 1.8 cm ([`GRASP_DEPTHS`]).
    pub fn pick(
        &self,
        q0: &Joints,
        state: &EnvState,
        object: ObjectId,
    ) -> Result<Motion, MotionError> {
        self.with_fallback(&format!("pick {object}"), |p| {
            p.pick_once(q0, state, object)
        })
    }

    /// [`Planner::pick`] with this planner's model of the hand.
    pub(super) fn pick_once(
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
        let h = half_height(&o.label);
        let boxy = proact_model::objects::object(&o.label).is_some_and(|k| k.boxy());
        let mut first_error = None;
        // Centred grasps at both depths first; then, for a box, grasps off
        // its centre along the faces the fingers close on (a wall or a
        // neighbour close beside it where the fingers or the wrist go).
        for off_centre in [false, true] {
            if off_centre && !boxy {
                break;
            }
            let mut tried = f64::NAN;
            // The shallower grasps are for the hand body: its lowest part
            // over a wall's rim, a tilted approach's lower finger over the
            // floor. Checking the fingers alone, the usual two.
            let depths = match self.hand {
                HandModel::Described => &GRASP_DEPTHS[..],
                HandModel::FingersOnly => &GRASP_DEPTHS[..2],
            };
            for &depth in depths {
                // Fingertips `depth` below the top (not below the centre).
                let grasp = Vector3::new(c.x, c.y, (c.z + h - depth).max(c.z));
                if grasp.z == tried {
                    continue;
                }
                tried = grasp.z;
                match self.pick_from(q0, state, o, grasp, off_centre) {
                    Ok(motion) => return Ok(motion),
                    Err(e) => {
                        tracing::trace!(
                            "pick {object}, fingertips {depth} m below its top{}: {e}",
                            if off_centre { ", off centre" } else { "" }
                        );
                        keep_telling(&mut first_error, e);
                    }
                }
            }
        }
        Err(first_error.unwrap_or(MotionError::UnknownObject(object)))
    }

    /// [`Planner::pick`] with the fingertips down to `grasp`: on the
    /// object's centre line, or `off_centre` by as much as the faces the
    /// fingers close on allow ([`MAX_OFF_CENTRE`]), either way.
    fn pick_from(
        &self,
        q0: &Joints,
        state: &EnvState,
        o: &proact_protocol::Object,
        grasp: Vector3<f64>,
        off_centre: bool,
    ) -> Result<Motion, MotionError> {
        let object = o.id;
        let c = Vector3::from(o.pose.p);
        let rot = crate::isometry(&o.pose).rotation;
        let h = half_height(&o.label);
        let hang = grasp.z - (c.z - h);
        let transit = self.transit(state, hang);
        let aim0 = Aim::of(q0);
        let yaw0 = aim0.yaw;
        let name = format!("object {object}");
        let base = self.scene(state, &[object]);
        // The way down: the object's hull for the hand body and the links.
        let scene = base.with_grasped(o);
        let half = crate::collision::half_extents(&o.label);
        let obj_pose = crate::collision::box_pose(&o.label, &o.pose);
        let (lift_scene, cleared) = base
            .lifting_out_of(o.location.container().map(|c| c.as_str()))
            .clearing(&obj_pose, half);
        if !cleared.is_empty() {
            tracing::debug!(
                "lifting {name}: {} already overlap it as perceived; not checked",
                cleared.join(", ")
            );
        }
        // An object perceived a millimetre into the table rises straight
        // off it all the same (generated G7-0563: a banana's box 0.6 mm into
        // the table refused its lift four times, "the held object would hit
        // the table").
        let lift_scene = if lift_scene.box_on_table(&obj_pose, half) {
            lift_scene.rising_off_table()
        } else {
            lift_scene
        };
        // Stopped part way down to something (a replan mid-motion): rising
        // straight up out of it is the way out.
        let (rise_scene, left) = base.leaving(q0, Hand::open());
        if !left.is_empty() {
            tracing::debug!("rising from {}: not checked against them", left.join(", "));
        }
        let pick = Pick {
            q0: *q0,
            start: arm::tcp(q0).translation.vector,
            aim0,
            transit,
            name,
            scene: &scene,
            rise_scene: &rise_scene,
            lift_scene: &lift_scene,
            half,
            obj_pose,
            memo: std::cell::RefCell::default(),
        };
        // The lowest start of the descent: 2.5 cm over the object's top
        // with the hand fully open.
        let lowest = c.z + h + self.params.clearance * 0.5;
        let mut first_error = None;
        // The wrist may reach one of the two equivalent grasps and not the other.
        let yaws = Self::grasp_yaws(&rot, &o.label, yaw0);
        let open = yaws.iter().map(|&y| (y, None));
        let narrow = yaws
            .iter()
            .filter_map(|&y| Self::preshape(&obj_pose, half, y).map(|w| (y, Some(w))));
        let shifts = |yaw: f64| -> Vec<f64> {
            if !off_centre {
                return vec![0.0];
            }
            let along = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
            let s = (crate::collision::extent_along(&obj_pose.rotation, half, &along) / 2.0
                - PAD_INSIDE)
                .min(MAX_OFF_CENTRE);
            if s < 0.005 { vec![] } else { vec![s, -s] }
        };
        let level: Vec<(f64, Option<f64>, f64)> = open
            .chain(narrow)
            .flat_map(|(y, w)| shifts(y).into_iter().map(move |s| (y, w, s)))
            .collect();
        // Straight down first; tilted only where no level way is free.
        // Tilting lifts the hand body over a wall: checking the fingers
        // alone, straight down only.
        let tilts = match self.hand {
            HandModel::Described => &proact_model::grasp::TILTS[..],
            HandModel::FingersOnly => &proact_model::grasp::TILTS[..1],
        };
        let ways: Vec<(f64, Option<f64>, f64, f64)> = tilts
            .iter()
            .copied()
            .flat_map(|t| level.iter().map(move |&(y, w, s)| (y, w, s, t)))
            .collect();
        let mut finger_hits: Vec<FingerHit> = Vec::new();
        for (yaw, preshape, shift, tilt) in ways {
            let aim = Aim { yaw, tilt };
            let at = Vector3::new(c.x + shift * yaw.cos(), c.y + shift * yaw.sin(), grasp.z);
            let mut z = transit;
            while z > lowest + OVER_STEP
                && ik::solve(&aim.frame(Vector3::new(at.x, at.y, z)), q0).is_err()
            {
                z -= OVER_STEP;
            }
            let over = Vector3::new(at.x, at.y, z.max(lowest));
            // Close in front of the base the arm reaches down to the table
            // and up at transit height but not the band between (the
            // forearm folds onto the upper arm): when IK cannot follow the
            // line from above, the descent starts at its lowest, the
            // transit coming down to it (in joint space where it must).
            let mut overs = vec![over];
            if over.z > lowest + 0.01 {
                overs.push(Vector3::new(at.x, at.y, lowest));
            }
            // The hand is the same turned half a turn about its own axis
            // (yaw half a turn on, the tilt the other way): where its
            // fingers hit something on the way down at one, they do at the
            // other.
            let twin_hit = finger_hits.iter().any(|(h, w, a, o)| {
                (arm::wrap(yaw - h.yaw).abs() - std::f64::consts::PI).abs() < 1e-9
                    && (tilt + h.tilt).abs() < 1e-9
                    && match (w, preshape) {
                        (None, None) => true,
                        (Some(a), Some(b)) => (a - b).abs() < 1e-9,
                        _ => false,
                    }
                    && (a - at).norm() < 1e-9
                    && (o - over).norm() < 1e-9
            });
            if twin_hit {
                continue;
            }
            // The hand at the grasp itself first: where its body or fingers
            // touch a wall or a neighbour there, no way down to it does.
            let opening = preshape.map_or(Hand::open(), Hand::Open);
            if let Some(hit) = scene.hand_hit(&aim.frame(at), opening) {
                keep_telling(
                    &mut first_error,
                    MotionError::Collision {
                        what: format!("down to {}", pick.name),
                        hit,
                    },
                );
                continue;
            }
            'overs: for over in overs {
                for backwards in [false, true] {
                    let way = Way {
                        yaw,
                        tilt,
                        preshape,
                        grasp: at,
                        over,
                        backwards,
                    };
                    match self.pick_by(&pick, way) {
                        Ok(motion) => return Ok(motion),
                        Err(e) => {
                            tracing::trace!(
                                "pick {object} at ({:.3}, {:.3}, {:.3}): yaw {:.0}°, tilt {:.0}°, \
                                 opening {preshape:?}, {:.3} m off centre, from {:.3} m, {}: {e}",
                                c.x,
                                c.y,
                                c.z,
                                yaw.to_degrees(),
                                tilt.to_degrees(),
                                shift,
                                over.z,
                                if backwards { "backwards" } else { "forwards" }
                            );
                            let ik_failed = matches!(
                                e,
                                MotionError::Discontinuous { .. } | MotionError::Unreachable { .. }
                            );
                            // A collision on the way over (not on the way
                            // down), or of a link on the way down (the
                            // elbow or the wrist against a tall neighbour),
                            // may be avoided backwards: from another of the
                            // arm's configurations at the grasp.
                            let on_the_way = matches!(
                                &e,
                                MotionError::Collision { what, hit }
                                    if !what.starts_with("down") || hit.starts_with("link")
                            );
                            let fingers_down = matches!(
                                &e,
                                MotionError::Collision { what, hit }
                                    if what.starts_with("down") && hit.starts_with("the fingers")
                            );
                            keep_telling(&mut first_error, e);
                            if !ik_failed && !on_the_way {
                                if fingers_down && !backwards {
                                    finger_hits.push((aim, preshape, at, over));
                                }
                                break 'overs;
                            }
                        }
                    }
                }
            }
        }
        Err(first_error.unwrap_or(MotionError::UnknownObject(object)))
    }

    /// The pick of `p` done `way`.
    fn pick_by(&self, p: &Pick, way: Way) -> Result<Motion, MotionError> {
        let risen = p.memo.borrow().rise.clone();
        let risen = match risen {
            Some(r) => r,
            None => {
                let mut q = p.q0;
                let mut segments = Vec::new();
                let up = Vector3::new(p.start.x, p.start.y, p.transit.max(p.start.z));
                let r = self
                    .rise(
                        &mut q,
                        &mut segments,
                        p.start,
                        up,
                        p.aim0,
                        Hand::open(),
                        (p.scene, p.rise_scene),
                    )
                    .map(|(from, free)| (q, segments, from, std::ptr::eq(free.0, p.rise_scene)));
                p.memo.borrow_mut().rise = Some(r.clone());
                r
            }
        };
        let (mut q, mut segments, from, from_rise_scene) = risen?;
        let free = (
            if from_rise_scene {
                p.rise_scene
            } else {
                p.scene
            },
            Hand::open(),
        );
        let down_name = format!("down to {}", p.name);
        let descending = (p.scene, way.preshape.map_or(Hand::open(), Hand::Open));
        let (travel, descent) = if way.backwards {
            let (travel, descent) =
                self.approach_backwards(&mut q, from, way, p, &down_name, free, descending)?;
            (vec![travel], descent)
        } else {
            let known = p
                .memo
                .borrow()
                .travels
                .iter()
                .find(|t| t.0 == way.aim() && t.1 == way.over)
                .map(|t| t.2.clone());
            let planned = match known {
                Some(t) => t,
                None => {
                    let mut there = q;
                    let t = self
                        .travel_over(&mut there, from, p, way, free)
                        .map(|segs| (there, segs));
                    p.memo
                        .borrow_mut()
                        .travels
                        .push((way.aim(), way.over, t.clone()));
                    t
                }
            };
            let (there, travel) = planned?;
            q = there;
            let descent = self.line(
                &mut q,
                way.over,
                way.grasp,
                way.aim(),
                way.aim(),
                &down_name,
                descending,
            )?;
            (travel, descent)
        };
        segments.extend(travel);
        if let Some(w) = way.preshape {
            segments.push(Segment::Grip(Grip::Preshape {
                mm: (w * 1e3).round() as u16,
            }));
        }
        segments.push(descent);
        segments.push(Segment::Grip(Grip::Close));
        let held = Held {
            half: p.half,
            in_tcp: arm::tcp(&q).inverse() * p.obj_pose,
        };
        segments.push(self.line(
            &mut q,
            way.grasp,
            way.over,
            way.aim(),
            way.aim(),
            &format!("lift {}", p.name),
            (p.lift_scene, Hand::Holding(&held)),
        )?);
        Ok(Motion { segments, end: q })
    }

    /// The forward travel from `from` (the arm at `q`) to over the object
    /// for `way`. A descent starting low (see [`Planner::pick`]) is come
    /// down to from over the object at transit height where the hand
    /// points down there: not across the table at that height.
    fn travel_over(
        &self,
        q: &mut Joints,
        from: Vector3<f64>,
        p: &Pick,
        way: Way,
        free: (&Scene, Hand),
    ) -> Result<Vec<Segment>, MotionError> {
        let over_name = format!("over {}", p.name);
        let high = Vector3::new(way.over.x, way.over.y, p.transit);
        if way.over.z < p.transit - 0.01 && ik::solve(&way.aim().frame(high), q).is_ok() {
            let across = self.travel(q, from, high, p.aim0, way.aim(), &over_name, free)?;
            let lower = self.travel(
                q,
                high,
                way.over,
                way.aim(),
                way.aim(),
                &format!("lower over {}", p.name),
                free,
            )?;
            Ok(vec![across, lower])
        } else {
            Ok(vec![self.travel(
                q,
                from,
                way.over,
                p.aim0,
                way.aim(),
                &over_name,
                free,
            )?])
        }
    }

    /// The travel over the object and the descent to the grasp, planned
    /// from the grasp: every distinct IK solution there, a straight line up
    /// from it to `way.over`, and a move from `q` to the top of that line
    /// (the straight TCP line where it ends there, else a line in joint
    /// space).
    #[allow(clippy::too_many_arguments)]
    fn approach_backwards(
        &self,
        q: &mut Joints,
        from: Vector3<f64>,
        way: Way,
        p: &Pick,
        down_name: &str,
        free: (&Scene, Hand),
        descending: (&Scene, Hand),
    ) -> Result<(Segment, Segment), MotionError> {
        let mut first_error = None;
        let heights = (
            from.z.min(way.over.z) - self.params.clearance * 0.5,
            from.z.max(way.over.z),
        );
        for at_grasp in ik::solutions(&way.aim().frame(way.grasp), q) {
            // The line up checks each configuration after its first: the
            // grasp itself is checked here (a link of one of the arm's
            // configurations there can stand in a tall neighbour).
            if let Some(hit) = descending.0.collision(&at_grasp, descending.1) {
                first_error.get_or_insert(MotionError::Collision {
                    what: down_name.to_owned(),
                    hit,
                });
                continue;
            }
            let mut top = at_grasp;
            let mut up = match self.line_points(
                &mut top,
                way.grasp,
                way.over,
                way.aim(),
                way.aim(),
                down_name,
                descending,
            ) {
                Ok(points) => points,
                Err(e) => {
                    first_error.get_or_insert(e);
                    continue;
                }
            };
            up.reverse();
            let mut there = *q;
            let travel = match self.line_points(
                &mut there,
                from,
                way.over,
                p.aim0,
                way.aim(),
                &format!("over {}", p.name),
                free,
            ) {
                Ok(mut points) if max_step(&there, &top) <= MAX_JOINT_STEP => {
                    points.push(top);
                    Some(points)
                }
                _ => Self::joint_line(q, &top, heights, free),
            };
            let Some(travel) = travel else {
                continue;
            };
            *q = at_grasp;
            return Ok((
                Segment::Move(JointPath::timed(travel, self.params.speed_scale)),
                Segment::Move(JointPath::timed(up, self.params.speed_scale)),
            ));
        }
        Err(first_error.unwrap_or_else(|| MotionError::Collision {
            what: format!("over {}", p.name),
            hit: "no collision-free move to the top of any line down".to_owned(),
        }))
    }
}
