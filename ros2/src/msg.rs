//! The ROS 2 messages ProAct speaks, as plain structs with their CDR
//! layout: sensor_msgs Image, CameraInfo and JointState; tf2_msgs
//! TFMessage; control_msgs FollowJointTrajectory; franka_msgs Grasp and
//! Move; and the action_msgs parts every action uses.

use crate::cdr::{CdrError, Reader, Writer};

/// Something with a CDR layout.
pub trait Payload: Sized {
    fn write(&self, w: &mut Writer);
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError>;
    /// Bytes to reserve when encoding.
    fn size_hint(&self) -> usize {
        256
    }
}

/// A ROS 2 message type.
pub trait Message: Payload + Send + 'static {
    /// `pkg/msg/Name`.
    const NAME: &'static str;
}

/// A ROS 2 action type.
pub trait Action: Send + 'static {
    /// `pkg/action/Name`.
    const NAME: &'static str;
    type Goal: Payload + Send + 'static;
    type Result: Payload + Send + 'static;
}

/// The CDR_LE bytes of `p`, header included.
pub fn encode<P: Payload>(p: &P) -> Vec<u8> {
    let mut w = Writer::with_capacity(p.size_hint());
    p.write(&mut w);
    w.finish()
}

/// `P` from CDR_LE bytes (trailing padding is allowed).
pub fn decode<P: Payload>(bytes: &[u8]) -> Result<P, CdrError> {
    let mut r = Reader::new(bytes)?;
    P::read(&mut r)
}

macro_rules! message {
    ($t:ty, $name:literal) => {
        impl Message for $t {
            const NAME: &'static str = $name;
        }
    };
}

/// builtin_interfaces Time and Duration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    pub fn from_secs_f64(s: f64) -> Self {
        let s = s.max(0.0);
        let sec = s.floor();
        let mut nanosec = ((s - sec) * 1e9).round() as u32;
        let mut sec = sec as i32;
        if nanosec >= 1_000_000_000 {
            sec += 1;
            nanosec -= 1_000_000_000;
        }
        Self { sec, nanosec }
    }
    pub fn as_secs_f64(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }
    /// Now on the system clock (ROS time without a sim clock).
    pub fn now() -> Self {
        let d = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap_or_default();
        Self {
            sec: d.as_secs() as i32,
            nanosec: d.subsec_nanos(),
        }
    }
}

impl Payload for Time {
    fn write(&self, w: &mut Writer) {
        w.i32(self.sec);
        w.u32(self.nanosec);
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        let sec = r.i32("Time.sec")?;
        let nanosec = r.u32("Time.nanosec")?;
        Ok(Self { sec, nanosec })
    }
}
message!(Time, "builtin_interfaces/msg/Time");

#[derive(Debug, Clone, PartialEq, Default)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

impl Payload for Header {
    fn write(&self, w: &mut Writer) {
        self.stamp.write(w);
        w.string(&self.frame_id);
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            stamp: Time::read(r)?,
            frame_id: r.string("Header.frame_id")?,
        })
    }
}
message!(Header, "std_msgs/msg/Header");

/// sensor_msgs/msg/Image.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Image {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub encoding: String,
    pub is_bigendian: u8,
    pub step: u32,
    pub data: Vec<u8>,
}

impl Payload for Image {
    fn write(&self, w: &mut Writer) {
        self.header.write(w);
        w.u32(self.height);
        w.u32(self.width);
        w.string(&self.encoding);
        w.u8(self.is_bigendian);
        w.u32(self.step);
        w.bytes(&self.data);
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            height: r.u32("Image.height")?,
            width: r.u32("Image.width")?,
            encoding: r.string("Image.encoding")?,
            is_bigendian: r.u8("Image.is_bigendian")?,
            step: r.u32("Image.step")?,
            data: r.bytes("Image.data")?.to_vec(),
        })
    }
    fn size_hint(&self) -> usize {
        self.data.len() + 96
    }
}
message!(Image, "sensor_msgs/msg/Image");

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RegionOfInterest {
    pub x_offset: u32,
    pub y_offset: u32,
    pub height: u32,
    pub width: u32,
    pub do_rectify: bool,
}

