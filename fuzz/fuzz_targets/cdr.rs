//! The ROS 2 CDR decoder on arbitrary bytes, as they arrive from the
//! network: every message ProAct reads or serves may be refused, never
//! panic, never allocate beyond what the bytes can hold; whatever decodes
//! re-encodes to bytes that decode to the same bytes again. Also the
//! rmw_zenoh attachment and the simulator's labels JSON.
#![no_main]

use libfuzzer_sys::fuzz_target;
use proact_ros2::keys::Attachment;
use proact_ros2::msg::{
    CameraInfo, CancelGoalRequest, CancelGoalResponse, FollowJointTrajectoryGoal,
    FollowJointTrajectoryResult, GetResultRequest, GetResultResponse, GoalStatusArray, GraspGoal,
    GripperResult, Image, JointState, MoveGoal, Payload, SendGoalRequest, SendGoalResponse,
    StringMsg, TfMessage, decode, encode,
};

fn check<P: Payload>(data: &[u8]) {
    if let Ok(m) = decode::<P>(data) {
        let once = encode(&m);
        let again = decode::<P>(&once).expect("what was decoded re-encodes to a valid message");
        assert_eq!(encode(&again), once, "the round trip is stable");
    }
}

fuzz_target!(|data: &[u8]| {
    check::<Image>(data);
    check::<CameraInfo>(data);
    check::<JointState>(data);
    check::<TfMessage>(data);
    check::<StringMsg>(data);
    check::<GoalStatusArray>(data);
    check::<CancelGoalRequest>(data);
    check::<CancelGoalResponse>(data);
    check::<SendGoalRequest<FollowJointTrajectoryGoal>>(data);
    check::<SendGoalRequest<GraspGoal>>(data);
    check::<SendGoalRequest<MoveGoal>>(data);
    check::<SendGoalResponse>(data);
    check::<GetResultRequest>(data);
    check::<GetResultResponse<FollowJointTrajectoryResult>>(data);
    check::<GetResultResponse<GripperResult>>(data);
    if let Ok(a) = Attachment::decode(data) {
        assert_eq!(Attachment::decode(&a.encode()).ok(), Some(a));
    }
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = proact_edge::ros2::parse_labels(text);
    }
});
