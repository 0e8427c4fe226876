//! The environment state estimator E (paper §III-B, its perception figure):
//! one synchronous step per camera frame.
//!
//! - **Tracking** (DeAOT's role, every frame): the segmenter's masks are
//!   matched to the tracks by an optimal assignment on mask IoU, the
//!   distance of their 3-D centroids and label agreement; a matched track
//!   takes the new mask. Identities persist: an object hidden by the arm is
//!   kept with its last pose, an object in the gripper follows the gripper
//!   (its pose from the arm's kinematics), an object is *removed* only after
//!   its last place has been visible and empty for `removal_timeout_s`.
//! - **Environment update** (phase (c), every `update_every` frames):
//!   unmatched detections go through the CMR test against the tracked label
//!   map (eqs. 5–6, [`crate::perception::cmr`]); those that pass become
//!   tracks with new IDs (eq. 7) and get a pose from scratch.
//! - **Poses** (FoundationPose's role): ICP against the label's CAD model
//!   ([`crate::perception::pose`]), re-run only when a free object's mask
//!   has moved, so a frame of objects at rest costs no ICP.
//!
//! Containers are fixtures of the work cell: their IDs and bounds come from
//! configuration (the scenario in simulation), not from pixels. Their
//! *presence* is watched in depth every frame: the outer wall faces that
//! face the camera are sampled; where the depth there shows the table
//! behind the wall instead of the wall, for `removal_timeout_s`, the
//! container has been taken away and leaves the state.
//!
//! Output: an `EnvState` (contract §3) and, on request, the augmented image.

use std::collections::HashMap;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use proact_model::camera::Camera;
use proact_protocol::{Container, ContainerId, EnvState, Gripper, Location, Object, RobotId, V1};

use crate::perception::cmr::{self, CmrParams};
use crate::perception::fixtures::{on_a_wall, on_the_hand};
use crate::perception::mask::{LabelMap, Mask};
use crate::perception::pose::{self, IcpParams, Model};
use crate::perception::segment::{FrameView, SegmentError, Segmenter};
use crate::perception::support::{self, Supports};
use crate::perception::track::{self, Observed};
pub use crate::perception::track::{Seen, Track};
use crate::perception::visibility::{container_seen, seen_through, visibility};

mod new_object;

/// The estimator's knobs (config section `[perception]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorParams {
    /// n: frames between environment updates (detection + CMR).
    pub update_every: u32,
    pub cmr: CmrParams,
    /// Seconds an object's last place must be seen empty before it is removed.
    pub removal_timeout_s: f64,
    /// Distance (metres) within which a detection's centroid may continue a
    /// track whose mask it does not overlap.
    pub gate_m: f64,
    /// Depth pixels per mask used for poses.
    pub max_points: usize,
    pub icp: IcpParams,
    /// Consecutive frames a new object must be detected in (the update
    /// frame and the ones just before it, at mask IoU ≥ [`CONFIRM_IOU`])
    /// before it becomes a track; 1: the update frame alone. The first
    /// frame is exempt (none came before it; the initial plan is asked for
    /// what it shows). A learned
    /// segmenter's false detections are mostly single-frame, and one that
    /// became a track would be sorted by the planner and avoided by the
    /// motion planner; a real object is seen again a frame later.
    pub confirm_frames: u32,
    /// Frames the initial scene is taken from: each of the first
    /// `initial_frames` runs the environment update, and the initial plan
    /// waits for them, and for label votes that agree
    /// ([`Estimator::settling`]). With one frame, an object
    /// the detector missed in it (a 10 % miss rate misses one of five
    /// objects every other episode) was reported `object_added` at the
    /// next update although it stood there from the start.
    pub initial_frames: u32,
}

/// Mask IoU at which detections in consecutive frames are taken for the
/// same new object ([`EstimatorParams::confirm_frames`]).
pub const CONFIRM_IOU: f64 = 0.5;

impl Default for EstimatorParams {
    fn default() -> Self {
        Self {
            update_every: 5,
            cmr: CmrParams::default(),
            removal_timeout_s: 0.25,
            gate_m: 0.06,
            max_points: 2000,
            icp: IcpParams::default(),
            confirm_frames: 1,
            initial_frames: 5,
        }
    }
}