/// sensor_msgs/msg/CameraInfo.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CameraInfo {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub distortion_model: String,
    pub d: Vec<f64>,
    pub k: [f64; 9],
    pub r: [f64; 9],
    pub p: [f64; 12],
    pub binning_x: u32,
    pub binning_y: u32,
    pub roi: RegionOfInterest,
}

impl Payload for CameraInfo {
    fn write(&self, w: &mut Writer) {
        self.header.write(w);
        w.u32(self.height);
        w.u32(self.width);
        w.string(&self.distortion_model);
        w.f64s(&self.d);
        w.f64_array(&self.k);
        w.f64_array(&self.r);
        w.f64_array(&self.p);
        w.u32(self.binning_x);
        w.u32(self.binning_y);
        w.u32(self.roi.x_offset);
        w.u32(self.roi.y_offset);
        w.u32(self.roi.height);
        w.u32(self.roi.width);
        w.bool(self.roi.do_rectify);
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            height: r.u32("CameraInfo.height")?,
            width: r.u32("CameraInfo.width")?,
            distortion_model: r.string("CameraInfo.distortion_model")?,
            d: r.f64s("CameraInfo.d")?,
            k: r.f64_array("CameraInfo.k")?,
            r: r.f64_array("CameraInfo.r")?,
            p: r.f64_array("CameraInfo.p")?,
            binning_x: r.u32("CameraInfo.binning_x")?,
            binning_y: r.u32("CameraInfo.binning_y")?,
            roi: RegionOfInterest {
                x_offset: r.u32("CameraInfo.roi.x_offset")?,
                y_offset: r.u32("CameraInfo.roi.y_offset")?,
                height: r.u32("CameraInfo.roi.height")?,
                width: r.u32("CameraInfo.roi.width")?,
                do_rectify: r.bool("CameraInfo.roi.do_rectify")?,
            },
        })
    }
}
message!(CameraInfo, "sensor_msgs/msg/CameraInfo");

/// sensor_msgs/msg/JointState.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct JointState {
    pub header: Header,
    pub name: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}

impl Payload for JointState {
    fn write(&self, w: &mut Writer) {
        self.header.write(w);
        w.strings(&self.name);
        w.f64s(&self.position);
        w.f64s(&self.velocity);
        w.f64s(&self.effort);
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            name: r.strings("JointState.name")?,
            position: r.f64s("JointState.position")?,
            velocity: r.f64s("JointState.velocity")?,
            effort: r.f64s("JointState.effort")?,
        })
    }
}
message!(JointState, "sensor_msgs/msg/JointState");

/// geometry_msgs/msg/TransformStamped: `parent (header.frame_id) ←
/// child`, translation metres, rotation quaternion `[x, y, z, w]`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TransformStamped {
    pub header: Header,
    pub child_frame_id: String,
    pub translation: [f64; 3],
    pub rotation: [f64; 4],
}

impl Payload for TransformStamped {
    fn write(&self, w: &mut Writer) {
        self.header.write(w);
        w.string(&self.child_frame_id);
        w.f64_array(&self.translation);
        w.f64_array(&self.rotation);
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            child_frame_id: r.string("TransformStamped.child_frame_id")?,
            translation: r.f64_array("TransformStamped.transform.translation")?,
            rotation: r.f64_array("TransformStamped.transform.rotation")?,
        })
    }
}

/// std_msgs/msg/String.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct StringMsg {
    pub data: String,
}

impl Payload for StringMsg {
    fn write(&self, w: &mut Writer) {
        w.string(&self.data);
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            data: r.string("String.data")?,
        })
    }
    fn size_hint(&self) -> usize {
        8 + self.data.len()
    }
}

message!(StringMsg, "std_msgs/msg/String");

