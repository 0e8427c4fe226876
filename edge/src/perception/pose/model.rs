//! The object models pose estimation fits: surface samples with normals
//! from the CAD mesh, a k-d tree and a dense nearest-sample grid over them,
//! the model's symmetries, and the library of every object kind's model.

use nalgebra::{Point3, Rotation3, UnitQuaternion, Vector3};
use proact_model::objects::ObjectKind;

use crate::perception::kdtree::KdTree;

/// Target distance between neighbouring model samples (metres).
/// Point-to-plane residuals do not depend on where on its face the nearest
/// sample lies, so a coarse sampling keeps the k-d tree small.
pub const MODEL_SPACING: f64 = 0.005;
/// Sample spacing used to decide a model's symmetries.
const SYMMETRY_SPACING: f64 = 0.0025;
/// Bounds on the number of samples per model.
pub const MODEL_POINTS: (usize, usize) = (500, 12_000);

/// A dense lookup of the nearest model sample, per cubic cell around the
/// model: correspondence search in O(1) during ICP iterations. The answer
/// is the sample nearest the cell's centre (at most half a cell diagonal
/// from exact), which point-to-plane residuals barely notice; exact
/// queries (the k-d tree) decide the final residual and inliers.
#[derive(Debug, Clone)]
struct Grid {
    origin: Vector3<f64>,
    cell: f64,
    dims: [usize; 3],
    nearest: Vec<u32>,
}

/// Grid cell side and the margin it extends beyond the model, metres.
const GRID_CELL: f64 = 0.003;
const GRID_MARGIN: f64 = 0.03;

impl Grid {
    fn build(points: &[Point3<f64>], tree: &KdTree) -> Option<Self> {
        if points.is_empty() {
            return None;
        }
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for p in points {
            lo = lo.inf(&p.coords);
            hi = hi.sup(&p.coords);
        }
        let origin = lo - Vector3::repeat(GRID_MARGIN);
        let span = hi - lo + Vector3::repeat(2.0 * GRID_MARGIN);
        let dims = [0, 1, 2].map(|k| ((span[k] / GRID_CELL).ceil() as usize).max(1));
        let mut nearest = Vec::with_capacity(dims[0] * dims[1] * dims[2]);
        for z in 0..dims[2] {
            for y in 0..dims[1] {
                for x in 0..dims[0] {
                    let c = origin
                        + Vector3::new(x as f64 + 0.5, y as f64 + 0.5, z as f64 + 0.5) * GRID_CELL;
                    let j = tree.nearest(&Point3::from(c)).map_or(0, |r| r.0 as u32);
                    nearest.push(j);
                }
            }
        }
        Some(Self {
            origin,
            cell: GRID_CELL,
            dims,
            nearest,
        })
    }

    fn lookup(&self, q: &Point3<f64>) -> Option<usize> {
        let r = (q.coords - self.origin) / self.cell;
        if r.x < 0.0 || r.y < 0.0 || r.z < 0.0 {
            return None;
        }
        let (x, y, z) = (r.x as usize, r.y as usize, r.z as usize);
        if x >= self.dims[0] || y >= self.dims[1] || z >= self.dims[2] {
            return None;
        }
        self.nearest
            .get((z * self.dims[1] + y) * self.dims[0] + x)
            .map(|&j| j as usize)
    }
}

/// The models of every kind the process knows, built once per kind and
/// shared; kinds a library adds later are built when first asked for.
pub fn library() -> &'static std::collections::HashMap<String, Model> {
    type Library = std::collections::HashMap<String, Model>;
    static LIBRARY: std::sync::RwLock<Option<&'static Library>> = std::sync::RwLock::new(None);
    let known = proact_model::objects::count();
    if let Some(lib) = *LIBRARY.read().unwrap_or_else(|e| e.into_inner())
        && lib.len() == known
    {
        return lib;
    }
    let mut slot = LIBRARY.write().unwrap_or_else(|e| e.into_inner());
    let old = *slot;
    if let Some(lib) = old
        && lib.len() == known
    {
        return lib;
    }
    let kinds: Vec<_> = proact_model::objects::kinds()
        .into_iter()
        .filter(|k| old.is_none_or(|l| !l.contains_key(k.label)))
        .collect();
    let mut all: Library = old.cloned().unwrap_or_default();
    all.extend(build(&kinds));
    // Leaked once per growth of the registry (libraries are read at
    // start-up): every caller may keep the reference.
    let lib: &'static Library = Box::leak(Box::new(all));
    *slot = Some(lib);
    lib
}

