//! Collision checks with parry3d: the Panda's links (capsules between
//! neighbouring joint frames, thinner towards the wrist), its fingers (a
//! box), and a held
//! object (its bounding box, fixed to the fingers) against the table, the
//! containers (floor and four walls each) and the other objects (their
//! bounding boxes at their perceived poses).
//!
//! The scene is built from the perceived `EnvState`, so what the robot
//! avoids is what it believes is there. The fingers and a held object are
//! checked against everything by boxes; the links against the table and
//! containers, and against each perceived object's convex hull (of its CAD
//! mesh, at its perceived pose) with [`LINK_MARGIN`] to spare — tighter
//! than its box, so a wrist passing beside a tall neighbour's corner is
//! not refused, a forearm sweeping through a mug is.
//!
//! Resolution: motion planning checks every IK waypoint (at most 2 cm of
//! TCP travel apart) and, where a joint frame would move further between
//! two, configurations between them: no joint frame moves more than
//! [`RESOLUTION`] (3 cm) between two checks. A point of a link lies on the
//! segment between two frames, so it moves no more than they do: under
//! twice the thinnest capsule's radius (4.5 cm), no obstacle of any
//! thickness can pass between two checks of a link unseen.

use nalgebra::{Isometry3, Point3};
use parry3d::bounding_volume::{Aabb, BoundingVolume as _};
use parry3d::math::{Pose, Rot3, Vector};
use parry3d::query;
use parry3d::shape::{Capsule, ConvexPolyhedron, Cuboid, Shape, SharedShape};
use proact_model::arm::{self, DOF, Joints};
use proact_model::robot::Role;
use proact_model::robot::collide::PartShape;
use proact_protocol::{EnvState, Location, ObjectId};
use std::sync::{Arc, OnceLock};

/// Radii of the capsules standing for links 3–7 and the wrist (link 7 to
/// the flange), metres.
pub const LINK_RADII: [f64; 5] = [0.06, 0.06, 0.055, 0.05, 0.045];
/// The capsules' names, in [`LINK_RADII`]'s order.
const LINK_NAMES: [&str; 5] = ["link 3", "link 4", "link 5", "link 6", "link 7"];
/// The most any joint frame moves between two checked configurations of a
/// motion, metres ([`Scene::collision_between`]): under twice the thinnest
/// link capsule's radius (4.5 cm), so no obstacle of any thickness passes
/// between two checks of a link unseen; and under the smallest extent of
/// any library object (3 cm), for the fingers.
pub const RESOLUTION: f64 = 0.03;

/// How far the links keep from a perceived object's convex hull, metres
/// (on top of the capsules' radii): room for the pose's error.
pub const LINK_MARGIN: f64 = 0.005;

/// Thickness assumed for container walls and floors, metres.
pub const WALL: f64 = 0.008;

fn pose(iso: &Isometry3<f64>) -> Pose {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    Pose::from_parts(
        Vector::new(t.x as f32, t.y as f32, t.z as f32),
        Rot3::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32),
    )
}

fn cuboid(half: [f64; 3]) -> Cuboid {
    Cuboid::new(Vector::new(half[0] as f32, half[1] as f32, half[2] as f32))
}

/// One fixed obstacle.
#[derive(Debug, Clone)]
struct Obstacle {
    what: String,
    pose: Pose,
    shape: Cuboid,
    /// An object (not the table or a container part).
    object: bool,
    /// The container this part belongs to, if one.
    container: Option<String>,
    /// A container's wall (not its floor).
    wall: bool,
    /// Its world-aligned bounding box, for a cheap first test.
    aabb: Aabb,
    /// An object's convex hull (object frame) and its pose: what the
    /// links are checked against.
    hull: Option<(Pose, Arc<ConvexPolyhedron>, Aabb)>,
    /// The object being grasped: the fingers close on it, the hand body
    /// and the links must not touch its hull.
    grasped: bool,
}

/// The convex hull of a library object's CAD mesh, in its own frame, by
/// label (built once, by the kind).
fn hull(label: &str) -> Option<Arc<ConvexPolyhedron>> {
    proact_model::objects::object(label)?.hull()
}

