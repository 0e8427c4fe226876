//! What a release spot hides from the work cell's camera: the objects about
//! and the surfaces where objects stand or may be put, weighed by
//! [`super::release_spots`] among the spots of its first rank.

use nalgebra::{Vector2, Vector3};
use proact_protocol::{Container, EnvState};

use super::{Floor, Item};
use crate::collision::{extent_along, half_extents};

/// How high above the floor or the table [`Floor::hides`] probes the view:
/// the top of a small object (a cube is 5 cm), metres.
const PROBE_HEIGHT: f64 = 0.04;
/// How far apart [`Floor::hides`]'s probes are, metres.
const PROBE_STEP: f64 = 0.015;
/// How much hidden surface [`release_spots`] weighs as one step, square
/// metres: a small object's footprint (5 × 5 cm).
pub(super) const HIDDEN_STEP: f64 = 0.0025;

/// The points [`Floor::view_lost`] watches for the objects of `state` but
/// the held one: just below each one's top (a line of sight grazing it
/// counts).
pub(super) fn tops(state: &EnvState) -> Vec<Vector3<f64>> {
    state
        .objects
        .iter()
        .filter(|o| Some(o.id) != state.gripper.holding)
        .map(|o| {
            let at = crate::collision::box_pose(&o.label, &o.pose);
            let c = at.translation.vector;
            let up = extent_along(&at.rotation, half_extents(&o.label), &Vector3::z()) / 2.0;
            Vector3::new(c.x, c.y, c.z + up - 0.005)
        })
        .collect()
}

impl Floor {
    /// How much of the surfaces where objects may stand or be put `item`
    /// hides from a camera at `eye` (base frame), square metres: of a grid
    /// of probes [`PROBE_STEP`] apart, [`PROBE_HEIGHT`] above the floor
    /// inside the walls and above the table outside the container (the
    /// top of a small object there), those that the line of sight to them
    /// passes through its box and that the container's walls do not hide
    /// already.
    ///
    /// A tall object stands between the camera and what is behind it: an
    /// object added there later is not seen (generated G7-0383: a tennis
    /// ball on the table behind a sugar box the robot had stood at a
    /// basket's far side; G7-0578: a tennis ball put into a basket behind
    /// a mustard bottle). Where the far wall takes part of the shadow, the
    /// far side of a basket hides less than the near side.
    #[cfg(test)]
    pub(super) fn hides(&self, item: &Item, eye: &Vector3<f64>, target: &Container) -> f64 {
        self.view_lost(item, eye, target, &[]).1
    }