/// The models of `kinds`, built on all cores (a model's samples, k-d tree,
/// nearest-sample grid and symmetries take ~0.1 s).
fn build(kinds: &[&'static ObjectKind]) -> Vec<(String, Model)> {
    let workers = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(kinds.len())
        .max(1);
    let next = std::sync::atomic::AtomicUsize::new(0);
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..workers)
            .map(|_| {
                scope.spawn(|| {
                    let mut out = Vec::new();
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(k) = kinds.get(i) else {
                            return out;
                        };
                        out.push((k.label.to_owned(), Model::of(k)));
                    }
                })
            })
            .collect();
        let mut all = Vec::new();
        for h in handles {
            match h.join() {
                Ok(models) => all.extend(models),
                // A panic while building a model is a bug; surface it.
                Err(p) => std::panic::resume_unwind(p),
            }
        }
        all
    })
}

/// One object model: surface samples in the object frame (origin at the
/// bounding-box centre, as the simulator's and the contract's poses are)
/// and a k-d tree over them.
#[derive(Debug, Clone)]
pub struct Model {
    pub label: String,
    pub points: Vec<Point3<f64>>,
    /// Unit surface normal at each sample.
    pub normals: Vec<Vector3<f64>>,
    tree: KdTree,
    grid: Option<Grid>,
    /// Half the smallest bounding-box side: how far the surface the camera
    /// sees lies in front of the centre, at least.
    pub min_half_extent: f64,
    /// Half the bounding box's height (z side).
    pub half_height: f64,
    /// Half the bounding box's diagonal: no surface point lies farther
    /// from the centre.
    pub radius: f64,
    /// Half the bounding box's sides (object frame).
    pub half_extents: [f64; 3],
    /// Whether orientation is unobservable from shape (a sphere).
    pub rotation_free: bool,
    /// Rotations that map the model onto itself (identity first): the
    /// discrete symmetries pose errors are measured up to.
    pub symmetries: Vec<UnitQuaternion<f64>>,
}

impl Model {
    /// How far below its centre the model's bounding box reaches when
    /// turned by `rotation` (object → base): the centre's height above
    /// what it rests on.
    pub fn reach_below(&self, rotation: &UnitQuaternion<f64>) -> f64 {
        let r = rotation.to_rotation_matrix();
        (0..3).map(|k| r[(2, k)].abs() * self.half_extents[k]).sum()
    }

    /// The model of a library object.
    pub fn of(kind: &ObjectKind) -> Self {
        let mesh = kind.mesh();
        let area = mesh.area();
        let n = ((area / (MODEL_SPACING * MODEL_SPACING)) as usize)
            .clamp(MODEL_POINTS.0, MODEL_POINTS.1);
        let (points, normals) = mesh.sample_surface_with_normals(n).into_iter().unzip();
        let size = kind.size();
        let rotation_free = kind.symmetry == proact_model::objects::Symmetry::Sphere;
        let spacing = (area / n as f64).sqrt();
        let mut model = Self::new(kind.label, points, normals, size, rotation_free, spacing);
        // Symmetries are decided on a denser sampling than ICP needs.
        let dense_n = ((area / (SYMMETRY_SPACING * SYMMETRY_SPACING)) as usize)
            .clamp(MODEL_POINTS.0, 4 * MODEL_POINTS.1);
        let (dp, dn) = mesh
            .sample_surface_with_normals(dense_n)
            .into_iter()
            .unzip();
        let dense_spacing = (area / dense_n as f64).sqrt();
        model.symmetries =
            Self::new(kind.label, dp, dn, size, rotation_free, dense_spacing).symmetries;
        model
    }

