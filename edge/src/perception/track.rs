//! Tracks: one per object the estimator follows, and the cost of pairing
//! a track with a detection (the tracker's association, solved optimally
//! by [`assign`](super::assign)).

use nalgebra::{Isometry3, Point3};

use crate::perception::assign::FORBIDDEN;
use crate::perception::mask::Mask;
use crate::perception::segment::Detection;

/// How a track was seen in the latest frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Seen {
    /// Matched to a detection.
    Detected,
    /// Not detected; something is in front of where it should be.
    Occluded,
    /// Not detected, but the depth there still shows it (a detector miss).
    Undetected,
    /// Not detected and its place is visible and empty: the removal clock runs.
    Absent,
    /// In the gripper.
    Held,
}

/// One tracked object.
#[derive(Debug, Clone)]
pub struct Track {
    pub id: u32,
    /// Accumulated detection scores per label; the label is the argmax.
    pub(super) votes: Vec<(String, f32)>,
    pub(super) detections: u32,
    pub(super) score_sum: f32,
    /// The latest matched mask and its 3-D surface centroid.
    pub mask: Mask,
    pub(super) centroid: Point3<f64>,
    /// Pose when `centroid` was measured (to predict it for held objects).
    pub(super) pose_at_centroid: Isometry3<f64>,
    pub pose: Isometry3<f64>,
    /// The mask the pose was estimated from; `None` forces a new estimate.
    pub(super) pose_mask: Option<Mask>,
    /// The label whose model the pose was fitted with: when the votes turn
    /// to another, the pose is estimated again with that one's model.
    pub(super) pose_label: String,
    /// Object pose in the TCP frame while held.
    pub(super) held: Option<Isometry3<f64>>,
    pub(super) absent_s: f64,
    pub seen: Seen,
    /// Let go by the hand opening ([`Estimator::letting_go`]), not taken
    /// from it: where it should have come to rest is believed while hidden.
    ///
    /// [`Estimator::letting_go`]: super::estimator::Estimator::letting_go
    pub(super) put_down: bool,
}

impl Track {
    /// Let go (or taken from the hand) and not seen since: its pose is the
    /// prediction of where it came to rest, no detection has confirmed it.
    pub(super) fn unconfirmed(&self) -> bool {
        self.held.is_none() && self.pose_mask.is_none()
    }

    pub fn label(&self) -> &str {
        self.votes
            .iter()
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map_or("unknown", |(l, _)| l.as_str())
    }

    /// Label agreement times mean detection score.
    pub fn confidence(&self) -> f32 {
        let total: f32 = self.votes.iter().map(|v| v.1).sum();
        let top = self.votes.iter().map(|v| v.1).fold(0.0f32, f32::max);
        if total <= 0.0 || self.detections == 0 {
            return 0.0;
        }
        ((top / total) * (self.score_sum / self.detections as f32)).clamp(0.0, 1.0)
    }

    /// Whether the label's votes agree: the top label holds at least three
    /// quarters of the score (two look-alike votes against one right one,
    /// or one against one, do not).
    pub fn label_agreed(&self) -> bool {
        let total: f32 = self.votes.iter().map(|v| v.1).sum();
        let top = self.votes.iter().map(|v| v.1).fold(0.0f32, f32::max);
        top * 4.0 >= total * 3.0
    }

    pub fn is_held(&self) -> bool {
        self.held.is_some()
    }

    pub(super) fn vote(&mut self, label: &str, score: f32) {
        match self.votes.iter_mut().find(|v| v.0 == label) {
            Some(v) => v.1 += score,
            None => self.votes.push((label.to_owned(), score)),
        }
        self.detections += 1;
        self.score_sum += score;
    }
}

/// A detection with what the tracker derives from it.
pub(super) struct Observed {
    pub(super) det: Detection,
    pub(super) points: Vec<Point3<f64>>,
    pub(super) centroid: Option<Point3<f64>>,
}

/// The overlap with a track's last mask that a detection of another label
/// needs to continue it.
pub const MISMATCH_MIN_IOU: f64 = 0.5;

