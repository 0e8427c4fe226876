//! Placing: over a release spot in a container, down, open and back up,
//! the spot checked with the pick planner itself: a release must not leave
//! an object near it unpickable that was pickable before (the ranking of
//! [`super::placement`] checks the hand at each grasp, not the arm's links
//! above it, the line down or IK).

use nalgebra::{UnitQuaternion, Vector2, Vector3};
use proact_model::arm::{self, Joints};
use proact_protocol::{Container, EnvState, Location, ObjectId};

use super::MotionError;
use super::placement::{
    ALTERNATIVES_APART, Ask, Release, release_spots, release_spots_away, release_spots_turned,
};
use super::planner::{Aim, MAX_HANG_ASIDE, Planner, half_height};
use super::trajectory::{Grip, Motion, Segment};
use crate::collision::{Hand, Held, Scene, WALL};

/// How far from a release spot an object's pick is checked again with the
/// object released there, metres: the links of an arm reaching down to
/// an object pass within this of it (an elbow over a basket beside a cube
/// just past its wall, generated G7-0549).
pub const RELEASE_CHECK_RADIUS: f64 = 0.3;

/// What every spot's place motion shares: the held object as it hangs in
/// the hand, the scenes checked (the rise's less what the hand already
/// touches), the release and transit heights, where the TCP starts and where it points, the top
/// of the rise, and where the object hangs beside the TCP.
struct Placing {
    held: Option<Held>,
    scene: Scene,
    rise_scene: Scene,
    release: f64,
    transit: f64,
    start: Vector3<f64>,
    aim: Aim,
    up: Vector3<f64>,
    beside: Vector3<f64>,
}

impl Planner {
    /// Place the held object (the state's `gripper.holding`, of `label`,
    /// reaching `hang` metres below the TCP) into `target`: released just
    /// above the rim or anything already inside that sticks out.
    ///
    /// The spot is the first of `placement::release_spots`'s ranking where the
    /// release leaves pickable every object the arm can pick now: the
    /// released one and those within [`RELEASE_CHECK_RADIUS`] of the spot
    /// (`Planner::spoiled_picks`; generated G7-0099: a tennis ball let
    /// go beside a mustard bottle, where the wrist then hit the bottle on
    /// every way down to it). A spot in a full container, where the object
    /// comes to rest against the others, is checked the same way (G7-0547:
    /// a baseball let go against an apple that was to leave the basket).
    /// Where every spot spoils some, the one that spoils the fewest. A spot
    /// whose motion fails (not the rise, which no spot changes) gives way
    /// to the next too. After the ranking's own turn of the hand: where
    /// the held object's own pick is spoiled, the best spots at the hand's
    /// other turns (`placement::release_spots_turned`), then spots away
    /// from what it stands against; where a neighbour's is, spots away from
    /// it, then the other turns.
    pub fn place(
        &self,
        q0: &Joints,
        state: &EnvState,
        label: &str,
        hang: f64,
        target: &Container,
    ) -> Result<Motion, MotionError> {
        self.with_fallback(&format!("place into {}", target.id), |p| {
            p.place_once(q0, state, label, hang, target)
        })
    }

