//! The second ONNX path: a detector's boxes prompt a mask decoder — the
//! paper's Grounded-SAM shape (a detector finds and names the objects, a
//! promptable segmenter cuts their masks), with exports users make today:
//!
//! - **detector**: an Ultralytics YOLO export, detection
//!   (`output0` `[1, 4 + nc, N]`: YOLOv8/11, YOLO-World or YOLOE with a
//!   fixed vocabulary) or segmentation (its boxes only); fixed
//!   `[1, 3, H, W]` input, letterboxed as in [`super::onnx`]; class names
//!   from config or its `names` metadata.
//! - **mask encoder + decoder**, one of two signatures, told apart by the
//!   decoder's input names:
//!   - *SAM* (segment-anything's ONNX export, which MobileSAM and
//!     samexporter's SAM/MobileSAM exports share): decoder inputs
//!     `image_embeddings`, `point_coords [1, n, 2]`, `point_labels [1, n]`,
//!     `mask_input [1, 1, 256, 256]`, `has_mask_input [1]`,
//!     `orig_im_size [2]`; outputs `masks [1, k, H, W]`,
//!     `iou_predictions [1, k]` and, where exported, `low_res_masks
//!     [1, k, 256, 256]`. A box is the points (x0, y0) and (x1, y1) with
//!     labels 2 and 3, in the encoder's frame: the image resized so its
//!     longer side is the encoder's size (1024). The encoder takes that
//!     image normalised (ImageNet mean/std on 0..255) and zero-padded
//!     bottom-right to `[1, 3, S, S]`, or, exported with its
//!     preprocessing, the resized `[h, w, 3]` RGB as 0..255 floats.
//!   - *EfficientSAM*: decoder inputs `image_embeddings`,
//!     `batched_point_coords [1, q, n, 2]`, `batched_point_labels
//!     [1, q, n]`, `orig_im_size [2]` (frame pixels; every box in one
//!     call); outputs `masks [1, q, k, H, W]` and `iou_predictions
//!     [1, q, k]`. The encoder takes the frame as `[1, 3, H, W]` in 0..1.
//!
//! Where a decoder answers k candidate masks, the one of highest predicted
//! IoU is taken. Mask logits > 0 (SAM's mask threshold) are the object,
//! within the detector's box grown by [`BOX_MARGIN`] (a box-prompted mask
//! that leaks past its box is leaking into the basket under it); masks
//! that repeat better ones are dropped as in [`super::onnx::Claims`]. The
//! label and score are the detector's. The encoder runs once a frame and
//! only when the detector found something.
//!
//! `low_res_masks` is preferred where exported: segment-anything's export
//! fixes the crop of its full-size `masks` to the example image's aspect
//! ratio at export time, so for another camera's aspect that output is
//! misaligned; the 256² logits are mapped to the frame here in one
//! bilinear step (the pad cropped, the resize undone).

use std::path::{Path, PathBuf};

use ort::session::Session;
use ort::value::{DynTensor, DynValue, Tensor, TensorElementType};

use crate::perception::mask::Mask;
use crate::perception::onnx::{
    Claims, Letterbox, OnnxError, RunError, bilinear_rgb, candidates, class_names, depth_input,
    image_input, nms, open_session, output_shape, run_image_model,
};
use crate::perception::segment::{Detection, FrameView, SegmentError, Segmenter};

/// How far past the detector's box (a share of its size, each side) a
/// prompted mask may reach.
pub const BOX_MARGIN: f64 = 0.1;

/// SAM's pixel mean and standard deviation (RGB, 0..255).
const SAM_MEAN: [f32; 3] = [123.675, 116.28, 103.53];
const SAM_STD: [f32; 3] = [58.395, 57.12, 57.375];

