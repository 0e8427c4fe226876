//! The simulated world: objects on the table, in containers or in the
//! gripper; a kinematic Panda whose gripper attaches the object between its
//! fingers when it closes and releases it when it opens; released objects
//! settle into the container below or onto the table; disturbances fire at
//! a simulated time or at a point of an action; a fixed-tick clock.
//!
//! Deterministic: the same scenario gives the same world, tick by tick. The
//! simulator's object identities (`uid`) are ground truth; perception never
//! sees them (it sees pixels) and assigns its own IDs.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use proact_protocol::{ContainerId, EnvState, Goal, Gripper, Location, Object, RobotId, V1};

use crate::scenario::{Change, ContainerSpec, ObjectSpec, Placement, RemoveTarget, Scenario, When};
use proact_model::objects::ObjectKind;
use proact_model::panda::{self, Joints};
use proact_model::reach;

/// How far from an object's centre fully open fingers reach (half the
/// 8 cm opening, the 5 mm finger, 1 cm to spare), metres.
pub const FINGER_ROOM: f64 = 0.055;

/// How close (metres, horizontally) the TCP must be to an object's centre
/// for a closing gripper to grasp it.
pub const GRASP_RADIUS: f64 = 0.03;
/// Gripper opening (distance between the fingers) below which it is closed.
pub const CLOSED_WIDTH: f64 = 0.01;

/// Where a simulated object is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Where {
    Table,
    /// Inside container number `i` of the scenario.
    In(usize),
    Held,
}

/// One simulated object.
#[derive(Debug, Clone, PartialEq)]
pub struct SimObject {
    /// Ground-truth identity, 1-based in order of appearance.
    pub uid: u32,
    pub kind: &'static ObjectKind,
    /// Pose of the bounding-box centre in the base frame.
    pub pose: Isometry3<f64>,
    pub at: Where,
}

/// Something a disturbance did, for events and for the evaluation.
#[derive(Debug, Clone, PartialEq)]
pub enum Fired {
    Added {
        uid: u32,
    },
    Removed {
        uid: u32,
    },
    /// A container taken away, with the objects that were in it.
    ContainerRemoved {
        id: ContainerId,
        objects: Vec<u32>,
    },
    GoalChanged,
}

/// The world state.
#[derive(Debug, Clone)]
pub struct World {
    /// Every container of the scenario, in file order; `Where::In(i)`
    /// indexes this list. See `present` for the ones still there.
    pub containers: Vec<ContainerSpec>,
    /// Whether each container is still in the work cell.
    pub present: Vec<bool>,
    pub objects: Vec<SimObject>,
    pub goal: Goal,
    pub q: Joints,
    /// Distance between the fingers, 0 to 0.08 m.
    pub gripper_width: f64,
    /// The held object's uid and its pose in the TCP frame.
    held: Option<(u32, Isometry3<f64>)>,
    disturbances: Vec<(When, Change, bool)>,
    next_uid: u32,
    /// Simulated time, seconds.
    pub time: f64,
    pub tick: u64,
    pub tick_hz: f64,
    /// The action being executed (counting from 1) and its progress 0–1.
    action: Option<(u32, f64)>,
}

fn yaw(a: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a)
}

/// How many floor slots a container has ([`World::slot`]).
const SLOTS: usize = 5;

/// How much of the way to a container's centre a slot out of the arm's
/// reach is pulled at a time ([`World::slot`]).
const REACH_PULL: f64 = 0.05;

/// Spots along each side of a container's floor searched for room when no
/// slot has any (this many intervals: 9 × 9 spots).
const ROOM_GRID: u32 = 8;

/// Which slot of a container an object put into it takes.
#[derive(Debug, Clone, Copy)]
enum Slot {
    /// The next in order (a scenario's initial contents).
    Next,
    /// The one with the most room ([`World::roomiest_slot`]).
    Roomiest,
}

impl World {
    /// The scenario's initial world, the arm in the ready pose.
    pub fn new(scenario: &Scenario, tick_hz: f64) -> Self {
        let mut w = Self {
            containers: scenario.containers.clone(),
            present: vec![true; scenario.containers.len()],
            objects: Vec::new(),
            goal: scenario.goal.clone(),
            q: panda::READY,
            gripper_width: 2.0 * panda::FINGER_MAX,
            held: None,
            disturbances: scenario
                .disturbances
                .iter()
                .map(|d| (d.when, d.change.clone(), false))
                .collect(),
            next_uid: 1,
            time: 0.0,
            tick: 0,
            tick_hz,
            action: None,
        };
        for spec in &scenario.objects {
            w.spawn(spec);
        }
        w
    }