/// What the robot itself knows, from its joint encoders and gripper.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Proprioception {
    /// Tool centre point in the base frame (forward kinematics).
    pub tcp: Isometry3<f64>,
    /// The gripper is closed on something (the Franka hand's grasp succeeded).
    pub grasped: bool,
}

/// What one step did, beyond the state.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepReport {
    /// Whether this frame ran the environment update.
    pub updated: bool,
    /// IDs of objects that appeared / were removed in this step.
    pub added: Vec<u32>,
    pub removed: Vec<u32>,
    /// Containers that left the work cell in this step.
    pub containers_removed: Vec<ContainerId>,
    /// Poses estimated by ICP in this step.
    pub icp_runs: u32,
    /// Detections the segmenter returned.
    pub detections: usize,
}

/// Why a step failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EstimateError {
    #[error(transparent)]
    Segment(#[from] SegmentError),
    #[error("frame is {got_w}×{got_h}, the camera is {want_w}×{want_h}")]
    FrameSize {
        got_w: u32,
        got_h: u32,
        want_w: u32,
        want_h: u32,
    },
}

/// The estimator: segmenter + tracker + CMR + poses.
#[derive(Debug)]
pub struct Estimator<S> {
    pub params: EstimatorParams,
    segmenter: S,
    camera: Camera,
    eye: Point3<f64>,
    containers: Vec<Container>,
    /// Per container: seconds its place has been seen empty, and whether
    /// the last frame saw it empty.
    container_absent: Vec<(f64, bool)>,
    models: &'static HashMap<String, Model>,
    tracks: Vec<Track>,
    next_id: u32,
    frame: u64,
    force_update: bool,
    /// The hand was told to open: the object leaving it now is put down.
    letting_go: bool,
    last_t: Option<f64>,
    seq: u64,
    labels: LabelMap,
    /// The unpaired detections' masks of the last `confirm_frames - 1`
    /// frames, newest last.
    recent: std::collections::VecDeque<Vec<Mask>>,
    /// A new object awaits confirmation: the next frame runs the update.
    confirm_next: bool,
}

impl<S: Segmenter> Estimator<S> {
    /// An estimator for `camera`, with the work cell's `containers`; models
    /// for every label of the object library.
    pub fn new(
        params: EstimatorParams,
        segmenter: S,
        camera: Camera,
        containers: Vec<Container>,
    ) -> Self {
        let models = pose::library();
        Self {
            params,
            segmenter,
            eye: Point3::from(camera.base_from_camera.translation.vector),
            labels: LabelMap::new(camera.width, camera.height),
            letting_go: false,
            camera,
            container_absent: vec![(0.0, false); containers.len()],
            containers,
            models,
            tracks: Vec::new(),
            next_id: 1,
            frame: 0,
            force_update: false,
            last_t: None,
            seq: 0,
            recent: std::collections::VecDeque::new(),
            confirm_next: false,
        }
    }

    /// Gives the segmenter back.
    pub fn into_segmenter(self) -> S {
        self.segmenter
    }

    pub fn tracks(&self) -> &[Track] {
        &self.tracks
    }

    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    pub fn containers(&self) -> &[Container] {
        &self.containers
    }

    /// Replaces the container list (a container added to or taken out of
    /// the work cell).
    pub fn set_containers(&mut self, containers: Vec<Container>) {
        self.container_absent = vec![(0.0, false); containers.len()];
        self.containers = containers;
    }

    /// Watches each container's walls in depth; removes those whose place
    /// has been seen empty for the removal timeout.
    fn watch_containers(&mut self, depth: &[f32], dt: f64, report: &mut StepReport) {
        let timeout = self.params.removal_timeout_s;
        let mut keep = Vec::with_capacity(self.containers.len());
        for (c, clock) in self.containers.iter().zip(&mut self.container_absent) {
            match container_seen(c, &self.camera, &self.eye, depth) {
                Seen::Absent => {
                    if clock.1 {
                        clock.0 += dt;
                    }
                    clock.1 = true;
                }
                Seen::Occluded => {}
                _ => *clock = (0.0, false),
            }
            keep.push(clock.0 < timeout - 1e-9);
        }
        let mut i = 0;
        self.containers.retain(|c| {
            let k = keep[i];
            i += 1;
            if !k {
                report.containers_removed.push(c.id.clone());
            }
            k
        });
        let mut i = 0;
        self.container_absent.retain(|_| {
            i += 1;
            keep[i - 1]
        });
    }

