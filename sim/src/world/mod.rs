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
use proact_model::arm::{self, Joints};
use proact_model::objects::ObjectKind;
use proact_model::{grasp, reach};

use crate::contact::{ContactLog, Judge};

/// A judge with the process's robot, its shapes built once.
fn default_judge() -> Judge {
    static J: std::sync::LazyLock<Judge> =
        std::sync::LazyLock::new(|| Judge::new(arm::robot().clone()));
    J.clone()
}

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
    /// The contact judge (contract §12), with the planner's robot unless
    /// [`World::judge_with`] says otherwise.
    judge: Judge,
}

fn yaw(a: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a)
}

/// How much room the robot's open hand takes over a container's floor
/// where a person puts an object in ([`World::roomiest_slot`]), metres: the
/// wrist's radius.
const HAND_RADIUS: f64 = 0.045;

/// How many floor slots a container has ([`World::slot`]).
const SLOTS: usize = 5;

/// In how many steps a slot out of the arm's reach is pulled to its
/// container's centre ([`World::slot`]): 5 % of the way at a time.
const REACH_STEPS: u32 = 20;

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
            q: arm::ready(),
            gripper_width: arm::max_opening(),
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
            judge: default_judge(),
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
                        self.slot(i, n, spec.kind, spec.yaw)
                    }
                    Slot::Roomiest => self.roomiest_slot(i, spec.kind, spec.yaw),
                };
                if self.present.get(i).copied().unwrap_or(false) {
                    let floor = self.containers[i].kind.wall;
                    (
                        Isometry3::from_parts(Translation3::new(x, y, floor + half), yaw(spec.yaw)),
                        Where::In(i),
                    )
                } else {
                    // Into a container taken away before this fired (a time
                    // and an action trigger interleave however the episode
                    // runs): the person sets it down where the container
                    // stood, on the table.
                    (
                        Isometry3::from_parts(Translation3::new(x, y, half), yaw(spec.yaw)),
                        Where::Table,
                    )
                }
            }
            Placement::Gripper => {
                let tcp = arm::tcp(&self.q);
                // Held upright, centred between the fingertips.
                let pose = Isometry3::from_parts(tcp.translation, yaw(spec.yaw));
                self.held = Some((uid, tcp.inverse() * pose));
                self.gripper_width = spec.kind.size()[1].min(arm::max_opening());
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
    /// in the far corner of a basket 0.83 m out). And never into a wall:
    /// an object longer than that room (a banana) stands in as far as its
    /// footprint at its heading needs. Nor where the robot's hand cannot
    /// close on it clear of the walls ([`World::hand_fits`]): the spot is
    /// pulled in until it can, as for the reach.
    fn slot(&self, i: usize, n: usize, kind: &ObjectKind, yaw: f64) -> (f64, f64) {
        let c = &self.containers[i];
        let [sx, sy, _] = kind.size();
        let (s, co) = yaw.sin_cos();
        let foot = [
            (sx * co.abs() + sy * s.abs()) / 2.0,
            (sx * s.abs() + sy * co.abs()) / 2.0,
        ];
        let room = |size: f64, half: f64| {
            (size / 4.0)
                .min(size / 2.0 - c.kind.wall - FINGER_ROOM.max(half))
                .max(0.0)
        };
        let (dx, dy) = (room(c.size[0], foot[0]), room(c.size[1], foot[1]));
        let offsets: [(f64, f64); SLOTS] = [(-dx, -dy), (dx, dy), (-dx, dy), (dx, -dy), (0.0, 0.0)];
        let (ox, oy) = offsets[n % SLOTS];
        let at = |step: u32| {
            let k = 1.0 - f64::from(step) / f64::from(REACH_STEPS);
            (c.center[0] + ox * k, c.center[1] + oy * k)
        };
        (0..REACH_STEPS)
            .map(at)
            .find(|&p| self.within_reach(i, p) && self.hand_fits(i, p, kind, yaw))
            .unwrap_or_else(|| at(REACH_STEPS))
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
    /// outlines ([`ObjectKind::outline_radius`]). Nor where the robot's
    /// hand is over the container: what it holds (or the open hand) takes
    /// room there as if already put down (generated G2-0086: a baseball
    /// put into a basket where the hand was letting go of a sugar box,
    /// which landed on it and hid it for good).
    fn roomiest_slot(&self, i: usize, kind: &ObjectKind, yaw: f64) -> (f64, f64) {
        let c = &self.containers[i];
        let tcp = arm::tcp(&self.q).translation.vector;
        let over = (0..2).all(|k| (tcp[k] - c.center[k]).abs() <= c.size[k] / 2.0);
        let hand = over.then(|| {
            let r = self
                .held()
                .and_then(|u| self.object(u))
                .map_or(HAND_RADIUS, |o| o.kind.outline_radius().max(HAND_RADIUS));
            (tcp.x, tcp.y, r)
        });
        // A container taken away leaves its floor to the table: what was
        // let go above it lies there now.
        let gone = !self.present.get(i).copied().unwrap_or(true);
        let room_by = |(x, y): (f64, f64), radius: &dyn Fn(&ObjectKind) -> f64| {
            self.objects
                .iter()
                .filter(|o| o.at == Where::In(i) || (gone && o.at == Where::Table))
                .map(|o| {
                    let p = o.pose.translation.vector;
                    (x - p.x).hypot(y - p.y) - radius(o.kind) - radius(kind)
                })
                .chain(hand.map(|(hx, hy, r)| (x - hx).hypot(y - hy) - r - radius(kind)))
                .fold(f64::INFINITY, f64::min)
        };
        let fits = |at| room_by(at, &|k: &ObjectKind| k.outline_radius());
        // From the next slot in order (where the scenario's generator
        // expects it, in the camera's view), the first among equals.
        let next = self.objects.iter().filter(|o| o.at == Where::In(i)).count();
        let mut best = (self.slot(i, next, kind, yaw), f64::NEG_INFINITY);
        for k in 0..SLOTS {
            let at = self.slot(i, next + k, kind, yaw);
            let free = room_by(at, &|k: &ObjectKind| k.footprint_radius());
            if free > best.1 + 1e-9 {
                best = (at, free);
            }
        }
        let mut best = (best.0, fits(best.0));
        let r = kind.outline_radius();
        // Among the spots with room, the one with the most where the
        // robot's hand closes on it clear of the walls
        // ([`World::hand_fits`]): a person does not push a ball into a
        // corner no fingers get down beside.
        let mut pickable: Option<((f64, f64), f64)> = None;
        for margin in [c.kind.wall + FINGER_ROOM, c.kind.wall + r] {
            if best.1 >= 0.0 || pickable.is_some() {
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
                    if !self.within_reach(i, at) {
                        continue;
                    }
                    if free >= 0.0
                        && pickable.is_none_or(|(_, f)| free > f + 1e-9)
                        && self.hand_fits(i, at, kind, yaw)
                    {
                        pickable = Some((at, free));
                    }
                    if free > best.1 + 1e-9 {
                        best = (at, free);
                    }
                }
            }
        }
        pickable.map_or(best.0, |(at, _)| at)
    }

    /// Whether the robot's hand (body and fingers, from its description)
    /// closes on an object of `kind` standing at `(x, y)` in container `i`
    /// at heading `yaw` clear of the container's floor and walls, straight
    /// down or tilted ([`grasp::fits_in_container`]).
    fn hand_fits(&self, i: usize, (x, y): (f64, f64), kind: &ObjectKind, yaw: f64) -> bool {
        let c = &self.containers[i];
        let pose = Isometry3::from_parts(
            Translation3::new(x, y, c.kind.wall + kind.size()[2] / 2.0),
            self::yaw(yaw),
        );
        grasp::fits_in_container(arm::robot(), kind, &pose, c.center, c.size, c.kind.wall)
    }

    /// Adds an object into container `i` as a person would (the roomiest
    /// spot, `roomiest_slot`) where it fits clear of what is
    /// already inside; `None` (nothing added) where it does not.
    pub fn add_if_room(
        &mut self,
        i: usize,
        kind: &'static ObjectKind,
        yaw_rad: f64,
    ) -> Option<u32> {
        let c = self.containers.get(i)?;
        let id = c.id.clone();
        let (x, y) = self.roomiest_slot(i, kind, yaw_rad);
        let r = kind.outline_radius();
        let (hx, hy) = (c.size[0] / 2.0 - c.kind.wall, c.size[1] / 2.0 - c.kind.wall);
        let inside =
            (x - c.center[0]).abs() + r <= hx + 1e-9 && (y - c.center[1]).abs() + r <= hy + 1e-9;
        let clear = self
            .objects
            .iter()
            .filter(|o| o.at == Where::In(i))
            .all(|o| {
                let p = o.pose.translation.vector;
                (x - p.x).hypot(y - p.y) >= r + o.kind.outline_radius()
            });
        if !(inside && clear) {
            return None;
        }
        let spec = ObjectSpec {
            kind,
            at: Placement::Container(id),
            yaw: yaw_rad,
        };
        Some(self.spawn_with(&spec, Slot::Roomiest))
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
            let pose = arm::tcp(&q) * offset;
            if let Some(o) = self.objects.iter_mut().find(|o| o.uid == uid) {
                o.pose = pose;
            }
        }
    }

    /// The object a gripper closing now would take: the nearest whose
    /// centre is within [`GRASP_RADIUS`] of the TCP across and within its
    /// half height (and 2 cm) along.
    pub fn grasp_candidate(&self) -> Option<u32> {
        if self.held.is_some() {
            return None;
        }
        let p = arm::tcp(&self.q).translation.vector;
        self.objects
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
            .map(|o| o.uid)
    }

    /// Closes the gripper: grasps the object between the fingers, if any.
    /// Returns its uid.
    pub fn close_gripper(&mut self) -> Option<u32> {
        if self.held.is_some() {
            return self.held();
        }
        let tcp = arm::tcp(&self.q);
        let grasped = self
            .grasp_candidate()
            .and_then(|u| self.object(u))
            .map(|o| (o.uid, o.pose, o.kind.size()[1]));
        match grasped {
            Some((uid, pose, width)) => {
                self.held = Some((uid, tcp.inverse() * pose));
                self.gripper_width = width.min(arm::max_opening());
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
        self.gripper_width = width.clamp(0.0, arm::max_opening());
        released
    }

    /// Opens the gripper: the held object drops and settles into the
    /// container below it, or onto the table. Returns its uid and where.
    pub fn open_gripper(&mut self) -> Option<(u32, Where)> {
        self.gripper_width = arm::max_opening();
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

    /// Judges the robot's contacts with the world as it is now (the
    /// simulator calls it every tick, after the arm moved).
    pub fn judge_contacts(&mut self) {
        let now = self.judge.penetrations(self);
        self.judge.record(now, self.time);
    }

    /// What the contact judge has seen.
    pub fn contacts(&self) -> &ContactLog {
        self.judge.log()
    }

    /// Judges contacts with `robot`'s geometry (`sim.robot`) from now on.
    pub fn judge_with(&mut self, robot: proact_model::robot::Robot) {
        self.judge = Judge::new(robot);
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
        let target = self
            .goal
            .target_for_object(o.kind.label, Some(o.kind.category))?;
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
            (o.kind.label, Some(o.kind.category), at)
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
                    category: o.kind.reported_category(),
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
mod tests;
