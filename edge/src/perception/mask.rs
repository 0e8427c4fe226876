//! Binary masks and label maps over one camera image.
//!
//! A [`Mask`] is sparse (the sorted pixel indices it covers, plus its
//! bounding box): objects cover a few thousand of a frame's 307,200 pixels.
//! A [`LabelMap`] is dense: one track ID per pixel, 0 for background — the
//! paper's tracked masks T, whose zero set is the background mask T₀.

/// A set of pixels of a `width × height` image.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Mask {
    pub width: u32,
    pub height: u32,
    /// Row-major pixel indices, sorted, without duplicates.
    pixels: Vec<u32>,
}

impl Mask {
    /// A mask from pixel indices (sorted and de-duplicated here; indices
    /// outside the image are dropped).
    pub fn from_indices(width: u32, height: u32, mut pixels: Vec<u32>) -> Self {
        let n = width * height;
        pixels.retain(|&p| p < n);
        pixels.sort_unstable();
        pixels.dedup();
        Self {
            width,
            height,
            pixels,
        }
    }

    /// The pixels of the axis-aligned rectangle `[u0, u1) × [v0, v1)`.
    pub fn rect(width: u32, height: u32, u0: u32, v0: u32, u1: u32, v1: u32) -> Self {
        let mut px = Vec::new();
        for v in v0..v1.min(height) {
            for u in u0..u1.min(width) {
                px.push(v * width + u);
            }
        }
        Self::from_indices(width, height, px)
    }

    pub fn pixels(&self) -> &[u32] {
        &self.pixels
    }

    /// Number of pixels (the paper's x_s for a detection).
    pub fn area(&self) -> usize {
        self.pixels.len()
    }

    pub fn is_empty(&self) -> bool {
        self.pixels.is_empty()
    }

    /// Pixels shared with `other`.
    pub fn intersection_area(&self, other: &Mask) -> usize {
        let (mut i, mut j, mut n) = (0, 0, 0);
        let (a, b) = (&self.pixels, &other.pixels);
        while i < a.len() && j < b.len() {
            match a[i].cmp(&b[j]) {
                std::cmp::Ordering::Less => i += 1,
                std::cmp::Ordering::Greater => j += 1,
                std::cmp::Ordering::Equal => {
                    n += 1;
                    i += 1;
                    j += 1;
                }
            }
        }
        n
    }

    /// Intersection over union with `other` (0 when both are empty).
    pub fn iou(&self, other: &Mask) -> f64 {
        let inter = self.intersection_area(other);
        let union = self.area() + other.area() - inter;
        if union == 0 {
            0.0
        } else {
            inter as f64 / union as f64
        }
    }

    /// `(u_min, v_min, u_max, v_max)`, inclusive; `None` when empty.
    pub fn bbox(&self) -> Option<(u32, u32, u32, u32)> {
        let w = self.width;
        let mut it = self.pixels.iter().map(|&p| (p % w, p / w));
        let (u, v) = it.next()?;
        Some(it.fold((u, v, u, v), |(a, b, c, d), (u, v)| {
            (a.min(u), b.min(v), c.max(u), d.max(v))
        }))
    }
}

/// One track ID per pixel; 0 is background.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LabelMap {
    pub width: u32,
    pub height: u32,
    labels: Vec<u32>,
}

impl LabelMap {
    /// All background.
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            labels: vec![0; (width * height) as usize],
        }
    }

    /// Back to all background, keeping the allocation.
    pub fn clear(&mut self) {
        self.labels.fill(0);
    }

    pub fn get(&self, pixel: u32) -> u32 {
        self.labels.get(pixel as usize).copied().unwrap_or(0)
    }

    /// Whether `pixel` is background in this map (the paper's T₀ = 1).
    pub fn is_background(&self, pixel: u32) -> bool {
        self.get(pixel) == 0
    }

    /// Labels the pixels of `mask` with `id`, overwriting.
    pub fn paint(&mut self, mask: &Mask, id: u32) {
        for &p in mask.pixels() {
            if let Some(l) = self.labels.get_mut(p as usize) {
                *l = id;
            }
        }
    }

    /// Labels only the background pixels of `mask` with `id`: adding a new
    /// object never takes pixels from an existing track.
    pub fn paint_background(&mut self, mask: &Mask, id: u32) {
        for &p in mask.pixels() {
            if let Some(l) = self.labels.get_mut(p as usize)
                && *l == 0
            {
                *l = id;
            }
        }
    }

    /// Pixels labelled `id`.
    pub fn area_of(&self, id: u32) -> usize {
        self.labels.iter().filter(|&&l| l == id).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_operations() {
        let a = Mask::rect(10, 10, 0, 0, 4, 4);
        let b = Mask::rect(10, 10, 2, 2, 6, 6);
        assert_eq!((a.area(), b.area()), (16, 16));
        assert_eq!(a.intersection_area(&b), 4);
        assert!((a.iou(&b) - 4.0 / 28.0).abs() < 1e-12);
        assert_eq!(a.bbox(), Some((0, 0, 3, 3)));
        let empty = Mask::from_indices(10, 10, vec![]);
        assert_eq!((empty.iou(&empty), empty.bbox()), (0.0, None));
        let m = Mask::from_indices(10, 10, vec![5, 3, 5, 200]);
        assert_eq!(m.pixels(), &[3, 5], "sorted, unique, inside the image");
    }

    #[test]
    fn painting_background_keeps_existing_tracks() {
        let mut map = LabelMap::new(10, 10);
        map.paint(&Mask::rect(10, 10, 0, 0, 4, 4), 1);
        map.paint_background(&Mask::rect(10, 10, 2, 2, 6, 6), 2);
        assert_eq!(map.area_of(1), 16);
        assert_eq!(map.area_of(2), 12);
        assert!(map.is_background(99));
    }
}
