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
    /// The table: everywhere but under a container, where its floor is.
    Table,
    Rect(Rect),
    Disc {
        x: f64,
        y: f64,
        r: f64,
    },
    /// A container's rim: its walls' top, between `outer` and `inner`
    /// (the inside of the walls). An object rests on it only where it
    /// bridges the inside (its footprint over both opposite walls) or its
    /// centre is over a wall; one smaller than the inside falls in.
    Rim {
        outer: Rect,
        inner: Rect,
    },
}

/// An axis-aligned rectangle of the table plane.
#[derive(Debug, Clone, Copy)]
struct Rect {
    min: [f64; 2],
    max: [f64; 2],
}

impl Rect {
    /// A container's outer footprint.
    fn of(c: &Container) -> Self {
        Self {
            min: [c.min[0], c.min[1]],
            max: [c.max[0], c.max[1]],
        }
    }

    fn contains(&self, x: f64, y: f64) -> bool {
        x >= self.min[0] && x <= self.max[0] && y >= self.min[1] && y <= self.max[1]
    }
}

impl Region {
    /// Whether an object centred at (`x`, `y`) reaching `reach` either way
    /// along x and y (its footprint's half extents) stands on this region,
    /// `footprints` the containers' (where the table is out of reach).
    fn holds(&self, x: f64, y: f64, reach: [f64; 2], footprints: &[Rect]) -> bool {
        match *self {
            Region::Table => !footprints.iter().any(|f| f.contains(x, y)),
            Region::Rect(rect) => rect.contains(x, y),
            Region::Disc { x: cx, y: cy, r } => (x - cx).hypot(y - cy) <= r,
            Region::Rim { outer, inner } => {
                let p = [x, y];
                let bridges = (0..2)
                    .any(|k| p[k] - reach[k] <= inner.min[k] && p[k] + reach[k] >= inner.max[k]);
                outer.contains(x, y) && (bridges || !inner.contains(x, y))
            }
        }
    }
}

/// The surfaces of a work cell at one moment.
#[derive(Debug, Clone, Default)]
pub struct Supports {
    levels: Vec<Level>,
    /// The containers' outer footprints, where the table is not reachable.
    footprints: Vec<Rect>,
}

/// The height of what stands under (`x`, `y`) at the bottom: a container's
/// floor inside its footprint (the highest, where bounds overlap), else the
/// table (z = 0).
pub fn floor_under(containers: &[Container], x: f64, y: f64) -> f64 {
    containers
        .iter()
        .filter(|c| Rect::of(c).contains(x, y))
        .map(|c| c.min[2] + FLOOR_M)
        .fold(0.0, f64::max)
}

impl Supports {
    /// The table (z = 0) outside the containers, each container's floor
    /// and rim, and the top of each of `objects` (model and pose) over its
    /// footprint.
    pub fn new<'a>(
        containers: &[Container],
        objects: impl IntoIterator<Item = (&'a Model, Isometry3<f64>)>,
    ) -> Self {
        let mut levels = vec![Level {
            z: 0.0,
            region: Region::Table,
        }];
        let mut footprints = Vec::with_capacity(containers.len());
        for c in containers {
            let outer = Rect::of(c);
            footprints.push(outer);
            levels.push(Level {
                z: c.min[2] + FLOOR_M,
                region: Region::Rect(outer),
            });
            let wall = crate::collision::WALL;
            levels.push(Level {
                z: c.max[2],
                region: Region::Rim {
                    outer,
                    inner: Rect {
                        min: [c.min[0] + wall, c.min[1] + wall],
                        max: [c.max[0] - wall, c.max[1] - wall],
                    },
                },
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
        Self { levels, footprints }
    }

    /// Whether `model` at `pose` stands on one of the surfaces: its lowest
    /// point within [`REST_TOLERANCE_M`] of a surface under its centre.
    pub fn holds(&self, model: &Model, pose: &Isometry3<f64>) -> bool {
        let p = pose.translation.vector;
        let bottom = p.z - model.reach_below(&pose.rotation);
        let r = pose.rotation.to_rotation_matrix();
        let reach = [0, 1].map(|i| {
            (0..3)
                .map(|k| r[(i, k)].abs() * model.half_extents[k])
                .sum::<f64>()
        });
        self.levels.iter().any(|l| {
            (bottom - l.z).abs() <= REST_TOLERANCE_M
                && l.region.holds(p.x, p.y, reach, &self.footprints)
        })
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
    fn inside_a_container_the_floor_stands_under_an_object_not_the_table() {
        // Generated G3-0033 on the RGB-D model: a "tennis ball" fitted 1.6
        // cm into the table inside a basket rested on the table under the
        // floor, 2.4 cm below the floor.
        let lib = pose::library();
        let ball = &lib["tennis_ball"];
        let up = UnitQuaternion::identity();
        let r = ball.half_height;
        let s = Supports::new(&[basket()], []);
        let sunk = at(0.3, -0.5, r - 0.016, up);
        assert!(
            !s.holds(ball, &sunk),
            "in the basket, 2.4 cm into its floor"
        );
        assert!(s.holds(ball, &at(0.6, 0.0, r - 0.016, up)), "on the table");
        assert!(
            s.holds(ball, &at(0.3, -0.5, FLOOR_M + r, up)),
            "on the floor"
        );
        assert_eq!(floor_under(&[basket()], 0.3, -0.5), FLOOR_M);
        assert_eq!(floor_under(&[basket()], 0.6, 0.0), 0.0);
        // Without the basket, the same spot is the table's.
        assert!(Supports::new(&[], []).holds(ball, &sunk));
    }

    #[test]
    fn a_rim_holds_only_what_bridges_the_inside_or_sits_on_a_wall() {
        // Generated G7-0462: a sugar box set upright into a basket was
        // estimated lying at rim height over the inside (no wall under it
        // but the rim's level); it stood there for good, a table object.
        let lib = pose::library();
        let sugar = &lib["sugar_box"];
        let [_, _, long] = sugar.half_extents;
        // On its side, its long axis along x (the basket's inside is
        // 0.234 m along x, 0.234 along y).
        let side = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2);
        let high = long;
        let flat = sugar.reach_below(&side);
        let rim = basket().max[2];
        let s = Supports::new(&[basket()], []);
        assert!(
            !s.holds(sugar, &at(0.33, -0.47, rim + flat, side)),
            "over the inside"
        );
        // Centred over a wall.
        assert!(s.holds(sugar, &at(0.2, -0.47, rim + flat, side)));
        // Across a narrow basket, from wall to wall.
        let mut narrow = basket();
        narrow.max[0] = narrow.min[0] + 2.0 * long - 0.01;
        let s = Supports::new(&[narrow.clone()], []);
        let mid = (narrow.min[0] + narrow.max[0]) / 2.0;
        assert!(
            s.holds(sugar, &at(mid, -0.47, rim + flat, side)),
            "bridging"
        );
        // Upright there, it stands on the floor, not on the rim.
        let up = UnitQuaternion::identity();
        assert!(s.holds(sugar, &at(mid, -0.47, FLOOR_M + high, up)));
        assert!(!s.holds(sugar, &at(mid, -0.47, rim + high, up)));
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
