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

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ort::session::Session;
use ort::value::Tensor;

use crate::perception::mask::Mask;
use crate::perception::segment::{Detection, FrameView, SegmentError, Segmenter};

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

/// The library to load: `ORT_DYLIB_PATH`, else the Python package's.
pub fn find_library() -> Result<PathBuf, OnnxError> {
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH") {
        let p = PathBuf::from(p);
        return if p.is_file() {
            Ok(p)
        } else {
            Err(OnnxError::Library(format!(
                "ORT_DYLIB_PATH={} is not a file",
                p.display()
            )))
        };
    }
    let out = std::process::Command::new("python3")
        .args([
            "-c",
            "import os, onnxruntime; print(os.path.join(os.path.dirname(onnxruntime.__file__), 'capi'))",
        ])
        .output()
        .map_err(|e| OnnxError::Library(format!("ORT_DYLIB_PATH is not set and python3 cannot be run ({e})")))?;
    if !out.status.success() {
        return Err(OnnxError::Library(
            "ORT_DYLIB_PATH is not set and python3 has no onnxruntime package".into(),
        ));
    }
    let capi = PathBuf::from(String::from_utf8_lossy(&out.stdout).trim());
    let found = std::fs::read_dir(&capi)
        .ok()
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
                n.starts_with("libonnxruntime.so")
                    || n.starts_with("libonnxruntime.") && n.ends_with(".dylib")
                    || n == "onnxruntime.dll"
            })
        })
        .filter(|p| !p.to_string_lossy().contains("providers"))
        .min();
    found.ok_or_else(|| OnnxError::Library(format!("no libonnxruntime in {}", capi.display())))
}

/// The process's ONNX Runtime environment, loaded once.
fn environment() -> Result<&'static ort::environment::Environment, OnnxError> {
    static ENV: OnceLock<Result<ort::environment::Environment, OnnxError>> = OnceLock::new();
    ENV.get_or_init(|| {
        let lib = find_library()?;
        let builder = ort::init_from(&lib)
            .map_err(|e| OnnxError::Library(format!("{}: {e}", lib.display())))?;
        builder
            .with_name("proact")
            .build()
            .map_err(|e| OnnxError::Library(format!("{}: {e}", lib.display())))
    })
    .as_ref()
    .map_err(Clone::clone)
}

/// Parses Ultralytics' `names` metadata, a Python dict literal such as
/// `{0: 'person', 1: "traffic light"}`, into names by index.
pub fn parse_names(text: &str) -> Option<Vec<String>> {
    let inner = text.trim().strip_prefix('{')?.strip_suffix('}')?;
    let mut out: Vec<(usize, String)> = Vec::new();
    let mut rest = inner.trim();
    while !rest.is_empty() {
        let colon = rest.find(':')?;
        let idx: usize = rest[..colon].trim().parse().ok()?;
        let after = rest[colon + 1..].trim_start();
        let quote = after.chars().next()?;
        if quote != '\'' && quote != '"' {
            return None;
        }
        let end = after[1..].find(quote)? + 1;
        out.push((idx, after[1..end].to_owned()));
        rest = after[end + 1..].trim_start();
        rest = rest.strip_prefix(',').unwrap_or(rest).trim_start();
    }
    out.sort_by_key(|(i, _)| *i);
    out.iter()
        .enumerate()
        .all(|(k, (i, _))| k == *i)
        .then(|| out.into_iter().map(|(_, n)| n).collect())
}

/// Letterbox geometry: input = original × scale + pad.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Letterbox {
    pub scale: f64,
    pub pad_x: f64,
    pub pad_y: f64,
    pub in_w: u32,
    pub in_h: u32,
}

impl Letterbox {
    pub fn new(width: u32, height: u32, in_w: u32, in_h: u32) -> Self {
        let scale = (f64::from(in_w) / f64::from(width)).min(f64::from(in_h) / f64::from(height));
        let (nw, nh) = (
            (f64::from(width) * scale).round(),
            (f64::from(height) * scale).round(),
        );
        Self {
            scale,
            pad_x: ((f64::from(in_w) - nw) / 2.0).floor(),
            pad_y: ((f64::from(in_h) - nh) / 2.0).floor(),
            in_w,
            in_h,
        }
    }

