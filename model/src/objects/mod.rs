//! The object and container libraries: what a scenario's `kind` means.
//!
//! Object kinds come from library files (contract §11, [`library`]): the
//! built-in one (`model/objects/builtin.toml` and its meshes, embedded in
//! the binary) and any a site adds (`model.object_libraries`, a scenario's
//! or workcell's `libraries`). Every consumer — the renderer, pose
//! estimation, collision, placement, grasps, the generator, the prompts'
//! labels and categories — reads a kind's mesh and what is derived from it
//! here; no object geometry is written in code.
//!
//! The libraries of a process form one registry: kinds are added, never
//! changed or removed, so a `&'static ObjectKind` stays valid.

pub mod library;

use std::sync::{Arc, OnceLock, RwLock};

use parry3d::shape::ConvexPolyhedron;

use crate::mesh::{self, Mesh};

pub use library::{LibraryError, load_library};

/// Which rotations leave an object looking the same (contract §11).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Symmetry {
    /// None: every orientation is told apart (a mug's handle, a printed box).
    None,
    /// About its vertical axis (a can).
    Cylinder,
    /// Every rotation (a ball): orientation is unobservable from shape.
    Sphere,
    /// The box's half turns (a plain cube or brick).
    Box,
}

impl Symmetry {
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Cylinder => "cylinder",
            Self::Sphere => "sphere",
            Self::Box => "box",
        }
    }
}

/// One kind of object a scenario can place.
#[derive(Debug)]
pub struct ObjectKind {
    /// The label perception reports and scenarios name (`"tennis_ball"`).
    pub label: &'static str,
    /// What goals' `assign` keys may name (`"food"`).
    pub category: &'static str,
    /// sRGB albedo.
    pub color: [u8; 3],
    pub symmetry: Symmetry,
    /// The library file it came from (`builtin` for the embedded one).
    pub source: &'static str,
    mesh: Mesh,
    size: [f64; 3],
    /// Its volume over its bounding box's: 1 for a box.
    fill: f64,
    hull: OnceLock<Option<Arc<ConvexPolyhedron>>>,
}

impl PartialEq for ObjectKind {
    fn eq(&self, other: &Self) -> bool {
        self.label == other.label && self.source == other.source
    }
}

impl ObjectKind {
    /// A kind from its mesh (any frame: it is moved so that its bounding
    /// box is centred on the origin, the object frame poses refer to).
    pub fn new(
        label: &'static str,
        category: &'static str,
        mesh: Mesh,
        color: [u8; 3],
        symmetry: Option<Symmetry>,
        source: &'static str,
    ) -> Self {
        let (lo, hi) = mesh.bounds();
        let mesh = mesh.translated(-(lo.coords + hi.coords) / 2.0);
        let size = [hi.x - lo.x, hi.y - lo.y, hi.z - lo.z];
        let fill = mesh.volume().abs() / size.iter().product::<f64>().max(1e-12);
        let symmetry = symmetry.unwrap_or_else(|| library::infer_symmetry(&mesh, size, fill));
        Self {
            label,
            category,
            color,
            symmetry,
            source,
            mesh,
            size,
            fill,
            hull: OnceLock::new(),
        }
    }

    /// The category goals assign (`shape`, `food`).
    pub fn category(&self) -> &'static str {
        self.category
    }

    /// The category an object of this kind is reported with on the wire
    /// (`Object.category`): only where the protocol's catalog does not
    /// already say it, so messages about the built-in kinds are unchanged.
    pub fn reported_category(&self) -> Option<String> {
        (proact_protocol::catalog::category_of(self.label) != Some(self.category))
            .then(|| self.category.to_owned())
    }

    /// Bounding-box size x, y, z.
    pub fn size(&self) -> [f64; 3] {
        self.size
    }

    /// Whether the shape looks the same under some rotations: pose errors
    /// are measured up to symmetry.
    pub fn symmetric(&self) -> bool {
        self.symmetry != Symmetry::None
    }

    /// Whether it fills its bounding box (a box, a brick): its faces are
    /// flat, so fingers may close on them off its centre.
    pub fn boxy(&self) -> bool {
        self.fill > BOXY_FILL
    }

    /// Half the diagonal of the bounding box's footprint: a circle about
    /// the centre that covers the footprint at any yaw, what the
    /// validator's and the planners' overlap checks use (for a ball or a
    /// can, √2 times its radius: conservative).
    pub fn footprint_radius(&self) -> f64 {
        let [x, y, _] = self.size;
        (x * x + y * y).sqrt() / 2.0
    }

    /// The smallest such circle for a shape round about its vertical axis
    /// (a ball's or a can's own radius), the bounding box's half-diagonal
    /// otherwise. What the simulator uses for where an object physically
    /// fits.
    pub fn outline_radius(&self) -> f64 {
        match self.symmetry {
            Symmetry::Sphere | Symmetry::Cylinder => self.size[0].max(self.size[1]) / 2.0,
            _ => self.footprint_radius(),
        }
    }

    /// The mesh in the object frame (origin at the bounding-box centre).
    pub fn mesh(&self) -> &Mesh {
        &self.mesh
    }

    /// The convex hull of the mesh in the object frame: what collision
    /// checks and the contact judge use; built once.
    pub fn hull(&self) -> Option<Arc<ConvexPolyhedron>> {
        self.hull
            .get_or_init(|| {
                let points = crate::robot::collide::points(&self.mesh.vertices);
                ConvexPolyhedron::from_convex_hull(&points).map(Arc::new)
            })
            .clone()
    }
}