/// The SAM decoder's names, in the export's order.
const SAM_INPUTS: [&str; 6] = [
    "image_embeddings",
    "point_coords",
    "point_labels",
    "mask_input",
    "has_mask_input",
    "orig_im_size",
];
const EFFICIENT_SAM_INPUTS: [&str; 4] = [
    "image_embeddings",
    "batched_point_coords",
    "batched_point_labels",
    "orig_im_size",
];

/// What the encoder takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum EncoderInput {
    /// SAM: `[1, 3, S, S]`, resized to S on the longer side, normalised,
    /// zero-padded bottom-right.
    SamPadded { size: u32 },
    /// SAM exported with its preprocessing: the resized `[h, w, 3]` RGB in
    /// 0..255 (the side: four times the decoder's `mask_input`).
    SamHwc { size: u32 },
    /// EfficientSAM: the frame, `[1, 3, H, W]` in 0..1.
    Frame,
}

/// Which decoder signature, and where its outputs are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum DecoderKind {
    Sam {
        masks: usize,
        iou: usize,
        low_res: Option<usize>,
        /// `orig_im_size`'s element type is int64 (else float).
        size_i64: bool,
        /// `mask_input`'s side (256 in every export).
        mask_side: usize,
    },
    EfficientSam {
        masks: usize,
        iou: usize,
        size_i64: bool,
    },
}

/// Detector boxes + a box-prompted mask decoder.
#[derive(Debug)]
pub struct PromptedSegmenter {
    detector: Session,
    det_input: String,
    /// The `depth` input of an RGB-D detector (the built-in model).
    det_depth: Option<String>,
    det_w: u32,
    det_h: u32,
    /// Mask coefficients a segmentation export's boxes carry (0 for a
    /// detection export).
    det_nm: usize,
    encoder: Session,
    enc_input: String,
    enc: EncoderInput,
    decoder: Session,
    dec: DecoderKind,
    pub classes: Vec<String>,
    pub score_threshold: f32,
    pub iou_threshold: f64,
    claims: Claims,
}

/// The files of a prompted segmenter.
#[derive(Debug, Clone, Copy)]
pub struct PromptedModels<'a> {
    /// The detector; `None` for the built-in segmenter's boxes.
    pub detector: Option<&'a Path>,
    pub encoder: &'a Path,
    pub decoder: &'a Path,
}

fn model_error(path: &Path) -> impl Fn(String) -> OnnxError + '_ {
    move |message| OnnxError::Model {
        path: path.to_path_buf(),
        message,
    }
}

fn element_type(session: &Session, name: &str) -> Option<TensorElementType> {
    session
        .inputs()
        .iter()
        .find(|i| i.name() == name)
        .and_then(|i| i.dtype().tensor_type())
}

fn input_shape(session: &Session, name: &str) -> Vec<i64> {
    session
        .inputs()
        .iter()
        .find(|i| i.name() == name)
        .and_then(|i| {
            i.dtype()
                .tensor_shape()
                .map(|s| s.iter().copied().collect())
        })
        .unwrap_or_default()
}

fn output_index(session: &Session, name: &str, fallback: usize) -> usize {
    session
        .outputs()
        .iter()
        .position(|o| o.name() == name)
        .unwrap_or(fallback)
}