    /// A box in input pixels as frame pixels: the first column and row in
    /// it and one past the last, clamped to the frame.
    pub fn frame_box(&self, bx: &[f64; 4], width: u32, height: u32) -> [u32; 4] {
        let [x0, y0, x1, y1] = self.frame_box_f(bx, width, height);
        [
            x0.floor() as u32,
            y0.floor() as u32,
            (x1.ceil() as u32).min(width),
            (y1.ceil() as u32).min(height),
        ]
    }

    /// A box in input pixels in (continuous) frame pixels, clamped to it.
    pub fn frame_box_f(&self, bx: &[f64; 4], width: u32, height: u32) -> [f64; 4] {
        let (w, h) = (f64::from(width), f64::from(height));
        [
            ((bx[0] - self.pad_x) / self.scale).clamp(0.0, w),
            ((bx[1] - self.pad_y) / self.scale).clamp(0.0, h),
            ((bx[2] - self.pad_x) / self.scale).clamp(0.0, w),
            ((bx[3] - self.pad_y) / self.scale).clamp(0.0, h),
        ]
    }

    /// The model input (NCHW, 0..1) for an RGB8 frame, bilinear resize.
    pub fn input(&self, rgb: &[u8], width: u32, height: u32) -> Vec<f32> {
        let (iw, ih) = (self.in_w as usize, self.in_h as usize);
        let mut out = vec![114.0 / 255.0; 3 * iw * ih];
        for y in 0..ih {
            for x in 0..iw {
                let ox = (x as f64 + 0.5 - self.pad_x) / self.scale - 0.5;
                let oy = (y as f64 + 0.5 - self.pad_y) / self.scale - 0.5;
                if ox < -0.5
                    || oy < -0.5
                    || ox > f64::from(width) - 0.5
                    || oy > f64::from(height) - 0.5
                {
                    continue;
                }
                let px = bilinear_rgb(rgb, width, height, ox, oy);
                for (c, v) in px.iter().enumerate() {
                    out[c * iw * ih + y * iw + x] = (v / 255.0) as f32;
                }
            }
        }
        out
    }

    /// The model's `depth` input (1 × H × W, metres) for a depth frame in
    /// metres with 0 where nothing was measured: at each input pixel the
    /// bilinear mean of the measured frame pixels it reads (weights
    /// renormalised over them), 0 where none is and in the padding. At half
    /// size that is the mean of the measured pixels of each 2 × 2 block, as
    /// scripts/train_segmenter.py's `half_depth`.
    pub fn depth_input(&self, depth: &[f32], width: u32, height: u32) -> Vec<f32> {
        let (iw, ih) = (self.in_w as usize, self.in_h as usize);
        let (w, h) = (width as usize, height as usize);
        let mut out = vec![0.0f32; iw * ih];
        if w == 0 || h == 0 || depth.len() < w * h {
            return out;
        }
        for y in 0..ih {
            for x in 0..iw {
                let ox = (x as f64 + 0.5 - self.pad_x) / self.scale - 0.5;
                let oy = (y as f64 + 0.5 - self.pad_y) / self.scale - 0.5;
                if ox < -0.5 || oy < -0.5 || ox > w as f64 - 0.5 || oy > h as f64 - 0.5 {
                    continue;
                }
                let (cx, cy) = (ox.clamp(0.0, (w - 1) as f64), oy.clamp(0.0, (h - 1) as f64));
                let (x0, y0) = (cx.floor() as usize, cy.floor() as usize);
                let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
                let (fx, fy) = (cx - x0 as f64, cy - y0 as f64);
                let (mut sum, mut weight) = (0.0f64, 0.0f64);
                for (px, py, wt) in [
                    (x0, y0, (1.0 - fx) * (1.0 - fy)),
                    (x1, y0, fx * (1.0 - fy)),
                    (x0, y1, (1.0 - fx) * fy),
                    (x1, y1, fx * fy),
                ] {
                    let d = depth[py * w + px];
                    if d > 0.0 && d.is_finite() && wt > 0.0 {
                        sum += f64::from(d) * wt;
                        weight += wt;
                    }
                }
                if weight > 0.0 {
                    out[y * iw + x] = (sum / weight) as f32;
                }
            }
        }
        out
    }
}