/// The cost of continuing `tr` with `o` ([`FORBIDDEN`] where it may not):
/// mask overlap, distance from where the track's surface centroid is
/// predicted or, if less, `from_box` — how far the detection's centroid
/// lies from the track's box at its pose — (gated at `gate`, plus
/// `held_reach` — how far a held object's surface reaches from its centre
/// — for the object in the hand) and label agreement.
///
/// The surface centroid moves with what hides the object: an object let
/// go high over a basket beside a box hid the box's lower half on the way
/// down, and each track's predicted centroid lay nearer the other's
/// detection — they swapped (generated G7-0381). Where the centroid of
/// what is seen lies inside the track's box, it is a view of that object.
pub(super) fn pair_cost(
    tr: &Track,
    o: &Observed,
    gate_m: f64,
    held_reach: Option<f64>,
    from_box: Option<f64>,
) -> f64 {
    let predicted =
        tr.centroid + (tr.pose.translation.vector - tr.pose_at_centroid.translation.vector);
    let dist = o
        .centroid
        .map_or(f64::INFINITY, |c| (c - predicted).norm())
        .min(from_box.unwrap_or(f64::INFINITY));
    let (iou, gate) = match held_reach {
        // Between the fingers the visible part changes as the hand and the
        // basket walls hide and uncover it: the centroid of what is seen
        // can lie anywhere within the object's extent.
        Some(reach) => (0.0, gate_m + reach),
        // Let go or taken from the hand and not seen since, its last mask
        // shows it in the air, over whatever lies beyond it as the camera
        // sees it: overlap with that says nothing (generated G2-0060: a
        // baseball taken from the hand high over a basket took, by its
        // mask from the air, the detection of the baseball 13 cm beyond).
        None if tr.unconfirmed() => (0.0, gate_m),
        None => (tr.mask.iou(&o.det.mask), gate_m),
    };
    if iou < 0.05 && dist > gate {
        return FORBIDDEN;
    }
    let same = o.det.label == tr.label();
    // A detection of another label continues a track only where it covers
    // what the track showed (a look-alike label on the same mask). Near is
    // not enough: a bottle let go beside a box took the box's track, and
    // the box the bottle's, for good (generated scenario G3-0017).
    if !same && held_reach.is_none() && iou < MISMATCH_MIN_IOU {
        return FORBIDDEN;
    }
    let label = if same { 0.0 } else { 0.5 };
    (1.0 - iou) + dist.min(gate_m * 4.0) / gate_m + label
}

/// What leaving a track or a detection unpaired costs: a pair is made only
/// where it costs less than leaving both alone (a track of an object at
/// rest and a detection: 2 × [`MISS`]; a held or just released object's
/// track: [`MISS_LOOSE`] + [`MISS`]). Without it the pairing maximised the
/// number of pairs first, and a track refused its own detection (seen in
/// a new piece) took a neighbour's, whose track then took the first one's
/// (generated scenario G2-0038).
pub const MISS: f64 = 1.5;
pub const MISS_LOOSE: f64 = 2.5;

/// The pairing of tracks (rows of `cost`) with `cols` detections of least
/// total cost, each track left unpaired at `miss[row]` and each detection
/// at [`MISS`].
pub(super) fn associate(cost: &[Vec<f64>], cols: usize, miss: &[f64]) -> Vec<Option<usize>> {
    let rows = cost.len();
    let n = rows + cols;
    let mut ext = vec![vec![FORBIDDEN; n]; n];
    for (r, row) in ext.iter_mut().enumerate().take(rows) {
        for (c, x) in row.iter_mut().enumerate().take(cols) {
            *x = cost[r].get(c).copied().unwrap_or(FORBIDDEN);
        }
        row[cols + r] = miss.get(r).copied().unwrap_or(MISS);
    }
    for (c, row) in ext.iter_mut().skip(rows).enumerate() {
        row[c] = MISS;
        row[cols..].fill(0.0);
    }
    let mut out = super::assign::assign(&ext, n);
    out.truncate(rows);
    out.into_iter().map(|m| m.filter(|&c| c < cols)).collect()
}

#[cfg(test)]
mod tests {
    use nalgebra::Translation3;

    use super::*;

    /// A mask of the pixel columns `x0..x1` of rows 0..10 of a 100×10 image.
    fn mask(x0: u32, x1: u32) -> Mask {
        Mask::from_indices(
            100,
            10,
            (0..10)
                .flat_map(|y| (x0..x1).map(move |x| y * 100 + x))
                .collect(),
        )
    }

    fn track(label: &str, m: Mask, at: [f64; 3]) -> Track {
        let pose =
            Isometry3::from_parts(Translation3::new(at[0], at[1], at[2]), Default::default());
        let mut t = Track {
            id: 1,
            votes: Vec::new(),
            detections: 0,
            score_sum: 0.0,
            pose_mask: Some(m.clone()),
            pose_label: label.to_owned(),
            mask: m,
            centroid: Point3::new(at[0], at[1], at[2]),
            pose_at_centroid: pose,
            pose,
            held: None,
            absent_s: 0.0,
            seen: Seen::Detected,
            put_down: false,
        };
        t.vote(label, 0.9);
        t
    }

