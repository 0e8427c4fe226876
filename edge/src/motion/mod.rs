//! Motion planning M (paper §III): pick and place as sequences of straight
//! tool-centre-point lines, solved by IK at closely spaced waypoints (each
//! seeded by the previous solution, so the arm takes the configuration
//! nearest the one it is in), and time-parameterised within the Franka's
//! published joint velocity and acceleration limits.
//!
//! - `pick`: over the object at transit height → descend to the grasp →
//!   close → lift back to transit height;
//! - `place`: over the container at transit height → descend until the held
//!   object is just above the rim → open → retreat up.
//!
//! Transit height clears every known object and container with the held
//! object hanging below the fingers. A line with a waypoint IK cannot reach
//! fails the action with a reason (`MotionError`), which the next plan
//! request carries.

//!
//! Layout: [`trajectory`] (joint paths, their speed profiles and controlled
//! stops, an action's segments), [`planner`] (pick, place and free moves as
//! IK'd TCP lines, collision-checked), [`placement`] (where to release an
//! object in a container, how far a held object hangs below the hand).

pub mod pick;
pub mod place;
pub mod placement;
pub mod planner;
pub mod trajectory;

use proact_model::ik;
use proact_protocol::ObjectId;

pub use placement::hang_of;
pub use planner::Planner;
pub use trajectory::{GRIP_TIME, Grip, JointPath, JointSample, MAX_JOINT_STEP, Motion, Segment};

/// Motion knobs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionParams {
    /// Fraction of the published joint velocity and acceleration limits used.
    pub speed_scale: f64,
    /// Distance between IK waypoints along a line, metres.
    pub waypoint_step: f64,
    /// Lowest transit height of the TCP, metres above the table.
    pub min_transit: f64,
    /// Clearance kept above everything in transit, and above the rim when
    /// releasing, metres.
    pub clearance: f64,
    /// How far off a perceived object's pose may be, metres: once a fresh
    /// look has repeated a refusal for a collision with a perceived object,
    /// the next try may come this far into that object's box
    /// ([`Scene::with_object_slack`](crate::collision::Scene::with_object_slack)).
    /// 0 turns the tolerant try off.
    pub pose_tolerance: f64,
    /// How far the links keep from a perceived object's convex hull,
    /// metres ([`LINK_MARGIN`](crate::collision::LINK_MARGIN) by default).
    pub link_margin: f64,
    /// Where the camera that watches the table is, base frame: a release
    /// spot that would hide table from it is avoided where another as good
    /// does not (`placement::release_spots`). `None`: not weighed. The
    /// agent sets it from its work cell's camera.
    pub camera_eye: Option<[f64; 3]>,
    /// Where no way clears the hand body and fingers of the robot
    /// description, plan with the fingers alone
    /// ([`HandModel::FingersOnly`](crate::collision::HandModel)) rather
    /// than refuse: a transitional mode for layouts no real hand picks
    /// cleanly (the simulator's contact judge reports what it touches).
    pub hand_fallback: bool,
    /// What of the hand the checks see.
    pub hand: crate::collision::HandModel,
}

impl Default for MotionParams {
    fn default() -> Self {
        Self {
            speed_scale: 0.5,
            waypoint_step: 0.02,
            min_transit: 0.30,
            clearance: 0.05,
            pose_tolerance: 0.004,
            link_margin: crate::collision::LINK_MARGIN,
            camera_eye: None,
            hand_fallback: true,
            hand: crate::collision::HandModel::default(),
        }
    }
}

/// Why an action cannot be executed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum MotionError {
    #[error("object {0} is not in the current state")]
    UnknownObject(ObjectId),
    #[error("container {0} is not in the current state")]
    UnknownContainer(String),
    #[error("no continuous joint path for {what}: IK jumped {jump:.2} rad between waypoints")]
    Discontinuous { what: String, jump: f64 },
    #[error("collision on {what}: {hit}")]
    Collision { what: String, hit: String },
    #[error("unreachable: {what} ({source})")]
    Unreachable {
        what: String,
        #[source]
        source: ik::NoSolution,
    },
}

impl MotionError {
    /// A collision with a perceived object (not the table or a container,
    /// fixtures of the workcell): the obstacle names
    /// [`Scene::from_state`](crate::collision::Scene::from_state) gives
    /// objects.
    pub fn hits_perceived_object(&self) -> bool {
        let MotionError::Collision { hit, .. } = self else {
            return false;
        };
        hit.contains(proact_protocol::ActionFailure::OBSTACLE)
    }

    /// The failure code a plan request carries.
    pub fn code(&self) -> &'static str {
        match self {
            MotionError::UnknownObject(_) | MotionError::UnknownContainer(_) => "unknown_target",
            MotionError::Unreachable { .. } | MotionError::Discontinuous { .. } => "unreachable",
            MotionError::Collision { .. } => "collision",
        }
    }
}

#[cfg(all(test, feature = "sim"))]
mod tests;