    fn container_index(&self, id: &ContainerId) -> Option<usize> {
        self.containers.iter().position(|c| c.id == *id)
    }

    /// Puts the object of `spec` into the world, into a container at the
    /// next slot in order (how a scenario's initial contents are laid out).
    pub(crate) fn spawn(&mut self, spec: &ObjectSpec) -> u32 {
        self.spawn_with(spec, Slot::Next)
    }

    fn spawn_with(&mut self, spec: &ObjectSpec, rule: Slot) -> u32 {
        let uid = self.next_uid;
        self.next_uid += 1;
        let half = spec.kind.size()[2] / 2.0;
        let (pose, at) = match &spec.at {
            Placement::Table { x, y } => (
                Isometry3::from_parts(Translation3::new(*x, *y, half), yaw(spec.yaw)),
                Where::Table,
            ),
            Placement::Container(id) => {
                let i = self.container_index(id).unwrap_or(0);
                let (x, y) = match rule {
                    Slot::Next => {
                        let n = self.objects.iter().filter(|o| o.at == Where::In(i)).count();
                        self.slot(i, n)
                    }
                    Slot::Roomiest => self.roomiest_slot(i, spec.kind),
                };
                let floor = self.containers[i].kind.wall;
                (
                    Isometry3::from_parts(Translation3::new(x, y, floor + half), yaw(spec.yaw)),
                    Where::In(i),
                )
            }
            Placement::Gripper => {
                let tcp = panda::tcp(&self.q);
                // Held upright, centred between the fingertips.
                let pose = Isometry3::from_parts(tcp.translation, yaw(spec.yaw));
                self.held = Some((uid, tcp.inverse() * pose));
                self.gripper_width = spec.kind.size()[1].min(2.0 * panda::FINGER_MAX);
                (pose, Where::Held)
            }
        };
        self.objects.push(SimObject {
            uid,
            kind: spec.kind,
            pose,
            at,
        });
        uid
    }

    /// Where the n-th object placed into container `i` goes: a 2 × 2 grid
    /// of the floor, then the centre — each spot at least [`FINGER_ROOM`]
    /// inside the walls, so that open fingers fit down beside it, and
    /// within the arm's reach ([`World::within_reach`]): a corner of a
    /// basket near the edge of the reach is pulled towards its centre
    /// (which the scenario validator checks) until a top-down hand gets
    /// there. A person laying out the scene puts things where the robot
    /// can take them; the validator accepting a scenario whose objects the
    /// arm cannot reach would be a promise broken (G7-0248: a tennis ball
    /// in the far corner of a basket 0.83 m out).
    fn slot(&self, i: usize, n: usize) -> (f64, f64) {
        let c = &self.containers[i];
        let room = |size: f64| {
            (size / 4.0)
                .min(size / 2.0 - c.kind.wall - FINGER_ROOM)
                .max(0.0)
        };
        let (dx, dy) = (room(c.size[0]), room(c.size[1]));
        let offsets: [(f64, f64); SLOTS] = [(-dx, -dy), (dx, dy), (-dx, dy), (dx, -dy), (0.0, 0.0)];
        let (ox, oy) = offsets[n % SLOTS];
        let mut k = 0.0;
        while k < 1.0
            && !self.within_reach(
                i,
                (c.center[0] + ox * (1.0 - k), c.center[1] + oy * (1.0 - k)),
            )
        {
            k += REACH_PULL;
        }
        let k = k.min(1.0);
        (c.center[0] + ox * (1.0 - k), c.center[1] + oy * (1.0 - k))
    }

    /// Whether a top-down hand reaches `(x, y)` in container `i` at any
    /// finger yaw ([`reach::reachable`]) both low (fingertips 2 cm over
    /// its floor) and at its rim, where the hand comes down past the
    /// walls.
    fn within_reach(&self, i: usize, (x, y): (f64, f64)) -> bool {
        let c = &self.containers[i];
        [c.kind.wall + 0.02, c.size[2]]
            .iter()
            .all(|&z| reach::reachable(x, y, z))
    }