/// The RGB of an RGB8 frame at (x, y) in pixel units (pixel centres at
/// integers), bilinear, clamped to the frame.
pub(crate) fn bilinear_rgb(rgb: &[u8], width: u32, height: u32, x: f64, y: f64) -> [f64; 3] {
    let (x, y) = (
        x.clamp(0.0, f64::from(width - 1)),
        y.clamp(0.0, f64::from(height - 1)),
    );
    let (x0, y0) = (x.floor() as u32, y.floor() as u32);
    let (x1, y1) = ((x0 + 1).min(width - 1), (y0 + 1).min(height - 1));
    let (fx, fy) = (x - f64::from(x0), y - f64::from(y0));
    std::array::from_fn(|c| {
        let at = |u: u32, v: u32| {
            f64::from(
                rgb.get(((v * width + u) * 3) as usize + c)
                    .copied()
                    .unwrap_or(0),
            )
        };
        let top = at(x0, y0) * (1.0 - fx) + at(x1, y0) * fx;
        let bottom = at(x0, y1) * (1.0 - fx) + at(x1, y1) * fx;
        top * (1.0 - fy) + bottom * fy
    })
}

/// One candidate before NMS, in input pixels.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Candidate {
    pub class: usize,
    pub score: f32,
    /// x0, y0, x1, y1 in model-input pixels.
    pub bx: [f64; 4],
    pub coeffs: Vec<f32>,
}

fn box_iou(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let iw = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let ih = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = iw * ih;
    let union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter;
    if union <= 0.0 { 0.0 } else { inter / union }
}

/// The default detection score threshold (`perception.onnx.score_threshold`).
/// Higher than Ultralytics' 0.25 for a reason particular to a tracker: a
/// missed object is seen again a frame later, but a false detection that
/// passes the CMR test becomes a track the planner sorts and the motion
/// planner avoids. On 24 held-back frames the first built-in model's
/// 0.25 → 0.4 cost 0.7 points of recall and removed 9 of 12 false
/// detections (docs/perception.md).
pub const SCORE_THRESHOLD: f64 = 0.4;

/// The share of a mask that masks of higher score may already claim before
/// it is taken for a duplicate of theirs and dropped ([`decode`]).
pub const MASK_OVERLAP: f64 = 0.5;

/// The pixels the masks kept so far in a frame claim, highest score first:
/// a pixel shows one object, so a mask mostly inside masks already kept is
/// a second answer for the same object — another class's peak, another
/// cell along an elongated one whose box the NMS let through, a second box
/// on one object — and is dropped ([`MASK_OVERLAP`]); one that only
/// overlaps keeps the pixels no other mask claimed. Kept by the segmenter
/// and reused frame to frame (only the claimed pixels are cleared).
#[derive(Debug, Default, Clone)]
pub struct Claims {
    claimed: Vec<bool>,
    touched: Vec<u32>,
}

impl Claims {
    /// A new frame of `pixels` pixels.
    pub fn reset(&mut self, pixels: usize) {
        if self.claimed.len() != pixels {
            self.claimed = vec![false; pixels];
        } else {
            for &i in &self.touched {
                self.claimed[i as usize] = false;
            }
        }
        self.touched.clear();
    }

    /// Keeps `px` (sorted or not) as the next mask unless it is a
    /// duplicate: false, and nothing claimed, for an empty mask or one
    /// whose [`MASK_OVERLAP`] share is claimed already; otherwise the
    /// claimed pixels are removed from `px` and the rest claimed.
    pub fn admit(&mut self, px: &mut Vec<u32>) -> bool {
        px.retain(|&i| (i as usize) < self.claimed.len());
        let taken = px.iter().filter(|&&i| self.claimed[i as usize]).count();
        if px.is_empty() || taken as f64 >= MASK_OVERLAP * px.len() as f64 {
            return false;
        }
        px.retain(|&i| !self.claimed[i as usize]);
        for &i in px.iter() {
            self.claimed[i as usize] = true;
        }
        self.touched.extend_from_slice(px);
        true
    }
}

