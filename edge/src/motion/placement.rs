//! Where to release an object in a container, and how a held object hangs
//! below the hand.

use nalgebra::Vector3;
use proact_protocol::{Container, EnvState};

use super::planner::half_height;

/// Where in `target` to release an object of `label`: of a 5 × 5 grid of
/// spots over the floor (keeping the object's footprint and the open
/// fingers off the walls),
/// the one farthest from the objects already inside, nearest the centre
/// among equals — so that later picks have room around each object. Spots
/// the hand cannot reach at `carry` (the transit height) are skipped: a
/// basket near the edge of the arm's reach fills from its near side.
pub(crate) fn release_spot(
    state: &EnvState,
    target: &Container,
    label: &str,
    carry: f64,
) -> Vector3<f64> {
    let (lo, hi) = (target.min, target.max);
    let centre = Vector3::new((lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, 0.0);
    let r = proact_model::objects::object(label).map_or(0.03, |k| k.footprint_radius());
    // The object's footprint, and the open fingers beside it (half their
    // opening and their thickness), off the walls, with 1 cm to spare.
    let fingers = proact_model::panda::FINGER_MAX + crate::collision::FINGER_THICKNESS;
    let margin = r.max(fingers) + crate::collision::WALL + 0.01;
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
            let better = room > best.0 + 1e-9 || ((room - best.0).abs() <= 1e-9 && off < best.1);
            // (Reach is asked only of a spot that would win.)
            if better && proact_model::reach::reachable(x, y, carry) {
                best = (room, off, Vector3::new(x, y, 0.0));
            }
        }
    }
    best.2
}

/// How far below the TCP a held object of `label` reaches, when grasped by
/// [`Planner::pick`](super::Planner::pick) (fingertips 3 cm below its top).
pub fn hang_of(label: &str) -> f64 {
    let h = half_height(label);
    (2.0 * h - 0.03).max(h)
}