    /// Where a person adding an object of `kind` to container `i` (one the
    /// robot may have been filling) puts it: of the slots
    /// ([`World::slot`]), the one that keeps the most room from what the
    /// container holds now (among equals, the first from the next slot in
    /// order) — if the object fits there. Where no slot has room (a small
    /// container with something in its middle), the spot with the most room
    /// where open fingers still fit beside it (as far inside the walls as
    /// the slots), else anywhere its footprint is inside the walls: never
    /// into what is there already (generated scenario G3-0026 had an apple
    /// half inside a baseball). Whether it fits is judged on the objects'
    /// outlines ([`ObjectKind::outline_radius`]).
    fn roomiest_slot(&self, i: usize, kind: &ObjectKind) -> (f64, f64) {
        let room_by = |(x, y): (f64, f64), radius: &dyn Fn(&ObjectKind) -> f64| {
            self.objects
                .iter()
                .filter(|o| o.at == Where::In(i))
                .map(|o| {
                    let p = o.pose.translation.vector;
                    (x - p.x).hypot(y - p.y) - radius(o.kind) - radius(kind)
                })
                .fold(f64::INFINITY, f64::min)
        };
        let fits = |at| room_by(at, &|k: &ObjectKind| k.outline_radius());
        // From the next slot in order (where the scenario's generator
        // expects it, in the camera's view), the first among equals.
        let next = self.objects.iter().filter(|o| o.at == Where::In(i)).count();
        let mut best = (self.slot(i, next), f64::NEG_INFINITY);
        for k in 0..SLOTS {
            let at = self.slot(i, next + k);
            let free = room_by(at, &|k: &ObjectKind| k.footprint_radius());
            if free > best.1 + 1e-9 {
                best = (at, free);
            }
        }
        let mut best = (best.0, fits(best.0));
        let c = &self.containers[i];
        let r = kind.outline_radius();
        for margin in [c.kind.wall + FINGER_ROOM, c.kind.wall + r] {
            if best.1 >= 0.0 {
                break;
            }
            let reach = |size: f64| (size / 2.0 - margin).max(0.0);
            let (ax, ay) = (reach(c.size[0]), reach(c.size[1]));
            let n = f64::from(ROOM_GRID) / 2.0;
            for a in 0..=ROOM_GRID {
                for b in 0..=ROOM_GRID {
                    let at = (
                        c.center[0] + ax * (f64::from(a) / n - 1.0),
                        c.center[1] + ay * (f64::from(b) / n - 1.0),
                    );
                    let free = fits(at);
                    if free > best.1 + 1e-9 && self.within_reach(i, at) {
                        best = (at, free);
                    }
                }
            }
        }
        best.0
    }

    pub fn object(&self, uid: u32) -> Option<&SimObject> {
        self.objects.iter().find(|o| o.uid == uid)
    }

    pub fn held(&self) -> Option<u32> {
        self.held.map(|(u, _)| u)
    }

    /// Sets the arm's joints; a held object moves with the TCP.
    pub fn set_joints(&mut self, q: Joints) {
        self.q = q;
        if let Some((uid, offset)) = self.held {
            let pose = panda::tcp(&q) * offset;
            if let Some(o) = self.objects.iter_mut().find(|o| o.uid == uid) {
                o.pose = pose;
            }
        }
    }

    /// Closes the gripper: grasps the object between the fingers, if any.
    /// Returns its uid.
    pub fn close_gripper(&mut self) -> Option<u32> {
        if self.held.is_some() {
            return self.held();
        }
        let tcp = panda::tcp(&self.q);
        let p = tcp.translation.vector;
        let grasped = self
            .objects
            .iter()
            .filter(|o| o.at != Where::Held)
            .filter(|o| {
                let c = o.pose.translation.vector;
                let half = o.kind.size()[2] / 2.0;
                (c.xy() - p.xy()).norm() <= GRASP_RADIUS && (c.z - p.z).abs() <= half + 0.02
            })
            .min_by(|a, b| {
                let da = (a.pose.translation.vector - p).norm();
                let db = (b.pose.translation.vector - p).norm();
                da.total_cmp(&db)
            })
            .map(|o| (o.uid, o.pose, o.kind.size()[1]));
        match grasped {
            Some((uid, pose, width)) => {
                self.held = Some((uid, tcp.inverse() * pose));
                self.gripper_width = width.min(2.0 * panda::FINGER_MAX);
                if let Some(o) = self.objects.iter_mut().find(|o| o.uid == uid) {
                    o.at = Where::Held;
                }
                Some(uid)
            }
            None => {
                self.gripper_width = 0.0;
                None
            }
        }
    }

