//! The `onnx` segmenter: an Ultralytics YOLO segmentation export
//! (YOLOv8/11-seg, YOLO-World/YOLOE with a fixed vocabulary) run by ONNX
//! Runtime through `ort`, loaded dynamically.
//!
//! Export layout: input `[1, 3, H, W]` RGB in 0..1, letterboxed (aspect
//! kept, grey 114 padding, centred); `output0` `[1, 4 + nc + nm, N]` (or
//! transposed): per anchor box centre/size in input pixels, nc class
//! scores, nm mask coefficients; `output1` `[1, nm, H/4, W/4]` prototype
//! masks. A detection's mask is σ(coefficients · prototypes) > 0.5 inside
//! its box. Class names come from config or the model's `names` metadata
//! (`{0: 'person', 1: 'bicycle'}`).
//!
//! RGB-D models (the built-in one): a second input named `depth`,
//! `[1, 1, H, W]`, gets the frame's depth in metres through the same
//! letterbox (the bilinear weights of the measured pixels only; 0 where
//! none was measured, and in the padding). Any other second input is an
//! error naming it.
//!
//! ONNX Runtime is found through `ORT_DYLIB_PATH`, else by asking the
//! installed Python `onnxruntime` package where its library is.
mod decode;
mod letterbox;
mod session;

use std::path::{Path, PathBuf};

use ort::session::Session;

use crate::perception::segment::{Detection, FrameView, SegmentError, Segmenter};

pub use decode::{Claims, MASK_OVERLAP, SCORE_THRESHOLD, decode};
pub(crate) use decode::{candidates, nms};
pub use letterbox::Letterbox;
pub(crate) use letterbox::bilinear_rgb;
pub use session::{BUILTIN_MODEL, BUILTIN_NAME, find_library, parse_names};
pub(crate) use session::{
    RunError, class_names, depth_input, image_input, open_session, output_shape, run_image_model,
};

/// Why the ONNX segmenter could not start or run.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum OnnxError {
    #[error(
        "ONNX Runtime not found: {0}. Install it with `pip install onnxruntime==1.31.1` (or run scripts/setup-onnx.sh) and set ORT_DYLIB_PATH to its libonnxruntime (site-packages/onnxruntime/capi/)"
    )]
    Library(String),
    #[error("ONNX model {path}: {message}")]
    Model { path: PathBuf, message: String },
}

/// The ONNX segmenter.
#[derive(Debug)]
pub struct OnnxSegmenter {
    session: Session,
    input: String,
    /// The `depth` input of an RGB-D model.
    depth_input: Option<String>,
    in_w: u32,
    in_h: u32,
    pub classes: Vec<String>,
    pub score_threshold: f32,
    pub iou_threshold: f64,
    claims: Claims,
}

impl OnnxSegmenter {
    /// Loads `model`; class names from `classes`, else the model's metadata.
    pub fn load(
        model: &Path,
        classes: &[String],
        score_threshold: f64,
        iou_threshold: f64,
    ) -> Result<Self, OnnxError> {
        let session = open_session(model, None).map_err(|e| match e {
            OnnxError::Model { path, message } if message == "no such file" => OnnxError::Model {
                path,
                message: "no such file (set perception.onnx.model, or leave it empty for the built-in model)".into(),
            },
            e => e,
        })?;
        Self::from_session(session, model, classes, score_threshold, iou_threshold)
    }

    /// The built-in model ([`BUILTIN_MODEL`]).
    pub fn builtin(
        classes: &[String],
        score_threshold: f64,
        iou_threshold: f64,
    ) -> Result<Self, OnnxError> {
        let name = Path::new(BUILTIN_NAME);
        let session = open_session(name, Some(BUILTIN_MODEL))?;
        Self::from_session(session, name, classes, score_threshold, iou_threshold)
    }

