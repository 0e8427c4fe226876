//! `Segmenter`: frame in, masks with labels and scores out — Grounded-SAM's
//! role in the paper. The trait lives here, with its consumer; backends sit
//! beside it.
//!
//! The `sim` backend reads a simulated frame's instance buffer: the stand-in for
//! a detector on simulated frames. It reports what a detector would — a
//! mask, a label and a score per visible object — and never the simulator's
//! identities, so the tracker must earn its IDs as it would on a real camera.
//! An optional seeded error model adds missed detections, label confusion
//! between look-alikes and mask erosion or dilation.

use std::collections::HashMap;

use crate::perception::mask::Mask;

/// A camera frame as perception sees it.
#[derive(Debug, Clone, Copy)]
pub struct FrameView<'a> {
    pub width: u32,
    pub height: u32,
    /// Row-major RGB8.
    pub rgb: &'a [u8],
    /// Row-major metres; 0 where the camera measured nothing.
    pub depth: &'a [f32],
    /// Simulated cameras only: the renderer's instance buffer and the label
    /// of each object instance. Real cameras have `None`.
    pub sim: Option<SimTruth<'a>>,
}

/// What only a simulated camera knows.
#[derive(Debug, Clone, Copy)]
pub struct SimTruth<'a> {
    pub instance: &'a [u32],
    /// Object uid → label.
    pub labels: &'a HashMap<u32, &'static str>,
    /// The pixel rectangle `[x0, y0, x1, y1]` (inclusive) outside which the
    /// instance buffer shows no object (the renderer knows); `None`: the
    /// whole frame.
    pub region: Option<[u32; 4]>,
    /// Pixels showing an object hold `object_base + uid` (the renderer's
    /// encoding); smaller values show no object.
    pub object_base: u32,
}

/// One detected object.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    pub mask: Mask,
    pub label: String,
    pub score: f32,
}

/// Why segmentation failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum SegmentError {
    #[error("the sim segmenter needs a simulated frame (with an instance buffer)")]
    NotSimulated,
    #[error("frame buffers do not match {width}×{height}")]
    BadFrame { width: u32, height: u32 },
    #[error("{0}")]
    Backend(String),
}

/// Frame → detections.
pub trait Segmenter: Send + std::fmt::Debug {
    fn segment(&mut self, frame: &FrameView<'_>) -> Result<Vec<Detection>, SegmentError>;
}

impl<S: Segmenter + ?Sized> Segmenter for Box<S> {
    fn segment(&mut self, frame: &FrameView<'_>) -> Result<Vec<Detection>, SegmentError> {
        (**self).segment(frame)
    }
}

/// The sim backend's error model; all zero is a perfect detector.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ErrorModel {
    /// Probability that a visible object is not detected in a frame.
    pub miss_rate: f64,
    /// Probability that a look-alike's label is reported instead.
    pub confusion_rate: f64,
    /// Largest erosion (negative) or dilation (positive), pixels.
    pub mask_jitter_px: u32,
}

/// Label pairs a detector confuses (paper: "confusing a cube with a sugar box").
const LOOK_ALIKES: &[(&str, &str)] = &[
    ("cube", "sugar_box"),
    ("tennis_ball", "baseball"),
    ("apple", "tennis_ball"),
];

fn look_alike(label: &str) -> Option<&'static str> {
    LOOK_ALIKES.iter().find_map(|&(a, b)| {
        if a == label {
            Some(b)
        } else if b == label {
            Some(a)
        } else {
            None
        }
    })
}

/// Masks from the simulator's instance buffer.
#[derive(Debug, Clone)]
pub struct SimSegmenter {
    pub errors: ErrorModel,
    /// Objects smaller than this many visible pixels are not detected.
    pub min_pixels: usize,
    rng: u64,
}

impl SimSegmenter {
    pub fn new(errors: ErrorModel, min_pixels: usize, seed: u64) -> Self {
        Self {
            errors,
            min_pixels,
            rng: seed ^ 0x5eed_0f5e_6700_0000,
        }
    }

