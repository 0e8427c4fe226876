//! The environment update's new objects: a detection no track took and
//! the CMR test calls new is checked against what it cannot be (a tracked
//! object seen again, the hand, a container's wall, a fit in the table,
//! a place depth shows empty), confirmed over frames, fitted at rest and
//! given a new ID (eq. 7).

use super::*;

/// How far outside an object's box the TCP may be for a fit to have it
/// between the fingers (the pads close on its faces, the TCP between them).
const IN_HAND_M: f64 = 0.01;

/// How far into the table (z = 0), or into the floor of the container it
/// stands in, a new object's fitted box may reach: more than a fit's error
/// on a partial view, less than any object's half extent.
const BELOW_TABLE_M: f64 = 0.02;

/// Solid objects do not pass through each other: a new object with this
/// share or more of its solid ([`Solid`]) inside a tracked object's of
/// another kind is a piece of that object read as another kind.
const SOLID_SHARE: f64 = 0.1;

/// How far inside its box a tracked object's solid part starts, for
/// [`SOLID_SHARE`]: boxes of objects that merely touch overlap by a fit's
/// error.
const SOLID_MARGIN_M: f64 = 0.005;

/// An object's solid: a sphere's ball (rotation-free models, radius the
/// smallest half extent), else the inside of its model's surface (a
/// banana's curve, a mug's body and handle: not their boxes, most of which
/// is air another object may stand in), within its box.
#[derive(Debug, Clone, Copy)]
pub(super) struct Solid<'m> {
    pub half: [f64; 3],
    pub ball: bool,
    /// The surface whose inside is solid; `None`: the whole box.
    pub surface: Option<&'m Model>,
}

impl<'m> Solid<'m> {
    fn of(m: &'m Model) -> Self {
        Self {
            half: m.half_extents,
            ball: m.rotation_free,
            surface: Some(m),
        }
    }

    /// Whether `p` (object frame) lies inside, `margin` in from the surface.
    fn holds(&self, p: &Point3<f64>, margin: f64) -> bool {
        if self.ball {
            let r = self.half.iter().copied().fold(f64::INFINITY, f64::min) - margin;
            return r > 0.0 && p.coords.norm() <= r;
        }
        (0..3).all(|a| p[a].abs() <= self.half[a] - margin)
            && self.surface.is_none_or(|m| m.signed_distance(p) <= -margin)
    }

    /// No point of the solid lies farther than this from its centre.
    fn radius(&self) -> f64 {
        self.half.iter().map(|h| h * h).sum::<f64>().sqrt()
    }
}

/// The share of solid `a` at `pose` that lies inside solid `b` at
/// `other_pose` shrunk by `margin` (a 7 × 7 × 7 grid of `a`'s box, the
/// points inside `a`).
pub(super) fn solid_overlap(
    pose: &Isometry3<f64>,
    a: Solid<'_>,
    other_pose: &Isometry3<f64>,
    b: Solid<'_>,
    margin: f64,
) -> f64 {
    const N: usize = 7;
    let apart = (pose.translation.vector - other_pose.translation.vector).norm();
    if apart >= a.radius() + b.radius() {
        return 0.0;
    }
    let inv = other_pose.inverse() * pose;
    let at = |i: usize, h: f64| h * ((i as f64 + 0.5) / N as f64 * 2.0 - 1.0);
    let (mut own, mut inside) = (0usize, 0usize);
    for i in 0..N {
        for j in 0..N {
            for k in 0..N {
                let p = Point3::new(at(i, a.half[0]), at(j, a.half[1]), at(k, a.half[2]));
                if !a.holds(&p, 0.0) {
                    continue;
                }
                own += 1;
                if b.holds(&(inv * p), margin) {
                    inside += 1;
                }
            }
        }
    }
    inside as f64 / own.max(1) as f64
}