    /// A model from surface points (object frame), its bounding-box size
    /// and the typical distance between neighbouring samples.
    pub fn new(
        label: &str,
        points: Vec<Point3<f64>>,
        normals: Vec<Vector3<f64>>,
        size: [f64; 3],
        rotation_free: bool,
        spacing: f64,
    ) -> Self {
        let tree = KdTree::new(&points);
        let grid = Grid::build(&points, &tree);
        let mut m = Self {
            label: label.to_owned(),
            points,
            normals,
            tree,
            grid,
            min_half_extent: size.iter().copied().fold(f64::INFINITY, f64::min) / 2.0,
            half_height: size[2] / 2.0,
            radius: size.iter().map(|s| s * s).sum::<f64>().sqrt() / 2.0,
            half_extents: size.map(|s| s / 2.0),
            rotation_free,
            symmetries: vec![UnitQuaternion::identity()],
        };
        m.symmetries = m.find_symmetries(spacing);
        m
    }

    /// The axis-aligned rotations (the 24 of the cube group) under which
    /// the model's samples land on its own surface: no sample farther than
    /// two sample spacings from another, and on average within half of one.
    fn find_symmetries(&self, spacing: f64) -> Vec<UnitQuaternion<f64>> {
        let mut out = vec![UnitQuaternion::identity()];
        let axes = [Vector3::x(), Vector3::y(), Vector3::z()];
        let mut candidates = Vec::new();
        for (i, &a) in axes.iter().enumerate() {
            for (j, &b) in axes.iter().enumerate() {
                if i == j {
                    continue;
                }
                for sa in [1.0, -1.0] {
                    for sb in [1.0, -1.0] {
                        let (x, y) = (a * sa, b * sb);
                        let z = x.cross(&y);
                        let r = Rotation3::from_basis_unchecked(&[x, y, z]);
                        candidates.push(UnitQuaternion::from_rotation_matrix(&r));
                    }
                }
            }
        }
        for q in candidates {
            if q.angle() < 1e-9 {
                continue;
            }
            let (mut worst, mut sum, mut n) = (0.0f64, 0.0, 0.0);
            for p in self.points.iter().step_by(3) {
                let d = self
                    .tree
                    .nearest(&(q * p))
                    .map_or(f64::INFINITY, |r| r.1.sqrt());
                worst = worst.max(d);
                sum += d;
                n += 1.0;
            }
            if worst < 2.0 * spacing && sum / n < 0.5 * spacing {
                out.push(q);
            }
        }
        out
    }

    /// How far `q` (object frame) lies outside the model's surface, from
    /// the nearest surface sample and its outward normal: negative inside
    /// (the distance to that sample), positive outside, ±0 on it. Good to
    /// about a sample spacing ([`MODEL_SPACING`]) near the surface, exact
    /// in sign for a closed surface sampled that densely.
    pub fn signed_distance(&self, q: &Point3<f64>) -> f64 {
        match self.tree.nearest(q) {
            None => f64::INFINITY,
            Some((j, d2)) => {
                let d = d2.sqrt();
                if (q - self.points[j]).dot(&self.normals[j]) < 0.0 {
                    -d
                } else {
                    d
                }
            }
        }
    }

    /// The nearest model point to `q` (object frame) within `sqrt(bound2)`.
    pub(super) fn nearest(&self, q: &Point3<f64>, bound2: f64) -> Option<(usize, f64)> {
        self.tree.nearest_within(q, bound2)
    }

    /// A near model point to `q` within `sqrt(bound2)`: the grid's answer
    /// inside it, the k-d tree's outside.
    pub(super) fn near(&self, q: &Point3<f64>, bound2: f64) -> Option<(usize, f64)> {
        match self.grid.as_ref().and_then(|g| g.lookup(q)) {
            Some(j) => {
                let d2 = (self.points[j] - q).norm_squared();
                (d2 < bound2).then_some((j, d2))
            }
            None => self.nearest(q, bound2),
        }
    }
}
