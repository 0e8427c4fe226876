//! The edge agent's configuration: `[edge]`, `[perception]` and `[sim]`,
//! beside the shared `prefix` and `[zenoh]`. `config/edge.toml` documents
//! every key; `docs/config.md` lists them all.
//!
//! Stage one is the raw serde structs below (unknown keys refused, defaults
//! filled in); stage two, [`EdgeConfig::from_parts`], checks ranges and turns
//! strings into validated types.

use proact_protocol::{KeySpace, RobotId, Strategy};
use proact_runtime::{Checker, ConfigDoc, ConfigError, ZenohRaw, ZenohSettings, key_space};
use serde::Deserialize;

use crate::monitor::MonitorMode;

/// `[edge]`, stage one.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EdgeRaw {
    pub robot: String,
    pub monitor: MonitorMode,
    pub relevance_filter: bool,
    pub strategy: Strategy,
    pub driver: DriverKind,
    pub camera: CameraKind,
    pub planner_timeout_ms: u64,
    pub retry_initial_ms: u64,
    pub retry_max_ms: u64,
    pub state_rate_hz: f64,
    pub image_rate_hz: f64,
    pub image_format: ImageFormat,
    pub jpeg_quality: u8,
    pub channel_capacity: usize,
}

impl Default for EdgeRaw {
    fn default() -> Self {
        Self {
            robot: "r1".into(),
            monitor: MonitorMode::Continuous,
            relevance_filter: false,
            strategy: Strategy::Proact,
            driver: DriverKind::Sim,
            camera: CameraKind::Sim,
            planner_timeout_ms: 30_000,
            retry_initial_ms: 250,
            retry_max_ms: 4_000,
            state_rate_hz: 10.0,
            image_rate_hz: 1.0,
            image_format: ImageFormat::Jpeg,
            jpeg_quality: 85,
            channel_capacity: 64,
        }
    }
}

/// Which `RobotDriver` runs the arm.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DriverKind {
    /// The simulated Franka tabletop.
    #[default]
    Sim,
    /// A franka_ros2-style robot on the ROS 2 graph (`[ros2]`).
    Ros2,
}

/// Which `CameraSource` feeds perception.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CameraKind {
    /// The simulated camera of the sim driver's world.
    #[default]
    Sim,
    /// realsense2_camera-style topics on the ROS 2 graph (`[ros2]`).
    Ros2,
    /// Those topics from a rosbag2 MCAP recording (`[mcap]`).
    Mcap,
}

/// `[mcap]`: the recording `edge.camera = "mcap"` replays.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct McapRaw {
    /// The `.mcap` file (or the rosbag2 folder holding one).
    pub file: String,
    /// `"recorded"` (default) or `"fastest"`.
    pub pace: crate::ros2::Pace,
}

/// What the type-hash part of a ROS 2 key holds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TypeHashKind {
    /// `RIHS01_…` (Jazzy and later).
    #[default]
    Rihs01,
    /// `TypeHashNotSupported` (Humble-era peers).
    None,
}

/// How ROS 2 topics map onto Zenoh keys.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MappingKind {
    /// rmw_zenoh: typed keys, liveliness tokens, attachments.
    #[default]
    RmwZenoh,
    /// zenoh-bridge-ros2dds: the topic name as the key.
    Bridge,
}

/// `[ros2]`, stage one (contract §8; docs/ros2.md).
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Ros2Raw {
    pub domain_id: u32,
    pub type_hash: TypeHashKind,
    pub mapping: MappingKind,
    pub node_name: String,
    pub joint_prefix: String,
    /// The robot's base frame (default `{joint_prefix}_link0`).
    pub base_frame: String,
    pub color_topic: String,
    pub depth_topic: String,
    pub camera_info_topic: String,
    pub joint_states_topic: String,
    pub trajectory_action: String,
    pub grasp_action: String,
    pub move_action: String,
    /// Joint states older than this hold the robot.
    pub stale_ms: u64,
    /// Colour and depth stamps further apart than this do not pair.
    pub sync_tolerance_ms: u64,
    /// An action server that does not answer a goal within this fails it.
    pub goal_timeout_ms: u64,
    /// Trajectory points are this far apart.
    pub trajectory_dt_ms: u64,
    /// A grasp succeeds with the fingers between these widths (metres).
    pub grasp_width_min: f64,
    pub grasp_width_max: f64,
    pub grasp_speed: f64,
    pub grasp_force: f64,
    pub open_width: f64,
    /// How long `proact-edge` waits for CameraInfo before it starts.
    pub startup_timeout_s: f64,
    /// Simulated robots only (`proact sim-robot`): the instance-buffer
    /// image (`32SC1`) the sim segmenter reads, with its labels on
    /// `{topic}/labels`. Empty: a real camera, no truth.
    pub sim_truth_topic: String,
}