    /// The fingers closed on nothing where object `id` was believed: it is
    /// there only once a detection confirms it again (then with a fresh
    /// pose estimate). Until then neither occlusion nor depth that agrees
    /// keeps it, as for an object let go (generated G7-0453: a cube taken
    /// from a deep basket as the hand came down for it; the hand hid the
    /// spot between the tries, the removal was never seen, and the grasp
    /// closed on nothing four times).
    pub fn grasp_missed(&mut self, id: u32) {
        if let Some(tr) = self
            .tracks
            .iter_mut()
            .find(|t| t.id == id && t.held.is_none())
        {
            tr.pose_mask = None;
            tr.put_down = false;
        }
        self.request_update();
    }

    /// The hand is told to open: the object that leaves it next is put down
    /// where it hangs. Hidden there (behind a basket wall, under the arm
    /// going away), it is kept as occlusion keeps any object — unlike one
    /// taken from the hand, which is believed where it would have come to
    /// rest only once a detection confirms it there (generated G7-0124: a
    /// banana put into a basket, hidden by its wall, was removed a second
    /// after the release while the arm went out of the camera's way).
    pub fn letting_go(&mut self) {
        self.letting_go = true;
    }

    /// Makes the next step an environment update, whatever the frame count.
    pub fn request_update(&mut self) {
        self.force_update = true;
    }

    /// Frames perceived so far.
    pub fn frames(&self) -> u64 {
        self.frame
    }

    /// Whether the initial scene is still being taken
    /// ([`EstimatorParams::initial_frames`]): the first plan waits. Past
    /// those frames (when more than one) it goes on, up to three times as
    /// many, while some object's label votes disagree (noisy S7: a cube
    /// seen first as a sugar box at 0.95 and once as a cube at 0.90 in
    /// five frames went into the initial plan as a sugar box, 3 cm into
    /// the table, and its first pick was wasted).
    pub fn settling(&self) -> bool {
        let n = u64::from(self.params.initial_frames);
        self.frame < n
            || n > 1
                && self.frame < 3 * n
                && self
                    .tracks
                    .iter()
                    .any(|t| t.held.is_none() && !t.label_agreed())
    }

    /// Whether a full update asked for by [`Estimator::request_update`] has
    /// yet to run.
    pub fn update_pending(&self) -> bool {
        self.force_update
    }

