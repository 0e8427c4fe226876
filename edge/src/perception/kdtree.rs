//! A static 3-D k-d tree for nearest-neighbour queries: ICP's
//! correspondence search against points sampled from an object's CAD mesh.
//!
//! Built once per object model (a few thousand points), queried thousands of
//! times per ICP iteration. The tree is implicit: the points are reordered so
//! that each range's median is its splitting node, with the split axis (the
//! axis of largest spread) stored beside it; ranges of at most `LEAF`
//! points are scanned linearly. A query may start from a known upper bound
//! (the previous iteration's correspondence), which prunes most of the tree.

use nalgebra::Point3;

/// Ranges this small are scanned instead of split.
const LEAF: usize = 8;

/// A k-d tree over a fixed set of points.
#[derive(Debug, Clone)]
pub struct KdTree {
    /// The points, reordered into tree order.
    points: Vec<[f64; 3]>,
    /// Index of each tree-order point in the caller's original order.
    original: Vec<u32>,
    /// Split axis of the node at each position (meaningful at range medians).
    axis: Vec<u8>,
}

impl KdTree {
    pub fn new(points: &[Point3<f64>]) -> Self {
        let mut order: Vec<(u32, [f64; 3])> = points
            .iter()
            .enumerate()
            .map(|(i, p)| (i as u32, [p.x, p.y, p.z]))
            .collect();
        let mut axis = vec![0u8; order.len()];
        build(&mut order, &mut axis);
        Self {
            points: order.iter().map(|(_, p)| *p).collect(),
            original: order.iter().map(|(i, _)| *i).collect(),
            axis,
        }
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The nearest point to `q`: its index in the original order and the
    /// squared distance. `None` only for an empty tree.
    pub fn nearest(&self, q: &Point3<f64>) -> Option<(usize, f64)> {
        self.nearest_within(q, f64::INFINITY)
    }

    /// The nearest point strictly closer than `sqrt(bound2)`, if any. A tight
    /// bound (a point known to be near) makes the query much cheaper.
    pub fn nearest_within(&self, q: &Point3<f64>, bound2: f64) -> Option<(usize, f64)> {
        let q = [q.x, q.y, q.z];
        let mut best = (usize::MAX, bound2);
        self.search(&q, 0, self.points.len(), &mut best);
        (best.0 != usize::MAX).then(|| (self.original[best.0] as usize, best.1))
    }

    fn search(&self, q: &[f64; 3], lo: usize, hi: usize, best: &mut (usize, f64)) {
        if hi - lo <= LEAF {
            for i in lo..hi {
                let d = dist2(q, &self.points[i]);
                if d < best.1 {
                    *best = (i, d);
                }
            }
            return;
        }
        let mid = lo + (hi - lo) / 2;
        let a = usize::from(self.axis[mid]);
        let p = &self.points[mid];
        let d = dist2(q, p);
        if d < best.1 {
            *best = (mid, d);
        }
        let diff = q[a] - p[a];
        let (near, far) = if diff < 0.0 {
            ((lo, mid), (mid + 1, hi))
        } else {
            ((mid + 1, hi), (lo, mid))
        };
        self.search(q, near.0, near.1, best);
        if diff * diff < best.1 {
            self.search(q, far.0, far.1, best);
        }
    }
}

fn dist2(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    let (x, y, z) = (a[0] - b[0], a[1] - b[1], a[2] - b[2]);
    x * x + y * y + z * z
}

fn build(points: &mut [(u32, [f64; 3])], axis: &mut [u8]) {
    let n = points.len();
    if n <= LEAF {
        return;
    }
    // Split on the axis of largest spread.
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for (_, p) in points.iter() {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let a = (0..3)
        .max_by(|&i, &j| (hi[i] - lo[i]).total_cmp(&(hi[j] - lo[j])))
        .unwrap_or(0);
    let mid = n / 2;
    points.select_nth_unstable_by(mid, |x, y| x.1[a].total_cmp(&y.1[a]));
    axis[mid] = a as u8;
    let (left, right) = points.split_at_mut(mid);
    let (laxis, raxis) = axis.split_at_mut(mid);
    build(left, laxis);
    build(&mut right[1..], &mut raxis[1..]);
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;

    fn brute(points: &[Point3<f64>], q: &Point3<f64>) -> (usize, f64) {
        points
            .iter()
            .enumerate()
            .map(|(i, p)| (i, (p - q).norm_squared()))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .expect("non-empty")
    }

    proptest! {
        #[test]
        fn agrees_with_brute_force(
            pts in prop::collection::vec((-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0), 1..300),
            qs in prop::collection::vec((-1.5f64..1.5, -1.5f64..1.5, -1.5f64..1.5), 1..20),
        ) {
            let points: Vec<Point3<f64>> = pts.iter().map(|&(x, y, z)| Point3::new(x, y, z)).collect();
            let tree = KdTree::new(&points);
            prop_assert_eq!(tree.len(), points.len());
            for &(x, y, z) in &qs {
                let q = Point3::new(x, y, z);
                let (i, d) = tree.nearest(&q).expect("non-empty");
                let (_, bd) = brute(&points, &q);
                prop_assert!((d - bd).abs() < 1e-12, "tree {d} brute {bd}");
                prop_assert!(((points[i] - q).norm_squared() - d).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn a_bound_excludes_farther_points() {
        let points = vec![Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, 0.0, 0.0)];
        let tree = KdTree::new(&points);
        let q = Point3::new(0.9, 0.0, 0.0);
        assert_eq!(tree.nearest(&q).map(|r| r.0), Some(1));
        assert_eq!(tree.nearest_within(&q, 0.001).map(|r| r.0), None);
        assert!(KdTree::new(&[]).nearest(&q).is_none());
    }
}
