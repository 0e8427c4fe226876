//! The contact judge (contract §12): every tick, the true geometry of the
//! robot — every link, the hand body, the fingers, from a robot
//! description (`sim.robot`, by default the planner's own) — against the
//! true world: the table, each container's floor and walls, every object's
//! convex hull at its true pose.
//!
//! A contact is a penetration deeper than [`PENETRATION_M`]. Not contacts:
//! the fingers with the object being grasped (the one a closing gripper
//! would take) or held; the held object — part of the robot while held
//! (`held/{kind}`) — with what it is let go onto or lifted off (the
//! container floor or the table under it); and the parts the arm is
//! mounted by with the table they stand on (those that touch it in the
//! ready pose). Each pair that comes into contact counts once until it
//! separates again.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;

use nalgebra::Isometry3;
use parry3d::bounding_volume::{Aabb, BoundingVolume as _};
use parry3d::math::Pose;
use parry3d::query;
use parry3d::shape::SharedShape;
use proact_model::grasp;
use proact_model::objects::ObjectKind;
use proact_model::robot::collide::{PartShape, pose, shapes};
use proact_model::robot::{Robot, Role};

use crate::world::{Where, World};

/// How deep two bodies must interpenetrate to count as a contact, metres.
pub const PENETRATION_M: f64 = 0.001;

/// The table's slab under the robot and the work area: its top at z = 0,
/// well beyond every reach (metres).
const TABLE_HALF: [f64; 3] = [1.2, 1.2, 0.025];
const TABLE_CENTRE: [f64; 3] = [0.4, 0.0, -0.025];

/// The hull of an object kind's mesh (built once, by the kind).
fn hull(kind: &ObjectKind) -> Option<SharedShape> {
    kind.hull().map(|h| SharedShape(h))
}

/// What the judge has seen in an episode.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ContactLog {
    /// Contacts that began (a pair counts again after it separated).
    pub contacts: u32,
    /// By `robot part/world part` (`hand/red_basket`, `held/mug/table`
    /// reads `held/mug` against `table`).
    pub pairs: BTreeMap<String, u32>,
    /// The deepest penetration seen, metres.
    pub deepest_m: f64,
    /// The first contact: simulated time, the pair and its depth.
    pub first: Option<(f64, String, f64)>,
}

/// What a world part is, for the rules.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum WorldPart {
    Table,
    Floor(usize),
    Wall(usize),
    Object(u32),
}

/// The judge: a robot's collision geometry and what it has seen.
#[derive(Clone)]
pub struct Judge {
    robot: Arc<Robot>,
    shapes: Arc<Vec<PartShape>>,
    /// Parts that stand on the table in the ready pose: mounted, not
    /// judged against it.
    mounted: Arc<BTreeSet<usize>>,
    touching: BTreeSet<String>,
    log: ContactLog,
}

impl std::fmt::Debug for Judge {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Judge")
            .field("robot", &self.robot.source)
            .field("shapes", &self.shapes.len())
            .field("log", &self.log)
            .finish()
    }
}

fn table() -> (Pose, SharedShape) {
    (
        pose(&Isometry3::translation(
            TABLE_CENTRE[0],
            TABLE_CENTRE[1],
            TABLE_CENTRE[2],
        )),
        SharedShape::cuboid(
            TABLE_HALF[0] as f32,
            TABLE_HALF[1] as f32,
            TABLE_HALF[2] as f32,
        ),
    )
}

fn depth(p1: &Pose, s1: &SharedShape, p2: &Pose, s2: &SharedShape) -> f64 {
    match query::contact(p1, s1.as_ref(), p2, s2.as_ref(), 0.0) {
        Ok(Some(c)) => f64::from(-c.dist),
        _ => 0.0,
    }
}

impl Judge {
    /// A judge with `robot`'s geometry.
    pub fn new(robot: Robot) -> Self {
        let shapes = shapes(&robot, |_| true);
        let (tp, ts) = table();
        let anchors = robot.anchors(&robot.ready);
        let mounted = shapes
            .iter()
            .filter(|s| {
                let at =
                    robot.part_pose(&robot.parts[s.part], &anchors, robot.max_opening()) * s.local;
                depth(&pose(&at), &s.shape, &tp, &ts) > 0.0
            })
            .map(|s| s.part)
            .collect();
        Self {
            robot: Arc::new(robot),
            shapes: Arc::new(shapes),
            mounted: Arc::new(mounted),
            touching: BTreeSet::new(),
            log: ContactLog::default(),
        }
    }

    /// The robot description it judges with.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// What it has seen so far.
    pub fn log(&self) -> &ContactLog {
        &self.log
    }

