//! New objects in the state estimator on rendered frames: the initial
//! scene taken over several frames, confirmation over consecutive frames,
//! look-alike labels at first sight. The sim segmenter's detections are
//! edited per frame to play a learned model's faults.

mod rig;

use proact_edge::perception::estimator::EstimatorParams;
use proact_edge::perception::mask::Mask;
use proact_edge::perception::pose::{self, Model};
use proact_edge::perception::segment::{
    Detection, ErrorModel, FrameView, SegmentError, Segmenter, SimSegmenter,
};
use proact_sim::scenario::Scenario;
use proact_sim::world::World;
use rig::{watch_still, watch_still_with};

/// A scene of one `kind` standing at `at`, yawed `yaw_deg`, beside a red
/// basket.
fn one_object(kind: &str, at: [f64; 2], yaw_deg: f64) -> World {
    let text = format!(
        r#"
name = "one {kind}"
goal = {{ text = "Put the {kind} into the red_basket.", assign = {{ "{kind}" = "red_basket" }} }}

[[container]]
id = "red_basket"
kind = "basket"
color = [200, 40, 40]
center = [0.6, -0.367]
size = [0.22, 0.239, 0.091]

[[object]]
kind = "{kind}"
at = [{}, {}]
yaw_deg = {yaw_deg}
"#,
        at[0], at[1]
    );
    let s = Scenario::parse(&text, std::path::Path::new("one.toml")).expect("valid");
    World::new(&s, 30.0)
}

/// The sim segmenter with each frame's detections edited by `edit(k,
/// detections)` (k counts frames from 0): the learned models' faults —
/// a look-alike label at first sight, a detection that flickers — on the
/// sim's masks.
struct Edited<F> {
    inner: SimSegmenter,
    frame: u64,
    edit: F,
}

impl<F> Edited<F> {
    fn new(inner: SimSegmenter, edit: F) -> Self {
        Self {
            inner,
            frame: 0,
            edit,
        }
    }
}

impl<F> std::fmt::Debug for Edited<F> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Edited")
            .field("inner", &self.inner)
            .field("frame", &self.frame)
            .finish_non_exhaustive()
    }
}

impl<F: FnMut(u64, &mut Vec<Detection>) + Send> Segmenter for Edited<F> {
    fn segment(&mut self, frame: &FrameView<'_>) -> Result<Vec<Detection>, SegmentError> {
        let k = self.frame;
        self.frame += 1;
        let mut out = self.inner.segment(frame)?;
        (self.edit)(k, &mut out);
        Ok(out)
    }
}

/// The cube's detections labelled `wrong` for the first `first` frames (a
/// look-alike confusion at first sight), then as the cube they are,
/// scored higher.
fn first_label_wrong(
    inner: SimSegmenter,
    first: u64,
    wrong: &'static str,
) -> Edited<impl FnMut(u64, &mut Vec<Detection>) + Send> {
    Edited::new(inner, move |k, out: &mut Vec<Detection>| {
        for d in out.iter_mut().filter(|d| d.label == "cube") {
            if k < first {
                d.label = wrong.into();
                d.score = 0.6;
            } else {
                d.score = 0.95;
            }
        }
    })
}