/// Per-class non-maximum suppression; highest score first.
pub(crate) fn nms(mut c: Vec<Candidate>, iou: f64) -> Vec<Candidate> {
    c.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut keep: Vec<Candidate> = Vec::new();
    for cand in c {
        if keep
            .iter()
            .all(|k| k.class != cand.class || box_iou(&k.bx, &cand.bx) <= iou)
        {
            keep.push(cand);
        }
    }
    keep
}

/// The boxes of a YOLO detection output, `[1, 4 + nc + nm, n]` or
/// transposed (nm = 0 for a detection export), above `score_threshold`.
pub(crate) fn candidates(
    out0: (&[i64], &[f32]),
    nc: usize,
    nm: usize,
    score_threshold: f32,
) -> Result<Vec<Candidate>, String> {
    let (s0, d0) = out0;
    let c = 4 + nc + nm;
    if s0.len() != 3 || s0[0] != 1 {
        return Err(format!(
            "detection output has shape {s0:?}, expected [1, 4+nc+nm, anchors]"
        ));
    }
    let (channels_first, n) = if s0[1] as usize == c {
        (true, s0[2] as usize)
    } else if s0[2] as usize == c {
        (false, s0[1] as usize)
    } else {
        return Err(format!(
            "detection output has shape {s0:?}: neither dimension is 4 + {nc} classes + {nm} mask coefficients = {c}"
        ));
    };
    if d0.len() != c * n {
        return Err("output data does not match its shape".into());
    }
    let at = |ch: usize, i: usize| {
        if channels_first {
            d0[ch * n + i]
        } else {
            d0[i * c + ch]
        }
    };
    let mut cands = Vec::new();
    for i in 0..n {
        let (class, score) = (0..nc)
            .map(|k| (k, at(4 + k, i)))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((0, 0.0));
        if score < score_threshold {
            continue;
        }
        let (cx, cy, w, h) = (
            f64::from(at(0, i)),
            f64::from(at(1, i)),
            f64::from(at(2, i)),
            f64::from(at(3, i)),
        );
        cands.push(Candidate {
            class,
            score,
            bx: [cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0],
            coeffs: (0..nm).map(|k| at(4 + nc + k, i)).collect(),
        });
    }
    Ok(cands)
}

