//! `[perception]` and `[perception.onnx]`, stage one: the state
//! estimator's keys and the segmenter they choose (checked in stage two,
//! [`super::EdgeConfig::from_parts`]).

use serde::Deserialize;

/// Which segmentation backend the state estimator uses.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SegmenterKind {
    /// Masks from the simulator's instance buffer (stand-in for Grounded-SAM).
    #[default]
    Sim,
    /// An Ultralytics YOLO-seg ONNX model through ONNX Runtime.
    Onnx,
}

/// `[perception]`, stage one.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PerceptionRaw {
    pub segmenter: SegmenterKind,
    /// n: frames between full environment updates (the paper's phase (c)).
    pub update_every: u32,
    /// t in the CMR test x_N / x_s > t (paper eq. 6).
    pub cmr_threshold: f64,
    pub min_area_px: u32,
    pub removal_timeout_s: f64,
    /// Frames in a row a new object must be detected in; unset: 1 for the
    /// sim segmenter (its errors are misses and wrong labels, never masks
    /// of nothing), 2 for a learned one.
    pub confirm_frames: Option<u32>,
    /// Frames the initial scene is taken from before the first plan.
    pub initial_frames: u32,
    pub onnx: OnnxRaw,
    /// The sim segmenter's detection errors.
    pub sim: SimSegRaw,
}

/// `[perception.sim]`: the errors the simulated detector makes, seeded by
/// `sim.seed` (all 0: a perfect detector).
#[derive(Debug, Clone, Copy, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimSegRaw {
    /// Probability that a visible object is missed in a frame.
    pub miss_rate: f64,
    /// Probability that a look-alike's label is reported instead.
    pub confusion_rate: f64,
    /// Largest erosion or dilation of a mask, pixels.
    pub mask_jitter_px: u32,
}

impl Default for PerceptionRaw {
    fn default() -> Self {
        Self {
            segmenter: SegmenterKind::Sim,
            update_every: 5,
            cmr_threshold: 0.5,
            min_area_px: 150,
            removal_timeout_s: 0.25,
            confirm_frames: None,
            initial_frames: 5,
            onnx: OnnxRaw::default(),
            sim: SimSegRaw::default(),
        }
    }
}

impl PerceptionRaw {
    /// The estimator's parameters these keys set.
    pub fn estimator_params(&self) -> crate::perception::estimator::EstimatorParams {
        crate::perception::estimator::EstimatorParams {
            update_every: self.update_every.max(1),
            cmr: crate::perception::cmr::CmrParams {
                threshold: self.cmr_threshold,
                min_area: self.min_area_px as usize,
            },
            removal_timeout_s: self.removal_timeout_s,
            confirm_frames: self.confirm_frames.unwrap_or(match self.segmenter {
                SegmenterKind::Sim => 1,
                SegmenterKind::Onnx => 2,
            }),
            initial_frames: self.initial_frames.max(1),
            ..Default::default()
        }
    }
}

impl PerceptionRaw {
    /// The segmenter these keys choose: the sim backend (perfect detector,
    /// seeded) or the ONNX model, loaded now (a missing library or a bad
    /// model file is reported here, naming what to install or set).
    pub fn segmenter(
        &self,
        seed: u64,
    ) -> Result<Box<dyn crate::perception::segment::Segmenter>, crate::perception::onnx::OnnxError>
    {
        use crate::perception::segment::{ErrorModel, SimSegmenter};
        match self.segmenter {
            SegmenterKind::Sim => {
                let errors = ErrorModel {
                    miss_rate: self.sim.miss_rate,
                    confusion_rate: self.sim.confusion_rate,
                    mask_jitter_px: self.sim.mask_jitter_px,
                };
                Ok(Box::new(SimSegmenter::new(errors, 60, seed)))
            }
            SegmenterKind::Onnx if !self.onnx.mask_decoder.is_empty() => Ok(Box::new(
                crate::perception::prompted::PromptedSegmenter::load(
                    crate::perception::prompted::PromptedModels {
                        detector: (!self.onnx.model.is_empty())
                            .then(|| std::path::Path::new(&self.onnx.model)),
                        encoder: std::path::Path::new(&self.onnx.mask_encoder),
                        decoder: std::path::Path::new(&self.onnx.mask_decoder),
                    },
                    &self.onnx.classes,
                    self.onnx.score_threshold,
                    self.onnx.iou_threshold,
                )?,
            )),
            SegmenterKind::Onnx if self.onnx.model.is_empty() => {
                Ok(Box::new(crate::perception::onnx::OnnxSegmenter::builtin(
                    &self.onnx.classes,
                    self.onnx.score_threshold,
                    self.onnx.iou_threshold,
                )?))
            }
            SegmenterKind::Onnx => Ok(Box::new(crate::perception::onnx::OnnxSegmenter::load(
                std::path::Path::new(&self.onnx.model),
                &self.onnx.classes,
                self.onnx.score_threshold,
                self.onnx.iou_threshold,
            )?)),
        }
    }
}

/// `[perception.onnx]`, stage one.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OnnxRaw {
    pub model: String,
    /// A box-prompted mask decoder's image encoder and decoder (SAM,
    /// MobileSAM or EfficientSAM exports): both set, `model`'s boxes
    /// prompt them (`perception::prompted`); both empty, `model` is a
    /// YOLO-seg export whose own masks are used.
    pub mask_encoder: String,
    pub mask_decoder: String,
    pub classes: Vec<String>,
    pub score_threshold: f64,
    pub iou_threshold: f64,
}

impl Default for OnnxRaw {
    fn default() -> Self {
        Self {
            model: String::new(),
            mask_encoder: String::new(),
            mask_decoder: String::new(),
            classes: Vec::new(),
            score_threshold: crate::perception::onnx::SCORE_THRESHOLD,
            iou_threshold: 0.5,
        }
    }
}