impl Default for Ros2Raw {
    fn default() -> Self {
        Self {
            domain_id: 0,
            type_hash: TypeHashKind::Rihs01,
            mapping: MappingKind::RmwZenoh,
            node_name: "proact_edge".into(),
            joint_prefix: "fr3".into(),
            base_frame: String::new(),
            color_topic: "/camera/camera/color/image_raw".into(),
            depth_topic: "/camera/camera/aligned_depth_to_color/image_raw".into(),
            camera_info_topic: "/camera/camera/color/camera_info".into(),
            joint_states_topic: "/joint_states".into(),
            trajectory_action: "/fr3_arm_controller/follow_joint_trajectory".into(),
            grasp_action: "/franka_gripper/grasp".into(),
            move_action: "/franka_gripper/move".into(),
            stale_ms: 100,
            sync_tolerance_ms: 20,
            goal_timeout_ms: 2_000,
            trajectory_dt_ms: 50,
            grasp_width_min: 0.005,
            grasp_width_max: 0.08,
            grasp_speed: 0.1,
            grasp_force: 20.0,
            open_width: 0.08,
            startup_timeout_s: 30.0,
            sim_truth_topic: String::new(),
        }
    }
}

impl Ros2Raw {
    /// The joint names, `{prefix}_joint1..7`.
    pub fn joint_names(&self) -> Vec<String> {
        (1..=7)
            .map(|i| format!("{}_joint{i}", self.joint_prefix))
            .collect()
    }
    /// The finger joints, `{prefix}_finger_joint1..2`.
    pub fn finger_names(&self) -> [String; 2] {
        [1, 2].map(|i| format!("{}_finger_joint{i}", self.joint_prefix))
    }
    pub fn base_frame(&self) -> String {
        if self.base_frame.is_empty() {
            format!("{}_link0", self.joint_prefix)
        } else {
            self.base_frame.clone()
        }
    }
    /// The node settings of `[ros2]`.
    pub fn node(&self, name: &str) -> proact_ros2::node::NodeConfig {
        proact_ros2::node::NodeConfig {
            domain: self.domain_id,
            name: name.into(),
            namespace: "/".into(),
            hash: match self.type_hash {
                TypeHashKind::Rihs01 => proact_ros2::keys::HashMode::Rihs01,
                TypeHashKind::None => proact_ros2::keys::HashMode::None,
            },
            mapping: match self.mapping {
                MappingKind::RmwZenoh => proact_ros2::keys::Mapping::RmwZenoh,
                MappingKind::Bridge => proact_ros2::keys::Mapping::Bridge,
            },
        }
    }

    fn check(&self, c: &Checker<'_>) -> Result<(), ConfigError> {
        for (key, v) in [
            ("ros2.node_name", &self.node_name),
            ("ros2.joint_prefix", &self.joint_prefix),
        ] {
            if v.is_empty() || v.contains(['/', ' ']) {
                return Err(c.fail(key, "a name without `/` or spaces"));
            }
        }
        for (key, v) in [
            ("ros2.color_topic", &self.color_topic),
            ("ros2.depth_topic", &self.depth_topic),
            ("ros2.camera_info_topic", &self.camera_info_topic),
            ("ros2.joint_states_topic", &self.joint_states_topic),
            ("ros2.trajectory_action", &self.trajectory_action),
            ("ros2.grasp_action", &self.grasp_action),
            ("ros2.move_action", &self.move_action),
        ]
        .into_iter()
        .chain(
            (!self.sim_truth_topic.is_empty())
                .then_some(("ros2.sim_truth_topic", &self.sim_truth_topic)),
        ) {
            if !v.starts_with('/') || v.ends_with('/') || v.contains("//") || v.contains(' ') {
                return Err(c.fail(key, "an absolute ROS name such as /joint_states"));
            }
        }
        c.range("ros2.stale_ms", self.stale_ms, 1, 10_000)?;
        c.range("ros2.sync_tolerance_ms", self.sync_tolerance_ms, 0, 1_000)?;
        c.range("ros2.goal_timeout_ms", self.goal_timeout_ms, 10, 600_000)?;
        c.range("ros2.trajectory_dt_ms", self.trajectory_dt_ms, 1, 1_000)?;
        c.range("ros2.grasp_width_min", self.grasp_width_min, 0.0, 0.08)?;
        c.range(
            "ros2.grasp_width_max",
            self.grasp_width_max,
            self.grasp_width_min,
            0.08,
        )?;
        c.positive("ros2.grasp_speed", self.grasp_speed)?;
        c.positive("ros2.grasp_force", self.grasp_force)?;
        c.range("ros2.open_width", self.open_width, 0.0, 0.08)?;
        c.positive("ros2.startup_timeout_s", self.startup_timeout_s)?;
        Ok(())
    }
}