impl PromptedSegmenter {
    /// Loads the three models and checks their signatures; class names
    /// from `classes`, else the detector's metadata.
    pub fn load(
        models: PromptedModels<'_>,
        classes: &[String],
        score_threshold: f64,
        iou_threshold: f64,
    ) -> Result<Self, OnnxError> {
        let (detector, det_path): (Session, PathBuf) = match models.detector {
            Some(p) => (open_session(p, None)?, p.to_path_buf()),
            None => {
                let name = Path::new(crate::perception::onnx::BUILTIN_NAME);
                (
                    open_session(name, Some(crate::perception::onnx::BUILTIN_MODEL))?,
                    name.to_path_buf(),
                )
            }
        };
        let bad = model_error(&det_path);
        let (det_input, det_w, det_h) = image_input(&detector, &bad)?;
        let det_depth = depth_input(&detector, det_w, det_h, &bad)?;
        let classes = class_names(&detector, classes, &bad)?;
        let nc = classes.len() as i64;
        let o0 = output_shape(&detector, 0);
        let det_nm = match detector.outputs().len() {
            0 => return Err(bad("the model has no output".into())),
            1 => 0,
            _ => {
                let o1 = output_shape(&detector, 1);
                if o1.len() == 4 && o1[1] > 0 {
                    o1[1] as usize
                } else {
                    return Err(bad(format!(
                        "two outputs, the second of shape {o1:?}: expected a detection export (one output [1, 4 + nc, anchors]) or a -seg export ([1, nm, h, w] prototypes)"
                    )));
                }
            }
        };
        let c = 4 + nc + det_nm as i64;
        if o0.len() != 3 || (o0[1] > 0 && o0[2] > 0 && o0[1] != c && o0[2] != c) {
            return Err(bad(format!(
                "output {:?} has shape {o0:?}; expected [1, 4 + {nc} classes{} = {c}, anchors] (do the class names fit the model?)",
                detector.outputs()[0].name(),
                if det_nm > 0 {
                    format!(" + {det_nm} mask coefficients")
                } else {
                    String::new()
                }
            )));
        }

        let decoder = open_session(models.decoder, None)?;
        let bad = model_error(models.decoder);
        let names: Vec<&str> = decoder.inputs().iter().map(|i| i.name()).collect();
        let has = |want: &[&str]| want.iter().all(|w| names.contains(w));
        let is_i64 = |name: &str| element_type(&decoder, name) == Some(TensorElementType::Int64);
        let dec = if has(&SAM_INPUTS) {
            if decoder.outputs().len() < 2 {
                return Err(bad(format!(
                    "a SAM decoder with {} output(s); expected masks and iou_predictions (and low_res_masks)",
                    decoder.outputs().len()
                )));
            }
            let side = input_shape(&decoder, "mask_input");
            DecoderKind::Sam {
                masks: output_index(&decoder, "masks", 0),
                iou: output_index(&decoder, "iou_predictions", 1),
                low_res: decoder
                    .outputs()
                    .iter()
                    .position(|o| o.name() == "low_res_masks"),
                size_i64: is_i64("orig_im_size"),
                mask_side: side.get(3).copied().filter(|&s| s > 0).unwrap_or(256) as usize,
            }
        } else if has(&EFFICIENT_SAM_INPUTS) {
            if decoder.outputs().len() < 2 {
                return Err(bad(format!(
                    "an EfficientSAM decoder with {} output(s); expected masks and iou_predictions",
                    decoder.outputs().len()
                )));
            }
            DecoderKind::EfficientSam {
                masks: output_index(&decoder, "masks", 0),
                iou: output_index(&decoder, "iou_predictions", 1),
                size_i64: is_i64("orig_im_size"),
            }
        } else {
            return Err(bad(format!(
                "decoder inputs {names:?}; expected a box-prompted mask decoder: SAM's ({}) or EfficientSAM's ({})",
                SAM_INPUTS.join(", "),
                EFFICIENT_SAM_INPUTS.join(", ")
            )));
        };

        let encoder = open_session(models.encoder, None)?;
        let bad = model_error(models.encoder);
        let input = encoder
            .inputs()
            .first()
            .ok_or_else(|| bad("the model has no input".into()))?;
        let dims: Vec<i64> = input
            .dtype()
            .tensor_shape()
            .map(|s| s.iter().copied().collect())
            .unwrap_or_default();
        let enc_input = input.name().to_owned();
        let enc = match dec {
            DecoderKind::Sam { mask_side, .. } => match dims.as_slice() {
                [1, 3, h, w] if *h > 0 && h == w => EncoderInput::SamPadded { size: *h as u32 },
                // The prompt frame's side is four times the low-res mask's
                // (1024 and 256 in every SAM export).
                [_, _, 3] => EncoderInput::SamHwc {
                    size: 4 * mask_side as u32,
                },
                _ => {
                    return Err(bad(format!(
                        "input {enc_input:?} has shape {dims:?}; a SAM encoder takes a square [1, 3, S, S] (normalised, padded) or [h, w, 3] (with its preprocessing)"
                    )));
                }
            },
            DecoderKind::EfficientSam { .. } => match dims.as_slice() {
                [1, 3, _, _] => EncoderInput::Frame,
                _ => {
                    return Err(bad(format!(
                        "input {enc_input:?} has shape {dims:?}; an EfficientSAM encoder takes [1, 3, H, W]"
                    )));
                }
            },
        };
        if encoder.outputs().is_empty() {
            return Err(bad("the encoder has no output".into()));
        }
        // Where both state the embedding's shape, they must agree.
        let (emb_out, emb_in) = (
            output_shape(&encoder, 0),
            input_shape(&decoder, "image_embeddings"),
        );
        if emb_out.len() == emb_in.len() {
            if emb_out
                .iter()
                .zip(&emb_in)
                .any(|(a, b)| *a > 0 && *b > 0 && a != b)
            {
                return Err(bad(format!(
                    "the encoder's output has shape {emb_out:?} but the decoder {} takes image_embeddings {emb_in:?}: not a matching pair",
                    models.decoder.display()
                )));
            }
        } else if !emb_out.is_empty() && !emb_in.is_empty() {
            return Err(bad(format!(
                "the encoder's output has shape {emb_out:?} but the decoder {} takes image_embeddings {emb_in:?}: not a matching pair",
                models.decoder.display()
            )));
        }
        Ok(Self {
            detector,
            det_input,
            det_depth,
            det_w,
            det_h,
            det_nm,
            encoder,
            enc_input,
            enc,
            decoder,
            dec,
            classes,
            score_threshold: score_threshold as f32,
            iou_threshold,
            claims: Claims::default(),
        })
    }