    fn seen(label: &str, m: Mask, at: [f64; 3]) -> Observed {
        Observed {
            det: Detection {
                label: label.into(),
                score: 0.9,
                mask: m,
            },
            points: Vec::new(),
            centroid: Some(Point3::new(at[0], at[1], at[2])),
        }
    }

    #[test]
    fn another_label_continues_a_track_only_on_its_mask() {
        let gate = 0.06;
        let boxed = track("sugar_box", mask(0, 20), [0.5, 0.0, 0.1]);
        // A bottle let go 3 cm from the box, its mask touching the box's.
        let bottle = seen("mustard_bottle", mask(15, 40), [0.5, 0.03, 0.1]);
        assert_eq!(pair_cost(&boxed, &bottle, gate, None, None), FORBIDDEN);
        // The same place seen as a box: continued.
        let same = seen("sugar_box", mask(15, 40), [0.5, 0.03, 0.1]);
        assert!(pair_cost(&boxed, &same, gate, None, None) < FORBIDDEN);
        // A look-alike label on the box's own mask (a detector's confusion):
        // continued, at a price.
        let look_alike = seen("mustard_bottle", mask(0, 20), [0.5, 0.0, 0.1]);
        let (a, b) = (
            pair_cost(&boxed, &look_alike, gate, None, None),
            pair_cost(
                &boxed,
                &seen("sugar_box", mask(0, 20), [0.5, 0.0, 0.1]),
                gate,
                None,
                None,
            ),
        );
        assert!(a < FORBIDDEN && a > b, "{a} {b}");
        // In the hand, what shows is whatever the fingers let through.
        assert!(pair_cost(&boxed, &bottle, gate, Some(0.1), None) < FORBIDDEN);
    }

    #[test]
    fn a_track_refused_its_own_detection_is_left_unpaired_rather_than_swapped() {
        // G2-0038's release frame: resting box 1 shows a new piece (its
        // own detection d1 forbidden); its only pair is released box 6's
        // detection d2. Pairing everything swapped the two.
        let cost = vec![vec![FORBIDDEN, 2.21], vec![3.04, 1.52]];
        let miss = [MISS, MISS_LOOSE];
        assert_eq!(associate(&cost, 2, &miss), vec![None, Some(1)]);
        // Good pairs are all made; a pair dearer than leaving both alone
        // is not.
        let cost = vec![vec![0.1, 2.0], vec![2.0, 0.2]];
        assert_eq!(associate(&cost, 2, &[MISS, MISS]), vec![Some(0), Some(1)]);
        assert_eq!(associate(&[vec![3.2]], 1, &[MISS]), vec![None]);
        assert_eq!(associate(&[vec![3.2]], 1, &[MISS_LOOSE]), vec![Some(0)]);
        assert_eq!(associate(&[], 3, &[]), Vec::<Option<usize>>::new());
        assert_eq!(
            associate(&[vec![], vec![]], 0, &[MISS, MISS]),
            vec![None, None]
        );
    }

    #[test]
    fn a_track_let_go_is_continued_by_where_it_fell_not_by_its_mask_from_the_air() {
        let gate = 0.06;
        // G2-0060: taken from the hand 19 cm up over a basket, believed
        // fallen straight down; its mask from the air covered the baseball
        // in the basket 13 cm beyond (7 cm from its box).
        let mut taken = track("baseball", mask(0, 20), [0.539, 0.014, 0.045]);
        taken.pose_mask = None;
        let beyond = seen("baseball", mask(2, 20), [0.432, 0.014, 0.058]);
        let from_box = Some(0.07);
        assert_eq!(pair_cost(&taken, &beyond, gate, None, from_box), FORBIDDEN);
        // Seen again where it fell: continued, whatever its mask.
        let fell = seen("baseball", mask(60, 80), [0.54, 0.02, 0.045]);
        assert!(pair_cost(&taken, &fell, gate, None, Some(0.0)) < MISS + MISS_LOOSE);
        // The same overlap continues a track confirmed at rest.
        let mut rests = taken.clone();
        rests.pose_mask = Some(rests.mask.clone());
        assert!(pair_cost(&rests, &beyond, gate, None, from_box) < FORBIDDEN);
    }

    #[test]
    fn far_and_apart_is_no_continuation() {
        let t = track("cube", mask(0, 10), [0.5, 0.0, 0.03]);
        let far = seen("cube", mask(50, 60), [0.5, 0.2, 0.03]);
        assert_eq!(pair_cost(&t, &far, 0.06, None, None), FORBIDDEN);
    }
}