/// How the augmented image is encoded on the wire.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ImageFormat {
    #[default]
    Jpeg,
    Png,
}

impl EdgeRaw {
    /// The wire encoding of images these keys choose.
    pub fn image_encoding(&self) -> crate::perception::augment::Encoding {
        match self.image_format {
            ImageFormat::Jpeg => crate::perception::augment::Encoding::Jpeg {
                quality: self.jpeg_quality,
            },
            ImageFormat::Png => crate::perception::augment::Encoding::Png,
        }
    }
}

mod perception;
pub use perception::{OnnxRaw, PerceptionRaw, SegmenterKind, SimSegRaw};

/// `[model]`, stage one: the robot description (contract §11).
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelRaw {
    /// `"fr3"`, `"panda"` or a URDF path (relative to the config file).
    pub robot: String,
    /// `package://NAME/…` → `DIR` (relative to the config file).
    pub urdf_packages: std::collections::BTreeMap<String, String>,
    /// Object library files (relative to the config file) added to the
    /// built-in one.
    pub object_libraries: Vec<String>,
}

impl Default for ModelRaw {
    fn default() -> Self {
        Self {
            robot: "fr3".into(),
            urdf_packages: std::collections::BTreeMap::new(),
            object_libraries: Vec::new(),
        }
    }
}

/// `[sim]`, stage one.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimRaw {
    /// The robot description the contact judge uses (contract §12); the
    /// planner's (`model.robot`) when absent.
    pub robot: Option<String>,
    /// An episode with a contact has failed (contract §12). Off while the
    /// generator and the people's additions may still lay objects out
    /// where the real hand cannot pick them cleanly (docs/cell.md): the
    /// contacts are reported either way.
    pub contacts_fail: bool,
    pub tick_hz: f64,
    pub realtime: bool,
    pub seed: u64,
    pub depth_noise_m: f64,
    pub camera: CameraRaw,
}

impl Default for SimRaw {
    fn default() -> Self {
        Self {
            robot: None,
            contacts_fail: false,
            tick_hz: 30.0,
            realtime: false,
            seed: 0,
            depth_noise_m: 0.0,
            camera: CameraRaw::default(),
        }
    }
}

/// `[sim.camera]`, stage one: pinhole intrinsics (pixels) and where the
/// camera is (base frame, metres): at `eye`, looking at `target`.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraRaw {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub eye: [f64; 3],
    pub target: [f64; 3],
    /// Frames per second the camera delivers (the estimator runs on each).
    pub fps: f64,
}

impl Default for CameraRaw {
    /// A RealSense D435 at 640 × 480 in front of the table, looking down at
    /// it at an angle.
    fn default() -> Self {
        Self {
            width: 640,
            height: 480,
            fx: 615.0,
            fy: 615.0,
            cx: 320.0,
            cy: 240.0,
            eye: [1.20, 0.0, 0.95],
            target: [0.45, 0.0, 0.0],
            fps: 15.0,
        }
    }
}

impl CameraRaw {
    /// The camera these keys describe.
    pub fn camera(&self) -> proact_model::camera::Camera {
        proact_model::camera::Camera::new(
            self.width,
            self.height,
            self.fx,
            self.fy,
            self.cx,
            self.cy,
            self.eye,
            self.target,
        )
    }
}