    /// One frame at time `t` (seconds).
    pub fn step(
        &mut self,
        frame: &FrameView<'_>,
        robot: &Proprioception,
        t: f64,
    ) -> Result<StepReport, EstimateError> {
        if (frame.width, frame.height) != (self.camera.width, self.camera.height) {
            return Err(EstimateError::FrameSize {
                got_w: frame.width,
                got_h: frame.height,
                want_w: self.camera.width,
                want_h: self.camera.height,
            });
        }
        let dt = self.last_t.map_or(0.0, |l| (t - l).max(0.0));
        self.last_t = Some(t);
        let confirming = std::mem::take(&mut self.confirm_next);
        // The first frame has none before it: the scene the initial plan
        // is asked for is taken from it as it is.
        let first = self.frame == 0;
        let update = std::mem::take(&mut self.force_update)
            || confirming
            || self.settling()
            || self
                .frame
                .is_multiple_of(u64::from(self.params.update_every.max(1)));
        self.frame += 1;
        let mut report = StepReport {
            updated: update,
            ..StepReport::default()
        };

        self.grasp(robot);
        self.watch_containers(frame.depth, dt, &mut report);
        let observed: Vec<Observed> = self
            .segmenter
            .segment(frame)?
            .into_iter()
            .map(|det| {
                let points = pose::back_project(
                    &det.mask,
                    frame.depth,
                    &self.camera,
                    self.params.max_points,
                );
                let centroid = centroid(&points);
                Observed {
                    det,
                    points,
                    centroid,
                }
            })
            .collect();

        report.detections = observed.len();
        // Associate.
        let cost: Vec<Vec<f64>> = self
            .tracks
            .iter()
            .map(|tr| observed.iter().map(|o| self.cost(tr, o)).collect())
            .collect();
        let miss: Vec<f64> = self
            .tracks
            .iter()
            .map(|t| {
                if t.held.is_some() || t.pose_mask.is_none() {
                    track::MISS_LOOSE
                } else {
                    track::MISS
                }
            })
            .collect();
        let matches = track::associate(&cost, observed.len(), &miss);
        let mut used = vec![false; observed.len()];
        for (ti, m) in matches.iter().enumerate() {
            match m {
                Some(di) => {
                    used[*di] = true;
                    let (tr, o) = (&self.tracks[ti], &observed[*di]);
                    if o.det.label != tr.label() {
                        tracing::debug!(
                            "object {} ({}) continued by a {} (cost {:.2})",
                            tr.id,
                            tr.label(),
                            o.det.label,
                            cost[ti][*di]
                        );
                    }
                    let runs = self.continue_track(ti, &observed[*di], frame.depth);
                    report.icp_runs += runs;
                }
                None => self.unseen(ti, frame.depth, dt),
            }
        }
        let paired: Vec<u32> = matches
            .iter()
            .zip(&self.tracks)
            .filter(|(m, _)| m.is_some())
            .map(|(_, t)| t.id)
            .collect();
        let timeout = self.params.removal_timeout_s;
        self.tracks.retain(|tr| {
            let gone = tr.held.is_none() && tr.absent_s >= timeout - 1e-9;
            if gone {
                let p = tr.pose.translation.vector;
                tracing::debug!(
                    "t = {t:.2} s: track {} ({}) at ({:.3}, {:.3}, {:.3}) removed: its place \
                     was seen empty for {:.2} s",
                    tr.id,
                    tr.label(),
                    p.x,
                    p.y,
                    p.z,
                    tr.absent_s
                );
                report.removed.push(tr.id);
            }
            !gone
        });

        // Environment update: CMR on what no track took.
        if update {
            self.labels.clear();
            for tr in &self.tracks {
                self.labels.paint(&tr.mask, tr.id);
            }
            for (di, o) in observed.iter().enumerate() {
                if used[di] || !cmr::is_new(&self.labels, &o.det.mask, self.params.cmr) {
                    continue;
                }
                self.consider_new(o, &paired, first, robot, frame.depth, t, &mut report);
            }
            // An object already between the fingers when first seen.
            if robot.grasped && self.tracks.iter().all(|t| t.held.is_none()) {
                self.grasp(robot);
            }
        }
        let keep = self.params.confirm_frames.saturating_sub(1) as usize;
        if keep > 0 {
            let unpaired = observed
                .into_iter()
                .zip(&used)
                .filter(|(_, u)| !**u)
                .map(|(o, _)| o.det.mask)
                .collect();
            self.recent.push_back(unpaired);
            while self.recent.len() > keep {
                self.recent.pop_front();
            }
        }
        Ok(report)
    }

    /// Attaches the track between the fingers when the gripper closes on
    /// something; releases it (to settle below) when it opens.
    fn grasp(&mut self, robot: &Proprioception) {
        let held = self.tracks.iter().position(|t| t.held.is_some());
        match (robot.grasped, held) {
            (true, None) => {
                // The fingers close on the object's surface: the TCP lies
                // within the object's reach of its centre (a tall bottle
                // held near its top hangs its centre 10 cm below), or
                // within [`HELD_MARGIN_M`] of its box (a bottle found
                // hanging from the fingertips at the start, its centre
                // 12 cm below the TCP: generated G1-0017).
                let tcp = robot.tcp.translation.vector;
                let nearest = self
                    .tracks
                    .iter()
                    .enumerate()
                    .filter(|(_, t)| {
                        let d = (t.pose.translation.vector - tcp).norm();
                        d < self.held_reach(t).max(0.08)
                            || self.models.get(t.label()).is_some_and(|m| {
                                box_distance(&t.pose, m.half_extents, &tcp) <= HELD_MARGIN_M
                            })
                    })
                    .map(|(i, t)| (i, (t.pose.translation.vector - tcp).norm()))
                    .min_by(|a, b| a.1.total_cmp(&b.1));
                self.letting_go = false;
                if let Some((i, _)) = nearest {
                    let tr = &mut self.tracks[i];
                    tr.held = Some(robot.tcp.inverse() * tr.pose);
                    tr.seen = Seen::Held;
                    tr.absent_s = 0.0;
                }
            }
            (true, Some(i)) => {
                let tr = &mut self.tracks[i];
                if let Some(offset) = tr.held {
                    tr.pose = robot.tcp * offset;
                }
            }
            (false, Some(i)) => {
                let put_down = std::mem::take(&mut self.letting_go);
                let settled = self.settle(&self.tracks[i], put_down);
                let tr = &mut self.tracks[i];
                tr.held = None;
                tr.pose = settled;
                tr.pose_mask = None;
                tr.put_down = put_down;
            }
            (false, None) => {}
        }
    }

