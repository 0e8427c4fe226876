//! The agent's ports on a ROS 2 graph over rmw_zenoh (contract §8,
//! docs/ros2.md): [`Ros2Driver`] drives a franka_ros2-style arm —
//! `/joint_states`, a FollowJointTrajectory controller, the franka_gripper
//! Grasp and Move actions — and [`Ros2Camera`] reads a realsense2_camera-
//! style colour + aligned depth + CameraInfo triple.

mod camera;
mod driver;

pub use camera::{CameraStats, Ros2Camera, camera_from_info};
pub use driver::{Ros2Driver, trajectory_of};
