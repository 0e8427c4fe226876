//! The augmented image (paper §III-B): the camera's RGB frame with each
//! tracked object's outline and ID number drawn on it, so that a VLM can
//! name objects by ID. Encoded as JPEG or PNG for the wire and the prompt.

use image::codecs::jpeg::JpegEncoder;
use image::codecs::png::PngEncoder;
use image::{ExtendedColorType, ImageEncoder};

use crate::perception::mask::Mask;

/// Distinct, saturated outline colours, cycled by ID.
const PALETTE: [[u8; 3]; 8] = [
    [255, 0, 255],
    [0, 255, 255],
    [255, 128, 0],
    [0, 255, 0],
    [255, 255, 0],
    [255, 0, 0],
    [0, 128, 255],
    [255, 255, 255],
];

/// 5 × 7 bitmaps of the digits 0–9, one row per byte (bit 4 leftmost).
const DIGITS: [[u8; 7]; 10] = [
    [0x0e, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0e],
    [0x04, 0x0c, 0x04, 0x04, 0x04, 0x04, 0x0e],
    [0x0e, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1f],
    [0x1f, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0e],
    [0x02, 0x06, 0x0a, 0x12, 0x1f, 0x02, 0x02],
    [0x1f, 0x10, 0x1e, 0x01, 0x01, 0x11, 0x0e],
    [0x06, 0x08, 0x10, 0x1e, 0x11, 0x11, 0x0e],
    [0x1f, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
    [0x0e, 0x11, 0x11, 0x0e, 0x11, 0x11, 0x0e],
    [0x0e, 0x11, 0x11, 0x0f, 0x01, 0x02, 0x0c],
];

/// Glyph scale: 5 × 7 digits become 15 × 21 pixels, legible to a VLM.
const SCALE: u32 = 3;

/// Outline colour of an ID.
pub fn color_of(id: u32) -> [u8; 3] {
    PALETTE[(id as usize).wrapping_sub(1) % PALETTE.len()]
}

/// Draws `mask`'s outline (2 px) in `color` onto `rgb` (row-major RGB8).
pub fn draw_outline(rgb: &mut [u8], mask: &Mask, color: [u8; 3]) {
    let (w, h) = (mask.width as i64, mask.height as i64);
    let px = mask.pixels();
    let contains = |u: i64, v: i64| {
        u >= 0 && v >= 0 && u < w && v < h && px.binary_search(&((v * w + u) as u32)).is_ok()
    };
    for &p in px {
        let (u, v) = (i64::from(p) % w, i64::from(p) / w);
        let edge = [(-1, 0), (1, 0), (0, -1), (0, 1)]
            .iter()
            .any(|(du, dv)| !contains(u + du, v + dv));
        if !edge {
            continue;
        }
        // Thicken outwards by one pixel.
        for (du, dv) in [(0, 0), (-1, 0), (1, 0), (0, -1), (0, 1)] {
            let (x, y) = (u + du, v + dv);
            if x >= 0 && y >= 0 && x < w && y < h {
                let i = ((y * w + x) * 3) as usize;
                if let Some(dst) = rgb.get_mut(i..i + 3) {
                    dst.copy_from_slice(&color);
                }
            }
        }
    }
}

/// Draws the decimal `id` centred at `(cu, cv)`: white digits on a black
/// box with a border in the outline colour.
pub fn draw_id(rgb: &mut [u8], width: u32, height: u32, cu: f64, cv: f64, id: u32, color: [u8; 3]) {
    let text = id.to_string();
    let n = text.len() as u32;
    let (gw, gh) = (5 * SCALE, 7 * SCALE);
    let pad = 2;
    let bw = n * gw + (n - 1) * SCALE + 2 * pad;
    let bh = gh + 2 * pad;
    let u0 = (cu - f64::from(bw) / 2.0)
        .round()
        .clamp(0.0, f64::from(width.saturating_sub(bw))) as u32;
    let v0 = (cv - f64::from(bh) / 2.0)
        .round()
        .clamp(0.0, f64::from(height.saturating_sub(bh))) as u32;
    let mut put = |x: u32, y: u32, c: [u8; 3]| {
        if x < width && y < height {
            let i = ((y * width + x) * 3) as usize;
            if let Some(dst) = rgb.get_mut(i..i + 3) {
                dst.copy_from_slice(&c);
            }
        }
    };
    for y in 0..bh {
        for x in 0..bw {
            let border = x == 0 || y == 0 || x == bw - 1 || y == bh - 1;
            put(u0 + x, v0 + y, if border { color } else { [0, 0, 0] });
        }
    }
    for (k, ch) in text.bytes().enumerate() {
        let glyph = DIGITS[usize::from(ch - b'0')];
        let gx = u0 + pad + k as u32 * (gw + SCALE);
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..5u32 {
                if bits & (0x10 >> col) == 0 {
                    continue;
                }
                for sy in 0..SCALE {
                    for sx in 0..SCALE {
                        put(
                            gx + col * SCALE + sx,
                            v0 + pad + row as u32 * SCALE + sy,
                            [255, 255, 255],
                        );
                    }
                }
            }
        }
    }
}