    /// Where a released object comes to rest: straight down onto a
    /// container's floor or the table — or, taken from the hand or lost
    /// (not `put_down` where the planner found room), onto the top of a
    /// tracked object below, never into it — orientation kept. A
    /// prediction until the camera sees it again (generated G1-0093: a
    /// mustard bottle taken from the hand right over another was believed
    /// on the table inside the other, whose detection then confirmed it:
    /// two tracks for one bottle; put down beside a neighbour whose box
    /// reached under its centre, one was believed on top of it and
    /// removed as soon as that spot showed empty, G7-0247).
    fn settle(&self, tr: &Track, put_down: bool) -> Isometry3<f64> {
        let p = tr.pose.translation.vector;
        let half = self.models.get(tr.label()).map_or(0.03, |m| m.half_height);
        let floor = support::floor_under(&self.containers, p.x, p.y);
        let floor = self
            .tracks
            .iter()
            .filter(|t| !put_down && t.id != tr.id && t.held.is_none())
            .filter_map(|t| {
                let m = self.models.get(t.label())?;
                let c = t.pose.translation.vector;
                let under = box_distance(&t.pose, m.half_extents, &Vector3::new(p.x, p.y, c.z));
                (under <= 0.0 && c.z < p.z).then_some(c.z + m.half_height)
            })
            .fold(floor, f64::max);
        Isometry3::from_parts(Translation3::new(p.x, p.y, floor + half), tr.pose.rotation)
    }

    fn cost(&self, tr: &Track, o: &Observed) -> f64 {
        let reach = tr.held.is_some().then(|| self.held_reach(tr));
        let from_box = o.centroid.and_then(|c| {
            let m = self.models.get(tr.label())?;
            Some(box_distance(&tr.pose, m.half_extents, &c.coords))
        });
        track::pair_cost(tr, o, self.params.gate_m, reach, from_box)
    }

    /// How far from its centre a held object's surface reaches.
    /// (Unknown labels: a generous 10 cm.)
    fn held_reach(&self, tr: &Track) -> f64 {
        self.models.get(tr.label()).map_or(0.1, |m| m.radius)
    }

    /// The track `o` is a view of, if any: most of its points lie in a
    /// tracked object's bounding box (plus `HELD_MARGIN_M`) at its pose —
    /// the pose the hand carries it at for the held object (which nothing
    /// else can be), the last estimate for one of the same label elsewhere.
    /// An object of another label where a tracked one was is a swap: the
    /// removal test decides about the old one — except where nothing can
    /// have been swapped: the tracked one was just let go (or taken from
    /// the hand) and not seen since, or depth there still shows it this
    /// frame ([`Seen::Undetected`]). There the detection is a look at the
    /// tracked object under a look-alike's label (S1 under noise: a tennis
    /// ball put into a basket, seen there as a baseball with a mask the
    /// arm cut below half its last one, became a second object, reported
    /// added).
    ///
    /// For a track `paired` with a mask of its own this frame, a second
    /// mask is a piece of it only with [`PIECE_SHARE`] of its points in
    /// the box (generated G7-0997: a banana added across another in a
    /// basket, half its points in the long box of the first, was taken
    /// for a piece of it and never reported).
    fn track_containing(&self, o: &Observed, paired: &[u32]) -> Option<usize> {
        if o.points.is_empty() {
            return None;
        }
        self.tracks.iter().position(|t| {
            let Some(m) = self.models.get(t.label()) else {
                return false;
            };
            let same_object = t.held.is_some()
                || t.label() == o.det.label
                || t.unconfirmed()
                || (t.seen == Seen::Undetected && t.absent_s == 0.0);
            if !same_object {
                return false;
            }
            let to_obj = t.pose.inverse();
            let inside = o
                .points
                .iter()
                .filter(|p| {
                    let q = to_obj * *p;
                    (0..3).all(|k| q[k].abs() <= m.half_extents[k] + HELD_MARGIN_M)
                })
                .count();
            let share = if t.held.is_none() && paired.contains(&t.id) {
                PIECE_SHARE
            } else {
                0.5
            };
            inside as f64 >= share * o.points.len() as f64
        })
    }