    /// The detector's boxes on the frame, best first: (class, score, box in
    /// continuous frame pixels).
    fn boxes(&mut self, frame: &FrameView<'_>) -> Result<Vec<(usize, f32, [f64; 4])>, String> {
        let (w, h) = (frame.width, frame.height);
        let lb = Letterbox::new(w, h, self.det_w, self.det_h);
        let outputs = run_image_model(
            &mut self.detector,
            &self.det_input,
            self.det_depth.as_deref(),
            &lb,
            frame,
        )
        .map_err(|e| match e {
            RunError::DepthSize(n) => {
                format!("a depth buffer of {n} values for a {w}×{h} frame")
            }
            RunError::Backend(e) => format!("detector: {e}"),
        })?;
        let (s0, d0) = outputs[0]
            .try_extract_tensor::<f32>()
            .map_err(|e| format!("detector output 0: {e}"))?;
        let s0: Vec<i64> = s0.iter().copied().collect();
        let cands = candidates(
            (&s0, d0),
            self.classes.len(),
            self.det_nm,
            self.score_threshold,
        )?;
        Ok(nms(cands, self.iou_threshold)
            .into_iter()
            .map(|c| (c.class, c.score, lb.frame_box_f(&c.bx, w, h)))
            .filter(|(_, _, b)| b[2] > b[0] && b[3] > b[1])
            .collect())
    }