/// `[motion]`: how the arm moves.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotionRaw {
    /// Fraction of the arm's published joint velocity and acceleration
    /// limits the trajectories use, (0, 1].
    pub speed_scale: f64,
    /// How far off a perceived object's pose may be, metres, [0, 0.02]:
    /// after a fresh look repeated a refusal for a collision with a
    /// perceived object, the next try may come this far into its box.
    pub pose_tolerance_m: f64,
    /// How far the links keep from a perceived object's convex hull,
    /// metres, [0, 0.05].
    pub link_margin_m: f64,
    /// Where no way clears the described hand body, plan with the
    /// fingers alone instead of refusing (`MotionParams::hand_fallback`).
    pub hand_fallback: bool,
    /// What of the hand the motion planner checks: `"described"` (default:
    /// the robot description's body, fingers and links) or `"fingers"`.
    pub hand: crate::collision::HandModel,
}

impl Default for MotionRaw {
    fn default() -> Self {
        let d = crate::motion::MotionParams::default();
        Self {
            speed_scale: d.speed_scale,
            pose_tolerance_m: d.pose_tolerance,
            link_margin_m: d.link_margin,
            hand_fallback: d.hand_fallback,
            hand: d.hand,
        }
    }
}

impl MotionRaw {
    /// The motion planner's knobs: these, the rest at their defaults.
    pub fn params(&self) -> crate::motion::MotionParams {
        crate::motion::MotionParams {
            speed_scale: self.speed_scale,
            pose_tolerance: self.pose_tolerance_m,
            link_margin: self.link_margin_m,
            hand_fallback: self.hand_fallback,
            hand: self.hand,
            ..Default::default()
        }
    }
}

/// A whole `proact-edge` config file, stage one.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EdgeFile {
    pub prefix: Option<String>,
    pub zenoh: ZenohRaw,
    pub edge: EdgeRaw,
    pub perception: PerceptionRaw,
    pub motion: MotionRaw,
    pub model: ModelRaw,
    pub sim: SimRaw,
    pub ros2: Ros2Raw,
    pub mcap: McapRaw,
}

/// The validated edge configuration.
#[derive(Debug, Clone)]
pub struct EdgeConfig {
    pub keys: KeySpace,
    pub zenoh: ZenohSettings,
    pub robot: RobotId,
    pub edge: EdgeRaw,
    pub perception: PerceptionRaw,
    pub motion: MotionRaw,
    pub model: ModelRaw,
    pub sim: SimRaw,
    /// The robot the contact judge uses (`sim.robot`, else `model.robot`).
    pub sim_robot: std::sync::Arc<proact_model::robot::Robot>,
    pub ros2: Ros2Raw,
    pub mcap: McapRaw,
}

/// Loads the description `key` names (a shipped name or a URDF path
/// relative to the config file), resolving `package://` through
/// `model.urdf_packages`.
fn load_robot(
    c: &Checker,
    key: &str,
    spec: &str,
    packages: &std::collections::BTreeMap<String, String>,
) -> Result<proact_model::robot::Robot, ConfigError> {
    let base = c.doc().base_dir(key);
    let packages = packages
        .iter()
        .map(|(k, v)| {
            (
                k.clone(),
                c.doc()
                    .base_dir(&format!("model.urdf_packages.{k}"))
                    .join(v),
            )
        })
        .collect();
    proact_model::robot::Robot::load(spec, &base, &packages)
        .map_err(|e| c.fail(key, format!("a robot description that loads; {e}")))
}

impl EdgeConfig {
    /// Both stages on a `proact-edge` config document.
    pub fn load(doc: &ConfigDoc) -> Result<Self, ConfigError> {
        let file: EdgeFile = doc.deserialize()?;
        Self::from_parts(doc, file)
    }

