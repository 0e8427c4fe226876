//! The perception tests' rig: a simulated world rendered frame by frame
//! into the state estimator, a scripted arm (straight TCP lines, IK at
//! every point) and a check on every frame that each track stays on one
//! true object. Identities are judged against the simulator's ground
//! truth, which the estimator never sees. Shared by `perception.rs` and
//! `removals.rs`: each test binary uses part of it.
#![allow(dead_code)]

use std::collections::HashMap;
use std::path::PathBuf;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use proact_edge::perception::estimator::{Estimator, EstimatorParams, Proprioception, Seen};
use proact_edge::perception::segment::{ErrorModel, FrameView, Segmenter, SimSegmenter, SimTruth};
use proact_model::camera::Camera;
use proact_model::{arm, ik};
use proact_protocol::{Location, RobotId};
use proact_sim::render::{Frame, Renderer};
use proact_sim::scenario::Scenario;
use proact_sim::world::{Fired, World};

pub fn scenario(name: &str) -> Scenario {
    let p =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../config/scenarios/{name}.toml"));
    Scenario::load(&p).expect("valid scenario")
}

/// One tick of a scripted arm: joints, or a gripper command.
#[derive(Debug, Clone, Copy)]
pub enum Cmd {
    Move(arm::Joints),
    Close,
    Open,
}