/// tf2_msgs/msg/TFMessage (`/tf`, `/tf_static`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TfMessage {
    pub transforms: Vec<TransformStamped>,
}

impl Payload for TfMessage {
    fn write(&self, w: &mut Writer) {
        w.len(self.transforms.len());
        for t in &self.transforms {
            t.write(w);
        }
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            transforms: r.seq("TFMessage.transforms", 64, TransformStamped::read)?,
        })
    }
}
message!(TfMessage, "tf2_msgs/msg/TFMessage");

/// unique_identifier_msgs/msg/UUID: an action goal's ID.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, PartialOrd, Ord)]
pub struct Uuid(pub [u8; 16]);

impl Uuid {
    /// A random (version 4) UUID.
    pub fn random() -> Self {
        let mut b = [0u8; 16];
        for x in &mut b {
            *x = fastrand::u8(..);
        }
        b[6] = (b[6] & 0x0f) | 0x40;
        b[8] = (b[8] & 0x3f) | 0x80;
        Self(b)
    }
}

impl std::fmt::Display for Uuid {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for (i, b) in self.0.iter().enumerate() {
            if matches!(i, 4 | 6 | 8 | 10) {
                f.write_str("-")?;
            }
            write!(f, "{b:02x}")?;
        }
        Ok(())
    }
}

impl Payload for Uuid {
    fn write(&self, w: &mut Writer) {
        w.raw(&self.0);
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        r.raw::<16>("UUID.uuid").map(Self)
    }
}

/// action_msgs/msg/GoalInfo.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct GoalInfo {
    pub goal_id: Uuid,
    pub stamp: Time,
}

impl Payload for GoalInfo {
    fn write(&self, w: &mut Writer) {
        self.goal_id.write(w);
        self.stamp.write(w);
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            goal_id: Uuid::read(r)?,
            stamp: Time::read(r)?,
        })
    }
}

/// action_msgs/msg/GoalStatus `status` values.
pub mod status {
    pub const UNKNOWN: i8 = 0;
    pub const ACCEPTED: i8 = 1;
    pub const EXECUTING: i8 = 2;
    pub const CANCELING: i8 = 3;
    pub const SUCCEEDED: i8 = 4;
    pub const CANCELED: i8 = 5;
    pub const ABORTED: i8 = 6;

    /// The status's name.
    pub fn name(s: i8) -> &'static str {
        match s {
            ACCEPTED => "ACCEPTED",
            EXECUTING => "EXECUTING",
            CANCELING => "CANCELING",
            SUCCEEDED => "SUCCEEDED",
            CANCELED => "CANCELED",
            ABORTED => "ABORTED",
            _ => "UNKNOWN",
        }
    }
}

/// action_msgs/msg/GoalStatusArray (an action's `_action/status` topic).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct GoalStatusArray {
    pub status_list: Vec<(GoalInfo, i8)>,
}

impl Payload for GoalStatusArray {
    fn write(&self, w: &mut Writer) {
        w.len(self.status_list.len());
        for (g, s) in &self.status_list {
            g.write(w);
            w.i8(*s);
        }
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            status_list: r.seq("GoalStatusArray.status_list", 25, |r| {
                Ok((GoalInfo::read(r)?, r.i8("GoalStatus.status")?))
            })?,
        })
    }
}
message!(GoalStatusArray, "action_msgs/msg/GoalStatusArray");

/// action_msgs/srv/CancelGoal request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CancelGoalRequest {
    pub goal_info: GoalInfo,
}

impl Payload for CancelGoalRequest {
    fn write(&self, w: &mut Writer) {
        self.goal_info.write(w);
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            goal_info: GoalInfo::read(r)?,
        })
    }
}

/// action_msgs/srv/CancelGoal response `return_code` values.
pub mod cancel {
    pub const ERROR_NONE: i8 = 0;
    pub const ERROR_REJECTED: i8 = 1;
    pub const ERROR_UNKNOWN_GOAL_ID: i8 = 2;
    pub const ERROR_GOAL_TERMINATED: i8 = 3;
}