    /// Stage two, from the edge's sections (which may sit in a larger
    /// file: `proact`'s).
    pub fn from_parts(doc: &ConfigDoc, file: EdgeFile) -> Result<Self, ConfigError> {
        let EdgeFile {
            prefix,
            zenoh,
            edge,
            perception,
            motion,
            model,
            sim,
            ros2,
            mcap,
        } = file;
        let c = Checker::new(doc);
        // The planner's robot is the process's (proact_model::arm): chosen
        // here, where the configuration that names it is read.
        let planner_robot = load_robot(&c, "model.robot", &model.robot, &model.urdf_packages)?;
        for n in &planner_robot.notes {
            tracing::warn!("model.robot: {n}");
        }
        let sim_robot = match &sim.robot {
            None => planner_robot.clone(),
            Some(spec) => load_robot(&c, "sim.robot", spec, &model.urdf_packages)?,
        };
        proact_model::arm::select(planner_robot)
            .map_err(|e| c.fail("model.robot", e.to_string()))?;
        // The site's object kinds join the process's registry (every
        // consumer reads them from there).
        let base = c.doc().base_dir("model.object_libraries");
        for lib in &model.object_libraries {
            proact_model::objects::load_library(&base.join(lib)).map_err(|e| {
                c.fail(
                    "model.object_libraries",
                    format!("object libraries that load; {e}"),
                )
            })?;
        }
        ros2.check(&c)?;
        match (edge.driver, edge.camera) {
            (DriverKind::Sim, CameraKind::Sim)
            | (DriverKind::Ros2, CameraKind::Ros2)
            | (_, CameraKind::Mcap) => {}
            (DriverKind::Sim, _) => {
                return Err(c.fail(
                    "edge.camera",
                    "\"sim\" with edge.driver = \"sim\" (the simulated camera sees the simulated world)",
                ));
            }
            (DriverKind::Ros2, _) => {
                return Err(c.fail(
                    "edge.camera",
                    "\"ros2\" with edge.driver = \"ros2\" (a real arm needs a real camera)",
                ));
            }
        }
        if edge.camera == CameraKind::Mcap && mcap.file.is_empty() {
            return Err(c.fail(
                "mcap.file",
                "the rosbag2 MCAP recording to replay (edge.camera is \"mcap\")",
            ));
        }
        if matches!(edge.camera, CameraKind::Ros2 | CameraKind::Mcap)
            && perception.segmenter == SegmenterKind::Sim
            && ros2.sim_truth_topic.is_empty()
        {
            return Err(c.fail(
                "perception.segmenter",
                "\"onnx\" with a ROS 2 camera (live or recorded): the sim segmenter reads a simulator's \
                 instance buffer, which a real camera does not have (against `proact sim-robot`, \
                 set ros2.sim_truth_topic = \"/proact_sim/instance\" instead)",
            ));
        }
        let robot = c.parse("edge.robot", &edge.robot, |s| {
            RobotId::new(s).map_err(|e| format!("expected a robot ID; {s:?} {e}"))
        })?;
        c.at_least_one("edge.planner_timeout_ms", edge.planner_timeout_ms)?;
        c.at_least_one("edge.retry_initial_ms", edge.retry_initial_ms)?;
        c.range(
            "edge.retry_max_ms",
            edge.retry_max_ms,
            edge.retry_initial_ms,
            u64::MAX,
        )?;
        c.range("edge.state_rate_hz", edge.state_rate_hz, 10.0, 1000.0)?;
        c.range("edge.image_rate_hz", edge.image_rate_hz, 1.0, 100.0)?;
        c.range("edge.jpeg_quality", edge.jpeg_quality, 1, 100)?;
        c.at_least_one("edge.channel_capacity", edge.channel_capacity)?;

        c.at_least_one("perception.update_every", perception.update_every)?;
        if let Some(n) = perception.confirm_frames {
            c.at_least_one("perception.confirm_frames", n)?;
        }
        c.range(
            "perception.initial_frames",
            perception.initial_frames,
            1,
            300,
        )?;
        c.range(
            "perception.cmr_threshold",
            perception.cmr_threshold,
            0.0,
            1.0,
        )?;
        c.positive("perception.removal_timeout_s", perception.removal_timeout_s)?;
        c.range(
            "perception.sim.miss_rate",
            perception.sim.miss_rate,
            0.0,
            0.9,
        )?;
        c.range(
            "perception.sim.confusion_rate",
            perception.sim.confusion_rate,
            0.0,
            0.9,
        )?;
        c.range(
            "perception.sim.mask_jitter_px",
            perception.sim.mask_jitter_px,
            0,
            10,
        )?;
        let onnx = &perception.onnx;
        if onnx.mask_encoder.is_empty() != onnx.mask_decoder.is_empty() {
            let (missing, set) = if onnx.mask_encoder.is_empty() {
                (
                    "perception.onnx.mask_encoder",
                    "perception.onnx.mask_decoder",
                )
            } else {
                (
                    "perception.onnx.mask_decoder",
                    "perception.onnx.mask_encoder",
                )
            };
            return Err(c.fail(
                missing,
                format!("the other half of the box-prompted mask model ({set} is set; set both, or neither for a YOLO-seg model's own masks)"),
            ));
        }
        c.range(
            "perception.onnx.score_threshold",
            onnx.score_threshold,
            0.0,
            1.0,
        )?;
        c.range(
            "perception.onnx.iou_threshold",
            onnx.iou_threshold,
            0.0,
            1.0,
        )?;

        c.positive("motion.speed_scale", motion.speed_scale)?;
        c.range("motion.speed_scale", motion.speed_scale, 0.0, 1.0)?;
        c.range(
            "motion.pose_tolerance_m",
            motion.pose_tolerance_m,
            0.0,
            0.02,
        )?;
        c.range("motion.link_margin_m", motion.link_margin_m, 0.0, 0.05)?;

        c.range("sim.tick_hz", sim.tick_hz, 1.0, 1000.0)?;
        c.range("sim.depth_noise_m", sim.depth_noise_m, 0.0, 0.05)?;
        let cam = &sim.camera;
        c.range("sim.camera.width", cam.width, 16, 8192)?;
        c.range("sim.camera.fps", cam.fps, 1.0, sim.tick_hz)?;
        c.range("sim.camera.height", cam.height, 16, 8192)?;
        c.positive("sim.camera.fx", cam.fx)?;
        c.positive("sim.camera.fy", cam.fy)?;
        c.range("sim.camera.cx", cam.cx, 0.0, f64::from(cam.width))?;
        c.range("sim.camera.cy", cam.cy, 0.0, f64::from(cam.height))?;
        let d: f64 = (0..3)
            .map(|i| (cam.eye[i] - cam.target[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        if !(d.is_finite() && d > 0.01) {
            return Err(c.fail(
                "sim.camera.target",
                "a point at least 1 cm away from sim.camera.eye",
            ));
        }

        Ok(Self {
            keys: key_space(doc, prefix)?,
            zenoh: zenoh.validate(doc)?,
            robot,
            edge,
            perception,
            motion,
            model,
            sim,
            sim_robot: std::sync::Arc::new(sim_robot),
            ros2,
            mcap,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(sets: &[&str]) -> Result<EdgeConfig, ConfigError> {
        let mut doc = ConfigDoc::default();
        for s in sets {
            doc.apply_set(s)?;
        }
        EdgeConfig::load(&doc)
    }

    #[test]
    fn defaults_validate() {
        let c = load(&[]).expect("defaults are valid");
        assert_eq!(c.robot.as_str(), "r1");
        assert_eq!(c.edge.monitor, MonitorMode::Continuous);
        assert_eq!(c.keys.prefix(), "proact");
        assert_eq!(c.perception.cmr_threshold, 0.5);
    }

    #[test]
    fn contract_keys_can_be_set() {
        let c = load(&[
            "edge.robot=arm-2",
            "edge.monitor=post-execution",
            "prefix=lab/a",
        ])
        .expect("valid");
        assert_eq!(c.robot.as_str(), "arm-2");
        assert_eq!(c.edge.monitor, MonitorMode::PostExecution);
        assert_eq!(c.keys.prefix(), "lab/a");
    }

    #[test]
    fn errors_name_the_key() {
        let e = load(&["edge.monitor=always"])
            .expect_err("bad mode")
            .to_string();
        assert!(
            e.contains("key `edge.monitor`") && e.contains("continuous"),
            "{e}"
        );
        let e = load(&["edge.robot=r/1"]).expect_err("bad id").to_string();
        assert!(e.starts_with("--set: key `edge.robot`"), "{e}");
        let e = load(&["perception.cmr_threshold=1.5"])
            .expect_err("range")
            .to_string();
        assert!(
            e.contains("key `perception.cmr_threshold`: expected a value from 0 to 1"),
            "{e}"
        );
        // No model named: the built-in one.
        load(&["perception.segmenter=onnx"]).expect("the built-in model");
        // A box-prompted mask model is two files: one alone is named.
        let e = load(&["perception.onnx.mask_decoder=sam_decoder.onnx"])
            .expect_err("no encoder")
            .to_string();
        assert!(
            e.contains("perception.onnx.mask_encoder")
                && e.contains("perception.onnx.mask_decoder is set"),
            "{e}"
        );
        let e = load(&["planner.backend=openai"])
            .expect_err("not an edge key")
            .to_string();
        assert!(e.contains("key `planner`: unknown key"), "{e}");
        let e = load(&["prefix=a/*"]).expect_err("bad prefix").to_string();
        assert!(e.contains("key `prefix`"), "{e}");
        for bad in ["0", "-0.5", "1.5", "nan"] {
            let e = load(&[&format!("motion.speed_scale={bad}")])
                .expect_err("out of (0, 1]")
                .to_string();
            assert!(e.contains("key `motion.speed_scale`"), "{bad}: {e}");
        }
    }

    #[test]
    fn the_speed_scale_reaches_the_motion_planner() {
        let c = load(&[
            "motion.speed_scale=0.2",
            "motion.link_margin_m=0.02",
            "motion.pose_tolerance_m=0",
        ])
        .expect("valid");
        let a = crate::agent::AgentConfig::from_edge(&c);
        assert_eq!(a.motion.speed_scale, 0.2);
        assert_eq!(a.motion.link_margin, 0.02);
        assert_eq!(a.motion.pose_tolerance, 0.0);
        for bad in ["motion.link_margin_m=-0.01", "motion.pose_tolerance_m=0.5"] {
            let e = load(&[bad]).expect_err("out of range").to_string();
            assert!(
                e.contains(bad.split('=').next().unwrap_or("")),
                "{bad}: {e}"
            );
        }
        let d = crate::agent::AgentConfig::from_edge(&load(&[]).expect("defaults"));
        assert_eq!(d.motion, crate::motion::MotionParams::default());
    }

    #[test]
    fn ros2_keys_are_checked() {
        let c = load(&[
            "edge.driver=\"ros2\"",
            "edge.camera=\"ros2\"",
            "ros2.type_hash=\"none\"",
            "ros2.mapping=\"bridge\"",
            "ros2.joint_prefix=\"panda\"",
            "ros2.sim_truth_topic=\"/proact_sim/instance\"",
        ])
        .expect("valid");
        let node = c.ros2.node("n");
        assert_eq!(node.hash, proact_ros2::keys::HashMode::None);
        assert_eq!(node.mapping, proact_ros2::keys::Mapping::Bridge);
        assert_eq!(c.ros2.joint_names()[6], "panda_joint7");
        assert_eq!(c.ros2.base_frame(), "panda_link0");
        for (set, key) in [
            (&["ros2.type_hash=\"rihs02\""][..], "ros2.type_hash"),
            (&["ros2.mapping=\"dds\""][..], "ros2.mapping"),
            (
                &["ros2.joint_states_topic=\"joint_states\""][..],
                "ros2.joint_states_topic",
            ),
            (&["ros2.stale_ms=0"][..], "ros2.stale_ms"),
            (&["edge.camera=\"ros2\""][..], "edge.camera"),
            (&["edge.driver=\"ros2\""][..], "edge.camera"),
            (
                &["edge.driver=\"ros2\"", "edge.camera=\"ros2\""][..],
                "perception.segmenter",
            ),
            (
                &[
                    "edge.driver=\"ros2\"",
                    "edge.camera=\"ros2\"",
                    "ros2.sim_truth_topic=\"proact_sim\"",
                ][..],
                "ros2.sim_truth_topic",
            ),
        ] {
            let e = load(set).expect_err("refused").to_string();
            assert!(e.contains(&format!("key `{key}`")), "{set:?}: {e}");
        }
    }
}

#[cfg(test)]
mod shipped {
    use std::path::Path;

    use super::*;

    #[test]
    fn config_edge_toml_validates_and_states_the_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/edge.toml");
        let doc = ConfigDoc::from_file(&path).expect("readable");
        let c = EdgeConfig::load(&doc).expect("config/edge.toml is valid");
        // The file documents the defaults: loading it changes nothing but
        // the Zenoh file it points at.
        let d = EdgeConfig::load(&ConfigDoc::default()).expect("defaults");
        assert_eq!(format!("{:?}", c.edge), format!("{:?}", d.edge));
        assert_eq!(format!("{:?}", c.perception), format!("{:?}", d.perception));
        assert_eq!(format!("{:?}", c.sim), format!("{:?}", d.sim));
        assert_eq!(format!("{:?}", c.motion), format!("{:?}", d.motion));
        assert!(c.zenoh.config_file.is_some());
    }
}