    /// Moves the fingers to `width` apart (clamped to the stroke), holding
    /// nothing: what was held is released as by [`World::open_gripper`].
    pub fn open_gripper_to(&mut self, width: f64) -> Option<(u32, Where)> {
        let released = self.open_gripper();
        self.gripper_width = width.clamp(0.0, 2.0 * panda::FINGER_MAX);
        released
    }

    /// Opens the gripper: the held object drops and settles into the
    /// container below it, or onto the table. Returns its uid and where.
    pub fn open_gripper(&mut self) -> Option<(u32, Where)> {
        self.gripper_width = 2.0 * panda::FINGER_MAX;
        let (uid, _) = self.held.take()?;
        let idx = self.objects.iter().position(|o| o.uid == uid)?;
        let (p, kind) = (
            self.objects[idx].pose.translation.vector,
            self.objects[idx].kind,
        );
        let half = kind.size()[2] / 2.0;
        let below = self.containers.iter().enumerate().position(|(i, c)| {
            let inner = [c.size[0] / 2.0 - c.kind.wall, c.size[1] / 2.0 - c.kind.wall];
            self.present[i]
                && (p.x - c.center[0]).abs() <= inner[0]
                && (p.y - c.center[1]).abs() <= inner[1]
        });
        let (at, z) = match below {
            Some(i) => (Where::In(i), self.containers[i].kind.wall + half),
            None => (Where::Table, half),
        };
        // Settle upright, keeping the heading about z.
        let (_, _, heading) = self.objects[idx].pose.rotation.euler_angles();
        let o = &mut self.objects[idx];
        o.pose = Isometry3::from_parts(Translation3::new(p.x, p.y, z), yaw(heading));
        o.at = at;
        Some((uid, at))
    }

    /// The executor reports the action it is in (from 1) and its progress,
    /// for disturbances written as `when = { action, progress }`.
    pub fn set_action(&mut self, step: u32, progress: f64) {
        self.action = Some((step, progress.clamp(0.0, 1.0)));
    }

    /// Advances the clock one tick and fires the disturbances that are due.
    pub fn tick(&mut self) -> Vec<Fired> {
        self.tick += 1;
        self.time = self.tick as f64 / self.tick_hz;
        self.fire_due()
    }

    /// Fires every disturbance that is due now.
    pub fn fire_due(&mut self) -> Vec<Fired> {
        let mut out = Vec::new();
        for k in 0..self.disturbances.len() {
            let (when, _, fired) = &self.disturbances[k];
            let due = !*fired
                && match *when {
                    When::Time(t) => self.time >= t,
                    When::Action { step, progress } => self
                        .action
                        .is_some_and(|(s, p)| s > step || (s == step && p >= progress)),
                };
            if !due {
                continue;
            }
            self.disturbances[k].2 = true;
            let change = self.disturbances[k].1.clone();
            match change {
                Change::Add(spec) => {
                    let uid = self.spawn_with(&spec, Slot::Roomiest);
                    out.push(Fired::Added { uid });
                }
                Change::Remove(target) => {
                    let uid = match target {
                        // Index i of the file is the i-th spawned initial object.
                        RemoveTarget::Index(i) => u32::try_from(i + 1).ok(),
                        RemoveTarget::Kind(kind) => self
                            .objects
                            .iter()
                            .find(|o| o.kind.label == kind.label)
                            .map(|o| o.uid),
                        RemoveTarget::Container(id) => {
                            if let Some(i) = self.container_index(&id).filter(|&i| self.present[i])
                            {
                                self.present[i] = false;
                                let inside: Vec<u32> = self
                                    .objects
                                    .iter()
                                    .filter(|o| o.at == Where::In(i))
                                    .map(|o| o.uid)
                                    .collect();
                                self.objects.retain(|o| o.at != Where::In(i));
                                out.push(Fired::ContainerRemoved {
                                    id,
                                    objects: inside,
                                });
                            }
                            None
                        }
                    };
                    if let Some(uid) = uid.filter(|u| self.object(*u).is_some()) {
                        if self.held() == Some(uid) {
                            self.held = None;
                        }
                        self.objects.retain(|o| o.uid != uid);
                        out.push(Fired::Removed { uid });
                    }
                }
                Change::Goal(g) => {
                    self.goal = g;
                    out.push(Fired::GoalChanged);
                }
            }
        }
        out
    }