#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct CancelGoalResponse {
    pub return_code: i8,
    pub goals_canceling: Vec<GoalInfo>,
}

impl Payload for CancelGoalResponse {
    fn write(&self, w: &mut Writer) {
        w.i8(self.return_code);
        w.len(self.goals_canceling.len());
        for g in &self.goals_canceling {
            g.write(w);
        }
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            return_code: r.i8("CancelGoal_Response.return_code")?,
            goals_canceling: r.seq("CancelGoal_Response.goals_canceling", 24, GoalInfo::read)?,
        })
    }
}

/// `{Action}_SendGoal` request.
#[derive(Debug, Clone, PartialEq)]
pub struct SendGoalRequest<G> {
    pub goal_id: Uuid,
    pub goal: G,
}

impl<G: Payload> Payload for SendGoalRequest<G> {
    fn write(&self, w: &mut Writer) {
        self.goal_id.write(w);
        self.goal.write(w);
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            goal_id: Uuid::read(r)?,
            goal: G::read(r)?,
        })
    }
    fn size_hint(&self) -> usize {
        self.goal.size_hint() + 16
    }
}

/// `{Action}_SendGoal` response.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SendGoalResponse {
    pub accepted: bool,
    pub stamp: Time,
}

impl Payload for SendGoalResponse {
    fn write(&self, w: &mut Writer) {
        w.bool(self.accepted);
        self.stamp.write(w);
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            accepted: r.bool("SendGoal_Response.accepted")?,
            stamp: Time::read(r)?,
        })
    }
}

/// `{Action}_GetResult` request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct GetResultRequest {
    pub goal_id: Uuid,
}

impl Payload for GetResultRequest {
    fn write(&self, w: &mut Writer) {
        self.goal_id.write(w);
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            goal_id: Uuid::read(r)?,
        })
    }
}

/// `{Action}_GetResult` response.
#[derive(Debug, Clone, PartialEq)]
pub struct GetResultResponse<R> {
    pub status: i8,
    pub result: R,
}

impl<R: Payload> Payload for GetResultResponse<R> {
    fn write(&self, w: &mut Writer) {
        w.i8(self.status);
        self.result.write(w);
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            status: r.i8("GetResult_Response.status")?,
            result: R::read(r)?,
        })
    }
}

/// builtin_interfaces/msg/Duration.
pub type Duration = Time;

/// trajectory_msgs/msg/JointTrajectoryPoint.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct JointTrajectoryPoint {
    pub positions: Vec<f64>,
    pub velocities: Vec<f64>,
    pub accelerations: Vec<f64>,
    pub effort: Vec<f64>,
    pub time_from_start: Duration,
}

impl Payload for JointTrajectoryPoint {
    fn write(&self, w: &mut Writer) {
        w.f64s(&self.positions);
        w.f64s(&self.velocities);
        w.f64s(&self.accelerations);
        w.f64s(&self.effort);
        self.time_from_start.write(w);
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            positions: r.f64s("JointTrajectoryPoint.positions")?,
            velocities: r.f64s("JointTrajectoryPoint.velocities")?,
            accelerations: r.f64s("JointTrajectoryPoint.accelerations")?,
            effort: r.f64s("JointTrajectoryPoint.effort")?,
            time_from_start: Time::read(r)?,
        })
    }
}

/// trajectory_msgs/msg/JointTrajectory.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct JointTrajectory {
    pub header: Header,
    pub joint_names: Vec<String>,
    pub points: Vec<JointTrajectoryPoint>,
}

impl Payload for JointTrajectory {
    fn write(&self, w: &mut Writer) {
        self.header.write(w);
        w.strings(&self.joint_names);
        w.len(self.points.len());
        for p in &self.points {
            p.write(w);
        }
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            joint_names: r.strings("JointTrajectory.joint_names")?,
            points: r.seq("JointTrajectory.points", 24, JointTrajectoryPoint::read)?,
        })
    }
    fn size_hint(&self) -> usize {
        64 + self.points.len() * (self.joint_names.len() * 16 + 32)
    }
}