/// Decodes raw YOLO-seg outputs into detections on the original frame.
/// `out0` has shape `[1, c, n]` or `[1, n, c]` with c = 4 + nc + nm;
/// `protos` `[1, nm, ph, pw]`.
#[allow(clippy::too_many_arguments)]
pub fn decode(
    out0: (&[i64], &[f32]),
    protos: (&[i64], &[f32]),
    classes: &[String],
    lb: &Letterbox,
    width: u32,
    height: u32,
    score_threshold: f32,
    iou_threshold: f64,
    claims: &mut Claims,
) -> Result<Vec<Detection>, String> {
    let (sp, dp) = protos;
    if sp.len() != 4 || sp[0] != 1 {
        return Err(format!(
            "prototype output has shape {sp:?}, expected [1, nm, h, w]"
        ));
    }
    let (nm, ph, pw) = (sp[1] as usize, sp[2] as usize, sp[3] as usize);
    if dp.len() != nm * ph * pw {
        return Err("output data does not match its shape".into());
    }
    let cands = candidates(out0, classes.len(), nm, score_threshold)?;
    let stride_x = f64::from(lb.in_w) / pw as f64;
    let stride_y = f64::from(lb.in_h) / ph as f64;
    let mut out = Vec::new();
    claims.reset(width as usize * height as usize);
    for cand in nms(cands, iou_threshold) {
        let [u0, v0, u1, v1] = lb.frame_box(&cand.bx, width, height);
        // The mask's logits on the prototype grid first (bilinear
        // interpolation is linear: interpolating Σ c·P is Σ c·(interpolated
        // P)), over the cells the box touches and one beyond.
        let gx = |px: f64| (px / stride_x - 0.5).clamp(0.0, (pw - 1) as f64);
        let gy = |py: f64| (py / stride_y - 0.5).clamp(0.0, (ph - 1) as f64);
        let (cx0, cx1) = (
            gx(cand.bx[0]).floor() as usize,
            ((gx(cand.bx[2]).floor() as usize) + 1).min(pw - 1),
        );
        let (cy0, cy1) = (
            gy(cand.bx[1]).floor() as usize,
            ((gy(cand.bx[3]).floor() as usize) + 1).min(ph - 1),
        );
        let cw = cx1 - cx0 + 1;
        let mut grid = vec![0f64; cw * (cy1 - cy0 + 1)];
        for (k, &co) in cand.coeffs.iter().enumerate() {
            let co = f64::from(co);
            for y in cy0..=cy1 {
                let row = &dp[k * ph * pw + y * pw..k * ph * pw + y * pw + pw];
                let out = &mut grid[(y - cy0) * cw..(y - cy0 + 1) * cw];
                for (o, &p) in out.iter_mut().zip(&row[cx0..=cx1]) {
                    *o += co * f64::from(p);
                }
            }
        }
        let logit = |px: f64, py: f64| -> f64 {
            // Bilinear on the prototype grid (cell centres at (i + 0.5) × stride).
            let (x, y) = (gx(px), gy(py));
            let (x0, y0) = (x.floor() as usize, y.floor() as usize);
            let (x1, y1) = ((x0 + 1).min(pw - 1), (y0 + 1).min(ph - 1));
            let (fx, fy) = (x - x0 as f64, y - y0 as f64);
            let g = |x: usize, y: usize| {
                grid[(y.clamp(cy0, cy1) - cy0) * cw + (x.clamp(cx0, cx1) - cx0)]
            };
            let top = g(x0, y0) * (1.0 - fx) + g(x1, y0) * fx;
            let bottom = g(x0, y1) * (1.0 - fx) + g(x1, y1) * fx;
            top * (1.0 - fy) + bottom * fy
        };
        let mut px = Vec::new();
        for v in v0..v1 {
            for u in u0..u1 {
                let ix = (f64::from(u) + 0.5) * lb.scale + lb.pad_x;
                let iy = (f64::from(v) + 0.5) * lb.scale + lb.pad_y;
                if ix < cand.bx[0] || ix > cand.bx[2] || iy < cand.bx[1] || iy > cand.bx[3] {
                    continue;
                }
                // σ(x) > 0.5 ⇔ x > 0.
                if logit(ix, iy) > 0.0 {
                    px.push(v * width + u);
                }
            }
        }
        if !claims.admit(&mut px) {
            continue;
        }
        out.push(Detection {
            mask: Mask::from_indices(width, height, px),
            label: classes[cand.class].clone(),
            score: cand.score,
        });
    }
    Ok(out)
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

/// The segmenter ProAct ships (`perception.onnx.model = ""`): trained on
/// `proact dataset` frames by scripts/train_segmenter.py, its training
/// command, data seed and validation scores in `edge/models/proact-seg.json`
/// (docs/perception.md, "A learned segmenter"). Built into the binary, so
/// it needs no file at run time.
pub const BUILTIN_MODEL: &[u8] = include_bytes!("../../models/proact-seg.onnx");

/// What `perception.onnx.model` names when it is empty.
pub const BUILTIN_NAME: &str = "<built-in proact-seg>";

/// Opens an ONNX Runtime session (one intra-op thread: the estimator
/// shares the edge's cores) on the model file `path`, or on `bytes` named
/// `path` in errors.
pub(crate) fn open_session(path: &Path, bytes: Option<&[u8]>) -> Result<Session, OnnxError> {
    if bytes.is_none() && !path.is_file() {
        return Err(OnnxError::Model {
            path: path.to_path_buf(),
            message: "no such file".into(),
        });
    }
    let env = environment()?;
    let builder = Session::builder(env)
        .and_then(|b| b.with_intra_threads(1).map_err(Into::into))
        .map_err(|e| OnnxError::Model {
            path: path.to_path_buf(),
            message: format!("ONNX Runtime cannot open a session: {e}"),
        })?;
    let mut builder = builder;
    match bytes {
        Some(b) => builder.commit_from_memory(b),
        None => builder.commit_from_file(path),
    }
    .map_err(|e| OnnxError::Model {
        path: path.to_path_buf(),
        message: format!("ONNX Runtime cannot load it: {e}"),
    })
}

/// A session's fixed `[1, 3, H, W]` image input: its name and (H, W).
pub(crate) fn image_input(
    session: &Session,
    bad: &dyn Fn(String) -> OnnxError,
) -> Result<(String, u32, u32), OnnxError> {
    let input = session
        .inputs()
        .first()
        .ok_or_else(|| bad("the model has no input".into()))?;
    let shape = input
        .dtype()
        .tensor_shape()
        .ok_or_else(|| bad("the input is not a tensor".into()))?;
    let dims: Vec<i64> = shape.iter().copied().collect();
    if dims.len() != 4 || dims[1] != 3 || dims[2] <= 0 || dims[3] <= 0 {
        return Err(bad(format!(
            "input {:?} has shape {dims:?}; expected a fixed [1, 3, H, W] (export with a fixed imgsz)",
            input.name()
        )));
    }
    Ok((input.name().to_owned(), dims[3] as u32, dims[2] as u32))
}

/// A second input, which must be an RGB-D model's `depth` `[1, 1, H, W]`
/// at the image input's size: its name, or `None` for an RGB model.
pub(crate) fn depth_input(
    session: &Session,
    in_w: u32,
    in_h: u32,
    bad: &dyn Fn(String) -> OnnxError,
) -> Result<Option<String>, OnnxError> {
    let inputs = session.inputs();
    if inputs.len() > 2 {
        return Err(bad(format!(
            "{} inputs; expected the image and at most a `depth` input",
            inputs.len()
        )));
    }
    let Some(input) = inputs.get(1) else {
        return Ok(None);
    };
    let dims: Vec<i64> = input
        .dtype()
        .tensor_shape()
        .map(|s| s.iter().copied().collect())
        .unwrap_or_default();
    let want = [1, 1, i64::from(in_h), i64::from(in_w)];
    if input.name() != "depth" || dims != want {
        return Err(bad(format!(
            "second input {:?} of shape {dims:?}; expected `depth` of shape {want:?} (metres) or none",
            input.name()
        )));
    }
    Ok(Some(input.name().to_owned()))
}

/// Class names: `classes` where configured, else the model's Ultralytics
/// `names` metadata.
pub(crate) fn class_names(
    session: &Session,
    classes: &[String],
    bad: &dyn Fn(String) -> OnnxError,
) -> Result<Vec<String>, OnnxError> {
    if !classes.is_empty() {
        return Ok(classes.to_vec());
    }
    let meta = session
        .metadata()
        .map_err(|e| bad(format!("no metadata: {e}")))?;
    let names = meta
        .custom("names")
        .ok_or_else(|| bad("no `names` metadata; set perception.onnx.classes".into()))?;
    parse_names(&names).ok_or_else(|| bad(format!("cannot read the `names` metadata {names:?}")))
}

/// A session output's shape as the model states it (-1 where dynamic;
/// empty where unknown).
pub(crate) fn output_shape(session: &Session, i: usize) -> Vec<i64> {
    session
        .outputs()
        .get(i)
        .and_then(|o| {
            o.dtype()
                .tensor_shape()
                .map(|s| s.iter().copied().collect())
        })
        .unwrap_or_default()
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
        let data = lb.input(frame.rgb, w, h);
        let (iw, ih) = (self.in_w as usize, self.in_h as usize);
        let tensor = Tensor::from_array(([1usize, 3, ih, iw], data))
            .map_err(|e| SegmentError::Backend(format!("input tensor: {e}")))?;
        let outputs = match &self.depth_input {
            None => self
                .session
                .run(ort::inputs![self.input.as_str() => tensor]),
            Some(name) => {
                if frame.depth.len() != (w * h) as usize {
                    return Err(SegmentError::BadFrame {
                        width: w,
                        height: h,
                    });
                }
                let depth =
                    Tensor::from_array(([1usize, 1, ih, iw], lb.depth_input(frame.depth, w, h)))
                        .map_err(|e| SegmentError::Backend(format!("depth tensor: {e}")))?;
                self.session.run(ort::inputs![
                    self.input.as_str() => tensor,
                    name.as_str() => depth
                ])
            }
        }
        .map_err(|e| SegmentError::Backend(format!("ONNX Runtime: {e}")))?;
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
    fn names_metadata() {
        assert_eq!(
            parse_names("{0: 'person', 1: \"traffic light\", 2: 'a:b'}"),
            Some(vec!["person".into(), "traffic light".into(), "a:b".into()])
        );
        assert_eq!(parse_names("{}"), Some(vec![]));
        assert_eq!(parse_names("[0, 1]"), None);
        assert_eq!(parse_names("{0: 'a', 2: 'b'}"), None, "gaps");
    }

    #[test]
    fn depth_is_letterboxed_over_the_measured_pixels_only() {
        // Half size: the mean of the measured pixels of each 2 × 2 block.
        let (w, h) = (8u32, 4u32);
        let mut depth = vec![1.0f32; (w * h) as usize];
        depth[0] = 0.0; // block (0, 0): 1, 1, 1 measured
        depth[2] = 2.0; // block (1, 0): 2, 1, 1, 1
        for i in [4, 5, 12, 13] {
            depth[i] = 0.0; // block (2, 0): nothing measured
        }
        let lb = Letterbox::new(w, h, 4, 2);
        let d = lb.depth_input(&depth, w, h);
        assert_eq!(d.len(), 8);
        assert!((d[0] - 1.0).abs() < 1e-6, "{d:?}");
        assert!((d[1] - 1.25).abs() < 1e-6, "{d:?}");
        assert_eq!(d[2], 0.0, "{d:?}");
        assert!((d[3] - 1.0).abs() < 1e-6 && (d[4] - 1.0).abs() < 1e-6);
        // Padding rows (a 4 × 4 input for the 8 × 4 frame: 1 row each side).
        let lb = Letterbox::new(w, h, 4, 4);
        let d = lb.depth_input(&vec![1.5; (w * h) as usize], w, h);
        assert_eq!(&d[0..4], &[0.0; 4]);
        assert_eq!(&d[12..16], &[0.0; 4]);
        assert!(d[4..12].iter().all(|&v| (v - 1.5).abs() < 1e-6), "{d:?}");
    }

    #[test]
    fn letterbox_geometry() {
        let lb = Letterbox::new(640, 480, 640, 640);
        assert_eq!((lb.scale, lb.pad_x, lb.pad_y), (1.0, 0.0, 80.0));
        let lb = Letterbox::new(640, 480, 64, 64);
        assert!((lb.scale - 0.1).abs() < 1e-12);
        assert_eq!((lb.pad_x, lb.pad_y), (0.0, 8.0));
        let rgb = vec![255u8; 640 * 480 * 3];
        let input = lb.input(&rgb, 640, 480);
        assert_eq!(input.len(), 3 * 64 * 64);
        assert!((input[0] - 114.0 / 255.0).abs() < 1e-6, "padding is grey");
        assert!(
            (input[20 * 64 + 10] - 1.0).abs() < 1e-6,
            "the image is white"
        );
    }

    #[test]
    fn a_mask_mostly_inside_a_better_one_is_a_duplicate() {
        // Two classes, one prototype (1 everywhere: a mask fills its box).
        let classes = vec!["cube".to_owned(), "mug".to_owned()];
        let n = 4;
        let c = 4 + 2 + 1;
        let mut d0 = vec![0f32; c * n];
        let set = |d: &mut Vec<f32>, i: usize, v: [f32; 7]| {
            for (ch, x) in v.iter().enumerate() {
                d[ch * n + i] = *x;
            }
        };
        // A cube, and a mug answer at the same place (box NMS is per class).
        set(&mut d0, 0, [16.0, 16.0, 8.0, 8.0, 0.9, 0.0, 1.0]);
        set(&mut d0, 1, [16.0, 16.0, 8.0, 8.0, 0.0, 0.6, 1.0]);
        // A long box and, inside it, a short one of the same class whose box
        // IoU (0.25) the box NMS lets through.
        set(&mut d0, 2, [40.0, 48.0, 32.0, 8.0, 0.8, 0.0, 1.0]);
        set(&mut d0, 3, [36.0, 48.0, 8.0, 8.0, 0.7, 0.0, 1.0]);
        let protos = vec![1f32; 16 * 16];
        let lb = Letterbox::new(64, 64, 64, 64);
        // One claim buffer for every frame, as the segmenter keeps it: a
        // frame's claims must not leak into the next.
        let mut claims = Claims::default();
        let mut run = |d0: &[f32]| {
            decode(
                (&[1, c as i64, n as i64], d0),
                (&[1, 1, 16, 16], &protos),
                &classes,
                &lb,
                64,
                64,
                0.25,
                0.5,
                &mut claims,
            )
            .expect("decodes")
        };
        let dets = run(&d0);
        let got: Vec<(&str, f32)> = dets.iter().map(|d| (d.label.as_str(), d.score)).collect();
        assert_eq!(got, vec![("cube", 0.9), ("cube", 0.8)], "{dets:?}");
        // Half inside a better mask or less: kept, without the shared pixels.
        set(&mut d0, 3, [58.0, 48.0, 8.0, 8.0, 0.7, 0.0, 1.0]);
        let dets = run(&d0);
        assert_eq!(dets.len(), 3, "{dets:?}");
        assert_eq!(
            dets[2].mask.area(),
            8 * 6,
            "columns 54..56 are the long box's"
        );
    }

    #[test]
    fn decoding_nms_and_masks_without_a_runtime() {
        // One class, two overlapping boxes and one apart; one prototype.
        let classes = vec!["cube".to_owned()];
        let n = 3;
        let c = 4 + 1 + 1;
        let mut d0 = vec![0f32; c * n];
        let set = |d: &mut Vec<f32>, i: usize, v: [f32; 6]| {
            for (ch, x) in v.iter().enumerate() {
                d[ch * n + i] = *x;
            }
        };
        set(&mut d0, 0, [16.0, 16.0, 8.0, 8.0, 0.9, 1.0]);
        set(&mut d0, 1, [17.0, 16.0, 8.0, 8.0, 0.5, 1.0]);
        set(&mut d0, 2, [48.0, 48.0, 8.0, 8.0, 0.4, 1.0]);
        let protos = vec![1f32; 16 * 16];
        let lb = Letterbox::new(64, 64, 64, 64);
        let dets = decode(
            (&[1, c as i64, n as i64], &d0),
            (&[1, 1, 16, 16], &protos),
            &classes,
            &lb,
            64,
            64,
            0.25,
            0.5,
            &mut Claims::default(),
        )
        .expect("decodes");
        assert_eq!(dets.len(), 2, "the overlapping box is suppressed");
        assert_eq!(dets[0].score, 0.9);
        assert_eq!(dets[0].mask.area(), 64, "the mask fills the 8 × 8 box");
        assert_eq!(dets[0].mask.bbox(), Some((12, 12, 19, 19)));
        // Transposed layout gives the same.
        let mut t = vec![0f32; c * n];
        for i in 0..n {
            for ch in 0..c {
                t[i * c + ch] = d0[ch * n + i];
            }
        }
        let again = decode(
            (&[1, n as i64, c as i64], &t),
            (&[1, 1, 16, 16], &protos),
            &classes,
            &lb,
            64,
            64,
            0.25,
            0.5,
            &mut Claims::default(),
        )
        .expect("decodes");
        assert_eq!(again, dets);
        let err = decode(
            (&[1, 7, 3], &[0.0; 21]),
            (&[1, 1, 16, 16], &protos),
            &classes,
            &lb,
            64,
            64,
            0.25,
            0.5,
            &mut Claims::default(),
        )
        .expect_err("wrong channel count");
        assert!(err.contains("4 + 1 classes + 1 mask coefficients"), "{err}");
    }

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
