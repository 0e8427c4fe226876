//! Letterboxing a frame into a model's fixed input: the image (NCHW, 0..1,
//! grey padding) and an RGB-D model's depth (metres, 0 where nothing was
//! measured), and mapping boxes back to frame pixels.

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

#[cfg(test)]
mod tests {
    use super::*;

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
}