    fn uniform(&mut self) -> f64 {
        self.rng = self.rng.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.rng;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

impl Segmenter for SimSegmenter {
    fn segment(&mut self, frame: &FrameView<'_>) -> Result<Vec<Detection>, SegmentError> {
        let truth = frame.sim.ok_or(SegmentError::NotSimulated)?;
        let n = (frame.width * frame.height) as usize;
        if truth.instance.len() != n {
            return Err(SegmentError::BadFrame {
                width: frame.width,
                height: frame.height,
            });
        }
        // Pixels per object; runs of one object along a row reuse the
        // previous pixel's group instead of looking it up again.
        let mut slot: HashMap<u32, usize> = HashMap::new();
        let mut groups: Vec<(u32, Vec<u32>)> = Vec::new();
        let (w, h) = (frame.width as usize, frame.height as usize);
        let [x0, y0, x1, y1] = truth.region.map(|r| r.map(|c| c as usize)).unwrap_or([
            0,
            0,
            w.saturating_sub(1),
            h.saturating_sub(1),
        ]);
        for y in y0..=y1.min(h.saturating_sub(1)) {
            let row = y * w;
            let mut last: Option<(u32, usize)> = None;
            let (a, b) = (row + x0.min(w), row + (x1 + 1).min(w));
            for (i, &v) in truth.instance[a..b].iter().enumerate() {
                let Some(uid) = v.checked_sub(truth.object_base) else {
                    last = None;
                    continue;
                };
                let g = match last {
                    Some((u, g)) if u == uid => g,
                    _ => *slot.entry(uid).or_insert_with(|| {
                        groups.push((uid, Vec::new()));
                        groups.len() - 1
                    }),
                };
                groups[g].1.push((a + i) as u32);
                last = Some((uid, g));
            }
        }
        let mut out = Vec::new();
        // Order by where the mask starts in the image, as a detector's
        // output would be: never by the simulator's identities.
        groups.sort_by_key(|(_, px)| px.first().copied().unwrap_or(u32::MAX));
        for (uid, px) in groups {
            if px.len() < self.min_pixels {
                continue;
            }
            let Some(&label) = truth.labels.get(&uid) else {
                continue;
            };
            if self.errors.miss_rate > 0.0 && self.uniform() < self.errors.miss_rate {
                continue;
            }
            let label = match look_alike(label) {
                Some(other)
                    if self.errors.confusion_rate > 0.0
                        && self.uniform() < self.errors.confusion_rate =>
                {
                    other
                }
                _ => label,
            };
            let mut mask = Mask::from_indices(frame.width, frame.height, px);
            if self.errors.mask_jitter_px > 0 {
                let j = self.errors.mask_jitter_px as f64;
                let r = ((self.uniform() * 2.0 - 1.0) * j).round() as i32;
                mask = morph(&mask, r);
            }
            let score = (0.97 - 0.1 * self.uniform()) as f32;
            out.push(Detection {
                mask,
                label: label.to_owned(),
                score,
            });
        }
        Ok(out)
    }
}

/// Dilates (r > 0) or erodes (r < 0) a mask by |r| pixels (square element).
pub fn morph(mask: &Mask, r: i32) -> Mask {
    let Some((u0, v0, u1, v1)) = mask.bbox() else {
        return mask.clone();
    };
    if r == 0 {
        return mask.clone();
    }
    let (w, h) = (mask.width as i64, mask.height as i64);
    let k = i64::from(r.unsigned_abs());
    // A padded local bitmap around the bounding box.
    let (bx0, by0) = ((i64::from(u0) - k).max(0), (i64::from(v0) - k).max(0));
    let (bx1, by1) = (
        (i64::from(u1) + k).min(w - 1),
        (i64::from(v1) + k).min(h - 1),
    );
    let (bw, bh) = (bx1 - bx0 + 1, by1 - by0 + 1);
    let mut inside = vec![false; (bw * bh) as usize];
    for &p in mask.pixels() {
        let (u, v) = (i64::from(p) % w, i64::from(p) / w);
        inside[((v - by0) * bw + (u - bx0)) as usize] = true;
    }
    let at = |u: i64, v: i64| u >= 0 && v >= 0 && u < bw && v < bh && inside[(v * bw + u) as usize];
    let mut out = Vec::new();
    for v in 0..bh {
        for u in 0..bw {
            let keep = if r > 0 {
                (-k..=k).any(|dv| (-k..=k).any(|du| at(u + du, v + dv)))
            } else {
                (-k..=k).all(|dv| (-k..=k).all(|du| at(u + du, v + dv)))
            };
            if keep {
                out.push(((v + by0) * w + (u + bx0)) as u32);
            }
        }
    }
    Mask::from_indices(mask.width, mask.height, out)
}

#[cfg(all(test, feature = "sim"))]
mod tests {
    use std::path::PathBuf;

    use proact_model::camera::Camera;
    use proact_sim::render::{Frame, Renderer};
    use proact_sim::scenario::Scenario;
    use proact_sim::world::World;

    use super::*;

    fn s1() -> (World, Frame) {
        let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/scenarios/S1.toml");
        let w = World::new(&Scenario::load(&p).expect("S1"), 30.0);
        let cam = Camera::default_tabletop();
        let mut f = Frame::new(cam.width, cam.height);
        Renderer::new(cam, 0.0, 0).render(&w, &mut f);
        (w, f)
    }

    fn view<'a>(f: &'a Frame, labels: &'a HashMap<u32, &'static str>) -> FrameView<'a> {
        FrameView {
            width: f.width,
            height: f.height,
            rgb: &f.rgb,
            depth: &f.depth,
            sim: Some(SimTruth {
                instance: &f.instance,
                labels,
                region: f.moving_region(),
                object_base: proact_sim::render::OBJECT_BASE,
            }),
        }
    }