    /// The image embedding: the encoder's first output, handed to the
    /// decoder as it is (not copied: a SAM embedding is 4 MB).
    fn encode(&mut self, frame: &FrameView<'_>) -> Result<DynValue, String> {
        let (w, h) = (frame.width, frame.height);
        let tensor = match self.enc {
            EncoderInput::SamPadded { size } => {
                let (data, _) = sam_input(frame.rgb, w, h, size, true);
                let s = size as usize;
                Tensor::from_array(([1usize, 3, s, s], data)).map(|t| t.upcast())
            }
            EncoderInput::SamHwc { size } => {
                let (data, (rw, rh)) = sam_input(frame.rgb, w, h, size, false);
                Tensor::from_array(([rh as usize, rw as usize, 3], data)).map(|t| t.upcast())
            }
            EncoderInput::Frame => {
                let plane = (w * h) as usize;
                let mut data = vec![0f32; 3 * plane];
                for (i, px) in frame.rgb.chunks_exact(3).enumerate().take(plane) {
                    for c in 0..3 {
                        data[c * plane + i] = f32::from(px[c]) / 255.0;
                    }
                }
                Tensor::from_array(([1usize, 3, h as usize, w as usize], data)).map(|t| t.upcast())
            }
        }
        .map_err(|e| format!("encoder input: {e}"))?;
        let outputs = self
            .encoder
            .run(ort::inputs![self.enc_input.as_str() => tensor])
            .map_err(|e| format!("encoder: {e}"))?;
        let (_, embedding) = outputs
            .into_iter()
            .next()
            .ok_or("the encoder gave no output")?;
        embedding
            .try_extract_tensor::<f32>()
            .map_err(|e| format!("encoder output: {e}"))?;
        Ok(embedding)
    }

    fn size_tensor(w: u32, h: u32, as_i64: bool) -> Result<DynTensor, String> {
        if as_i64 {
            Tensor::from_array(([2usize], vec![i64::from(h), i64::from(w)])).map(|t| t.upcast())
        } else {
            Tensor::from_array(([2usize], vec![h as f32, w as f32])).map(|t| t.upcast())
        }
        .map_err(|e| format!("orig_im_size: {e}"))
    }

