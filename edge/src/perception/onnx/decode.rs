//! Decoding YOLO outputs: candidate boxes, per-class NMS, masks from the
//! prototypes, and the pixel claims that drop a second answer for one
//! object.

use crate::perception::mask::Mask;
use crate::perception::segment::Detection;

use super::Letterbox;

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

#[cfg(test)]
mod tests {
    use super::*;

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
}
