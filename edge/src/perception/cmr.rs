//! The paper's new-object test, Comparing Mask Results (CMR), §III-B phase
//! (c) "Environment updating".
//!
//! Every n frames detection runs again and yields masks Sⁿ. With T₀ⁿ⁻¹ the
//! background of the previous tracking result (pixels no track covers):
//!
//! - eq. (5): N_cand = T₀ⁿ⁻¹ ⊙ Sⁿ — each detection restricted to background;
//! - eq. (6): CMR(x) = 1 if x_N / x_s > t, else 0, where x_N and x_s are the
//!   pixels of detection x in N_cand and in Sⁿ;
//! - eq. (7): Tⁿ = Tⁿ⁻¹ + N — the new masks N, given new IDs, are merged in.
//!
//! We add a minimum area (`min_area_px`): a sliver of background at the edge
//! of a tracked object must not become a new object.

use crate::perception::mask::{LabelMap, Mask};

/// The test's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CmrParams {
    /// t: the fraction of a detection that must be background (paper: 0.5).
    pub threshold: f64,
    /// Detections smaller than this many pixels are never new.
    pub min_area: usize,
}

impl Default for CmrParams {
    fn default() -> Self {
        Self {
            threshold: 0.5,
            min_area: 150,
        }
    }
}

/// x_N: the pixels of detection `x` that lie in the background of `tracked`
/// (its area in N_cand, eq. 5).
pub fn background_pixels(tracked: &LabelMap, x: &Mask) -> usize {
    x.pixels()
        .iter()
        .filter(|&&p| tracked.is_background(p))
        .count()
}

/// CMR(x) (eq. 6), with the minimum-area guard.
pub fn is_new(tracked: &LabelMap, x: &Mask, params: CmrParams) -> bool {
    let x_s = x.area();
    if x_s == 0 || x_s < params.min_area {
        return false;
    }
    let x_n = background_pixels(tracked, x);
    x_n as f64 / x_s as f64 > params.threshold
}

/// Indices of the detections that are new objects (the set N).
pub fn new_objects(tracked: &LabelMap, detections: &[Mask], params: CmrParams) -> Vec<usize> {
    (0..detections.len())
        .filter(|&i| is_new(tracked, &detections[i], params))
        .collect()
}

/// Tⁿ = Tⁿ⁻¹ + N (eq. 7): each new mask joins the map under its new ID,
/// on the pixels that were background (it never takes pixels from a track).
pub fn merge(tracked: &mut LabelMap, new: &[(u32, &Mask)]) {
    for (id, mask) in new {
        tracked.paint_background(mask, *id);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: u32 = 100;
    const H: u32 = 100;

    fn params(t: f64) -> CmrParams {
        CmrParams {
            threshold: t,
            min_area: 10,
        }
    }

    /// One tracked object covering [20, 40) × [20, 40).
    fn tracked() -> LabelMap {
        let mut m = LabelMap::new(W, H);
        m.paint(&Mask::rect(W, H, 20, 20, 40, 40), 1);
        m
    }

    #[test]
    fn a_detection_entirely_on_background_is_new() {
        let x = Mask::rect(W, H, 60, 60, 70, 70);
        assert_eq!(background_pixels(&tracked(), &x), 100);
        assert!(is_new(&tracked(), &x, params(0.5)));
    }

    #[test]
    fn the_tracked_object_detected_again_is_not_new() {
        // The same object, detected a little larger (mask dilation).
        let x = Mask::rect(W, H, 19, 19, 41, 41);
        let xn = background_pixels(&tracked(), &x);
        assert_eq!((xn, x.area()), (484 - 400, 484));
        assert!(!is_new(&tracked(), &x, params(0.5)));
    }

    #[test]
    fn the_threshold_is_strict() {
        // Half on the track, half on background: x_N / x_s = 0.5, not > 0.5.
        let x = Mask::rect(W, H, 30, 20, 50, 40);
        assert_eq!(background_pixels(&tracked(), &x) * 2, x.area());
        assert!(!is_new(&tracked(), &x, params(0.5)));
        assert!(is_new(&tracked(), &x, params(0.49)));
    }

    #[test]
    fn an_object_placed_against_a_tracked_one_is_new() {
        // A new object touching the tracked one, overlapping it by a sliver
        // (segmentation bleed): mostly background, so new.
        let x = Mask::rect(W, H, 38, 20, 58, 40);
        assert!(is_new(&tracked(), &x, params(0.5)));
    }

    #[test]
    fn slivers_and_empty_masks_are_never_new() {
        let sliver = Mask::rect(W, H, 60, 60, 63, 63);
        assert_eq!(sliver.area(), 9);
        assert!(!is_new(&tracked(), &sliver, params(0.5)));
        let empty = Mask::from_indices(W, H, vec![]);
        assert!(!is_new(
            &tracked(),
            &empty,
            CmrParams {
                threshold: 0.0,
                min_area: 0
            }
        ));
    }

    #[test]
    fn everything_is_new_on_an_empty_map_and_merging_updates_it() {
        let mut map = LabelMap::new(W, H);
        let dets = vec![
            Mask::rect(W, H, 0, 0, 10, 10),
            Mask::rect(W, H, 50, 50, 60, 60),
        ];
        assert_eq!(new_objects(&map, &dets, params(0.5)), vec![0, 1]);
        merge(&mut map, &[(7, &dets[0]), (8, &dets[1])]);
        assert_eq!((map.area_of(7), map.area_of(8)), (100, 100));
        // Detected again in the next update, they are no longer new.
        assert!(new_objects(&map, &dets, params(0.5)).is_empty());
    }

    #[test]
    fn merging_never_steals_pixels_from_a_track() {
        let mut map = tracked();
        let x = Mask::rect(W, H, 30, 30, 50, 50);
        merge(&mut map, &[(2, &x)]);
        assert_eq!(map.area_of(1), 400, "the old track keeps its pixels");
        assert_eq!(map.area_of(2), 400 - 100);
    }
}