    /// Each box's mask: the frame pixels (row-major indices) where the
    /// decoder's logits for it are above 0, within the box grown by
    /// [`BOX_MARGIN`].
    fn masks(
        &mut self,
        frame: &FrameView<'_>,
        boxes: &[(usize, f32, [f64; 4])],
        embedding: DynValue,
    ) -> Result<Vec<Vec<u32>>, String> {
        let (w, h) = (frame.width, frame.height);
        let mut out = Vec::with_capacity(boxes.len());
        match self.dec {
            DecoderKind::Sam {
                masks,
                iou,
                low_res,
                size_i64,
                mask_side,
            } => {
                let size = match self.enc {
                    EncoderInput::SamPadded { size } | EncoderInput::SamHwc { size } => size,
                    EncoderInput::Frame => 1024,
                };
                let r = f64::from(size) / f64::from(w.max(h));
                for (_, _, b) in boxes {
                    let coords: Vec<f32> = b.iter().map(|x| (x * r) as f32).collect();
                    let inputs = ort::inputs![
                        "image_embeddings" => embedding.view(),
                        "point_coords" => Tensor::from_array(([1usize, 2, 2], coords))
                            .map_err(|e| format!("point_coords: {e}"))?,
                        "point_labels" => Tensor::from_array(([1usize, 2], vec![2f32, 3.0]))
                            .map_err(|e| format!("point_labels: {e}"))?,
                        "mask_input" => Tensor::from_array((
                            [1usize, 1, mask_side, mask_side],
                            vec![0f32; mask_side * mask_side],
                        ))
                        .map_err(|e| format!("mask_input: {e}"))?,
                        "has_mask_input" => Tensor::from_array(([1usize], vec![0f32]))
                            .map_err(|e| format!("has_mask_input: {e}"))?,
                        "orig_im_size" => Self::size_tensor(w, h, size_i64)?,
                    ];
                    let res = self
                        .decoder
                        .run(inputs)
                        .map_err(|e| format!("mask decoder: {e}"))?;
                    let (si, di) = res[iou]
                        .try_extract_tensor::<f32>()
                        .map_err(|e| format!("iou_predictions: {e}"))?;
                    let k = si.iter().product::<i64>().max(1) as usize;
                    let best = best_of(&di[..k.min(di.len())]);
                    let region = grown(b, w, h);
                    let px = match low_res {
                        Some(lr) => {
                            let (sl, dl) = res[lr]
                                .try_extract_tensor::<f32>()
                                .map_err(|e| format!("low_res_masks: {e}"))?;
                            let (lh, lw) = last_two(sl)?;
                            let plane = lh * lw;
                            let grid = dl
                                .get(best * plane..(best + 1) * plane)
                                .ok_or("low_res_masks is smaller than its shape")?;
                            // Frame pixel centre → encoder frame (×r) →
                            // low-res cell (÷ S/lw), one bilinear step.
                            let to_low = r * lw as f64 / f64::from(size);
                            pixels_where(region, w, |u, v| {
                                bilinear(
                                    grid,
                                    lw,
                                    lh,
                                    (u + 0.5) * to_low - 0.5,
                                    (v + 0.5) * to_low - 0.5,
                                ) > 0.0
                            })
                        }
                        None => {
                            let (sm, dm) = res[masks]
                                .try_extract_tensor::<f32>()
                                .map_err(|e| format!("masks: {e}"))?;
                            let (mh, mw) = last_two(sm)?;
                            if (mh, mw) != (h as usize, w as usize) {
                                return Err(format!(
                                    "the decoder's masks are {mw}×{mh} for a {w}×{h} frame (and it has no low_res_masks output)"
                                ));
                            }
                            let plane = mh * mw;
                            let m = dm
                                .get(best * plane..(best + 1) * plane)
                                .ok_or("masks is smaller than its shape")?;
                            pixels_where(region, w, |u, v| m[v as usize * mw + u as usize] > 0.0)
                        }
                    };
                    out.push(px);
                }
            }
            DecoderKind::EfficientSam {
                masks,
                iou,
                size_i64,
            } => {
                let q = boxes.len();
                let coords: Vec<f32> = boxes
                    .iter()
                    .flat_map(|(_, _, b)| b.iter().map(|&x| x as f32))
                    .collect();
                let labels: Vec<f32> = (0..q).flat_map(|_| [2f32, 3.0]).collect();
                let inputs = ort::inputs![
                    "image_embeddings" => embedding.view(),
                    "batched_point_coords" => Tensor::from_array(([1usize, q, 2, 2], coords))
                        .map_err(|e| format!("batched_point_coords: {e}"))?,
                    "batched_point_labels" => Tensor::from_array(([1usize, q, 2], labels))
                        .map_err(|e| format!("batched_point_labels: {e}"))?,
                    "orig_im_size" => Self::size_tensor(w, h, size_i64)?,
                ];
                let res = self
                    .decoder
                    .run(inputs)
                    .map_err(|e| format!("mask decoder: {e}"))?;
                let (sm, dm) = res[masks]
                    .try_extract_tensor::<f32>()
                    .map_err(|e| format!("masks: {e}"))?;
                let (si, di) = res[iou]
                    .try_extract_tensor::<f32>()
                    .map_err(|e| format!("iou_predictions: {e}"))?;
                if sm.len() != 5 || sm[1] as usize != q || si.len() != 3 || si[1] as usize != q {
                    return Err(format!(
                        "decoder outputs of shapes {:?} and {:?} for {q} boxes; expected masks [1, {q}, k, H, W] and iou_predictions [1, {q}, k]",
                        sm.iter().collect::<Vec<_>>(),
                        si.iter().collect::<Vec<_>>()
                    ));
                }
                let (k, mh, mw) = (sm[2] as usize, sm[3] as usize, sm[4] as usize);
                if (mh, mw) != (h as usize, w as usize) {
                    return Err(format!(
                        "the decoder's masks are {mw}×{mh} for a {w}×{h} frame"
                    ));
                }
                let plane = mh * mw;
                for (j, (_, _, b)) in boxes.iter().enumerate() {
                    let best = best_of(di.get(j * k..(j + 1) * k).ok_or("short iou_predictions")?);
                    let at = (j * k + best) * plane;
                    let m = dm.get(at..at + plane).ok_or("short masks")?;
                    out.push(pixels_where(grown(b, w, h), w, |u, v| {
                        m[v as usize * mw + u as usize] > 0.0
                    }));
                }
            }
        }
        Ok(out)
    }
}