    /// Whether every disturbance has fired.
    pub fn all_fired(&self) -> bool {
        self.disturbances.iter().all(|d| d.2)
    }

    /// Where object `o` is out of place: its target container, if the goal
    /// assigns it one it is not in.
    fn wanted_elsewhere(&self, o: &SimObject) -> Option<&str> {
        let target = self.goal.target_for_label(o.kind.label)?;
        match o.at {
            Where::In(i) if self.containers[i].id == *target => None,
            _ => Some(target.as_str()),
        }
    }

    /// What keeps the goal from being met, one line per object out of
    /// place ("cube (uid 6) on the table, wants white_basket"); empty when
    /// [`World::goal_reached`].
    pub fn misplaced(&self) -> Vec<String> {
        self.objects
            .iter()
            .filter_map(|o| {
                let target = self.wanted_elsewhere(o)?;
                let at = match o.at {
                    Where::In(i) => format!("in {}", self.containers[i].id),
                    Where::Table => "on the table".to_owned(),
                    Where::Held => "in the gripper".to_owned(),
                };
                Some(format!(
                    "{} (uid {}) {at}, wants {target}",
                    o.kind.label, o.uid
                ))
            })
            .collect()
    }

    /// The goal in force is met ([`Goal::verdict`], the rule the agent
    /// and the evaluation use): every object is in the container its label
    /// or category is assigned to (objects the goal does not constrain may
    /// be anywhere). A goal that assigns nothing is never met: it cannot be
    /// checked.
    pub fn goal_reached(&self) -> bool {
        self.verdict() == proact_protocol::Verdict::Reached
    }

    /// The goal in force against the truth.
    pub fn verdict(&self) -> proact_protocol::Verdict {
        self.goal.verdict(self.objects.iter().map(|o| {
            let at = match o.at {
                Where::In(i) => self.containers.get(i).map(|c| &c.id),
                Where::Table | Where::Held => None,
            };
            (o.kind.label, at)
        }))
    }

    /// The ground truth as an `EnvState`, with the simulator's uids as IDs.
    pub fn truth(&self, robot: &RobotId, seq: u64) -> EnvState {
        EnvState {
            v: V1,
            robot: robot.clone(),
            seq,
            stamp_ms: (self.time * 1e3).round() as u64,
            objects: self
                .objects
                .iter()
                .map(|o| Object {
                    id: o.uid,
                    label: o.kind.label.to_owned(),
                    pose: pose_of(&o.pose),
                    location: match o.at {
                        Where::Table => Location::Table,
                        Where::Held => Location::Gripper,
                        Where::In(i) => Location::Container(self.containers[i].id.clone()),
                    },
                    confidence: 1.0,
                })
                .collect(),
            containers: self
                .containers
                .iter()
                .zip(&self.present)
                .filter(|(_, here)| **here)
                .map(|(c, _)| c.to_protocol())
                .collect(),
            gripper: Gripper {
                holding: self.held(),
            },
        }
    }
}

