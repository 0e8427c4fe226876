//! Whether the hand reaches a release spot, asked once per spot.

use nalgebra::Vector2;
use proact_protocol::Container;

/// Nearer the base axis than this, metres, a top-down hand may not turn to
/// every finger yaw ([`proact_model::reach`]: about 0.245 m at grasp
/// heights): a container reaching in closer is asked spot by spot.
const SURE_INNER: f64 = 0.30;

/// Whether the hand reaches release spots in one container at the carry
/// height ([`proact_model::reach::reachable`], the rule the scenario
/// validator asks), each spot asked once for all of
/// [`release_spots`](super::release_spots)'s turns and margins. The reach
/// at a height is the ring between two circles about the base axis
/// (rotationally symmetric), so a container whose four corners are reached
/// and which lies wholly beyond [`SURE_INNER`] is reached everywhere inside
/// (a rectangle's farthest point from the axis is a corner): 16 IK solves
/// instead of 4 for each of a few hundred spots (the place bench: 9.3 ms
/// before). A container at the edge of the reach (generated G7-0282) is
/// asked spot by spot.
pub(super) struct Reach {
    carry: f64,
    /// The container's rectangle, where every spot is known reached.
    pub(super) whole: Option<(Vector2<f64>, Vector2<f64>)>,
    asked: std::cell::RefCell<std::collections::HashMap<[u64; 2], bool>>,
}

impl Reach {
    pub(super) fn new(target: &Container, carry: f64) -> Self {
        let (lo, hi) = (
            Vector2::new(target.min[0], target.min[1]),
            Vector2::new(target.max[0], target.max[1]),
        );
        let nearest = Vector2::new(0.0f64.clamp(lo.x, hi.x), 0.0f64.clamp(lo.y, hi.y)).norm();
        let corners = [(lo.x, lo.y), (lo.x, hi.y), (hi.x, lo.y), (hi.x, hi.y)];
        let whole = (nearest >= SURE_INNER
            && corners
                .iter()
                .all(|&(x, y)| proact_model::reach::reachable(x, y, carry)))
        .then_some((lo, hi));
        Self {
            carry,
            whole,
            asked: Default::default(),
        }
    }

    pub(super) fn at(&self, c: &Vector2<f64>) -> bool {
        if let Some((lo, hi)) = &self.whole
            && (lo.x..=hi.x).contains(&c.x)
            && (lo.y..=hi.y).contains(&c.y)
        {
            return true;
        }
        *self
            .asked
            .borrow_mut()
            .entry([c.x.to_bits(), c.y.to_bits()])
            .or_insert_with(|| proact_model::reach::reachable(c.x, c.y, self.carry))
    }
}
