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
}

/// How the augmented image is encoded on the wire.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ImageFormat {
    #[default]
    Jpeg,
    Png,
}

/// Which segmentation backend the state estimator uses.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SegmenterKind {
    /// Masks from the simulator's instance buffer (stand-in for Grounded-SAM).
    #[default]
    Sim,
    /// An Ultralytics YOLO-seg ONNX model through ONNX Runtime.
    Onnx,
}

/// `[perception]`, stage one.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PerceptionRaw {
    pub segmenter: SegmenterKind,
    /// n: frames between full environment updates (the paper's phase (c)).
    pub update_every: u32,
    /// t in the CMR test x_N / x_s > t (paper eq. 6).
    pub cmr_threshold: f64,
    pub min_area_px: u32,
    pub removal_timeout_s: f64,
    pub onnx: OnnxRaw,
    /// The sim segmenter's detection errors.
    pub sim: SimSegRaw,
}

/// `[perception.sim]`: the errors the simulated detector makes, seeded by
/// `sim.seed` (all 0: a perfect detector).
#[derive(Debug, Clone, Copy, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimSegRaw {
    /// Probability that a visible object is missed in a frame.
    pub miss_rate: f64,
    /// Probability that a look-alike's label is reported instead.
    pub confusion_rate: f64,
    /// Largest erosion or dilation of a mask, pixels.
    pub mask_jitter_px: u32,
}

impl Default for PerceptionRaw {
    fn default() -> Self {
        Self {
            segmenter: SegmenterKind::Sim,
            update_every: 5,
            cmr_threshold: 0.5,
            min_area_px: 150,
            removal_timeout_s: 1.0,
            onnx: OnnxRaw::default(),
            sim: SimSegRaw::default(),
        }
    }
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

impl PerceptionRaw {
    /// The estimator's parameters these keys set.
    pub fn estimator_params(&self) -> crate::perception::estimator::EstimatorParams {
        crate::perception::estimator::EstimatorParams {
            update_every: self.update_every.max(1),
            cmr: crate::perception::cmr::CmrParams {
                threshold: self.cmr_threshold,
                min_area: self.min_area_px as usize,
            },
            removal_timeout_s: self.removal_timeout_s,
            ..Default::default()
        }
    }
}

impl PerceptionRaw {
    /// The segmenter these keys choose: the sim backend (perfect detector,
    /// seeded) or the ONNX model, loaded now (a missing library or a bad
    /// model file is reported here, naming what to install or set).
    pub fn segmenter(
        &self,
        seed: u64,
    ) -> Result<Box<dyn crate::perception::segment::Segmenter>, crate::perception::onnx::OnnxError>
    {
        use crate::perception::segment::{ErrorModel, SimSegmenter};
        match self.segmenter {
            SegmenterKind::Sim => {
                let errors = ErrorModel {
                    miss_rate: self.sim.miss_rate,
                    confusion_rate: self.sim.confusion_rate,
                    mask_jitter_px: self.sim.mask_jitter_px,
                };
                Ok(Box::new(SimSegmenter::new(errors, 60, seed)))
            }
            SegmenterKind::Onnx => Ok(Box::new(crate::perception::onnx::OnnxSegmenter::load(
                std::path::Path::new(&self.onnx.model),
                &self.onnx.classes,
                self.onnx.score_threshold,
                self.onnx.iou_threshold,
            )?)),
        }
    }
}

/// `[perception.onnx]`, stage one.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OnnxRaw {
    pub model: String,
    pub classes: Vec<String>,
    pub score_threshold: f64,
    pub iou_threshold: f64,
}

impl Default for OnnxRaw {
    fn default() -> Self {
        Self {
            model: String::new(),
            classes: Vec::new(),
            score_threshold: 0.25,
            iou_threshold: 0.5,
        }
    }
}

/// `[sim]`, stage one.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimRaw {
    pub tick_hz: f64,
    pub realtime: bool,
    pub seed: u64,
    pub depth_noise_m: f64,
    pub camera: CameraRaw,
}

impl Default for SimRaw {
    fn default() -> Self {
        Self {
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

/// A whole `proact-edge` config file, stage one.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EdgeFile {
    pub prefix: Option<String>,
    pub zenoh: ZenohRaw,
    pub edge: EdgeRaw,
    pub perception: PerceptionRaw,
    pub sim: SimRaw,
}

/// The validated edge configuration.
#[derive(Debug, Clone)]
pub struct EdgeConfig {
    pub keys: KeySpace,
    pub zenoh: ZenohSettings,
    pub robot: RobotId,
    pub edge: EdgeRaw,
    pub perception: PerceptionRaw,
    pub sim: SimRaw,
}

impl EdgeConfig {
    /// Both stages on a `proact-edge` config document.
    pub fn load(doc: &ConfigDoc) -> Result<Self, ConfigError> {
        let file: EdgeFile = doc.deserialize()?;
        Self::from_parts(
            doc,
            file.prefix,
            file.zenoh,
            file.edge,
            file.perception,
            file.sim,
        )
    }

    /// Stage two, from sections that may sit in a larger file (`proact`'s).
    pub fn from_parts(
        doc: &ConfigDoc,
        prefix: Option<String>,
        zenoh: ZenohRaw,
        edge: EdgeRaw,
        perception: PerceptionRaw,
        sim: SimRaw,
    ) -> Result<Self, ConfigError> {
        let c = Checker::new(doc);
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
        if perception.segmenter == SegmenterKind::Onnx && onnx.model.is_empty() {
            return Err(c.fail(
                "perception.onnx.model",
                "a path to a YOLO-seg .onnx model (perception.segmenter is \"onnx\")",
            ));
        }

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
            sim,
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
        let e = load(&["perception.segmenter=onnx"])
            .expect_err("no model")
            .to_string();
        assert!(e.contains("perception.onnx.model"), "{e}");
        let e = load(&["planner.backend=openai"])
            .expect_err("not an edge key")
            .to_string();
        assert!(e.contains("key `planner`: unknown key"), "{e}");
        let e = load(&["prefix=a/*"]).expect_err("bad prefix").to_string();
        assert!(e.contains("key `prefix`"), "{e}");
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
        assert!(c.zenoh.config_file.is_some());
    }
}