#[test]
fn an_object_taken_for_a_look_alike_that_would_stand_in_the_table_is_no_object() {
    // Noisy S2 (seed 16): a cube first detected as a sugar box got the
    // sugar box's pose — its top at the cube's, 3.8 cm into the table
    // (nothing plausible fits a 17.5 cm box to a cube's points) — and every
    // pick of it was refused: "the fingers would hit the table". Noisy S2
    // (seed 8): the tracked cube read as a sugar box for a frame became a
    // second object 3.8 cm into the table beside it, in the fingers' way of
    // every pick of the cube. A fit that far into the table is no object:
    // the cube is found as the cube it is once its label reads so.
    let world = one_object("cube", [0.33, 0.14], 20.0);
    let truth = world.objects[0].pose;
    let segmenter = first_label_wrong(
        SimSegmenter::new(ErrorModel::default(), 60, 7),
        3,
        "sugar_box",
    );
    let est = watch_still(&world, segmenter, 30, |k, est, _| {
        if k == 2 {
            assert!(
                est.tracks().is_empty(),
                "a sugar box fitted into the table was taken for an object: {:?}",
                est.tracks()
                    .iter()
                    .map(|t| (t.label(), t.pose.translation.vector))
                    .collect::<Vec<_>>()
            );
        }
    });
    assert_eq!(est.tracks().len(), 1);
    let t = &est.tracks()[0];
    assert_eq!(t.label(), "cube");
    let model = Model::of(world.objects[0].kind);
    let (dp, _) = pose::pose_error(&model, &t.pose, &truth);
    assert!(
        dp < 0.01,
        "the cube is believed {dp:.3} m from where it stands: at {:?}",
        t.pose.translation.vector
    );
}

/// The sim segmenter's detections on the frames `show` lets through, none
/// on the others: a detection that flickers, as a learned model's false
/// ones do, or an object that appears at a given frame.
fn only(
    inner: SimSegmenter,
    show: fn(u64) -> bool,
) -> Edited<impl FnMut(u64, &mut Vec<Detection>) + Send> {
    Edited::new(inner, move |k, out: &mut Vec<Detection>| {
        if !show(k) {
            out.clear();
        }
    })
}

#[test]
fn a_new_object_must_be_seen_in_consecutive_frames_and_waits_one_frame_not_an_update() {
    let world = one_object("mug", [0.4, 0.1], 30.0);
    // Updates run on frames 0, 5, 10, ... (update_every 5).
    let first_added = |confirm_frames: u32, show: fn(u64) -> bool| {
        let params = EstimatorParams {
            confirm_frames,
            initial_frames: 1,
            ..EstimatorParams::default()
        };
        let seg = only(SimSegmenter::new(ErrorModel::default(), 60, 7), show);
        let mut at = None;
        watch_still_with(&world, params, seg, 16, |k, _, r| {
            if at.is_none() && !r.added.is_empty() {
                at = Some(k);
            }
        });
        at
    };
    // The first frame has none before it: what it shows is taken.
    assert_eq!(first_added(2, |_| true), Some(0));
    // Seen on update frame 5 alone: no object when two frames are needed,
    // an object on that frame when one is.
    assert_eq!(first_added(2, |k| k == 5), None);
    assert_eq!(first_added(1, |k| k == 5), Some(5));
    // Seen from frame 5 on: confirmed on frame 6, which runs the update
    // again, not on frame 10.
    assert_eq!(first_added(2, |k| k >= 5), Some(6));
    // Seen from frame 3 on: frame 4 confirms it on update frame 5, no delay.
    assert_eq!(first_added(2, |k| k >= 3), Some(5));
    assert_eq!(first_added(3, |k| k >= 3), Some(5));
    assert_eq!(first_added(3, |k| k >= 4), Some(6));
}

/// A scene of one cube standing at (0.40, 0.10), yawed 20°.
fn a_cube() -> World {
    one_object("cube", [0.40, 0.10], 20.0)
}

#[test]
fn the_initial_scene_is_taken_from_the_first_frames_not_the_first_alone() {
    // Under a 10 % miss rate one object of five is missed in the first
    // frame every other episode: from that frame alone it was no part of
    // the initial scene, and the next update reported it added although
    // it stood there from the start (noisy S1: "object_added" of a cube
    // nobody added).
    let world = a_cube();
    let added_at = |initial_frames: u32| {
        let params = EstimatorParams {
            initial_frames,
            ..EstimatorParams::default()
        };
        // Missed in frames 0 and 1.
        let seg = only(SimSegmenter::new(ErrorModel::default(), 60, 7), |k| k >= 2);
        let mut at = None;
        let mut settled_after = None;
        watch_still_with(&world, params, seg, 12, |k, est, r| {
            if at.is_none() && !r.added.is_empty() {
                at = Some(k);
            }
            if settled_after.is_none() && !est.settling() {
                settled_after = Some(k);
            }
        });
        (at, settled_after)
    };
    // Five initial frames: each runs the update; the cube is found on
    // frame 2, within the initial scene (settling ends after frame 4).
    assert_eq!(added_at(5), (Some(2), Some(4)));
    // One: found only at the next update (frame 5), after the scene.
    assert_eq!(added_at(1), (Some(5), Some(0)));
}