    /// Checks that `session` has a YOLO-seg signature: one fixed
    /// `[1, 3, H, W]` input, detections and prototypes out, class names.
    fn from_session(
        session: Session,
        model: &Path,
        classes: &[String],
        score_threshold: f64,
        iou_threshold: f64,
    ) -> Result<Self, OnnxError> {
        let bad = |message: String| OnnxError::Model {
            path: model.to_path_buf(),
            message,
        };
        let (input, in_w, in_h) = image_input(&session, &bad)?;
        let depth_input = depth_input(&session, in_w, in_h, &bad)?;
        if session.outputs().len() < 2 {
            return Err(bad(
                "expected two outputs (detections and mask prototypes): is this a -seg export?"
                    .into(),
            ));
        }
        let classes = class_names(&session, classes, &bad)?;
        // Where the export states its output shapes, they must fit the
        // classes: [1, 4 + nc + nm, anchors] (or transposed) and
        // [1, nm, h, w]. (A dynamic dimension, -1, is checked on the
        // first frame instead.)
        let (o0, o1) = (output_shape(&session, 0), output_shape(&session, 1));
        if o1.len() == 4 && o1[1] > 0 && o0.len() == 3 {
            let c = 4 + classes.len() as i64 + o1[1];
            if o0[1] > 0 && o0[2] > 0 && o0[1] != c && o0[2] != c {
                return Err(bad(format!(
                    "output {:?} has shape {o0:?}: neither dimension is 4 + {} classes + {} mask coefficients = {c} (do the class names fit the model?)",
                    session.outputs()[0].name(),
                    classes.len(),
                    o1[1]
                )));
            }
        } else if !o0.is_empty() && !o1.is_empty() {
            return Err(bad(format!(
                "outputs of shapes {o0:?} and {o1:?}; expected [1, 4 + nc + nm, anchors] and [1, nm, h, w] prototypes (a YOLO-seg export)"
            )));
        }
        Ok(Self {
            input,
            depth_input,
            in_w,
            in_h,
            session,
            claims: Claims::default(),
            classes,
            score_threshold: score_threshold as f32,
            iou_threshold,
        })
    }
}

impl Segmenter for OnnxSegmenter {
    fn segment(&mut self, frame: &FrameView<'_>) -> Result<Vec<Detection>, SegmentError> {
        let (w, h) = (frame.width, frame.height);
        if frame.rgb.len() != (w * h * 3) as usize {
            return Err(SegmentError::BadFrame {
                width: w,
                height: h,
            });
        }
        let lb = Letterbox::new(w, h, self.in_w, self.in_h);
        let outputs = run_image_model(
            &mut self.session,
            &self.input,
            self.depth_input.as_deref(),
            &lb,
            frame,
        )
        .map_err(|e| match e {
            RunError::DepthSize(_) => SegmentError::BadFrame {
                width: w,
                height: h,
            },
            RunError::Backend(e) => SegmentError::Backend(e),
        })?;
        if outputs.len() < 2 {
            return Err(SegmentError::Backend(
                "the model returned fewer than two outputs".into(),
            ));
        }
        let (s0, d0) = outputs[0]
            .try_extract_tensor::<f32>()
            .map_err(|e| SegmentError::Backend(format!("output 0: {e}")))?;
        let (s1, d1) = outputs[1]
            .try_extract_tensor::<f32>()
            .map_err(|e| SegmentError::Backend(format!("output 1: {e}")))?;
        let s0: Vec<i64> = s0.iter().copied().collect();
        let s1: Vec<i64> = s1.iter().copied().collect();
        decode(
            (&s0, d0),
            (&s1, d1),
            &self.classes,
            &lb,
            w,
            h,
            self.score_threshold,
            self.iou_threshold,
            &mut self.claims,
        )
        .map_err(SegmentError::Backend)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_model_file_is_named() {
        let err = OnnxSegmenter::load(Path::new("/nonexistent/model.onnx"), &[], 0.25, 0.5)
            .expect_err("missing");
        let text = err.to_string();
        assert!(
            text.contains("/nonexistent/model.onnx") && text.contains("perception.onnx.model"),
            "{text}"
        );
    }
}