    /// The pairs in contact in `world` now, with their depths (metres).
    pub fn penetrations(&self, world: &World) -> BTreeMap<String, f64> {
        let robot = &self.robot;
        let anchors = robot.anchors(&world.q);
        let opening = world.gripper_width;
        let grasped = world.grasp_candidate();
        let held = world.held();
        // The world's parts, named by what they belong to.
        let mut parts: Vec<(WorldPart, &str, Pose, SharedShape)> = Vec::new();
        let (tp, ts) = table();
        parts.push((WorldPart::Table, "table", tp, ts));
        for (i, c) in world.containers.iter().enumerate() {
            if !world.present.get(i).copied().unwrap_or(false) {
                continue;
            }
            // The floor first, then the four walls.
            for (k, (at, h)) in grasp::container_boxes(c.center, c.size, c.kind.wall)
                .iter()
                .enumerate()
            {
                parts.push((
                    if k == 0 {
                        WorldPart::Floor(i)
                    } else {
                        WorldPart::Wall(i)
                    },
                    c.id.as_str(),
                    pose(at),
                    SharedShape::cuboid(h[0] as f32, h[1] as f32, h[2] as f32),
                ));
            }
        }
        let mut held_shape = None;
        for o in &world.objects {
            let Some(h) = hull(o.kind) else { continue };
            if o.at == Where::Held {
                held_shape = Some((o.kind.label, pose(&o.pose), h));
            } else {
                parts.push((WorldPart::Object(o.uid), o.kind.label, pose(&o.pose), h));
            }
        }
        let aabbs: Vec<Aabb> = parts.iter().map(|(_, _, p, s)| s.compute_aabb(p)).collect();
        // What the held object rests on or is let go onto: the floor of the
        // container under it, else the table.
        let below = held.and_then(|u| world.object(u)).map(|o| {
            let p = o.pose.translation.vector;
            world
                .containers
                .iter()
                .enumerate()
                .position(|(i, c)| {
                    world.present.get(i).copied().unwrap_or(false)
                        && (p.x - c.center[0]).abs() <= c.size[0] / 2.0
                        && (p.y - c.center[1]).abs() <= c.size[1] / 2.0
                })
                .map_or(WorldPart::Table, WorldPart::Floor)
        });
        let mut out: BTreeMap<String, f64> = BTreeMap::new();
        // Named only once deep enough: most pairs that get this far touch
        // by less.
        let mut record = |pair: &dyn Fn() -> String, d: f64| {
            if d > PENETRATION_M {
                let e = out.entry(pair()).or_insert(0.0);
                *e = e.max(d);
            }
        };
        for s in self.shapes.iter() {
            let part = &robot.parts[s.part];
            let at = pose(&(robot.part_pose(part, &anchors, opening) * s.local));
            let aabb = s.shape.compute_aabb(&at);
            for (k, (what, name, p, shape)) in parts.iter().enumerate() {
                let exempt = match what {
                    WorldPart::Table => self.mounted.contains(&s.part),
                    WorldPart::Object(u) => {
                        part.role == Role::Finger
                            && (Some(u) == grasped.as_ref() || Some(u) == held.as_ref())
                    }
                    _ => false,
                };
                if exempt || !aabb.intersects(&aabbs[k]) {
                    continue;
                }
                record(
                    &|| format!("{}/{name}", part.name),
                    depth(&at, &s.shape, p, shape),
                );
            }
        }
        if let Some((label, hp, hs)) = &held_shape {
            let aabb = hs.compute_aabb(hp);
            for (k, (what, name, p, shape)) in parts.iter().enumerate() {
                if Some(*what) == below || !aabb.intersects(&aabbs[k]) {
                    continue;
                }
                record(&|| format!("held/{label}/{name}"), depth(hp, hs, p, shape));
            }
        }
        out
    }

    /// Judges `world` now: counts the pairs that came into contact.
    pub fn judge(&mut self, world: &World) {
        let now = self.penetrations(world);
        self.record(now, world.time);
    }

    /// Counts the pairs of `now` (from [`Judge::penetrations`] at `time`)
    /// that were not in contact before.
    pub fn record(&mut self, now: BTreeMap<String, f64>, time: f64) {
        for (pair, d) in &now {
            self.log.deepest_m = self.log.deepest_m.max(*d);
            if !self.touching.contains(pair) {
                self.log.contacts += 1;
                *self.log.pairs.entry(pair.clone()).or_insert(0) += 1;
                if self.log.first.is_none() {
                    self.log.first = Some((time, pair.clone(), *d));
                }
            }
        }
        self.touching = now.into_keys().collect();
    }
}