    #[test]
    fn a_perfect_sim_detector_finds_every_object_with_its_label() {
        let (w, f) = s1();
        let labels: HashMap<u32, &'static str> =
            w.objects.iter().map(|o| (o.uid, o.kind.label)).collect();
        let dets = SimSegmenter::new(ErrorModel::default(), 50, 1)
            .segment(&view(&f, &labels))
            .expect("segments");
        let mut found: Vec<&str> = dets.iter().map(|d| d.label.as_str()).collect();
        found.sort_unstable();
        let mut expected: Vec<&str> = w.objects.iter().map(|o| o.kind.label).collect();
        expected.sort_unstable();
        assert_eq!(found, expected);
        for d in &dets {
            assert!(d.mask.area() > 200 && d.score > 0.8, "{}", d.label);
        }
    }

    #[test]
    fn the_error_model_misses_confuses_and_jitters_reproducibly() {
        let (w, f) = s1();
        let labels: HashMap<u32, &'static str> =
            w.objects.iter().map(|o| (o.uid, o.kind.label)).collect();
        let errors = ErrorModel {
            miss_rate: 0.3,
            confusion_rate: 0.5,
            mask_jitter_px: 2,
        };
        let run = |seed| {
            let mut s = SimSegmenter::new(errors, 50, seed);
            (0..40)
                .map(|_| s.segment(&view(&f, &labels)).expect("segments"))
                .collect::<Vec<_>>()
        };
        let (a, b) = (run(3), run(3));
        assert_eq!(a, b, "seeded");
        let total: usize = a.iter().map(Vec::len).sum();
        assert!(
            total < 40 * 4 && total > 40 * 2,
            "about 30 % missed: {total}"
        );
        let confused = a
            .iter()
            .flatten()
            .any(|d| d.label == "baseball" || d.label == "sugar_box");
        assert!(confused, "look-alikes are confused sometimes");
    }

    #[test]
    fn real_frames_are_refused() {
        let (_, f) = s1();
        let v = FrameView {
            width: f.width,
            height: f.height,
            rgb: &f.rgb,
            depth: &f.depth,
            sim: None,
        };
        assert_eq!(
            SimSegmenter::new(ErrorModel::default(), 1, 0).segment(&v),
            Err(SegmentError::NotSimulated)
        );
    }

    #[test]
    fn morphology() {
        let m = Mask::rect(20, 20, 5, 5, 10, 10);
        assert_eq!(morph(&m, 1).area(), 49);
        assert_eq!(morph(&m, -1).area(), 9);
        assert_eq!(morph(&m, 0), m);
    }
}