/// The index of the largest value (0 for none).
fn best_of(v: &[f32]) -> usize {
    v.iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map_or(0, |(i, _)| i)
}

fn last_two(shape: &ort::value::Shape) -> Result<(usize, usize), String> {
    let d: Vec<i64> = shape.iter().copied().collect();
    match d.as_slice() {
        [.., h, w] if *h > 0 && *w > 0 => Ok((*h as usize, *w as usize)),
        _ => Err(format!("a mask output of shape {d:?}")),
    }
}

/// The box grown by [`BOX_MARGIN`], as the first column/row in it and one
/// past the last, clamped to the frame.
fn grown(b: &[f64; 4], w: u32, h: u32) -> [u32; 4] {
    let (mx, my) = ((b[2] - b[0]) * BOX_MARGIN, (b[3] - b[1]) * BOX_MARGIN);
    [
        (b[0] - mx).floor().max(0.0) as u32,
        (b[1] - my).floor().max(0.0) as u32,
        ((b[2] + mx).ceil().max(0.0) as u32).min(w),
        ((b[3] + my).ceil().max(0.0) as u32).min(h),
    ]
}

/// The frame pixels of `region` (pixel centres at u + 0.5) where `inside`.
fn pixels_where(region: [u32; 4], width: u32, inside: impl Fn(f64, f64) -> bool) -> Vec<u32> {
    let [u0, v0, u1, v1] = region;
    let mut px = Vec::new();
    for v in v0..v1 {
        for u in u0..u1 {
            if inside(f64::from(u), f64::from(v)) {
                px.push(v * width + u);
            }
        }
    }
    px
}

/// Bilinear sample of a row-major `w × h` grid at (x, y) in cell units
/// (cell centres at integers), clamped at the edges.
fn bilinear(g: &[f32], w: usize, h: usize, x: f64, y: f64) -> f64 {
    let (x, y) = (x.clamp(0.0, (w - 1) as f64), y.clamp(0.0, (h - 1) as f64));
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = (x - x0 as f64, y - y0 as f64);
    let at = |x: usize, y: usize| f64::from(g[y * w + x]);
    let top = at(x0, y0) * (1.0 - fx) + at(x1, y0) * fx;
    let bottom = at(x0, y1) * (1.0 - fx) + at(x1, y1) * fx;
    top * (1.0 - fy) + bottom * fy
}

/// SAM's encoder input for an RGB8 frame: resized (bilinear) so its longer
/// side is `size`; `padded`: normalised by SAM's mean/std, CHW, zero-padded
/// bottom-right to `size × size`; else HWC in 0..255 at the resized size.
/// Returns the data and the resized (w, h).
pub fn sam_input(
    rgb: &[u8],
    width: u32,
    height: u32,
    size: u32,
    padded: bool,
) -> (Vec<f32>, (u32, u32)) {
    let r = f64::from(size) / f64::from(width.max(height));
    let rw = ((f64::from(width) * r + 0.5) as u32).clamp(1, size);
    let rh = ((f64::from(height) * r + 0.5) as u32).clamp(1, size);
    let s = size as usize;
    let mut out = if padded {
        vec![0f32; 3 * s * s]
    } else {
        vec![0f32; 3 * (rw * rh) as usize]
    };
    let (sx, sy) = (
        f64::from(width) / f64::from(rw),
        f64::from(height) / f64::from(rh),
    );
    for y in 0..rh {
        let oy = (f64::from(y) + 0.5) * sy - 0.5;
        for x in 0..rw {
            let ox = (f64::from(x) + 0.5) * sx - 0.5;
            let px = bilinear_rgb(rgb, width, height, ox, oy);
            for (c, &v) in px.iter().enumerate() {
                let value = v as f32;
                if padded {
                    out[c * s * s + y as usize * s + x as usize] =
                        (value - SAM_MEAN[c]) / SAM_STD[c];
                } else {
                    out[(y * rw + x) as usize * 3 + c] = value;
                }
            }
        }
    }
    (out, (rw, rh))
}