    /// A track continues with detection `o`; returns the ICP runs made.
    fn continue_track(&mut self, ti: usize, o: &Observed, depth: &[f32]) -> u32 {
        let icp = self.params.icp;
        self.tracks[ti].vote(&o.det.label, o.det.score);
        // The model of the label the votes say now (this detection's
        // included), else of what this detection says.
        let model_label = if self.models.contains_key(self.tracks[ti].label()) {
            self.tracks[ti].label().to_owned()
        } else {
            o.det.label.clone()
        };
        let model = self.models.get(&model_label);
        let tr = &mut self.tracks[ti];
        tr.absent_s = 0.0;
        tr.mask = o.det.mask.clone();
        if let Some(c) = o.centroid {
            tr.centroid = c;
            tr.pose_at_centroid = tr.pose;
        }
        if tr.held.is_some() {
            tr.seen = Seen::Held;
            return 0;
        }
        tr.seen = Seen::Detected;
        // Re-estimate only when the mask has moved or grown beyond the one
        // the pose came from (a mask that only shrank is an occlusion), or
        // the votes have turned to a label other than the one whose model
        // the pose was fitted with (noisy S2, seed 16: a cube first taken
        // for a sugar box kept the box's pose, 3.8 cm into the table, and
        // every pick of it was refused).
        let relabelled = tr.pose_label != model_label;
        let moved = relabelled
            || match &tr.pose_mask {
                None => true,
                Some(pm) => {
                    let inside =
                        o.det.mask.intersection_area(pm) as f64 / o.det.mask.area().max(1) as f64;
                    inside < 0.9
                }
            };
        let Some(model) = model else {
            return 0;
        };
        if !moved || o.points.len() < 10 {
            return 0;
        }
        let shift = o
            .centroid
            .map_or(f64::INFINITY, |c| (c - tr.centroid).norm());
        let (id, last, pose_mask) = (tr.id, tr.pose, tr.pose_mask.is_some());
        let supports = self.supports(Some(id));
        let (camera, eye) = (&self.camera, &self.eye);
        let rests = |p: &Isometry3<f64>| {
            supports.holds(model, p) && !seen_through(model, p, camera, eye, depth)
        };
        // A pose fitted with another label's model is no start to refine.
        let refined = (pose_mask && shift < 0.02 && !relabelled)
            .then(|| pose::icp(model, &o.points, last, icp));
        let fit = match refined {
            // ICP from the last pose that slid off every support (along a
            // partial view) is no refinement: estimate afresh.
            Some(f) if rests(&f.pose) || !rests(&last) => Some(f),
            _ => pose::estimate_where(model, &o.points, eye, Some(last), icp, &rests, true),
        };
        let tr = &mut self.tracks[ti];
        if let Some(fit) = fit {
            tr.pose = fit.pose;
            tr.pose_at_centroid = fit.pose;
            tr.pose_mask = Some(o.det.mask.clone());
            tr.pose_label = model_label;
            return 1;
        }
        0
    }