impl<S: Segmenter> Estimator<S> {
    /// The environment update for one detection `o` that no track took and
    /// CMR calls new: a new track, or the reason it is none (logged);
    /// `paired` are the tracks the tracker paired this frame, `first`
    /// whether this is the first frame.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn consider_new(
        &mut self,
        o: &Observed,
        paired: &[u32],
        first: bool,
        robot: &Proprioception,
        depth: &[f32],
        t: f64,
        report: &mut StepReport,
    ) {
        // Where a tracked object is, a mask the tracker did not pair
        // with it (a part of it seen past the arm, the held object
        // past the fingers) is that object, never a new one.
        if let Some(ti) = self.track_containing(o, paired) {
            let tr = &self.tracks[ti];
            if tr.held.is_none() && !paired.contains(&tr.id) {
                tracing::debug!(
                    "a {} inside object {}'s box: taken as object {}, not a new one",
                    o.det.label,
                    tr.id,
                    tr.id
                );
                report.icp_runs += self.continue_track(ti, o, depth);
            } else {
                tracing::debug!(
                    "a {} inside object {}'s box: part of it, not a new object",
                    o.det.label,
                    tr.id
                );
            }
            return;
        }
        // Seen in the frames just before too, or it waits: the
        // next frame runs the update again (one frame's delay, not
        // an update period's).
        let need = self.params.confirm_frames.saturating_sub(1) as usize;
        let confirmed = first
            || self.recent.len() >= need
                && self
                    .recent
                    .iter()
                    .rev()
                    .take(need)
                    .all(|masks| masks.iter().any(|m| m.iou(&o.det.mask) >= CONFIRM_IOU));
        if !confirmed {
            tracing::debug!(
                "a {} ({:.2}) not yet seen in {} frames in a row: waiting a frame",
                o.det.label,
                o.det.score,
                need + 1
            );
            self.confirm_next = true;
            return;
        }
        // Containers are fixtures of known shape: what lies on a
        // wall's surface is the wall (generated G3-0024 on the
        // learned model: a corner of the red basket taken for an
        // apple, fitted into both walls, a pick of it refused four
        // times, the episode given up).
        // Nor is the robot's own hand an object: white, round at
        // its ends, it reads as a ball to a learned model
        // (generated G3-0031: a "baseball" 11 cm from the TCP,
        // found and removed again 25 times as the same pick was
        // stopped and tried again).
        if on_the_hand(&o.points, robot) {
            tracing::debug!(
                "a {} ({:.2}) on the hand: the robot, no object",
                o.det.label,
                o.det.score
            );
            return;
        }
        if let Some(c) = on_a_wall(&o.points, &self.containers) {
            tracing::debug!(
                "a {} ({:.2}) on the wall of {}: the wall, no object",
                o.det.label,
                o.det.score,
                c.id
            );
            return;
        }
        let Some(model) = self.models.get(&o.det.label) else {
            return;
        };
        let supports = self.supports(None);
        let (camera, eye) = (&self.camera, &self.eye);
        // First seen between the closed fingers, nothing tracked in
        // them: it hangs in the hand, on nothing; its box holds the
        // TCP (generated G7-0583: a sugar box held at the start, fitted
        // "at rest", slid off to the table behind the robot, and the
        // hand held nothing for good).
        let tcp = robot.tcp.translation.vector;
        let in_hand = robot.grasped
            && self.tracks.iter().all(|t| t.held.is_none())
            && o.centroid
                .is_some_and(|c| (c.coords - tcp).norm() <= model.radius + HELD_MARGIN_M);
        let rests = |p: &Isometry3<f64>| {
            let placed = if in_hand {
                box_distance(p, model.half_extents, &tcp) <= IN_HAND_M
            } else {
                supports.holds(model, p)
            };
            placed && !seen_through(model, p, camera, eye, depth)
        };
        // In the hand the first guess is a grasp's: upright, centred
        // between the fingers, across them.
        let grasp = in_hand.then(|| {
            let across = robot.tcp.rotation * Vector3::y();
            let yaw = across.y.atan2(across.x) - std::f64::consts::FRAC_PI_2;
            Isometry3::from_parts(
                Translation3::from(tcp),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
            )
        });
        let Some(fit) = pose::estimate_where(
            model,
            &o.points,
            &self.eye,
            grasp,
            self.params.icp,
            &rests,
            // Between the fingers nothing stands between it and
            // the camera but the hand.
            !in_hand,
        ) else {
            return;
        };
        report.icp_runs += 1;
        // Nothing stands in the table: a fit reaching more than
        // [`BELOW_TABLE_M`] below it (none resting anywhere fitted
        // the points) is a detection of something else — under
        // label noise, a cube read as a sugar box, fitted 3.8 cm
        // into the table beside the cube's own track (S2), found
        // in the fingers' way of every pick of the cube.
        // (A ball's box turns with its arbitrary orientation: it
        // reaches its radius below its centre.)
        let below = if model.rotation_free {
            model.half_height
        } else {
            model.reach_below(&fit.pose.rotation)
        };
        // Inside a container its floor is what stands under it, not the
        // table below the floor (generated G3-0033 on the RGB-D model: a
        // piece of a banana in a basket read as a tennis ball, fitted 1.6
        // cm into the table and 2.4 cm into the floor, blocked the banana's
        // pick for good).
        let p = fit.pose.translation.vector;
        let floor = support::floor_under(&self.containers, p.x, p.y);
        let bottom = p.z - below;
        if !in_hand && bottom < floor - BELOW_TABLE_M {
            tracing::debug!(
                "a {} ({:.2}) fitted {:.3} m into the {}: no object",
                o.det.label,
                o.det.score,
                floor - bottom,
                if floor > 0.0 {
                    "floor under it"
                } else {
                    "table"
                }
            );
            return;
        }
        // Where depth calls the fitted object's place empty, the
        // removal test would take it away again a quarter-second
        // later and the same detection bring it back: a detection
        // depth contradicts (a red basket's wall taken for an apple,
        // generated G3-0024: 647 additions and removals) is no object.
        if !in_hand && visibility(model, &fit.pose, &self.camera, &self.eye, depth) == Seen::Absent
        {
            tracing::debug!(
                "a {} ({:.2}) where depth shows nothing of it: no object",
                o.det.label,
                o.det.score
            );
            return;
        }
        // Nor does it stand inside an object already there: a piece of a
        // banana in a basket read as a tennis ball, fitted into it, made
        // each of the two block the other's pick for good (generated
        // G3-0018, G3-0024, G3-0033 on the RGB-D model).
        let inside = self
            .tracks
            .iter()
            .filter(|tr| tr.label() != o.det.label)
            .filter_map(|tr| {
                let m = self.models.get(tr.label())?;
                let share = solid_overlap(
                    &fit.pose,
                    Solid::of(model),
                    &tr.pose,
                    Solid::of(m),
                    SOLID_MARGIN_M,
                );
                Some((tr.id, share))
            })
            .max_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((other, share)) = inside
            && share > 0.0
        {
            tracing::debug!(
                "a {} ({:.2}) overlaps object {other} by {:.2} of its solid",
                o.det.label,
                o.det.score,
                share
            );
            if !in_hand && share >= SOLID_SHARE {
                tracing::debug!(
                    "a {} ({:.2}) fitted inside object {other}: a piece of it, no object",
                    o.det.label,
                    o.det.score
                );
                return;
            }
        }
        let id = self.next_id;
        self.next_id += 1;
        let p = fit.pose.translation.vector;
        tracing::debug!(
            "t = {t:.2} s: new object {id}, a {} ({:.2}) at ({:.3}, {:.3}, {:.3}), \
             {:.3} m from the TCP",
            o.det.label,
            o.det.score,
            p.x,
            p.y,
            p.z,
            (p - tcp).norm()
        );
        let mut tr = Track {
            id,
            votes: Vec::new(),
            detections: 0,
            score_sum: 0.0,
            mask: o.det.mask.clone(),
            centroid: o
                .centroid
                .unwrap_or_else(|| Point3::from(fit.pose.translation.vector)),
            pose_at_centroid: fit.pose,
            pose: fit.pose,
            pose_mask: Some(o.det.mask.clone()),
            pose_label: o.det.label.clone(),
            held: None,
            absent_s: 0.0,
            seen: Seen::Detected,
            put_down: false,
        };
        tr.vote(&o.det.label, o.det.score);
        // Eq. (7): Tⁿ = Tⁿ⁻¹ + N.
        cmr::merge(&mut self.labels, &[(id, &o.det.mask)]);
        self.tracks.push(tr);
        report.added.push(id);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(x: f64, y: f64, z: f64, yaw: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        )
    }

    #[test]
    fn solid_overlap_is_the_share_of_a_solid_inside_another_shrunk_by_the_margin() {
        let cube = Solid {
            half: [0.025; 3],
            ball: false,
            surface: None,
        };
        let banana = Solid {
            half: [0.09, 0.02, 0.018],
            ball: false,
            surface: None,
        };
        let ball = Solid {
            half: [0.033; 3],
            ball: true,
            surface: None,
        };
        let o = at(0.4, 0.0, 0.02, 0.3);
        assert!((solid_overlap(&o, cube, &o, cube, 0.0) - 1.0).abs() < 1e-9);
        // Touching side by side: nothing inside, even at a fit's error.
        let o0 = at(0.4, 0.0, 0.02, 0.0);
        let near = at(0.4 + 0.048, 0.0, 0.02, 0.0);
        assert_eq!(
            solid_overlap(&near, cube, &o0, cube, SOLID_MARGIN_M),
            0.0,
            "2 mm in"
        );
        assert!(solid_overlap(&at(0.44, 0.0, 0.02, 0.0), cube, &o0, cube, 0.0) > 0.1);
        // Half of it inside along x: 3 or 4 of 7 layers.
        let half = solid_overlap(&at(0.425, 0.0, 0.02, 0.0), cube, &o0, cube, 0.0);
        assert!(
            (3.0 / 7.0 - 1e-9..=4.0 / 7.0 + 1e-9).contains(&half),
            "{half}"
        );
        // A ball touching a turned box's corner region: its box would
        // overlap, its solid does not.
        let turned = at(0.4, 0.0, 0.02, 36f64.to_radians());
        let beside = at(0.4 + 0.025 + 0.033 + 0.012, 0.0, 0.033, 0.0);
        assert_eq!(
            solid_overlap(&beside, ball, &turned, cube, SOLID_MARGIN_M),
            0.0
        );
        // A ball fitted into the middle of a banana lying in a basket.
        let lying = at(0.33, 0.40, 0.026, 0.4);
        let share = solid_overlap(
            &at(0.33, 0.40, 0.02, 0.0),
            ball,
            &lying,
            banana,
            SOLID_MARGIN_M,
        );
        assert!(share >= SOLID_SHARE, "{share}");
    }

    #[test]
    fn a_mug_standing_in_a_bananas_curve_is_beside_it_not_inside() {
        // Generated G7-0067: a mug added into a basket beside a banana
        // overlapped the banana's box by 17 % of its own and was refused
        // as a piece of it; the banana's solid is its curved body.
        let lib = pose::library();
        let (banana, mug) = (&lib["banana"], &lib["mug"]);
        let lying = at(0.4, 0.0, banana.half_extents[2], 0.0);
        let boxed = |s: Solid<'_>| Solid { surface: None, ..s };
        // The curve's open side (+y): the boxes overlap, the solids hardly.
        let beside = at(0.4, 0.04, mug.half_extents[2], 0.0);
        let by_box = solid_overlap(
            &beside,
            boxed(Solid::of(mug)),
            &lying,
            boxed(Solid::of(banana)),
            SOLID_MARGIN_M,
        );
        let by_solid = solid_overlap(
            &beside,
            Solid::of(mug),
            &lying,
            Solid::of(banana),
            SOLID_MARGIN_M,
        );
        assert!(by_box >= SOLID_SHARE, "{by_box}");
        assert!(by_solid < 0.05, "{by_solid}");
        // A tennis ball fitted into the banana's middle is inside it.
        let ball = &lib["tennis_ball"];
        let into = at(0.4, 0.0, banana.half_extents[2], 0.0);
        let share = solid_overlap(
            &into,
            Solid::of(ball),
            &lying,
            Solid::of(banana),
            SOLID_MARGIN_M,
        );
        assert!(share >= SOLID_SHARE, "{share}");
        // Far apart: nothing, without sampling.
        let far = at(0.8, 0.3, mug.half_extents[2], 0.0);
        assert_eq!(
            solid_overlap(&far, Solid::of(mug), &lying, Solid::of(banana), 0.0),
            0.0
        );
    }
}