pub fn down(p: Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(p),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

/// Straight TCP lines at 1 cm per tick, IK at every point.
pub fn line(q: &mut arm::Joints, from: Vector3<f64>, to: Vector3<f64>, out: &mut Vec<Cmd>) {
    let n = ((to - from).norm() / 0.01).ceil().max(1.0) as usize;
    for k in 1..=n {
        let p = from + (to - from) * (k as f64 / n as f64);
        *q = ik::solve(&down(p), q).expect("reachable");
        out.push(Cmd::Move(*q));
    }
}

/// Pick the object at `obj` (its centre) and place it above `bin`.
pub fn pick_place(
    q: &mut arm::Joints,
    obj: Vector3<f64>,
    bin: Vector3<f64>,
) -> (Vec<Cmd>, Vec<Cmd>) {
    let start = arm::tcp(q).translation.vector;
    let mut pick = Vec::new();
    let above = Vector3::new(obj.x, obj.y, obj.z + 0.15);
    line(q, start, above, &mut pick);
    line(q, above, obj, &mut pick);
    pick.push(Cmd::Close);
    let lift = Vector3::new(obj.x, obj.y, 0.32);
    line(q, obj, lift, &mut pick);
    let mut place = Vec::new();
    let over = Vector3::new(bin.x, bin.y, 0.32);
    line(q, lift, over, &mut place);
    let low = Vector3::new(bin.x, bin.y, 0.22);
    line(q, over, low, &mut place);
    place.push(Cmd::Open);
    line(q, low, over, &mut place);
    (pick, place)
}

pub fn place_only(q: &mut arm::Joints, bin: Vector3<f64>) -> Vec<Cmd> {
    let start = arm::tcp(q).translation.vector;
    let mut place = Vec::new();
    let over = Vector3::new(bin.x, bin.y, 0.32);
    line(q, start, over, &mut place);
    let low = Vector3::new(bin.x, bin.y, 0.22);
    line(q, over, low, &mut place);
    place.push(Cmd::Open);
    line(q, low, over, &mut place);
    place
}

pub struct Rig {
    pub world: World,
    pub renderer: Renderer,
    pub frame: Frame,
    pub est: Estimator<SimSegmenter>,
    pub robot: RobotId,
    /// track id → truth uid, once matched.
    pub ids: HashMap<u32, u32>,
    /// Frames run; and (frame, fired) of every disturbance.
    pub frames: u64,
    pub fired: Vec<(u64, Fired)>,
    pub removed_at: HashMap<u32, u64>,
    pub containers_removed_at: HashMap<String, u64>,
    pub occluded_frames: HashMap<u32, u64>,
    /// The first frame each uid showed at least the CMR minimum area.
    pub first_visible: HashMap<u32, u64>,
    /// The arm pose given `lag` ticks late on every other frame (frames
    /// paired with joint states of uneven age); the arm states of the last
    /// ticks, newest last.
    pub lag: usize,
    pub arm: std::collections::VecDeque<(arm::Joints, bool)>,
    pub held_log: std::collections::VecDeque<Option<u32>>,
}

impl Rig {
    pub fn new(s: &Scenario, params: EstimatorParams, errors: ErrorModel) -> Self {
        let world = World::new(s, 30.0);
        let camera = Camera::default_tabletop();
        let containers = world.truth(&RobotId::new("r1").expect("id"), 0).containers;
        Self {
            renderer: Renderer::new(camera, 0.0, 1),
            frame: Frame::new(camera.width, camera.height),
            est: Estimator::new(params, SimSegmenter::new(errors, 60, 7), camera, containers),
            world,
            robot: RobotId::new("r1").expect("id"),
            ids: HashMap::new(),
            frames: 0,
            fired: Vec::new(),
            removed_at: HashMap::new(),
            containers_removed_at: HashMap::new(),
            occluded_frames: HashMap::new(),
            first_visible: HashMap::new(),
            lag: 0,
            arm: std::collections::VecDeque::new(),
            held_log: std::collections::VecDeque::new(),
        }
    }

    /// One tick: apply the command, advance the world, perceive, check.
    pub fn tick(&mut self, cmd: Option<Cmd>, action: Option<(u32, f64)>) {
        match cmd {
            Some(Cmd::Move(q)) => self.world.set_joints(q),
            Some(Cmd::Close) => {
                self.world.close_gripper();
            }
            Some(Cmd::Open) => {
                self.world.open_gripper();
            }
            None => {}
        }
        if let Some((step, progress)) = action {
            self.world.set_action(step, progress);
        }
        for f in self.world.tick() {
            self.fired.push((self.frames, f));
        }
        self.renderer.render(&self.world, &mut self.frame);
        for (uid, n) in self.frame.object_pixels() {
            if n >= self.est.params.cmr.min_area {
                self.first_visible.entry(uid).or_insert(self.frames);
            }
        }
        let labels: HashMap<u32, &'static str> = self
            .world
            .objects
            .iter()
            .map(|o| (o.uid, o.kind.label))
            .collect();
        let view = FrameView {
            width: self.frame.width,
            height: self.frame.height,
            rgb: &self.frame.rgb,
            depth: &self.frame.depth,
            sim: Some(SimTruth {
                instance: &self.frame.instance,
                labels: &labels,
                region: None,
                object_base: proact_sim::render::OBJECT_BASE,
            }),
        };
        self.arm
            .push_back((self.world.q, self.world.held().is_some()));
        self.held_log.push_back(self.world.held());
        while self.arm.len() > self.lag + 1 {
            self.arm.pop_front();
            self.held_log.pop_front();
        }
        // Every other frame on time, the others `lag` ticks late: jitter.
        let paired = if self.frames.is_multiple_of(2) {
            0
        } else {
            self.arm.len() - 1
        };
        let robot = Proprioception {
            tcp: arm::tcp(&self.arm[paired].0),
            grasped: self.world.held().is_some(),
        };
        let report = self
            .est
            .step(&view, &robot, self.world.time)
            .expect("steps");
        for id in report.removed {
            self.removed_at.insert(id, self.frames);
        }
        for c in report.containers_removed {
            self.containers_removed_at
                .insert(c.to_string(), self.frames);
        }
        for t in self.est.tracks() {
            if t.seen == Seen::Occluded {
                *self.occluded_frames.entry(t.id).or_default() += 1;
            }
        }
        self.check_identities();
        self.frames += 1;
    }

    /// Every track corresponds to one true object (same label, within 4 cm),
    /// and the correspondence never changes: no ID switches, no duplicates.
    fn check_identities(&mut self) {
        let state = self.est.state(&self.robot, 0);
        for o in &state.objects {
            let p = Vector3::from(o.pose.p);
            let nearest = self
                .world
                .objects
                .iter()
                .map(|t| (t, (t.pose.translation.vector - p).norm()))
                .min_by(|a, b| a.1.total_cmp(&b.1));
            let Some((truth, d)) = nearest else {
                panic!("frame {}: track {} but no object", self.frames, o.id);
            };
            let matched = d < 0.04 && truth.kind.label == o.label;
            // Told late, the estimator holds on for `lag` frames to what the
            // hand just let go.
            if o.location == Location::Gripper
                && self.world.held().is_none()
                && self.ids.get(&o.id).is_some_and(|u| self.held_lately(*u))
            {
                continue;
            }
            let held_ok = o.location == Location::Gripper && self.world.held() == Some(truth.uid);
            if !(matched || held_ok) {
                // A track whose object just left keeps its last pose until
                // the removal timeout; it must still map to its old uid.
                assert!(
                    self.ids
                        .get(&o.id)
                        .is_some_and(|u| self.world.object(*u).is_none()),
                    "frame {}: track {} ({} at {:?}) matches nothing (nearest {} at {d:.3} m; ids {:?}; world {:?})",
                    self.frames,
                    o.id,
                    o.label,
                    o.pose.p,
                    truth.kind.label,
                    self.ids,
                    self.world
                        .objects
                        .iter()
                        .map(|o| (o.uid, o.pose.translation.vector))
                        .collect::<Vec<_>>()
                );
                continue;
            }
            match self.ids.get(&o.id) {
                Some(&u) => assert_eq!(
                    u, truth.uid,
                    "frame {}: track {} switched objects",
                    self.frames, o.id
                ),
                None => {
                    assert!(
                        !self.ids.values().any(|&u| u == truth.uid),
                        "frame {}: a second track ({}) for object {}",
                        self.frames,
                        o.id,
                        truth.uid
                    );
                    self.ids.insert(o.id, truth.uid);
                }
            }
        }
    }

    /// Whether the world's gripper held `uid` within the last `lag` ticks.
    fn held_lately(&self, uid: u32) -> bool {
        self.held_log.iter().any(|h| *h == Some(uid))
    }

    pub fn run(&mut self, cmds: &[Cmd], step: u32) {
        let n = cmds.len();
        for (k, c) in cmds.iter().enumerate() {
            self.tick(Some(*c), Some((step, (k + 1) as f64 / n as f64)));
        }
    }

    pub fn idle(&mut self, ticks: usize) {
        for _ in 0..ticks {
            self.tick(None, None);
        }
    }

    pub fn centre_of(&self, label: &str) -> Vector3<f64> {
        self.world
            .objects
            .iter()
            .find(|o| o.kind.label == label)
            .map(|o| o.pose.translation.vector)
            .expect("present")
    }

    pub fn bin(&self, id: &str) -> Vector3<f64> {
        let c = self
            .world
            .containers
            .iter()
            .find(|c| c.id.as_str() == id)
            .expect("container");
        Vector3::new(c.center[0], c.center[1], 0.0)
    }
}

/// The scene of scenario `s` rendered once, standing still, and an
/// estimator with `segmenter` stepped on it `frames` times at 15 fps;
/// `each` sees the frame index, the estimator and its report after every
/// step.
pub fn watch_still<S: Segmenter>(
    world: &World,
    segmenter: S,
    frames: u32,
    each: impl FnMut(u32, &Estimator<S>, &proact_edge::perception::estimator::StepReport),
) -> Estimator<S> {
    watch_still_with(world, EstimatorParams::default(), segmenter, frames, each)
}

/// [`watch_still`] with the estimator's `params`.
pub fn watch_still_with<S: Segmenter>(
    world: &World,
    params: EstimatorParams,
    segmenter: S,
    frames: u32,
    mut each: impl FnMut(u32, &Estimator<S>, &proact_edge::perception::estimator::StepReport),
) -> Estimator<S> {
    let camera = Camera::default_tabletop();
    let containers = world.truth(&RobotId::new("r1").expect("id"), 0).containers;
    let mut est = Estimator::new(params, segmenter, camera, containers);
    let mut renderer = Renderer::new(camera, 0.0, 1);
    let mut frame = Frame::new(camera.width, camera.height);
    renderer.render(world, &mut frame);
    let labels: HashMap<u32, &'static str> = world
        .objects
        .iter()
        .map(|o| (o.uid, o.kind.label))
        .collect();
    let robot = Proprioception {
        tcp: arm::tcp(&world.q),
        grasped: false,
    };
    for k in 0..frames {
        let view = FrameView {
            width: frame.width,
            height: frame.height,
            rgb: &frame.rgb,
            depth: &frame.depth,
            sim: Some(SimTruth {
                instance: &frame.instance,
                labels: &labels,
                region: None,
                object_base: proact_sim::render::OBJECT_BASE,
            }),
        };
        let report = est.step(&view, &robot, f64::from(k) / 15.0).expect("steps");
        each(k, &est, &report);
    }
    est
}