impl Obstacle {
    /// A perceived object: its box at its pose, and its hull.
    fn of_object(o: &proact_protocol::Object) -> Self {
        let mut ob = Obstacle::new(
            format!("object {} ({})", o.id, o.label),
            pose(&box_pose(&o.label, &o.pose)),
            cuboid(half_extents(&o.label)),
            true,
            None,
        );
        ob.hull = hull(&o.label).map(|h| {
            let at = pose(&crate::isometry(&o.pose));
            let aabb = h.compute_aabb(&at);
            (at, h, aabb)
        });
        ob
    }

    /// The table: the one obstacle that is neither an object nor part of a
    /// container.
    fn is_table(&self) -> bool {
        !self.object && self.container.is_none()
    }

    fn new(
        what: String,
        pose: Pose,
        shape: Cuboid,
        object: bool,
        container: Option<String>,
    ) -> Self {
        let aabb = shape.compute_aabb(&pose);
        Self {
            what,
            pose,
            shape,
            object,
            container,
            wall: false,
            aabb,
            hull: None,
            grasped: false,
        }
    }
}

/// A held object: its half extents and its pose in the TCP frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Held {
    pub half: [f64; 3],
    pub in_tcp: Isometry3<f64>,
}

impl Held {
    /// How far apart the fingers are when closed on it: its box's extent
    /// along the TCP's y axis (the axis the fingers close on).
    pub fn across(&self) -> f64 {
        extent_along(&self.in_tcp.rotation, self.half, &nalgebra::Vector3::y())
    }
}

/// The extent of a box of half extents `half`, turned by `rot`, along the
/// unit vector `axis` (all in one frame).
pub fn extent_along(
    rot: &nalgebra::UnitQuaternion<f64>,
    half: [f64; 3],
    axis: &nalgebra::Vector3<f64>,
) -> f64 {
    (0..3)
        .map(|k| 2.0 * half[k] * (rot * nalgebra::Vector3::ith(k, 1.0)).dot(axis).abs())
        .sum()
}

/// What the hand is doing, for the finger box: empty with the fingers
/// `Open(m)` apart, or closed on a held object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Hand<'a> {
    Open(f64),
    Holding(&'a Held),
}

impl Hand<'_> {
    /// Empty, the fingers as far apart as they go.
    pub fn open() -> Hand<'static> {
        Hand::Open(arm::max_opening())
    }

    fn held(&self) -> Option<&Held> {
        match self {
            Hand::Open(_) => None,
            Hand::Holding(h) => Some(h),
        }
    }

    /// The distance between the fingers, metres.
    pub fn opening(&self) -> f64 {
        match self {
            Hand::Open(w) => w.clamp(0.0, arm::max_opening()),
            Hand::Holding(h) => h.across().min(arm::max_opening()),
        }
    }
}

/// The hand body's and the fingers' collision shapes from the robot
/// description, built once: the hand's own shapes (its body narrows
/// towards the fingers), each finger as the convex hull of its shapes (a
/// few millimetres more than its notch, one test instead of four).
fn hand_shapes() -> &'static [PartShape] {
    static S: OnceLock<Vec<PartShape>> = OnceLock::new();
    S.get_or_init(|| proact_model::robot::collide::hand(arm::robot()))
}

/// The description's collision shapes of arm links 3 to 7 (the base
/// links stand on the table and never come near anything), built once.
fn link_shapes() -> &'static [PartShape] {
    static S: OnceLock<Vec<PartShape>> = OnceLock::new();
    S.get_or_init(|| {
        proact_model::robot::collide::shapes(
            arm::robot(),
            |r| matches!(r, Role::Link(i) if (3..=DOF).contains(&i)),
        )
    })
}

/// What of the hand the checks see (`motion.hand`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
pub enum HandModel {
    /// The body and both fingers as the robot description has them, its
    /// links 3 to 7 as it shapes them, and the grasped object's hull kept
    /// clear of all but the fingers (`"described"`, the default).
    #[default]
    #[serde(rename = "described")]
    Described,
    /// The fingers only, as one thin plate either side 4.4 cm up from the
    /// TCP, no hand body, and the links as the planner's own capsules
    /// between the joint frames (`"fingers"`): the fallback of
    /// `motion.hand_fallback` where no way clears the real hand; the
    /// simulator's contact judge reports what the hand then touches.
    #[serde(rename = "fingers")]
    FingersOnly,
}