impl Segmenter for PromptedSegmenter {
    fn segment(&mut self, frame: &FrameView<'_>) -> Result<Vec<Detection>, SegmentError> {
        let (w, h) = (frame.width, frame.height);
        if frame.rgb.len() != (w * h * 3) as usize || w == 0 || h == 0 {
            return Err(SegmentError::BadFrame {
                width: w,
                height: h,
            });
        }
        let boxes = self.boxes(frame).map_err(SegmentError::Backend)?;
        if boxes.is_empty() {
            return Ok(Vec::new());
        }
        let embedding = self.encode(frame).map_err(SegmentError::Backend)?;
        let masks = self
            .masks(frame, &boxes, embedding)
            .map_err(SegmentError::Backend)?;
        self.claims.reset((w * h) as usize);
        let mut out = Vec::new();
        for ((class, score, _), mut px) in boxes.into_iter().zip(masks) {
            if !self.claims.admit(&mut px) {
                continue;
            }
            out.push(Detection {
                mask: Mask::from_indices(w, h, px),
                label: self.classes[class].clone(),
                score,
            });
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sam_input_resizes_the_longer_side_normalises_and_pads() {
        // A 640 × 480 frame, left half black, right half white, at S = 64.
        let (w, h) = (640u32, 480u32);
        let rgb: Vec<u8> = (0..w * h)
            .flat_map(|i| if i % w < w / 2 { [0u8; 3] } else { [255u8; 3] })
            .collect();
        let (data, (rw, rh)) = sam_input(&rgb, w, h, 64, true);
        assert_eq!((rw, rh), (64, 48), "the longer side is 64");
        assert_eq!(data.len(), 3 * 64 * 64);
        let at = |c: usize, x: usize, y: usize| data[c * 64 * 64 + y * 64 + x];
        assert!(
            (at(0, 5, 5) - (0.0 - 123.675) / 58.395).abs() < 1e-4,
            "black, normalised"
        );
        assert!(
            (at(2, 60, 40) - (255.0 - 103.53) / 57.375).abs() < 1e-4,
            "white, normalised"
        );
        assert_eq!(
            at(1, 10, 50),
            0.0,
            "rows 48.. are padding, zero after normalisation"
        );
        let (hwc, (rw, rh)) = sam_input(&rgb, w, h, 64, false);
        assert_eq!(hwc.len(), (rw * rh * 3) as usize);
        assert_eq!(hwc[(10 * 64 + 60) * 3], 255.0, "HWC in 0..255");
    }

    #[test]
    fn a_prompted_mask_stays_near_its_box() {
        let g = grown(&[100.0, 50.0, 200.0, 150.0], 640, 480);
        assert_eq!(g, [90, 40, 210, 160]);
        let g = grown(&[0.0, 0.0, 640.0, 480.0], 640, 480);
        assert_eq!(g, [0, 0, 640, 480], "clamped to the frame");
        let px = pixels_where([2, 1, 4, 3], 10, |_, _| true);
        assert_eq!(px, vec![12, 13, 22, 23]);
        // Bilinear on a 2 × 1 grid: halfway is the mean.
        assert!((bilinear(&[-1.0, 1.0], 2, 1, 0.5, 0.0)).abs() < 1e-12);
        assert_eq!(bilinear(&[-1.0, 1.0], 2, 1, -3.0, 0.0), -1.0, "clamped");
        assert_eq!(best_of(&[0.2, 0.9, 0.5]), 1);
    }
}
