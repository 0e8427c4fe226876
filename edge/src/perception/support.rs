//! What an object at rest can stand on: the table, a container's floor or
//! rim, or the top of another object. A pose estimate from a partial view
//! (a sliver of a box past a bottle, the top of an object under the hand)
//! can fit the few points it has with the object on its side in mid-air;
//! nothing at rest floats, so such a fit is refused while one that rests
//! exists ([`pose::estimate_where`](super::pose::estimate_where)).

use nalgebra::Isometry3;
use proact_protocol::Container;

use super::pose::Model;

/// How far an object's lowest point may lie from the surface it rests on:
/// the pose error of a good fit (a few millimetres) with room for a
/// container floor that is not quite where its bounds say.
pub const REST_TOLERANCE_M: f64 = 0.02;

/// A container's floor above its lower bound (the library basket's wall
/// thickness).
pub const FLOOR_M: f64 = 0.008;

/// One horizontal surface: its height and where it is.
#[derive(Debug, Clone, Copy)]
struct Level {
    z: f64,
    region: Region,
}

#[derive(Debug, Clone, Copy)]
enum Region {
    Everywhere,
    Rect { min: [f64; 2], max: [f64; 2] },
    Disc { x: f64, y: f64, r: f64 },
}

impl Region {
    fn contains(&self, x: f64, y: f64) -> bool {
        match *self {
            Region::Everywhere => true,
            Region::Rect { min, max } => x >= min[0] && x <= max[0] && y >= min[1] && y <= max[1],
            Region::Disc { x: cx, y: cy, r } => (x - cx).hypot(y - cy) <= r,
        }
    }
}

/// The surfaces of a work cell at one moment.
#[derive(Debug, Clone, Default)]
pub struct Supports {
    levels: Vec<Level>,
}

impl Supports {
    /// The table (z = 0), each container's floor and rim, and the top of
    /// each of `objects` (model and pose) over its footprint.
    pub fn new<'a>(
        containers: &[Container],
        objects: impl IntoIterator<Item = (&'a Model, Isometry3<f64>)>,
    ) -> Self {
        let mut levels = vec![Level {
            z: 0.0,
            region: Region::Everywhere,
        }];
        for c in containers {
            let region = Region::Rect {
                min: [c.min[0], c.min[1]],
                max: [c.max[0], c.max[1]],
            };
            levels.push(Level {
                z: c.min[2] + FLOOR_M,
                region,
            });
            levels.push(Level {
                z: c.max[2],
                region,
            });
        }
        for (m, pose) in objects {
            let p = pose.translation.vector;
            let [hx, hy, _] = m.half_extents;
            levels.push(Level {
                z: p.z + m.reach_below(&pose.rotation),
                region: Region::Disc {
                    x: p.x,
                    y: p.y,
                    r: hx.hypot(hy),
                },
            });
        }
        Self { levels }
    }

    /// Whether `model` at `pose` stands on one of the surfaces: its lowest
    /// point within [`REST_TOLERANCE_M`] of a surface under its centre.
    pub fn holds(&self, model: &Model, pose: &Isometry3<f64>) -> bool {
        let p = pose.translation.vector;
        let bottom = p.z - model.reach_below(&pose.rotation);
        self.levels
            .iter()
            .any(|l| l.region.contains(p.x, p.y) && (bottom - l.z).abs() <= REST_TOLERANCE_M)
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    use super::*;
    use crate::perception::pose;

    fn basket() -> Container {
        Container {
            id: "red_basket".parse().expect("id"),
            label: "basket".into(),
            min: [0.2, -0.6, 0.0],
            max: [0.45, -0.35, 0.107],
        }
    }

    fn at(x: f64, y: f64, z: f64, rotation: UnitQuaternion<f64>) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::new(x, y, z), rotation)
    }

    #[test]
    fn an_upright_box_stands_on_the_table_or_a_floor_and_not_in_mid_air() {
        let lib = pose::library();
        let sugar = &lib["sugar_box"];
        let up = UnitQuaternion::identity();
        let h = sugar.half_extents[2];
        let s = Supports::new(&[basket()], []);
        assert!(s.holds(sugar, &at(0.6, 0.0, h, up)), "on the table");
        assert!(
            s.holds(sugar, &at(0.3, -0.5, FLOOR_M + h, up)),
            "on the floor"
        );
        assert!(!s.holds(sugar, &at(0.6, 0.0, h + 0.05, up)), "5 cm up");
        // The floor is there only inside the basket.
        assert!(!s.holds(sugar, &at(0.6, 0.0, FLOOR_M + h + 0.015, up)));
        // On its side the centre is lower: what rests depends on the turn.
        let side = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
        let flat = sugar.half_extents[1];
        assert!(s.holds(sugar, &at(0.6, 0.0, flat, side)));
        assert!(
            !s.holds(sugar, &at(0.6, 0.0, h, side)),
            "on its side at the upright height"
        );
    }

    #[test]
    fn an_object_may_stand_on_another() {
        let lib = pose::library();
        let (cube, sugar) = (&lib["cube"], &lib["sugar_box"]);
        let up = UnitQuaternion::identity();
        let below = at(0.6, 0.1, sugar.half_extents[2], up);
        let top = 2.0 * sugar.half_extents[2];
        let on_it = at(0.6, 0.1, top + cube.half_extents[2], up);
        assert!(!Supports::new(&[], []).holds(cube, &on_it));
        assert!(Supports::new(&[], [(sugar, below)]).holds(cube, &on_it));
        // Beside it, not on it.
        let beside = at(0.8, 0.1, top + cube.half_extents[2], up);
        assert!(!Supports::new(&[], [(sugar, below)]).holds(cube, &beside));
    }
}