/// How thick a finger is in the [`HandModel::FingersOnly`] plates, metres
/// (and in the 2-D finger footprints release spots are ranked by; the
/// motion planned to the best spots checks the hand the planner checks).
pub const PLATE_THICKNESS: f64 = 0.005;

/// The obstacles of one planning problem.
#[derive(Debug, Clone, Default)]
pub struct Scene {
    obstacles: Vec<Obstacle>,
    /// A container a held object is being lifted straight out of: it fits
    /// there, so its walls are not checked against it.
    lifting_from: Option<String>,
    /// A held object rising straight up off the table it stands on (a
    /// pick stopped just after the grasp): not checked against the table.
    off_table: bool,
    /// How far the links keep from objects' hulls, metres.
    link_margin: f64,
    /// What of the hand is checked.
    hand_model: HandModel,
}

/// Half extents of a library object (a 5 cm cube for unknown labels).
pub fn half_extents(label: &str) -> [f64; 3] {
    proact_model::objects::object(label).map_or([0.025; 3], |k| k.size().map(|s| s / 2.0))
}

/// The pose of an object's bounding box: its perceived pose, upright for a
/// ball (its orientation is arbitrary, and a tilted box around it would
/// reach below the table it rests on).
pub fn box_pose(label: &str, pose: &proact_protocol::Pose) -> Isometry3<f64> {
    let iso = crate::isometry(pose);
    let ball = proact_model::objects::object(label)
        .is_some_and(|k| k.symmetry == proact_model::objects::Symmetry::Sphere);
    if ball {
        Isometry3::from_parts(iso.translation, nalgebra::UnitQuaternion::identity())
    } else {
        iso
    }
}