/// control_msgs/msg/JointTolerance.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct JointTolerance {
    pub name: String,
    pub position: f64,
    pub velocity: f64,
    pub acceleration: f64,
}

impl Payload for JointTolerance {
    fn write(&self, w: &mut Writer) {
        w.string(&self.name);
        w.f64(self.position);
        w.f64(self.velocity);
        w.f64(self.acceleration);
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            name: r.string("JointTolerance.name")?,
            position: r.f64("JointTolerance.position")?,
            velocity: r.f64("JointTolerance.velocity")?,
            acceleration: r.f64("JointTolerance.acceleration")?,
        })
    }
}

/// Skips a trajectory_msgs/msg/MultiDOFJointTrajectory (ProAct sends an
/// empty one and ignores one it receives).
fn skip_multi_dof(r: &mut Reader<'_>) -> Result<(), CdrError> {
    const F: &str = "FollowJointTrajectory_Goal.multi_dof_trajectory";
    Header::read(r)?;
    r.strings(F)?;
    let n = r.len(F, 20)?;
    for _ in 0..n {
        let transforms = r.len(F, 56)?;
        for _ in 0..transforms * 7 {
            r.f64(F)?;
        }
        for _ in 0..2 {
            let twists = r.len(F, 48)?;
            for _ in 0..twists * 6 {
                r.f64(F)?;
            }
        }
        Time::read(r)?;
    }
    Ok(())
}

/// Skips control_msgs/msg/JointComponentTolerance[].
fn skip_component_tolerances(r: &mut Reader<'_>) -> Result<(), CdrError> {
    const F: &str = "FollowJointTrajectory_Goal.component_tolerance";
    let n = r.len(F, 30)?;
    for _ in 0..n {
        r.string(F)?;
        r.u16(F)?;
        for _ in 0..3 {
            r.f64(F)?;
        }
    }
    Ok(())
}

/// control_msgs/action/FollowJointTrajectory goal (the multi-DOF parts
/// empty).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FollowJointTrajectoryGoal {
    pub trajectory: JointTrajectory,
    pub path_tolerance: Vec<JointTolerance>,
    pub goal_tolerance: Vec<JointTolerance>,
    pub goal_time_tolerance: Duration,
}

impl Payload for FollowJointTrajectoryGoal {
    fn write(&self, w: &mut Writer) {
        self.trajectory.write(w);
        // An empty multi_dof_trajectory: header, no names, no points.
        Header::default().write(w);
        w.len(0);
        w.len(0);
        w.len(self.path_tolerance.len());
        for t in &self.path_tolerance {
            t.write(w);
        }
        w.len(0);
        w.len(self.goal_tolerance.len());
        for t in &self.goal_tolerance {
            t.write(w);
        }
        w.len(0);
        self.goal_time_tolerance.write(w);
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        let trajectory = JointTrajectory::read(r)?;
        skip_multi_dof(r)?;
        let path_tolerance = r.seq(
            "FollowJointTrajectory_Goal.path_tolerance",
            28,
            JointTolerance::read,
        )?;
        skip_component_tolerances(r)?;
        let goal_tolerance = r.seq(
            "FollowJointTrajectory_Goal.goal_tolerance",
            28,
            JointTolerance::read,
        )?;
        skip_component_tolerances(r)?;
        Ok(Self {
            trajectory,
            path_tolerance,
            goal_tolerance,
            goal_time_tolerance: Time::read(r)?,
        })
    }
    fn size_hint(&self) -> usize {
        self.trajectory.size_hint() + 128
    }
}

