//! Golden bytes: every message ProAct puts on the wire, encoded here and
//! by an outside codec (PyPI `rosbags`, ROS 2 Jazzy type store:
//! `scripts/ros2_rosbags.py golden` printed the hex below). Each must
//! match byte for byte and decode back to the same value.

use proact_ros2::msg::*;

fn hex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).expect("hex"))
        .collect()
}

fn check<P: Payload + PartialEq + std::fmt::Debug>(m: P, golden: &str) {
    let bytes = encode(&m);
    assert_eq!(bytes, hex(golden), "{m:?}");
    assert_eq!(decode::<P>(&bytes).expect("decodes"), m);
}

fn header(sec: i32, nanosec: u32, frame: &str) -> Header {
    Header {
        stamp: Time { sec, nanosec },
        frame_id: frame.into(),
    }
}

fn uuid() -> Uuid {
    let mut b = [0u8; 16];
    for (i, x) in b.iter_mut().enumerate() {
        *x = i as u8;
    }
    Uuid(b)
}

#[test]
fn joint_state() {
    check(
        JointState {
            header: header(12, 345, "base"),
            name: vec!["fr3_joint1".into(), "j2".into()],
            position: vec![0.5, -1.25],
            velocity: vec![0.0, 0.0],
            effort: vec![],
        },
        "000100000c00000059010000050000006261736500000000020000000b0000006672335f6a6f696e74310000030000006a3200000200000000000000000000000000e03f000000000000f4bf02000000000000000000000000000000000000000000000000000000",
    );
}

#[test]
fn image() {
    check(
        Image {
            header: header(1, 2, "cam"),
            height: 1,
            width: 2,
            encoding: "rgb8".into(),
            is_bigendian: 0,
            step: 6,
            data: vec![1, 2, 3, 4, 5, 6],
        },
        "0001000001000000020000000400000063616d0001000000020000000500000072676238000000000600000006000000010203040506",
    );
}

#[test]
fn camera_info() {
    check(
        CameraInfo {
            header: header(3, 4, "camera_color_optical_frame"),
            height: 480,
            width: 640,
            distortion_model: "plumb_bob".into(),
            d: vec![0.1, 0.0, 0.0, 0.0, 0.0],
            k: [615.0, 0.0, 320.0, 0.0, 615.0, 240.0, 0.0, 0.0, 1.0],
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: [
                615.0, 0.0, 320.0, 0.0, 0.0, 615.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0,
            ],
            binning_x: 0,
            binning_y: 0,
            roi: RegionOfInterest {
                x_offset: 1,
                y_offset: 2,
                height: 3,
                width: 4,
                do_rectify: true,
            },
        },
        "0001000003000000040000001b00000063616d6572615f636f6c6f725f6f70746963616c5f6672616d650000e0010000800200000a000000706c756d625f626f6200000005000000000000009a9999999999b93f0000000000000000000000000000000000000000000000000000000000000000000000000038834000000000000000000000000000007440000000000000000000000000003883400000000000006e4000000000000000000000000000000000000000000000f03f000000000000f03f000000000000000000000000000000000000000000000000000000000000f03f000000000000000000000000000000000000000000000000000000000000f03f0000000000388340000000000000000000000000000074400000000000000000000000000000000000000000003883400000000000006e40000000000000000000000000000000000000000000000000000000000000f03f000000000000000000000000000000000100000002000000030000000400000001",
    );
}

#[test]
fn tf_message() {
    check(
        TfMessage {
            transforms: vec![TransformStamped {
                header: header(5, 6, "fr3_link0"),
                child_frame_id: "camera_link".into(),
                translation: [1.2, 0.0, 0.95],
                rotation: [0.0, 0.5, 0.0, 0.8660254],
            }],
        },
        "000100000100000005000000060000000a0000006672335f6c696e6b300000000c00000063616d6572615f6c696e6b0000000000333333333333f33f0000000000000000666666666666ee3f0000000000000000000000000000e03f0000000000000000912b50e67ab6eb3f",
    );
}

#[test]
fn goal_status_array() {
    check(
        GoalStatusArray {
            status_list: vec![(
                GoalInfo {
                    goal_id: uuid(),
                    stamp: Time { sec: 7, nanosec: 8 },
                },
                status::SUCCEEDED,
            )],
        },
        "0001000001000000000102030405060708090a0b0c0d0e0f070000000800000004",
    );
}

#[test]
fn follow_joint_trajectory_goal() {
    let point = |positions: Vec<f64>, sec, nanosec| JointTrajectoryPoint {
        positions,
        velocities: vec![0.0, 0.0],
        accelerations: vec![],
        effort: vec![],
        time_from_start: Time { sec, nanosec },
    };
    check(
        SendGoalRequest {
            goal_id: uuid(),
            goal: FollowJointTrajectoryGoal {
                trajectory: JointTrajectory {
                    header: header(0, 0, ""),
                    joint_names: vec!["fr3_joint1".into(), "fr3_joint2".into()],
                    points: vec![
                        point(vec![0.0, 0.1], 0, 0),
                        point(vec![0.2, 0.3], 1, 500_000_000),
                    ],
                },
                path_tolerance: vec![],
                goal_tolerance: vec![JointTolerance {
                    name: "fr3_joint1".into(),
                    position: 0.01,
                    velocity: 0.0,
                    acceleration: 0.0,
                }],
                goal_time_tolerance: Time {
                    sec: 0,
                    nanosec: 250_000_000,
                },
            },
        },
        "00010000000102030405060708090a0b0c0d0e0f00000000000000000100000000000000020000000b0000006672335f6a6f696e743100000b0000006672335f6a6f696e7432000002000000020000000000000000000000000000009a9999999999b93f0200000000000000000000000000000000000000000000000000000000000000000000000000000002000000000000009a9999999999c93f333333333333d33f0200000000000000000000000000000000000000000000000000000000000000010000000065cd1d0000000000000000010000000000000000000000000000000000000000000000010000000b0000006672335f6a6f696e74310000000000007b14ae47e17a843f00000000000000000000000000000000000000000000000080b2e60e",
    );
}

#[test]
fn grasp_goal() {
    check(
        GraspGoal {
            width: 0.04,
            epsilon_inner: 0.035,
            epsilon_outer: 0.04,
            speed: 0.1,
            force: 20.0,
        },
        "000100007b14ae47e17aa43fec51b81e85eba13f7b14ae47e17aa43f9a9999999999b93f0000000000003440",
    );
}

#[test]
fn truncated_messages_are_refused_with_the_field_named() {
    let full = hex(
        "000100000c00000059010000050000006261736500000000020000000b0000006672335f6a6f696e74310000030000006a3200000200000000000000000000000000e03f000000000000f4bf02000000000000000000000000000000000000000000000000000000",
    );
    for cut in 0..full.len() {
        let e = decode::<JointState>(&full[..cut]);
        assert!(e.is_err(), "cut at {cut} decoded: {e:?}");
    }
    let e = decode::<JointState>(&full[..40]).expect_err("truncated");
    assert!(e.to_string().contains("JointState."), "{e}");
}
