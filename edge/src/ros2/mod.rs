//! The agent's ports on a ROS 2 graph over rmw_zenoh (contract §8,
//! docs/ros2.md): [`Ros2Driver`] drives a franka_ros2-style arm —
//! `/joint_states`, a FollowJointTrajectory controller, the franka_gripper
//! Grasp and Move actions — and [`Ros2Camera`] reads a realsense2_camera-
//! style colour + aligned depth + CameraInfo triple; [`McapCamera`] replays
//! the same topics from a rosbag2 MCAP recording.

mod camera;
mod driver;
mod mcap;

pub use self::mcap::{McapCamera, NoArm, Pace, mcap_file};
pub use camera::{
    CameraStats, Ros2Camera, SimLabels, camera_from_info, camera_of, convert_instance,
    convert_pair, parse_labels, pose_in,
};
pub use driver::{Ros2Driver, trajectory_of};