impl Scene {
    /// The table, the containers and every object of `state` except those
    /// in `ignore` and the one in the gripper.
    pub fn from_state(state: &EnvState, ignore: &[ObjectId]) -> Self {
        let mut obstacles = vec![Obstacle::new(
            "the table".into(),
            pose(&Isometry3::translation(0.5, 0.0, -0.02)),
            cuboid([1.5, 1.5, 0.02]),
            false,
            None,
        )];
        for c in &state.containers {
            let (lo, hi) = (c.min, c.max);
            let (cx, cy) = ((lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0);
            let (hx, hy, hz) = (
                (hi[0] - lo[0]) / 2.0,
                (hi[1] - lo[1]) / 2.0,
                (hi[2] - lo[2]) / 2.0,
            );
            let cz = (lo[2] + hi[2]) / 2.0;
            let w = WALL / 2.0;
            let parts = [
                ("floor", [cx, cy, lo[2] + w], [hx, hy, w]),
                ("wall", [lo[0] + w, cy, cz], [w, hy, hz]),
                ("wall", [hi[0] - w, cy, cz], [w, hy, hz]),
                ("wall", [cx, lo[1] + w, cz], [hx, w, hz]),
                ("wall", [cx, hi[1] - w, cz], [hx, w, hz]),
            ];
            for (part, p, half) in parts {
                obstacles.push(Obstacle {
                    wall: part == "wall",
                    ..Obstacle::new(
                        format!("the {part} of {}", c.id),
                        pose(&Isometry3::translation(p[0], p[1], p[2])),
                        cuboid(half),
                        false,
                        Some(c.id.to_string()),
                    )
                });
            }
        }
        for o in &state.objects {
            if ignore.contains(&o.id) || o.location == Location::Gripper {
                continue;
            }
            obstacles.push(Obstacle::of_object(o));
        }
        Self {
            obstacles,
            lifting_from: None,
            off_table: false,
            link_margin: LINK_MARGIN,
            hand_model: HandModel::default(),
        }
    }

    /// A scene of one box, `half` extents at `at` (an object where it may
    /// come to stand), for what the hand at a grasp touches of it alone
    /// ([`Scene::hand_hit`]).
    pub fn of_box(at: &Isometry3<f64>, half: [f64; 3]) -> Self {
        Self {
            obstacles: vec![Obstacle::new(
                "the object let go there".into(),
                pose(at),
                cuboid(half),
                true,
                None,
            )],
            link_margin: LINK_MARGIN,
            ..Self::default()
        }
    }

    /// A scene of one object of `label` standing at `at`, as a pick that
    /// closes on it sees it ([`Scene::with_grasped`]): its hull, which all
    /// but the fingers keep clear of.
    pub fn grasping(label: &str, at: &Isometry3<f64>) -> Self {
        let mut ob = Obstacle::new(
            format!("the {label} grasped"),
            pose(at),
            cuboid(half_extents(label)),
            true,
            None,
        );
        ob.grasped = true;
        ob.hull = hull(label).map(|h| {
            let p = pose(at);
            let aabb = h.compute_aabb(&p);
            (p, h, aabb)
        });
        Self {
            obstacles: vec![ob],
            link_margin: LINK_MARGIN,
            ..Self::default()
        }
    }

    /// The same scene with `o`, the object a pick closes on, for the hand
    /// body and the links to keep clear of (its hull, as the contact judge
    /// sees it): only the fingers may touch it. With the described hand
    /// only; the fingers-only model has no body to check.
    pub fn with_grasped(&self, o: &proact_protocol::Object) -> Self {
        let mut out = self.clone();
        if self.hand_model == HandModel::Described {
            out.obstacles.push(Obstacle {
                grasped: true,
                ..Obstacle::of_object(o)
            });
        }
        out
    }

    /// The same scene with every perceived object's box `slack` metres
    /// smaller on each side (never below 5 mm): what a plan may brush
    /// against when the estimated poses are known to be off by up to that
    /// much. The table and the containers, fixtures of the workcell, keep
    /// their size.
    pub fn with_object_slack(&self, slack: f64) -> Self {
        let mut out = self.clone();
        if slack <= 0.0 {
            return out;
        }
        for ob in out.obstacles.iter_mut().filter(|o| o.object) {
            let h = ob.shape.half_extents;
            let shrink = |v: f32| (v - slack as f32).max(0.005_f32.min(v));
            ob.shape = Cuboid::new(Vector::new(shrink(h.x), shrink(h.y), shrink(h.z)));
            ob.aabb = ob.shape.compute_aabb(&ob.pose);
        }
        // The links may come as much closer to the objects' hulls.
        out.link_margin = (out.link_margin - slack).max(0.0);
        out
    }

    /// The same scene with the links kept `margin` metres from objects'
    /// hulls ([`LINK_MARGIN`] by default).
    pub fn with_link_margin(&self, margin: f64) -> Self {
        Self {
            link_margin: margin.max(0.0),
            ..self.clone()
        }
    }

    /// The same scene checked with `model` of the hand.
    pub fn with_hand_model(&self, model: HandModel) -> Self {
        Self {
            hand_model: model,
            ..self.clone()
        }
    }

    /// The same scene for lifting a held object straight out of `container`.
    pub fn lifting_out_of(&self, container: Option<&str>) -> Self {
        Self {
            lifting_from: container.map(str::to_owned),
            ..self.clone()
        }
    }

    /// The same scene without the objects and container walls whose boxes
    /// already intersect a box of half extents `half` at `at` (the object
    /// about to be lifted). Two solids cannot overlap, so such an overlap is
    /// a perception error (a pose or a settling prediction a few
    /// millimetres, or beside a wall a couple of centimetres, off); checking
    /// the lift straight up against it would refuse every lift until the
    /// estimate improves. The table and container floors stay.
    /// Returns the scene and what was left out.
    pub fn clearing(&self, at: &Isometry3<f64>, half: [f64; 3]) -> (Self, Vec<String>) {
        let (p, shape) = (pose(at), cuboid(half));
        let mut cleared = Vec::new();
        let obstacles = self
            .obstacles
            .iter()
            .filter(|ob| {
                let overlaps = (ob.object || ob.wall)
                    && query::intersection_test(&p, &shape, &ob.pose, &ob.shape)
                        .map(|r| r.intersecting)
                        .unwrap_or(false);
                if overlaps {
                    cleared.push(ob.what.clone());
                }
                !overlaps
            })
            .cloned()
            .collect();
        (
            Self {
                obstacles,
                lifting_from: self.lifting_from.clone(),
                off_table: self.off_table,
                link_margin: self.link_margin,
                hand_model: self.hand_model,
            },
            cleared,
        )
    }

    /// What the arm touches on its way from `a` (checked before) to `b`,
    /// if anything: `b`, and configurations between them (linear in joint
    /// space, as the trajectory passes) wherever a joint frame would
    /// otherwise move more than [`RESOLUTION`] between two checks.
    pub fn collision_between(&self, a: &Joints, b: &Joints, hand: Hand) -> Option<String> {
        let (fa, fb) = (arm::link_frames(a), arm::link_frames(b));
        let moved = fa
            .iter()
            .zip(&fb)
            .map(|(x, y)| (x.translation.vector - y.translation.vector).norm())
            .fold(0.0, f64::max);
        let n = (moved / RESOLUTION).ceil().max(1.0) as usize;
        for k in 1..n {
            let f = k as f64 / n as f64;
            let q: Joints = std::array::from_fn(|j| a[j] + (b[j] - a[j]) * f);
            if let Some(hit) = self.collision(&q, hand) {
                return Some(hit);
            }
        }
        self.collision(b, hand)
    }

    /// What the arm at `q`, its hand as `hand`, touches, if anything.
    pub fn collision(&self, q: &Joints, hand: Hand) -> Option<String> {
        self.first_hit(q, hand)
            .map(|(part, k)| format!("{part} would hit {}", self.obstacles[k].what))
    }

    /// Whether the object held at `q` touches the table (it still stands
    /// on it: the hand closed on it and has not lifted it yet).
    pub fn held_on_table(&self, q: &Joints, hand: Hand) -> bool {
        hand.held()
            .is_some_and(|h| self.box_on_table(&(arm::tcp(q) * h.in_tcp), h.half))
    }

    /// Whether a box of half extents `half` at `at` touches the table (an
    /// object standing on it, or perceived a millimetre into it).
    pub fn box_on_table(&self, at: &Isometry3<f64>, half: [f64; 3]) -> bool {
        let (p, shape) = (pose(at), cuboid(half));
        self.obstacles.iter().filter(|ob| ob.is_table()).any(|ob| {
            query::intersection_test(&p, &shape, &ob.pose, &ob.shape)
                .map(|r| r.intersecting)
                .unwrap_or(false)
        })
    }

    /// The same scene for a held object rising straight up off the table.
    pub fn rising_off_table(&self) -> Self {
        Self {
            off_table: true,
            ..self.clone()
        }
    }

    /// The same scene without the objects the arm at `q` already touches,
    /// and what they were: the way out of a motion stopped part way down to
    /// one (rising straight up from it). Tables and walls stay.
    pub fn leaving(&self, q: &Joints, hand: Hand) -> (Self, Vec<String>) {
        let mut out = self.clone();
        let mut left = Vec::new();
        while let Some((_, k)) = out.first_hit(q, hand) {
            if !out.obstacles[k].object {
                break;
            }
            left.push(out.obstacles.remove(k).what);
        }
        (out, left)
    }

    /// The first part of the arm that touches something, and the index of
    /// what it touches.
    fn first_hit(&self, q: &Joints, hand: Hand) -> Option<(&'static str, usize)> {
        let held = hand.held();
        let frames = arm::link_frames(q);
        let tcp = arm::tcp(q);
        // Links 3 to 7 and the wrist as capsules between neighbouring frame
        // origins, thinner towards the hand (the base links stand on the
        // table and never come near anything).
        let mut parts: Vec<(&'static str, Pose, SharedShape)> = Vec::with_capacity(16);
        match self.hand_model {
            // The description's links 3 to 7, as it shapes them.
            HandModel::Described => {
                let robot = arm::robot();
                let anchors = robot.anchors(q);
                for s in link_shapes() {
                    let Role::Link(i) = s.role else { continue };
                    let at =
                        robot.part_pose(&robot.parts[s.part], &anchors, hand.opening()) * s.local;
                    parts.push((LINK_NAMES[i - 3], pose(&at), s.shape.clone()));
                }
            }
            HandModel::FingersOnly => {
                for i in 2..frames.len() - 1 {
                    let a: Point3<f64> = frames[i].translation.vector.into();
                    let b: Point3<f64> = frames[i + 1].translation.vector.into();
                    let cap = Capsule::new(
                        Vector::new(a.x as f32, a.y as f32, a.z as f32),
                        Vector::new(b.x as f32, b.y as f32, b.z as f32),
                        LINK_RADII[i - 2] as f32,
                    );
                    parts.push((LINK_NAMES[i - 2], Pose::IDENTITY, SharedShape::new(cap)));
                }
            }
        }
        // The hand body and the fingers, `hand.opening()` apart, as the
        // robot description has them.
        self.push_hand(&mut parts, &frames[DOF - 1], &tcp, hand);
        if let Some(h) = held {
            parts.push((
                "the held object",
                pose(&(tcp * h.in_tcp)),
                SharedShape::new(cuboid(h.half)),
            ));
        }
        self.hit(&parts)
    }

    /// The hand body and fingers (or the plates of
    /// [`HandModel::FingersOnly`]), `hand.opening()` apart, with link 7 at
    /// `link7` and the TCP at `tcp`.
    fn push_hand(
        &self,
        parts: &mut Vec<(&'static str, Pose, SharedShape)>,
        link7: &Isometry3<f64>,
        tcp: &Isometry3<f64>,
        hand: Hand,
    ) {
        match self.hand_model {
            HandModel::Described => {
                let robot = arm::robot();
                // The hand's parts are fixed to link 7 (the description
                // says so): only that anchor counts.
                let mut anchors = [Isometry3::identity(); DOF + 1];
                anchors[DOF] = *link7;
                for hs in hand_shapes() {
                    let at =
                        robot.part_pose(&robot.parts[hs.part], &anchors, hand.opening()) * hs.local;
                    let name = if hs.role == Role::Finger {
                        "the fingers"
                    } else {
                        "the hand"
                    };
                    parts.push((name, pose(&at), hs.shape.clone()));
                }
            }
            HandModel::FingersOnly => {
                let fingers = tcp * Isometry3::translation(0.0, 0.0, -0.022);
                parts.push((
                    "the fingers",
                    pose(&fingers),
                    SharedShape::new(cuboid([
                        0.01,
                        hand.opening() / 2.0 + PLATE_THICKNESS,
                        0.022,
                    ])),
                ));
            }
        }
    }

    /// What the hand at TCP pose `tcp` (with `hand`'s opening; no held
    /// object) touches, if anything: a grasp pose's first test, before any
    /// motion to it is planned.
    pub fn hand_hit(&self, tcp: &Isometry3<f64>, hand: Hand) -> Option<String> {
        static LINK7_IN_TCP: OnceLock<Isometry3<f64>> = OnceLock::new();
        let l7 = LINK7_IN_TCP.get_or_init(|| {
            let r = arm::robot();
            r.tcp(&r.ready).inverse() * r.link_frames(&r.ready)[DOF - 1]
        });
        let mut parts = Vec::with_capacity(8);
        self.push_hand(&mut parts, &(tcp * l7), tcp, Hand::Open(hand.opening()));
        self.hit(&parts)
            .map(|(part, k)| format!("{part} would hit {}", self.obstacles[k].what))
    }

    /// The first of `parts` that touches something, and the index of what
    /// it touches.
    fn hit(&self, parts: &[(&'static str, Pose, SharedShape)]) -> Option<(&'static str, usize)> {
        let margin = self.link_margin as f32;
        for &(name, ref p, ref shape) in parts {
            let is_link = name.starts_with("link");
            let is_held = name == "the held object";
            let part_box = shape.compute_aabb(p);
            for (k, ob) in self.obstacles.iter().enumerate() {
                // The object being grasped: the fingers close on it; the
                // hand body and the links against its hull.
                if ob.grasped {
                    let Some((at, h, aabb)) = &ob.hull else {
                        continue;
                    };
                    if name == "the fingers" || !part_box.intersects(aabb) {
                        continue;
                    }
                    let hit = query::intersection_test(p, shape.as_ref(), at, h.as_ref())
                        .map(|r| r.intersecting)
                        .unwrap_or(false);
                    if hit {
                        return Some((name, k));
                    }
                    continue;
                }
                // The links against an object: its hull, the margin kept
                // (a wrist passing a few millimetres from a tall
                // neighbour's box corner is common in a crowded basket and
                // harmless to its real shape; a link through it is not).
                if is_link && ob.object {
                    let Some((at, h, aabb)) = &ob.hull else {
                        continue;
                    };
                    if !part_box.loosened(margin).intersects(aabb) {
                        continue;
                    }
                    let near = query::distance(p, shape.as_ref(), at, h.as_ref())
                        .map(|d| d.distance <= margin)
                        .unwrap_or(false);
                    if near {
                        return Some((name, k));
                    }
                    continue;
                }
                // Boxes apart: shapes apart (most pairs end here).
                if !part_box.intersects(&ob.aabb) {
                    continue;
                }
                if is_held && ob.container.is_some() && ob.container == self.lifting_from {
                    continue;
                }
                if is_held && self.off_table && ob.is_table() {
                    continue;
                }
                let hit = query::intersection_test(p, shape.as_ref(), &ob.pose, &ob.shape)
                    .map(|r| r.intersecting)
                    .unwrap_or(false);
                if hit {
                    return Some((name, k));
                }
            }
        }
        None
    }
}

#[cfg(all(test, feature = "sim"))]
mod tests {
    use proact_protocol::RobotId;

    use super::*;

    fn s1() -> (proact_sim::world::World, EnvState) {
        let p = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../config/scenarios/S1.toml");
        let s = proact_sim::scenario::Scenario::load(&p).expect("S1");
        let w = proact_sim::world::World::new(&s, 30.0);
        let st = w.truth(&RobotId::new("r1").expect("id"), 0);
        (w, st)
    }

    /// A state with one `label` at `p` (upright) and nothing else.
    fn one(label: &str, p: [f64; 3]) -> EnvState {
        let (_, mut st) = s1();
        st.containers.clear();
        st.objects.truncate(1);
        st.objects[0].label = label.into();
        st.objects[0].pose = proact_protocol::Pose {
            p,
            q: [0.0, 0.0, 0.0, 1.0],
        };
        st.objects[0].location = Location::Table;
        st
    }

    #[test]
    fn a_forearm_through_a_mug_is_a_collision_and_a_ball_beyond_the_margin_is_not() {
        // Issue 16: links were checked against the table and containers
        // only; a forearm sweeping through a mug passed.
        let q = arm::ready();
        let frames = arm::link_frames(&q);
        // Halfway along link 4 (between the frames of joints 4 and 5).
        let mid = (frames[3].translation.vector + frames[4].translation.vector) / 2.0;
        let st = one("mug", [mid.x, mid.y, mid.z]);
        // The planner's own capsules (`motion.hand = "fingers"`).
        let hit = Scene::from_state(&st, &[])
            .with_hand_model(HandModel::FingersOnly)
            .collision(&q, Hand::open())
            .expect("the forearm is inside the mug");
        assert!(hit.starts_with("link") && hit.contains("(mug)"), "{hit}");
        // Beside the link, beyond its radius and the margin from the
        // ball's hull: clear; within the margin: not.
        let axis = (frames[4].translation.vector - frames[3].translation.vector).normalize();
        let n = axis.cross(&nalgebra::Vector3::z()).normalize();
        let beside = |gap: f64| {
            let c = mid + n * (LINK_RADII[1] + 0.0365 + gap);
            Scene::from_state(&one("baseball", [c.x, c.y, c.z]), &[])
                .with_hand_model(HandModel::FingersOnly)
                .collision(&q, Hand::open())
        };
        assert_eq!(beside(LINK_MARGIN + 0.003), None);
        assert!(beside(LINK_MARGIN - 0.004).is_some(), "within the margin");
    }

    #[test]
    fn the_described_links_are_the_descriptions_shapes() {
        // FR3 link 7 has a second capsule 6 cm out along its x axis (the
        // flange's side); the planner's own capsule runs along the joint
        // axis. A ball against that side is hit by the described links
        // and not by the capsules.
        let q = arm::ready();
        let l7 = arm::link_frames(&q)[DOF - 1];
        let c = l7 * Point3::new(0.06 + 0.03 + 0.0365 - 0.004, 0.0, 0.082);
        let st = one("baseball", [c.x, c.y, c.z]);
        let scene = Scene::from_state(&st, &[]);
        let hit = scene
            .with_hand_model(HandModel::Described)
            .collision(&q, Hand::open())
            .expect("the described link 7 touches the ball");
        assert!(hit.starts_with("link 7"), "{hit}");
        assert_eq!(
            scene
                .with_hand_model(HandModel::FingersOnly)
                .collision(&q, Hand::open()),
            None
        );
    }

    #[test]
    fn no_obstacle_passes_unseen_between_two_checked_configurations() {
        // A joint-space step that carries link 7 across a cube between
        // two clear configurations: both ends clear, the way between not.
        let a = arm::ready();
        let mut b = a;
        b[0] += 0.9;
        let fa = arm::link_frames(&a);
        let fb = arm::link_frames(&b);
        let halfway: Joints = std::array::from_fn(|j| a[j] + (b[j] - a[j]) * 0.5);
        let m = arm::link_frames(&halfway)[6].translation.vector;
        let st = one("cube", [m.x, m.y, m.z]);
        let scene = Scene::from_state(&st, &[]).with_hand_model(HandModel::FingersOnly);
        assert_eq!(scene.collision(&a, Hand::open()), None);
        assert_eq!(scene.collision(&b, Hand::open()), None);
        let moved = (fa[6].translation.vector - fb[6].translation.vector).norm();
        assert!(moved > 0.2, "a long step: {moved}");
        let hit = scene
            .collision_between(&a, &b, Hand::open())
            .expect("the cube lies on the way");
        assert!(hit.contains("(cube)"), "{hit}");
    }

    #[test]
    fn the_ready_pose_is_free_and_a_hand_in_a_basket_wall_is_not() {
        // The fingers-only plate (between the fingers: an object centred
        // on the TCP is in it).
        let (w, st) = s1();
        let scene = Scene::from_state(&st, &[]).with_hand_model(HandModel::FingersOnly);
        assert_eq!(scene.collision(&w.q, Hand::open()), None);
        // Fingers down at the red basket's near wall, 5 cm above the table.
        let c = &st.containers[0];
        let wall_x = c.min[0] + WALL / 2.0;
        let target = Isometry3::from_parts(
            nalgebra::Translation3::new(wall_x, (c.min[1] + c.max[1]) / 2.0, 0.05),
            nalgebra::UnitQuaternion::from_axis_angle(
                &nalgebra::Vector3::x_axis(),
                std::f64::consts::PI,
            ),
        );
        let q = proact_model::ik::solve(&target, &w.q).expect("reachable");
        let hit = scene.collision(&q, Hand::open()).expect("collides");
        assert!(hit.contains("red_basket"), "{hit}");
        // An object in the way.
        let o = &st.objects[0];
        let target = Isometry3::from_parts(
            nalgebra::Translation3::new(o.pose.p[0], o.pose.p[1], o.pose.p[2]),
            target.rotation,
        );
        let q = proact_model::ik::solve(&target, &w.q).expect("reachable");
        assert!(
            scene
                .collision(&q, Hand::open())
                .expect("collides")
                .contains(&format!("object {}", o.id))
        );
        let without = Scene::from_state(&st, &[o.id]).with_hand_model(HandModel::FingersOnly);
        assert_eq!(
            without.collision(&q, Hand::open()),
            None,
            "the object being picked is ignored"
        );
    }

    #[test]
    fn objects_already_overlapping_the_lifted_one_are_perception_errors() {
        let (_, mut st) = s1();
        // Perception puts object 2 half into object 1 (a pose a few mm off
        // would do the same); object 3 stays where it is.
        let (a, b) = (st.objects[0].clone(), st.objects[2].clone());
        st.objects[1].pose.p = [a.pose.p[0] + 0.01, a.pose.p[1], a.pose.p[2]];
        let scene = Scene::from_state(&st, &[a.id]);
        let at = Isometry3::translation(a.pose.p[0], a.pose.p[1], a.pose.p[2]);
        let (cleared, what) = scene.clearing(&at, half_extents(&a.label));
        assert_eq!(
            what,
            vec![format!(
                "object {} ({})",
                st.objects[1].id, st.objects[1].label
            )]
        );
        assert_eq!(cleared.obstacles.len(), scene.obstacles.len() - 1);
        // A box that is really in the way is still checked.
        let far = Isometry3::translation(b.pose.p[0], b.pose.p[1], b.pose.p[2] + 0.2);
        let (kept, none) = scene.clearing(&far, half_extents(&a.label));
        assert!(none.is_empty());
        assert_eq!(kept.obstacles.len(), scene.obstacles.len());
    }
}