/// control_msgs/action/FollowJointTrajectory result `error_code` values.
pub mod fjt {
    pub const SUCCESSFUL: i32 = 0;
    pub const INVALID_GOAL: i32 = -1;
    pub const INVALID_JOINTS: i32 = -2;
    pub const OLD_HEADER_TIMESTAMP: i32 = -3;
    pub const PATH_TOLERANCE_VIOLATED: i32 = -4;
    pub const GOAL_TOLERANCE_VIOLATED: i32 = -5;

    pub fn name(code: i32) -> &'static str {
        match code {
            SUCCESSFUL => "SUCCESSFUL",
            INVALID_GOAL => "INVALID_GOAL",
            INVALID_JOINTS => "INVALID_JOINTS",
            OLD_HEADER_TIMESTAMP => "OLD_HEADER_TIMESTAMP",
            PATH_TOLERANCE_VIOLATED => "PATH_TOLERANCE_VIOLATED",
            GOAL_TOLERANCE_VIOLATED => "GOAL_TOLERANCE_VIOLATED",
            _ => "error",
        }
    }
}

/// control_msgs/action/FollowJointTrajectory result.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct FollowJointTrajectoryResult {
    pub error_code: i32,
    pub error_string: String,
}

impl Payload for FollowJointTrajectoryResult {
    fn write(&self, w: &mut Writer) {
        w.i32(self.error_code);
        w.string(&self.error_string);
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            error_code: r.i32("FollowJointTrajectory_Result.error_code")?,
            error_string: r.string("FollowJointTrajectory_Result.error_string")?,
        })
    }
}

/// control_msgs/action/FollowJointTrajectory.
#[derive(Debug)]
pub struct FollowJointTrajectory;

impl Action for FollowJointTrajectory {
    const NAME: &'static str = "control_msgs/action/FollowJointTrajectory";
    type Goal = FollowJointTrajectoryGoal;
    type Result = FollowJointTrajectoryResult;
}

/// franka_msgs/action/Grasp goal: close to `width` ± epsilon at `speed`
/// with `force`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GraspGoal {
    pub width: f64,
    pub epsilon_inner: f64,
    pub epsilon_outer: f64,
    pub speed: f64,
    pub force: f64,
}

impl Payload for GraspGoal {
    fn write(&self, w: &mut Writer) {
        w.f64(self.width);
        w.f64(self.epsilon_inner);
        w.f64(self.epsilon_outer);
        w.f64(self.speed);
        w.f64(self.force);
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            width: r.f64("Grasp_Goal.width")?,
            epsilon_inner: r.f64("Grasp_Goal.epsilon.inner")?,
            epsilon_outer: r.f64("Grasp_Goal.epsilon.outer")?,
            speed: r.f64("Grasp_Goal.speed")?,
            force: r.f64("Grasp_Goal.force")?,
        })
    }
}

/// franka_msgs/action/Move goal: open or close to `width` at `speed`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MoveGoal {
    pub width: f64,
    pub speed: f64,
}

impl Payload for MoveGoal {
    fn write(&self, w: &mut Writer) {
        w.f64(self.width);
        w.f64(self.speed);
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            width: r.f64("Move_Goal.width")?,
            speed: r.f64("Move_Goal.speed")?,
        })
    }
}

/// franka_msgs Grasp and Move result.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct GripperResult {
    pub success: bool,
    pub error: String,
}

impl Payload for GripperResult {
    fn write(&self, w: &mut Writer) {
        w.bool(self.success);
        w.string(&self.error);
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            success: r.bool("Gripper_Result.success")?,
            error: r.string("Gripper_Result.error")?,
        })
    }
}

/// franka_msgs/action/Grasp.
#[derive(Debug)]
pub struct Grasp;

impl Action for Grasp {
    const NAME: &'static str = "franka_msgs/action/Grasp";
    type Goal = GraspGoal;
    type Result = GripperResult;
}

/// franka_msgs/action/Move.
#[derive(Debug)]
pub struct Move;

impl Action for Move {
    const NAME: &'static str = "franka_msgs/action/Move";
    type Goal = MoveGoal;
    type Result = GripperResult;
}