    /// [`Planner::place`] with this planner's model of the hand.
    fn place_once(
        &self,
        q0: &Joints,
        state: &EnvState,
        label: &str,
        hang: f64,
        target: &Container,
    ) -> Result<Motion, MotionError> {
        let held_obj = state.gripper.holding.and_then(|id| state.object(id));
        let held = held_obj.map(|o| Held {
            half: crate::collision::half_extents(label),
            in_tcp: arm::tcp(q0).inverse() * crate::isometry(&o.pose),
        });
        // A shallower grasp (see `pick::GRASP_DEPTHS`) leaves the object hanging
        // lower than `hang` says: its box's bottom in the TCP frame (z
        // down), trusted up to 2 cm lower.
        let hang = held.as_ref().map_or(hang, |h| {
            let below = h.in_tcp.translation.vector.z
                + crate::collision::extent_along(&h.in_tcp.rotation, h.half, &Vector3::z()) / 2.0;
            hang.max(below.min(hang + 0.02))
        });
        let transit = self.transit(state, hang);
        let scene = self.scene(
            state,
            &held_obj.map(|o| o.id).into_iter().collect::<Vec<_>>(),
        );
        let inside_top = state
            .objects
            .iter()
            .filter(|o| o.location.container() == Some(&target.id))
            .map(|o| o.pose.p[2] + half_height(&o.label))
            .fold(target.max[2], f64::max);
        let release = inside_top + hang + self.params.clearance * 0.5;
        let start = arm::tcp(q0).translation.vector;
        // Where the hand points now (a tilted grasp's tilt too): the rise
        // keeps it, the travel turns it level.
        let aim = Aim::of(q0);
        let up = Vector3::new(start.x, start.y, transit.max(start.z));
        // Where the object hangs beside the TCP (a grasp off its centre),
        // horizontally, in the world at the wrist's yaw now: the hand goes
        // that much the other way for the object to land on the spot,
        // trusted up to the simulator's and a real grasp's 3 cm.
        let beside = held_obj.map_or(Vector3::zeros(), |o| {
            let d = Vector3::new(o.pose.p[0] - start.x, o.pose.p[1] - start.y, 0.0);
            if d.norm() <= MAX_HANG_ASIDE {
                d
            } else {
                Vector3::zeros()
            }
        });
        let hand = held.as_ref().map_or(Hand::open(), Hand::Holding);
        // A place right after a pick stopped during its lift (generated
        // G7-0580: the goal changed back with the apple still inside the
        // basket it came from): rising out of that container is the rest
        // of the lift, and its walls are not checked against the load.
        let inside = held_obj.and_then(|o| {
            let p = o.pose.p;
            state
                .containers
                .iter()
                .find(|c| (0..2).all(|i| c.min[i] < p[i] && p[i] < c.max[i]) && p[2] < c.max[2])
        });
        let (rise_scene, _) = scene
            .lifting_out_of(inside.map(|c| c.id.as_str()))
            .leaving(q0, hand);
        let placing = Placing {
            held,
            scene,
            rise_scene,
            release,
            transit,
            start,
            aim,
            up,
            beside,
        };
        let eye = self.params.camera_eye.map(Vector3::from);
        let ask = Ask {
            state,
            target,
            label,
            hand: self.hand,
        };
        let spots = release_spots(&ask, transit, eye.as_ref());
        let checked = held_obj.is_some();
        let mut first_error = None;
        let mut fallback: Option<(usize, Motion, Vec<ObjectId>)> = None;
        // The spots of one list in order: the first whose motion plans
        // and spoils no pick (`Ok(Some)`), none (`Ok(None)`, the one that
        // spoils the fewest kept in `fallback`), or the rise's error (no
        // spot changes the rise).
        let mut try_spots = |spots: &[Release],
                             fallback: &mut Option<(usize, Motion, Vec<ObjectId>)>|
         -> Result<Option<Motion>, MotionError> {
            for spot in spots {
                match self.place_at(q0, target, &placing, spot) {
                    Ok(m) => {
                        let spoiled = if checked {
                            self.spoiled_picks(&m.end, state, target, spot)
                        } else {
                            Vec::new()
                        };
                        if spoiled.is_empty() {
                            return Ok(Some(m));
                        }
                        tracing::debug!(
                            "release in {} at ({:.3}, {:.3}), the hand turned {:.0}°: would \
                             leave objects {spoiled:?} unpickable; the next spot",
                            target.id,
                            spot.at.x,
                            spot.at.y,
                            spot.turn.to_degrees()
                        );
                        if fallback.as_ref().is_none_or(|(n, _, _)| spoiled.len() < *n) {
                            *fallback = Some((spoiled.len(), m, spoiled));
                        }
                    }
                    Err(e) => {
                        let rise = matches!(
                            &e,
                            MotionError::Collision { what, .. }
                                | MotionError::Discontinuous { what, .. }
                                | MotionError::Unreachable { what, .. }
                                if what.starts_with("rise")
                        );
                        if rise {
                            return Err(e);
                        }
                        first_error.get_or_insert(e);
                    }
                }
            }
            Ok(None)
        };
        if let Some(m) = try_spots(&spots, &mut fallback)? {
            return Ok(m);
        }
        // The ranking's turn left the held object's own pick to the arm's
        // check to refuse (or no spot's motion planned): the other turns'
        // spots first. A neighbour's pick spoiled: the spots away from it
        // first, the other turns after them.
        let own_spoiled = fallback.as_ref().is_none_or(|(_, _, spoiled)| {
            state.gripper.holding.is_some_and(|h| spoiled.contains(&h))
        });
        let turned = || release_spots_turned(&ask, transit, eye.as_ref(), spots[0].turn);
        if checked
            && own_spoiled
            && let Some(m) = try_spots(&turned(), &mut fallback)?
        {
            return Ok(m);
        }
        let mut best: Option<(usize, Motion)> = None;
        // Every spot offered spoils a pick (by the links, which the
        // ranking's footprints do not foresee): spots as far from the
        // spoiled objects as the floor has.
        if let Some((_, _, spoiled)) = &fallback {
            // The held object's own pick spoiled: by what stands inside
            // (the walls the ranking weighs already); another's: by it.
            let own = state.gripper.holding.filter(|h| spoiled.contains(h));
            let away: Vec<Vector2<f64>> = state
                .objects
                .iter()
                .filter(|o| Some(o.id) != state.gripper.holding)
                .filter(|o| {
                    spoiled.contains(&o.id)
                        || (own.is_some() && o.location.container() == Some(&target.id))
                })
                .map(|o| Vector2::new(o.pose.p[0], o.pose.p[1]))
                .collect();
            let tried = |at: &Vector3<f64>| {
                spots
                    .iter()
                    .any(|s| (s.at.xy() - at.xy()).norm() < ALTERNATIVES_APART)
            };
            for spot in release_spots_away(&ask, transit, &away)
                .iter()
                .filter(|s| !tried(&s.at))
            {
                let Ok(m) = self.place_at(q0, target, &placing, spot) else {
                    continue;
                };
                let spoiled_here = self.spoiled_picks(&m.end, state, target, spot);
                if spoiled_here.is_empty() {
                    tracing::debug!(
                        "release in {} at ({:.3}, {:.3}), away from objects {spoiled:?}: \
                         leaves every object pickable",
                        target.id,
                        spot.at.x,
                        spot.at.y
                    );
                    return Ok(m);
                }
                if spoiled_here.len() < spoiled.len()
                    && best.as_ref().is_none_or(|(n, _)| spoiled_here.len() < *n)
                {
                    best = Some((spoiled_here.len(), m));
                }
            }
        }
        if checked
            && !own_spoiled
            && let Some(m) = try_spots(&turned(), &mut fallback)?
        {
            return Ok(m);
        }
        if let Some((_, m)) = best {
            return Ok(m);
        }
        if let Some((_, m, _)) = fallback {
            return Ok(m);
        }
        Err(first_error.unwrap_or_else(|| MotionError::UnknownContainer(target.id.to_string())))
    }