#[test]
fn a_look_alike_label_on_a_tracked_object_that_depth_still_shows_is_no_new_object() {
    // Noisy S1 (seed 9): a tennis ball at rest in a basket, its last mask
    // cut by the arm, seen next as a baseball with its whole mask: too
    // little overlap for a label that differs to continue it, new by the
    // CMR test, and a second object where the ball stood — reported added.
    let world = a_cube();
    let seg = Edited::new(
        SimSegmenter::new(ErrorModel::default(), 60, 7),
        |k, out: &mut Vec<Detection>| {
            for d in out.iter_mut().filter(|d| d.label == "cube") {
                if k < 10 {
                    // The left 40 % of it, as past the arm.
                    let w = d.mask.width;
                    let cols: Vec<u32> = d.mask.pixels().iter().map(|p| p % w).collect();
                    let lo = cols.iter().copied().min().unwrap_or(0);
                    let hi = cols.iter().copied().max().unwrap_or(0);
                    let cut = lo + (hi - lo) * 2 / 5;
                    let keep: Vec<u32> = d
                        .mask
                        .pixels()
                        .iter()
                        .copied()
                        .filter(|p| p % w <= cut)
                        .collect();
                    d.mask = Mask::from_indices(w, d.mask.height, keep);
                } else if k == 10 {
                    d.label = "sugar_box".into();
                }
            }
        },
    );
    let mut ids = Vec::new();
    let est = watch_still(&world, seg, 16, |_, est, r| {
        ids.extend(r.added.iter().copied());
        assert!(
            est.tracks().len() <= 1,
            "a second object: {:?}",
            est.tracks()
        );
    });
    assert_eq!(ids, vec![1], "one object, one ID");
    assert_eq!(est.tracks()[0].label(), "cube");
}

#[test]
fn the_initial_scene_waits_for_labels_that_agree_within_three_times_its_frames() {
    // Noisy S7 (seed 100): a cube taken for a sugar box in two of its
    // first three detections went into the initial plan as a sugar box
    // fitted 3 cm into the table; its first pick was wasted. (A fit that
    // far into the table is no object now: played here by a look-alike
    // that rests on the table, a ball.)
    let world = a_cube();
    let settled = |wrong_first: u64, flicker: bool| {
        let seg = Edited::new(
            SimSegmenter::new(ErrorModel::default(), 60, 7),
            move |k, out: &mut Vec<Detection>| {
                for d in out.iter_mut().filter(|d| d.label == "cube") {
                    if k < wrong_first || flicker && k % 2 == 1 {
                        d.label = "tennis_ball".into();
                    }
                    d.score = 0.9;
                }
            },
        );
        let mut at = None;
        watch_still(&world, seg, 20, |k, est, _| {
            if at.is_none() && !est.settling() {
                at = Some((k, est.tracks()[0].label().to_owned()));
            }
        });
        at
    };
    // Agreed from the start: the five frames.
    assert_eq!(settled(0, false), Some((4, "cube".into())));
    // Two wrong first: 2 : 3 after frame 4, 2 : 4 after frame 5 — three
    // quarters only at 2 : 6, after frame 7.
    assert_eq!(settled(2, false), Some((7, "cube".into())));
    // Never agreed: the scene is taken after fifteen frames at most.
    assert_eq!(settled(0, true).map(|s| s.0), Some(14));
}
