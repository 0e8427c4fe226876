//! The camera port: [`CameraSource`] hands the agent the newest RGB-D frame
//! with its stamp, intrinsics and extrinsics (a simulated camera, ROS 2
//! topics or a recording sit behind it alike). A source may instead hand
//! over a state perceived elsewhere — a perfect observer for reference
//! runs, or an outside perception system.

use proact_model::camera::Camera;
use proact_protocol::EnvState;

use crate::perception::segment::FrameView;

/// What a camera source delivers.
#[derive(Debug, Clone)]
pub enum Capture<'a> {
    /// An RGB-D frame for the state estimator.
    Frame(Frame<'a>),
    /// A state perceived elsewhere, used as it is (its IDs are kept).
    State(EnvState),
}

/// One RGB-D frame, depth aligned to colour.
#[derive(Debug, Clone, Copy)]
pub struct Frame<'a> {
    /// When it was taken, seconds on the agent's clock.
    pub stamp_s: f64,
    /// Intrinsics and the camera-to-base extrinsic it was taken with.
    pub camera: &'a Camera,
    pub view: FrameView<'a>,
}

/// A camera. Never blocks.
pub trait CameraSource {
    /// The newest capture not yet handed out, if one arrived since the
    /// last call.
    fn next(&mut self) -> Option<Capture<'_>>;
    /// No frame will ever come again (a recording that ended). Live
    /// cameras never are.
    fn exhausted(&self) -> bool {
        false
    }
}