/// Above this share of its bounding box's volume a mesh counts as a box
/// (a box is 1, a cylinder π/4 ≈ 0.79).
const BOXY_FILL: f64 = 0.95;

struct Registry {
    kinds: Vec<&'static ObjectKind>,
    /// Library files read, canonical, so that reading one twice adds nothing.
    files: Vec<std::path::PathBuf>,
}

impl Registry {
    /// The kinds read from the library file `source`.
    fn kinds_from(&self, source: &str) -> Vec<&'static ObjectKind> {
        self.kinds
            .iter()
            .filter(|k| k.source == source)
            .copied()
            .collect()
    }
}

fn registry() -> &'static RwLock<Registry> {
    static REGISTRY: OnceLock<RwLock<Registry>> = OnceLock::new();
    REGISTRY.get_or_init(|| {
        RwLock::new(Registry {
            kinds: library::builtin().to_vec(),
            files: Vec::new(),
        })
    })
}

/// Every object kind of this process: the built-in ones first, then those
/// of each library in the order it was read.
pub fn kinds() -> Vec<&'static ObjectKind> {
    registry()
        .read()
        .unwrap_or_else(|e| e.into_inner())
        .kinds
        .clone()
}

/// The library files read into this process (canonical paths), in order.
pub fn library_files() -> Vec<std::path::PathBuf> {
    registry()
        .read()
        .unwrap_or_else(|e| e.into_inner())
        .files
        .clone()
}

/// How many kinds this process knows (grows as libraries are read).
pub fn count() -> usize {
    registry()
        .read()
        .unwrap_or_else(|e| e.into_inner())
        .kinds
        .len()
}

/// The built-in kinds, in their library's order.
pub fn builtin() -> &'static [&'static ObjectKind] {
    library::builtin()
}

/// The kind called `label`.
pub fn object(label: &str) -> Option<&'static ObjectKind> {
    registry()
        .read()
        .unwrap_or_else(|e| e.into_inner())
        .kinds
        .iter()
        .find(|k| k.label == label)
        .copied()
}

/// The labels, for error messages.
pub fn object_labels() -> Vec<&'static str> {
    kinds().iter().map(|k| k.label).collect()
}

/// The categories of every kind, each once, in the order first seen.
pub fn categories() -> Vec<&'static str> {
    let mut out: Vec<&'static str> = Vec::new();
    for k in kinds() {
        if !out.contains(&k.category) {
            out.push(k.category);
        }
    }
    out
}

/// The category of `label`, if a library knows it.
pub fn category_of(label: &str) -> Option<&'static str> {
    object(label).map(|k| k.category)
}

/// One kind of container.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContainerKind {
    pub kind: &'static str,
    /// Outer size when the scenario gives none.
    pub default_size: [f64; 3],
    pub default_color: [u8; 3],
    pub wall: f64,
}

impl ContainerKind {
    /// The mesh for `size`, origin at the centre of its footprint on the table.
    pub fn mesh(&self, size: [f64; 3]) -> Mesh {
        mesh::basket(size, self.wall)
    }
}

/// Every container kind.
pub const CONTAINERS: &[ContainerKind] = &[ContainerKind {
    kind: "basket",
    default_size: [0.26, 0.22, 0.10],
    default_color: [200, 200, 200],
    wall: 0.008,
}];

pub fn container(kind: &str) -> Option<&'static ContainerKind> {
    CONTAINERS.iter().find(|k| k.kind == kind)
}

pub fn container_kinds() -> Vec<&'static str> {
    CONTAINERS.iter().map(|k| k.kind).collect()
}

#[cfg(test)]
mod tests;