use proact_model::pose_of;

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use proact_protocol::encode;

    use super::*;
    use proact_model::ik;

    fn scenario(name: &str) -> Scenario {
        let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join(format!("../config/scenarios/{name}.toml"));
        Scenario::load(&p).expect("valid scenario")
    }

    fn down_at(x: f64, y: f64, z: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
        )
    }

    fn move_tcp(w: &mut World, target: Isometry3<f64>) {
        let q = ik::solve(&target, &w.q).expect("reachable");
        w.set_joints(q);
    }

    #[test]
    fn the_initial_world_matches_the_scenario() {
        let w = World::new(&scenario("S5"), 30.0);
        let truth = w.truth(&RobotId::new("r1").expect("id"), 0);
        assert!(encode(&truth).is_ok(), "a valid EnvState");
        assert_eq!(truth.gripper.holding, Some(2), "the banana is held");
        assert_eq!(
            truth.objects[0].location,
            Location::Container(ContainerId::new("red_basket").expect("id"))
        );
        let cube = &truth.objects[0];
        assert!(
            truth.containers[0].min[0] < cube.pose.p[0]
                && cube.pose.p[0] < truth.containers[0].max[0]
        );
        assert!(!w.goal_reached());
    }

    #[test]
    fn objects_laid_into_a_basket_near_the_edge_of_reach_are_within_reach() {
        // G7-0248's red basket: its centre 0.75 m out, its far corner
        // 0.93 m; the second slot of the 2 × 2 grid (0.648, 0.515) is
        // beyond a top-down hand (the arm reaches ~0.80 m there).
        let text = r#"
name = "far-basket"
goal = { text = "Put the shape items into the red_basket.", assign = { "shape" = "red_basket" } }

[[container]]
id = "red_basket"
kind = "basket"
color = [200, 40, 40]
center = [0.576, 0.473]
size = [0.288, 0.213, 0.1]

[[object]]
kind = "baseball"
at = "red_basket"

[[object]]
kind = "tennis_ball"
at = "red_basket"

[[object]]
kind = "cube"
at = "red_basket"

[[object]]
kind = "cube"
at = "red_basket"

[[disturbance]]
when = { time_s = 0.1 }
add = { kind = "cube", at = "red_basket" }
"#;
        let s = Scenario::parse(text, std::path::Path::new("far-basket.toml")).expect("valid");
        let mut w = World::new(&s, 30.0);
        for _ in 0..10 {
            w.tick();
        }
        assert_eq!(w.objects.len(), 5, "the cube was added");
        let c = &w.containers[0];
        let (lo, hi) = (
            [c.center[0] - c.size[0] / 2.0, c.center[1] - c.size[1] / 2.0],
            [c.center[0] + c.size[0] / 2.0, c.center[1] + c.size[1] / 2.0],
        );
        let mut spots = Vec::new();
        for o in &w.objects {
            let p = o.pose.translation.vector;
            assert!(
                lo[0] < p.x && p.x < hi[0] && lo[1] < p.y && p.y < hi[1],
                "{} at ({:.3}, {:.3}) is in the basket",
                o.kind.label,
                p.x,
                p.y
            );
            let grasp = c.kind.wall + o.kind.size()[2] - reach::GRASP_BELOW_TOP;
            assert!(
                reach::reachable(p.x, p.y, grasp) && reach::reachable(p.x, p.y, c.size[2]),
                "{} at ({:.3}, {:.3}) is out of reach ({:.3} m out)",
                o.kind.label,
                p.x,
                p.y,
                p.x.hypot(p.y)
            );
            spots.push((p.x, p.y));
        }
        // Pulled in, the slots stay apart.
        for (a, pa) in spots.iter().enumerate() {
            for pb in &spots[a + 1..] {
                assert!((pa.0 - pb.0).hypot(pa.1 - pb.1) > 0.03, "{pa:?} and {pb:?}");
            }
        }
    }

    #[test]
    fn pick_and_place_into_a_basket() {
        let mut w = World::new(&scenario("S1"), 30.0);
        let cube = w.objects[0].clone();
        let c = cube.pose.translation.vector;
        move_tcp(&mut w, down_at(c.x, c.y, c.z + 0.10));
        assert_eq!(
            w.close_gripper(),
            None,
            "too high: nothing between the fingers"
        );
        w.open_gripper();
        move_tcp(&mut w, down_at(c.x, c.y, c.z));
        assert_eq!(w.close_gripper(), Some(cube.uid));
        move_tcp(&mut w, down_at(c.x, c.y, 0.25));
        let held = w.object(cube.uid).expect("present");
        assert!(
            (held.pose.translation.vector.z - (0.25)).abs() < 1e-3,
            "moves with the TCP"
        );
        // Over the red basket, release: it ends inside it.
        move_tcp(&mut w, down_at(0.45, 0.40, 0.25));
        let (uid, at) = w.open_gripper().expect("released");
        assert_eq!((uid, at), (cube.uid, Where::In(0)));
        let rest = w.object(uid).expect("present").pose.translation.vector;
        let red = &w.containers[0];
        assert!((rest.x - red.center[0]).abs() < red.size[0] / 2.0);
        assert!(
            (rest.z - (red.kind.wall + 0.025)).abs() < 1e-9,
            "resting on the floor"
        );
        // Released over the table: it lands on the table.
        let c2 = w.objects[1].pose.translation.vector;
        move_tcp(&mut w, down_at(c2.x, c2.y, c2.z));
        assert!(w.close_gripper().is_some());
        move_tcp(&mut w, down_at(0.60, 0.0, 0.20));
        assert_eq!(w.open_gripper().map(|r| r.1), Some(Where::Table));
    }

    #[test]
    fn disturbances_fire_at_their_moment() {
        let mut w = World::new(&scenario("S7"), 30.0);
        assert_eq!(w.objects.len(), 4);
        w.set_action(1, 0.4);
        assert!(w.tick().is_empty());
        w.set_action(1, 0.5);
        assert_eq!(w.tick(), vec![Fired::Added { uid: 5 }]);
        assert_eq!(w.objects.len(), 5);
        w.set_action(3, 0.6);
        assert_eq!(w.tick(), vec![Fired::GoalChanged]);
        assert_eq!(
            w.goal.target_for_label("banana").map(|c| c.as_str()),
            Some("red_basket")
        );
        assert!(w.all_fired());
        assert!(w.tick().is_empty(), "each fires once");

        let mut s5 = World::new(&scenario("S5"), 30.0);
        s5.set_action(1, 0.5);
        assert_eq!(s5.tick(), vec![Fired::Removed { uid: 3 }]);
        assert!(s5.objects.iter().all(|o| o.kind.label != "tennis_ball"));
    }

    #[test]
    fn time_disturbances_follow_the_fixed_clock_and_runs_repeat() {
        let text = std::fs::read_to_string(
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/scenarios/S1.toml"),
        )
        .expect("S1")
            + "\n[[disturbance]]\nwhen = { time_s = 1.0 }\nadd = { kind = \"apple\", at = [0.65, 0.20] }\n";
        let s = Scenario::parse(&text, std::path::Path::new("S1+.toml")).expect("valid");
        let run = || {
            let mut w = World::new(&s, 30.0);
            let mut fired_at = None;
            for _ in 0..60 {
                if !w.tick().is_empty() {
                    fired_at = Some(w.tick);
                }
            }
            (fired_at, w.truth(&RobotId::new("r").expect("id"), 0))
        };
        let (a, ta) = run();
        let (b, tb) = run();
        assert_eq!(a, Some(30), "1 s at 30 Hz");
        assert_eq!((a, ta), (b, tb), "deterministic");
    }

    #[test]
    fn an_object_added_to_a_basket_goes_where_there_is_room() {
        let text = std::fs::read_to_string(
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/scenarios/S1.toml"),
        )
        .expect("S1")
            + "\n[[disturbance]]\nwhen = { action = 1, progress = 0.5 }\n\
               add = { kind = \"baseball\", at = \"red_basket\" }\n";
        let s = Scenario::parse(&text, std::path::Path::new("S1-add.toml")).expect("valid");
        let mut w = World::new(&s, 30.0);
        let red = w
            .containers
            .iter()
            .position(|c| c.id.as_str() == "red_basket")
            .expect("red");
        // The robot has put the cube down where the next slot in order is
        // (not where slot 0 is): the ball goes to the opposite corner, not
        // onto the cube.
        let (x, y) = w.slot(red, 1);
        let cube = w
            .objects
            .iter_mut()
            .find(|o| o.kind.label == "cube")
            .expect("cube");
        cube.at = Where::In(red);
        cube.pose.translation.vector.x = x;
        cube.pose.translation.vector.y = y;
        w.set_action(1, 0.5);
        assert_eq!(w.tick().len(), 1, "the ball is added");
        let ball = w.objects.last().expect("ball").pose.translation.vector;
        let (x0, y0) = w.slot(red, 0);
        assert!(
            (ball.x - x0).abs() < 1e-9 && (ball.y - y0).abs() < 1e-9,
            "{ball:?} is not at slot 0 ({x0}, {y0})"
        );
    }

    #[test]
    fn an_object_added_where_no_slot_has_room_goes_into_nothing() {
        // G3-0026: a baseball in the middle of a small basket leaves no
        // slot room for an apple (every slot is 5.6 cm from the centre; the
        // two radii add up to 7.4 cm).
        let text = r#"
name = "small basket"
goal = { text = "Put the food items into the red_basket.", assign = { "food" = "red_basket" } }

[[container]]
id = "red_basket"
kind = "basket"
color = [200, 40, 40]
center = [0.382, 0.377]
size = [0.218, 0.189, 0.109]

[[object]]
kind = "baseball"
at = [0.258, 0.544]

[[disturbance]]
when = { action = 1, progress = 0.5 }
add = { kind = "apple", at = "red_basket" }
"#;
        let s = Scenario::parse(text, std::path::Path::new("small.toml")).expect("valid");
        let mut w = World::new(&s, 30.0);
        let ball = w
            .objects
            .iter_mut()
            .find(|o| o.kind.label == "baseball")
            .expect("ball");
        ball.at = Where::In(0);
        ball.pose.translation.vector.x = 0.382;
        ball.pose.translation.vector.y = 0.377;
        let ball = (ball.pose.translation.vector, ball.kind.outline_radius());
        w.set_action(1, 0.5);
        assert_eq!(w.tick().len(), 1, "the apple is added");
        let apple = w.objects.last().expect("apple");
        let p = apple.pose.translation.vector;
        let r = apple.kind.outline_radius();
        let gap = (p.xy() - ball.0.xy()).norm() - r - ball.1;
        assert!(gap >= 0.0, "the apple is {gap:.4} m into the ball at {p:?}");
        let c = &w.containers[0];
        for k in 0..2 {
            let inside = c.size[k] / 2.0 - c.kind.wall - r - (p[k] - c.center[k]).abs();
            assert!(inside >= -1e-9, "axis {k}: {inside:.4} m through the wall");
        }
    }

    #[test]
    fn a_removed_container_goes_with_its_contents() {
        let text = std::fs::read_to_string(
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/scenarios/S1.toml"),
        )
        .expect("S1")
            + "\n[[disturbance]]\nwhen = { action = 1, progress = 0.5 }\nremove = { container = \"red_basket\" }\n";
        let s = Scenario::parse(&text, std::path::Path::new("S1-red.toml")).expect("valid");
        let mut w = World::new(&s, 30.0);
        let red = w
            .containers
            .iter()
            .position(|c| c.id.as_str() == "red_basket")
            .expect("red");
        let cube = w
            .objects
            .iter()
            .find(|o| o.kind.label == "cube")
            .expect("cube")
            .uid;
        w.objects
            .iter_mut()
            .find(|o| o.uid == cube)
            .expect("cube")
            .at = Where::In(red);
        let before = w.objects.len();
        w.set_action(1, 0.5);
        let fired = w.tick();
        assert_eq!(
            fired,
            vec![Fired::ContainerRemoved {
                id: ContainerId::new("red_basket").expect("id"),
                objects: vec![cube],
            }]
        );
        assert_eq!(w.objects.len(), before - 1, "the cube went with it");
        let truth = w.truth(&RobotId::new("r").expect("id"), 0);
        assert!(
            truth
                .containers
                .iter()
                .all(|c| c.id.as_str() != "red_basket")
        );
        assert!(!w.goal_reached(), "shape items can no longer reach it");
        // Something released where it stood falls onto the table.
        let ball = w
            .objects
            .iter()
            .position(|o| o.kind.label != "cube")
            .expect("one");
        let c = &w.containers[red];
        let p = Isometry3::translation(c.center[0], c.center[1], 0.2);
        w.objects[ball].pose = p;
        w.objects[ball].at = Where::Held;
        w.held = Some((w.objects[ball].uid, Isometry3::identity()));
        assert_eq!(w.open_gripper().map(|(_, at)| at), Some(Where::Table));
    }

    #[test]
    fn the_goal_check_follows_the_goal_in_force() {
        let mut w = World::new(&scenario("S3"), 30.0);
        // Only the mustard bottle is out of place.
        assert!(!w.goal_reached());
        let m = w
            .objects
            .iter()
            .position(|o| o.kind.label == "mustard_bottle")
            .expect("mustard");
        w.objects[m].at = Where::In(1);
        assert!(w.goal_reached());
    }
}