    /// The place motion `p` into `target` releasing over `spot`.
    fn place_at(
        &self,
        q0: &Joints,
        target: &Container,
        p: &Placing,
        spot: &Release,
    ) -> Result<Motion, MotionError> {
        let centre = spot.at;
        let Placing {
            scene,
            rise_scene,
            held,
            release,
            transit,
            start,
            aim,
            up,
            beside,
        } = p;
        let (release, transit, start, aim, up, beside) =
            (*release, *transit, *start, *aim, *up, *beside);
        let yaw = aim.yaw;
        let hand = held.as_ref().map_or(Hand::open(), Hand::Holding);
        let name = target.id.as_str();
        // The gripper is symmetric: the hand turns on the way by the turn
        // the release spot was chosen for (a quarter, where the object
        // lies better across), or half a turn from it (the same
        // footprint) where the wrist cannot keep that angle all the way
        // (joint 7 at its limit, an elbow flip); then by the others.
        let mut first_error = None;
        use std::f64::consts::{FRAC_PI_2, PI};
        let turns = if spot.turn == 0.0 {
            [0.0, PI, FRAC_PI_2, -FRAC_PI_2]
        } else {
            [spot.turn, spot.turn - PI, 0.0, PI]
        };
        for turn in turns {
            let to_yaw = yaw + turn;
            let aside = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), turn) * beside;
            let over = Vector3::new(centre.x - aside.x, centre.y - aside.y, transit);
            let low = Vector3::new(over.x, over.y, release.min(transit));
            let mut q = *q0;
            let attempt = (|| {
                let mut segments = Vec::new();
                let (from, carrying) = self.rise(
                    &mut q,
                    &mut segments,
                    start,
                    up,
                    aim,
                    hand,
                    (scene, rise_scene),
                )?;
                segments.push(self.travel(
                    &mut q,
                    from,
                    over,
                    aim,
                    Aim::level(to_yaw),
                    &format!("over {name}"),
                    carrying,
                )?);
                segments.push(self.line(
                    &mut q,
                    over,
                    low,
                    Aim::level(to_yaw),
                    Aim::level(to_yaw),
                    &format!("down into {name}"),
                    (scene, hand),
                )?);
                segments.push(Segment::Grip(Grip::Open));
                segments.push(self.line(
                    &mut q,
                    low,
                    over,
                    Aim::level(to_yaw),
                    Aim::level(to_yaw),
                    &format!("retreat from {name}"),
                    (scene, Hand::open()),
                )?);
                Ok::<_, MotionError>(segments)
            })();
            match attempt {
                Ok(segments) => return Ok(Motion { segments, end: q }),
                Err(e) => {
                    tracing::trace!(
                        "place into {name}: held at {:?} from the TCP, hand turned {:.0}°, \
                         over ({:.3}, {:.3}) at {:.3} m, down to {:.3} m: {e}",
                        held.as_ref().map(|h| {
                            let t = h.in_tcp.translation.vector;
                            [t.x, t.y, t.z].map(|v| (v * 1e3).round() / 1e3)
                        }),
                        turn.to_degrees(),
                        over.x,
                        over.y,
                        over.z,
                        low.z
                    );
                    first_error.get_or_insert(e);
                }
            }
        }
        Err(first_error.unwrap_or(MotionError::UnknownContainer(name.to_owned())))
    }

    /// The objects that releasing the held object over `spot` in `target`
    /// (the arm then at `q`) leaves unpickable although the arm can pick
    /// them now: the released object itself, and those within
    /// [`RELEASE_CHECK_RADIUS`] of the spot that a pick planned from `q`
    /// reaches in `state` without the held object and not with it released
    /// there. Each is planned by [`Planner::pick`], whole-arm checks
    /// included.
    pub(crate) fn spoiled_picks(
        &self,
        q: &Joints,
        state: &EnvState,
        target: &Container,
        spot: &Release,
    ) -> Vec<ObjectId> {
        let Some(held) = state.gripper.holding else {
            return Vec::new();
        };
        let Some(after) = released(state, target, held, spot) else {
            return Vec::new();
        };
        // Pickable as this planner sees the hand, without falling back to
        // the fingers alone: a release that leaves an object to a pick the
        // real hand cannot make cleanly spoils it.
        let mut spoiled = Vec::new();
        if self.pick_once(q, &after, held).is_err() {
            spoiled.push(held);
        }
        let mut before = after.clone();
        before.objects.retain(|o| o.id != held);
        for o in &after.objects {
            let d = (o.pose.p[0] - spot.at.x).hypot(o.pose.p[1] - spot.at.y);
            if o.id == held || o.location == Location::Gripper || d > RELEASE_CHECK_RADIUS {
                continue;
            }
            if let Err(e) = self.pick_once(q, &after, o.id) {
                let was = self.pick_once(q, &before, o.id);
                tracing::trace!(
                    "released at ({:.3}, {:.3}), object {} cannot be picked ({e}); before: {}",
                    spot.at.x,
                    spot.at.y,
                    o.id,
                    was.as_ref()
                        .map_or_else(ToString::to_string, |_| "pickable".into())
                );
                if was.is_ok() {
                    spoiled.push(o.id);
                }
            }
        }
        spoiled
    }
}

/// `state` with its held object released over `spot` in `target`: resting
/// upright on the floor there, turned by the spot's turn, the hand empty.
fn released(
    state: &EnvState,
    target: &Container,
    held: ObjectId,
    spot: &Release,
) -> Option<EnvState> {
    let mut s = state.clone();
    s.gripper.holding = None;
    let o = s.objects.iter_mut().find(|o| o.id == held)?;
    let (_, _, yaw) = crate::isometry(&o.pose).rotation.euler_angles();
    let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw + spot.turn);
    o.pose.p = [
        spot.at.x,
        spot.at.y,
        target.min[2] + WALL + half_height(&o.label),
    ];
    o.pose.q = [q.i, q.j, q.k, q.w];
    o.location = Location::Container(target.id.clone());
    Some(s)
}