    /// A track no detection continued: occluded, missed, or gone.
    fn unseen(&mut self, ti: usize, depth: &[f32], dt: f64) {
        if self.tracks[ti].held.is_some() {
            self.tracks[ti].seen = Seen::Held;
            return;
        }
        let tr = &self.tracks[ti];
        // An object let go (or taken from the hand) is believed where it
        // should have come to rest only once a detection confirms it there:
        // it may never have got there. Until then neither occlusion nor
        // depth that agrees keeps it — a person took an apple from the
        // gripper over a spot behind a basket wall, whose depth matched the
        // apple's predicted surface; the prediction stood there for good and
        // every replan picked it (generated scenario G1-0048). (Keeping an
        // object the hand put down while it is hidden where it was put —
        // a mug set down behind a tall box, G2-0036's false removal — made a
        // flawed place let go onto a hidden object stand for good: the same
        // pick, 108 times; not done.)
        let seen = match self.models.get(tr.label()) {
            _ if tr.unconfirmed() && !tr.put_down => Seen::Absent,
            Some(model) => visibility(model, &tr.pose, &self.camera, &self.eye, depth),
            None => Seen::Occluded,
        };
        let tr = &mut self.tracks[ti];
        tracing::trace!("object {} ({}) not detected: {seen:?}", tr.id, tr.label());
        // The removal clock counts the time between consecutive observations
        // of an empty place; an occluded frame pauses it.
        if seen == Seen::Absent && tr.seen == Seen::Absent {
            tr.absent_s += dt;
        }
        tr.seen = seen;
    }

    /// The augmented image of `rgb` (this step's frame): every object seen
    /// in it outlined and numbered with its ID.
    pub fn augmented(&self, rgb: &[u8]) -> Vec<u8> {
        let shown: Vec<(u32, &Mask)> = self
            .tracks
            .iter()
            .filter(|t| matches!(t.seen, Seen::Detected | Seen::Held))
            .map(|t| (t.id, &t.mask))
            .collect();
        crate::perception::augment::augment(rgb, self.camera.width, self.camera.height, &shown)
    }

    /// The perceived state as a contract `EnvState`.
    pub fn state(&mut self, robot: &RobotId, stamp_ms: u64) -> EnvState {
        self.seq += 1;
        let mut objects: Vec<Object> = self
            .tracks
            .iter()
            .map(|tr| Object {
                id: tr.id,
                label: tr.label().to_owned(),
                pose: proact_model::pose_of(&tr.pose),
                location: self.location(tr),
                confidence: tr.confidence(),
                category: proact_model::objects::object(tr.label())
                    .and_then(|k| k.reported_category()),
            })
            .collect();
        objects.sort_by_key(|o| o.id);
        EnvState {
            v: V1,
            robot: robot.clone(),
            seq: self.seq,
            stamp_ms,
            objects,
            containers: self.containers.clone(),
            gripper: Gripper {
                holding: self.tracks.iter().find(|t| t.held.is_some()).map(|t| t.id),
            },
        }
    }

    /// The surfaces an object can rest on now: the table, the containers
    /// and every object at rest but track `skip`.
    fn supports(&self, skip: Option<u32>) -> Supports {
        Supports::new(
            &self.containers,
            self.tracks
                .iter()
                .filter(|t| t.held.is_none() && Some(t.id) != skip)
                .filter_map(|t| Some((self.models.get(t.label())?, t.pose))),
        )
    }

    fn location(&self, tr: &Track) -> Location {
        if tr.held.is_some() {
            return Location::Gripper;
        }
        let p = tr.pose.translation.vector;
        self.containers
            .iter()
            .find(|c| inside_xy(c, p.x, p.y) && p.z < c.max[2] + 0.03)
            .map_or(Location::Table, |c| Location::Container(c.id.clone()))
    }
}

/// How far `p` is from the box of half extents `half` at `pose` (0 inside).
fn box_distance(pose: &Isometry3<f64>, half: [f64; 3], p: &Vector3<f64>) -> f64 {
    let q = pose.inverse() * Point3::from(*p);
    (0..3)
        .map(|k| (q[k].abs() - half[k]).max(0.0).powi(2))
        .sum::<f64>()
        .sqrt()
}

fn inside_xy(c: &Container, x: f64, y: f64) -> bool {
    x >= c.min[0] && x <= c.max[0] && y >= c.min[1] && y <= c.max[1]
}

fn centroid(points: &[Point3<f64>]) -> Option<Point3<f64>> {
    (!points.is_empty()).then(|| {
        Point3::from(
            points.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / points.len() as f64,
        )
    })
}

/// The share of a mask's points that must lie in the box of a track
/// paired with another mask this frame for it to be a piece of that
/// object ([`Estimator::track_containing`]).
const PIECE_SHARE: f64 = 0.8;

/// How far outside the held object's box (pose error of the grasp, the arm
/// and the camera) points still count as the held object's.
const HELD_MARGIN_M: f64 = 0.03;