    /// [`Floor::hides`], and before it how many of the points `tops` (the
    /// tops of the objects about, to be watched for a removal) the lines
    /// of sight to which pass through `item`'s box (generated G7-0939: a
    /// tennis ball on the table behind a basket, hidden by the two mustard
    /// bottles stood at its far side; its removal was seen only when the
    /// arm picked at its place).
    pub(super) fn view_lost(
        &self,
        item: &Item,
        eye: &Vector3<f64>,
        target: &Container,
        tops: &[Vector3<f64>],
    ) -> (usize, f64) {
        let table = target.min[2] + PROBE_HEIGHT;
        let (bottom, top) = (self.floor, item.top);
        if eye.z <= top + 1e-6 {
            return (0, 0.0);
        }
        let (olo, ohi) = (
            Vector2::new(target.min[0], target.min[1]),
            Vector2::new(target.max[0], target.max[1]),
        );
        let e = Vector2::new(eye.x, eye.y);
        let [a, b] = item.foot.axes();
        let [ha, hb] = item.foot.half;
        // The probes' bounds: the footprint and where the lines of sight
        // over its top's corners come down to the table.
        let down = (eye.z - table) / (eye.z - top);
        let (mut lo, mut hi) = (item.foot.c, item.foot.c);
        for (sa, sb) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
            let corner = item.foot.c + a * (sa * ha) + b * (sb * hb);
            for p in [corner, e + (corner - e) * down] {
                lo = lo.inf(&p);
                hi = hi.sup(&p);
            }
        }
        let half_z = (top - bottom) / 2.0;
        let centre = Vector3::new(item.foot.c.x, item.foot.c.y, bottom + half_z);
        let axes = [
            (Vector3::new(a.x, a.y, 0.0), ha),
            (Vector3::new(b.x, b.y, 0.0), hb),
            (Vector3::z(), half_z),
        ];
        let through_box = |q: &Vector3<f64>| {
            let (o, d) = (eye - centre, q - eye);
            let (mut t0, mut t1) = (0.0f64, 1.0f64);
            for (axis, h) in &axes {
                let (ok, dk) = (o.dot(axis), d.dot(axis));
                if dk.abs() < 1e-12 {
                    if ok.abs() > *h {
                        return false;
                    }
                    continue;
                }
                let (u, v) = ((-h - ok) / dk, (h - ok) / dk);
                t0 = t0.max(u.min(v));
                t1 = t1.min(u.max(v));
                if t0 > t1 {
                    return false;
                }
            }
            true
        };
        let behind_wall = |q: &Vector3<f64>, inside: bool| self.behind_wall(eye, target, q, inside);
        let steps = |from: f64, to: f64| ((to - from) / PROBE_STEP).ceil().max(0.0) as usize;
        let (nx, ny) = (steps(lo.x, hi.x), steps(lo.y, hi.y));
        let mut hidden = 0usize;
        for i in 0..nx {
            for j in 0..ny {
                let p = Vector2::new(
                    lo.x + (i as f64 + 0.5) * PROBE_STEP,
                    lo.y + (j as f64 + 0.5) * PROBE_STEP,
                );
                let within = |l: &Vector2<f64>, h: &Vector2<f64>| {
                    (l.x..=h.x).contains(&p.x) && (l.y..=h.y).contains(&p.y)
                };
                let inside = within(&olo, &ohi);
                if (inside && !within(&self.ilo, &self.ihi)) || item.foot.distance_to(&p) <= 0.0 {
                    continue;
                }
                let z = if inside { bottom + PROBE_HEIGHT } else { table };
                let q = Vector3::new(p.x, p.y, z);
                if z < top && through_box(&q) && !behind_wall(&q, inside) {
                    hidden += 1;
                }
            }
        }
        let objects = tops.iter().filter(|q| through_box(q)).count();
        (objects, hidden as f64 * PROBE_STEP * PROBE_STEP)
    }

    /// Whether the container's walls hide the line of sight from `eye` to
    /// `q`: it crosses the container's outline below the rim, going in (a
    /// point `inside`) or coming out (one beyond it).
    fn behind_wall(
        &self,
        eye: &Vector3<f64>,
        target: &Container,
        q: &Vector3<f64>,
        inside: bool,
    ) -> bool {
        let e = Vector2::new(eye.x, eye.y);
        let (olo, ohi) = (
            Vector2::new(target.min[0], target.min[1]),
            Vector2::new(target.max[0], target.max[1]),
        );
        let d = Vector2::new(q.x, q.y) - e;
        let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
        for k in 0..2 {
            if d[k].abs() < 1e-12 {
                if e[k] <= olo[k] || e[k] >= ohi[k] {
                    return false;
                }
                continue;
            }
            let (u, v) = ((olo[k] - e[k]) / d[k], (ohi[k] - e[k]) / d[k]);
            t0 = t0.max(u.min(v));
            t1 = t1.min(u.max(v));
        }
        let t = if inside { t0 } else { t1 };
        t0 <= t1 && (0.0..=1.0).contains(&t) && eye.z + t * (q.z - eye.z) < self.rim
    }

    /// Whether the walls of `target` hide any of `item`'s own top from a
    /// camera at `eye`: of 9 points just below it, out to 0.8 of its half
    /// sides (the estimator needs a good part of the top in sight). An
    /// object the camera does not see may be taken away unnoticed
    /// (generated G7-0453: a cube put beside a deep basket's near wall,
    /// removed, and picked at its empty place after a goal change).
    pub(super) fn out_of_sight(&self, item: &Item, eye: &Vector3<f64>, target: &Container) -> bool {
        let [a, b] = item.foot.axes();
        let [ha, hb] = item.foot.half;
        let z = item.top - 0.005;
        [-0.8, 0.0, 0.8]
            .iter()
            .flat_map(|&sa| [-0.8, 0.0, 0.8].map(|sb| (sa, sb)))
            .any(|(sa, sb)| {
                let p = item.foot.c + a * (sa * ha) + b * (sb * hb);
                self.behind_wall(eye, target, &Vector3::new(p.x, p.y, z), true)
            })
    }
}
