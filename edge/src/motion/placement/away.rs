//! Release spots away from the picks every ranked spot spoils.

use nalgebra::{Vector2, Vector3};

use super::reach::Reach;
use super::{ALTERNATIVES, ALTERNATIVES_APART, Ask, Floor, Release, release_turns};

/// Release spots for when every spot
/// [`release_spots`](super::release_spots) offered leaves a pick refused
/// (the arm's links against what was let go, which footprints do not
/// foresee) — of the objects at `away`, or of the held one itself beside
/// the objects at `away`: the clear, reachable spots of the floor at every
/// turn [`release_spots`](super::release_spots) tries, farthest from the
/// nearest of `away` first, [`ALTERNATIVES_APART`] apart, at most
/// [`ALTERNATIVES`]. Generated G11-0078: a mustard bottle moved aside
/// within a basket for a tennis ball whose pick it spoiled went back to the
/// same spot, since all of the ranked spots were within 11 cm of the ball.
pub(crate) fn release_spots_away(ask: &Ask, carry: f64, away: &[Vector2<f64>]) -> Vec<Release> {
    let &Ask {
        state,
        target,
        label,
        hand,
    } = ask;
    if away.is_empty() {
        return Vec::new();
    }
    let turned =
        |o: &proact_protocol::Object| crate::collision::box_pose(&o.label, &o.pose).rotation;
    let held = state.gripper.holding.and_then(|id| state.object(id));
    let reach = Reach::new(target, carry);
    let mut found: Vec<(f64, Vector2<f64>, f64)> = Vec::new();
    for scale in [1.0, 0.0] {
        let floor = Floor::new(state, target, scale, hand);
        for &turn in &release_turns(state, label) {
            let rot = nalgebra::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), turn)
                * held.map_or_else(nalgebra::UnitQuaternion::identity, turned);
            for s in floor.spots(&floor.item(label, &rot), true) {
                let c = s.item.foot.c;
                if s.clear.is_empty() || !reach.at(&c) {
                    continue;
                }
                let d = away
                    .iter()
                    .map(|a| (a - c).norm())
                    .fold(f64::INFINITY, f64::min);
                found.push((d, c, turn));
            }
        }
        if !found.is_empty() {
            break;
        }
    }
    found.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut out: Vec<Release> = Vec::new();
    for (_, c, turn) in found {
        if out.len() >= ALTERNATIVES {
            break;
        }
        if out
            .iter()
            .all(|r| (r.at.xy() - c).norm() >= ALTERNATIVES_APART)
        {
            out.push(Release {
                at: Vector3::new(c.x, c.y, 0.0),
                turn,
                clear: true,
            });
        }
    }
    out
}
