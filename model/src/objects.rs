//! The object and container libraries: what a scenario's `kind` means.
//!
//! Sizes follow the YCB objects the paper used (to the centimetre); colours
//! are chosen so that Lambert-shaded renders stay recognisable. Categories
//! come from the shared catalog (`proact_protocol::catalog`).

use proact_protocol::catalog;

use crate::mesh::{self, Mesh};

/// The shape of an object, with its dimensions in metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// Side lengths x, y, z.
    Box([f64; 3]),
    Sphere {
        radius: f64,
    },
    Cylinder {
        radius: f64,
        height: f64,
    },
    /// A curved tube: chord length, thickness, bend angle (rad).
    Banana {
        length: f64,
        thickness: f64,
        bend: f64,
    },
    /// A cylinder with a handle.
    Mug {
        radius: f64,
        height: f64,
    },
}

/// One kind of object a scenario can place.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectKind {
    /// The label perception reports and scenarios name (`"tennis_ball"`).
    pub label: &'static str,
    pub shape: Shape,
    /// sRGB albedo.
    pub color: [u8; 3],
    /// Whether the shape looks the same under some rotations (a sphere, a
    /// cylinder about its axis): pose errors are measured up to symmetry.
    pub symmetric: bool,
}

impl ObjectKind {
    /// The catalog category (`shape`, `food`).
    pub fn category(&self) -> &'static str {
        catalog::category_of(self.label).unwrap_or("unknown")
    }

    /// Bounding-box size x, y, z.
    pub fn size(&self) -> [f64; 3] {
        match self.shape {
            Shape::Box(s) => s,
            Shape::Sphere { radius } => [2.0 * radius; 3],
            Shape::Cylinder { radius, height } => [2.0 * radius, 2.0 * radius, height],
            Shape::Mug { radius, height } => [2.0 * radius + 0.022, 2.0 * radius, height],
            Shape::Banana {
                length,
                thickness,
                bend,
            } => {
                // Its mesh's bounds, built once per shape (planners ask
                // for sizes thousands of times a plan).
                type Sizes = Vec<([u64; 3], [f64; 3])>;
                static SIZES: std::sync::Mutex<Sizes> = std::sync::Mutex::new(Vec::new());
                let key = [length.to_bits(), thickness.to_bits(), bend.to_bits()];
                let mut sizes = SIZES.lock().unwrap_or_else(|e| e.into_inner());
                if let Some((_, s)) = sizes.iter().find(|(k, _)| *k == key) {
                    return *s;
                }
                let (lo, hi) = self.mesh().bounds();
                let s = [hi.x - lo.x, hi.y - lo.y, hi.z - lo.z];
                sizes.push((key, s));
                s
            }
        }
    }

    /// Half the diagonal of the bounding box's footprint: a circle about
    /// the centre that covers the footprint at any yaw, what the
    /// validator's and the planners' overlap checks use (for a ball or a
    /// can, √2 times its radius: conservative).
    pub fn footprint_radius(&self) -> f64 {
        let [x, y, _] = self.size();
        (x * x + y * y).sqrt() / 2.0
    }

    /// The smallest such circle: a ball's or a can's own radius, the
    /// bounding box's half-diagonal otherwise. What the simulator uses for
    /// where an object physically fits.
    pub fn outline_radius(&self) -> f64 {
        match self.shape {
            Shape::Sphere { radius } | Shape::Cylinder { radius, .. } => radius,
            _ => self.footprint_radius(),
        }
    }

    /// The mesh in the object frame (origin at the bounding-box centre).
    pub fn mesh(&self) -> Mesh {
        match self.shape {
            Shape::Box(s) => mesh::cuboid(s),
            Shape::Sphere { radius } => mesh::sphere(radius, 12),
            Shape::Cylinder { radius, height } => mesh::cylinder(radius, height, 24),
            Shape::Banana {
                length,
                thickness,
                bend,
            } => mesh::banana(length, thickness, bend),
            Shape::Mug { radius, height } => mesh::mug(radius, height),
        }
    }
}

/// Every object kind, in a stable order.
pub const OBJECTS: &[ObjectKind] = &[
    ObjectKind {
        label: "cube",
        shape: Shape::Box([0.05, 0.05, 0.05]),
        color: [40, 90, 210],
        symmetric: true,
    },
    ObjectKind {
        label: "tennis_ball",
        shape: Shape::Sphere { radius: 0.0327 },
        color: [205, 225, 50],
        symmetric: true,
    },
    ObjectKind {
        label: "baseball",
        shape: Shape::Sphere { radius: 0.0365 },
        color: [235, 232, 220],
        symmetric: true,
    },
    ObjectKind {
        label: "banana",
        shape: Shape::Banana {
            length: 0.19,
            thickness: 0.036,
            bend: 1.1,
        },
        color: [240, 205, 45],
        symmetric: false,
    },
    ObjectKind {
        label: "mustard_bottle",
        shape: Shape::Box([0.095, 0.058, 0.19]),
        color: [235, 180, 20],
        symmetric: false,
    },
    ObjectKind {
        label: "sugar_box",
        shape: Shape::Box([0.092, 0.045, 0.175]),
        color: [70, 110, 200],
        symmetric: false,
    },
    ObjectKind {
        label: "apple",
        shape: Shape::Sphere { radius: 0.0375 },
        color: [200, 30, 35],
        symmetric: true,
    },
    ObjectKind {
        label: "mug",
        shape: Shape::Mug {
            radius: 0.04,
            height: 0.08,
        },
        color: [150, 60, 40],
        symmetric: false,
    },
];

/// The kind called `label`.
pub fn object(label: &str) -> Option<&'static ObjectKind> {
    OBJECTS.iter().find(|k| k.label == label)
}

/// The labels, for error messages.
pub fn object_labels() -> Vec<&'static str> {
    OBJECTS.iter().map(|k| k.label).collect()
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
mod tests {
    use super::*;

    #[test]
    fn the_library_covers_the_catalog() {
        for (label, category) in catalog::LABELS {
            let k = object(label).unwrap_or_else(|| panic!("{label} has no object kind"));
            assert_eq!(k.category(), *category);
        }
        assert_eq!(OBJECTS.len(), catalog::LABELS.len());
    }

    #[test]
    fn sizes_are_ycb_like_and_meshes_match_them() {
        for k in OBJECTS {
            let s = k.size();
            assert!(
                s.iter().all(|d| (0.02..0.25).contains(d)),
                "{}: {s:?}",
                k.label
            );
            let (lo, hi) = k.mesh().bounds();
            for i in 0..3 {
                assert!((hi[i] - lo[i] - s[i]).abs() < 2e-3, "{} axis {i}", k.label);
            }
        }
    }
}