/// The augmented image: a copy of `rgb` with every `(id, mask)` outlined
/// and numbered at its mask's centre.
pub fn augment(rgb: &[u8], width: u32, height: u32, objects: &[(u32, &Mask)]) -> Vec<u8> {
    let mut out = rgb.to_vec();
    for (id, mask) in objects {
        draw_outline(&mut out, mask, color_of(*id));
    }
    for (id, mask) in objects {
        if mask.is_empty() {
            continue;
        }
        let n = mask.area() as f64;
        let (su, sv) = mask.pixels().iter().fold((0.0, 0.0), |(a, b), &p| {
            (a + f64::from(p % width), b + f64::from(p / width))
        });
        draw_id(&mut out, width, height, su / n, sv / n, *id, color_of(*id));
    }
    out
}

/// Image encodings on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    Jpeg { quality: u8 },
    Png,
}

impl Encoding {
    /// The MIME type (Zenoh encoding and the prompt's data URL).
    pub fn mime(self) -> &'static str {
        match self {
            Encoding::Jpeg { .. } => "image/jpeg",
            Encoding::Png => "image/png",
        }
    }
}

/// Encodes an RGB8 image.
pub fn encode(
    rgb: &[u8],
    width: u32,
    height: u32,
    encoding: Encoding,
) -> Result<Vec<u8>, image::ImageError> {
    let mut out = Vec::new();
    match encoding {
        Encoding::Jpeg { quality } => {
            JpegEncoder::new_with_quality(&mut out, quality.clamp(1, 100)).write_image(
                rgb,
                width,
                height,
                ExtendedColorType::Rgb8,
            )?;
        }
        Encoding::Png => {
            PngEncoder::new(&mut out).write_image(rgb, width, height, ExtendedColorType::Rgb8)?;
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outlines_and_numbers_are_drawn_where_the_mask_is() {
        let (w, h) = (80u32, 60u32);
        let rgb = vec![100u8; (w * h * 3) as usize];
        let m = Mask::rect(w, h, 10, 10, 70, 50);
        let out = augment(&rgb, w, h, &[(12, &m)]);
        let at = |u: u32, v: u32| {
            let i = ((v * w + u) * 3) as usize;
            [out[i], out[i + 1], out[i + 2]]
        };
        assert_eq!(at(10, 30), color_of(12), "outline on the mask's edge");
        assert_eq!(at(3, 3), [100, 100, 100], "untouched far away");
        assert_eq!(at(15, 15), [100, 100, 100], "the inside is untouched");
        // The centre holds the number: white glyph pixels and black box.
        let mut white = 0;
        for v in 20..40 {
            for u in 20..50 {
                if at(u, v) == [255, 255, 255] {
                    white += 1;
                }
            }
        }
        assert!(white > 50, "digits drawn: {white}");
    }

    #[test]
    fn images_encode_and_decode() {
        let (w, h) = (32u32, 24u32);
        let rgb: Vec<u8> = (0..w * h * 3).map(|i| (i % 251) as u8).collect();
        let png = encode(&rgb, w, h, Encoding::Png).expect("png");
        let back = image::load_from_memory(&png).expect("decodes").to_rgb8();
        assert_eq!(back.as_raw(), &rgb);
        let jpg = encode(&rgb, w, h, Encoding::Jpeg { quality: 80 }).expect("jpeg");
        assert_eq!(&jpg[..2], &[0xff, 0xd8]);
        assert_eq!(image::load_from_memory(&jpg).expect("decodes").width(), w);
    }
}
