//! `Ros2Driver` against a franka_ros2-style robot made here on a second
//! Zenoh session over loopback: `/joint_states` at 100 Hz, a
//! FollowJointTrajectory server and the franka_gripper Grasp server
//! (`proact-ros2`'s action server). Trajectory goals run to their result,
//! a rejecting controller and a silent robot become typed driver errors,
//! and nothing is sent on a stale joint state.

use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use proact_edge::config::Ros2Raw;
use proact_edge::driver::{DriverError, GripStatus, MotionStatus, RobotDriver};
use proact_edge::motion::{Grip, JointPath};
use proact_edge::ros2::Ros2Driver;
use proact_edge::runner::SystemClock;
use proact_model::arm;
use proact_ros2::keys::Qos;
use proact_ros2::msg::{
    FollowJointTrajectory, FollowJointTrajectoryResult, GetResultResponse, Grasp, GripperResult,
    Header, JointState, JointTrajectory, SendGoalResponse, Time, status,
};
use proact_ros2::node::{Node, ServerRequest};

#[allow(dead_code)]
mod common;
use common::{free_port, peer_config};

fn session(endpoint: &str, listen: bool) -> zenoh::Session {
    use zenoh::Wait;
    zenoh::open(peer_config(endpoint, listen))
        .wait()
        .expect("session")
}

/// The fake robot's settings and what it saw.
#[derive(Default)]
struct Robot {
    publish: AtomicBool,
    reject: AtomicBool,
    goals: AtomicU32,
    last: Mutex<Option<JointTrajectory>>,
    stop: AtomicBool,
}

/// Runs the fake robot on `node` until `robot.stop`.
fn fake_robot(node: Arc<Node>, robot: Arc<Robot>) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let js = node
            .publisher::<JointState>("/joint_states", Qos::SENSOR)
            .expect("publisher");
        let arm = node
            .action_server::<FollowJointTrajectory>("/fr3_arm_controller/follow_joint_trajectory")
            .expect("arm server");
        let hand = node
            .action_server::<Grasp>("/franka_gripper/grasp")
            .expect("hand server");
        let names: Vec<String> = (1..=7).map(|i| format!("fr3_joint{i}")).collect();
        let mut running: Option<(proact_ros2::msg::Uuid, Instant, f64)> = None;
        let mut waiting = Vec::new();
        while !robot.stop.load(Ordering::SeqCst) {
            if robot.publish.load(Ordering::SeqCst) {
                js.put(&JointState {
                    header: Header {
                        stamp: Time::now(),
                        frame_id: String::new(),
                    },
                    name: names.clone(),
                    position: arm::ready().to_vec(),
                    velocity: vec![0.0; 7],
                    effort: vec![],
                })
                .expect("put");
            }
            while let Some(Ok(req)) = arm.try_recv() {
                match req {
                    ServerRequest::Goal { id, goal, reply } => {
                        robot.goals.fetch_add(1, Ordering::SeqCst);
                        let ok = !robot.reject.load(Ordering::SeqCst);
                        let end = goal
                            .trajectory
                            .points
                            .last()
                            .map(|p| p.time_from_start.as_secs_f64())
                            .unwrap_or(0.0);
                        *robot.last.lock().expect("lock") = Some(goal.trajectory);
                        reply.send(&SendGoalResponse {
                            accepted: ok,
                            stamp: Time::now(),
                        });
                        if ok {
                            running = Some((id, Instant::now(), end));
                        }
                    }
                    ServerRequest::Result { id, reply } => waiting.push((id, reply)),
                    ServerRequest::Cancel { reply, .. } => {
                        reply.send(&proact_ros2::msg::CancelGoalResponse::default())
                    }
                }
            }
            if let Some((id, t0, end)) = running
                && t0.elapsed().as_secs_f64() >= end
            {
                running = None;
                for (_, reply) in waiting.extract_if(.., |(w, _)| *w == id) {
                    reply.send(&GetResultResponse {
                        status: status::SUCCEEDED,
                        result: FollowJointTrajectoryResult::default(),
                    });
                }
            }
            while let Some(Ok(req)) = hand.try_recv() {
                match req {
                    ServerRequest::Goal { reply, .. } => reply.send(&SendGoalResponse {
                        accepted: true,
                        stamp: Time::now(),
                    }),
                    ServerRequest::Result { reply, .. } => reply.send(&GetResultResponse {
                        status: status::SUCCEEDED,
                        result: GripperResult {
                            success: true,
                            error: String::new(),
                        },
                    }),
                    ServerRequest::Cancel { reply, .. } => {
                        reply.send(&proact_ros2::msg::CancelGoalResponse::default())
                    }
                }
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    })
}

fn node(s: &zenoh::Session, name: &str) -> Arc<Node> {
    Node::new(s, Ros2Raw::default().node(name)).expect("node")
}

/// Polls `f` until it returns `Some` or 10 s pass.
fn until<T>(mut f: impl FnMut() -> Option<T>) -> T {
    let t0 = Instant::now();
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(t0.elapsed() < Duration::from_secs(10), "timed out");
        std::thread::sleep(Duration::from_millis(10));
    }
}

struct Setup {
    robot: Arc<Robot>,
    driver: Ros2Driver,
    thread: Option<std::thread::JoinHandle<()>>,
    _sessions: (zenoh::Session, zenoh::Session),
}

impl Drop for Setup {
    fn drop(&mut self) {
        self.robot.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn setup() -> Setup {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let a = session(&endpoint, true);
    let b = session(&endpoint, false);
    let robot = Arc::new(Robot::default());
    robot.publish.store(true, Ordering::SeqCst);
    let thread = fake_robot(node(&a, "fake_franka"), robot.clone());
    let driver = Ros2Driver::new(
        &node(&b, "proact_edge"),
        &Ros2Raw::default(),
        SystemClock::default(),
    )
    .expect("driver");
    until(|| driver.joint_state().ok());
    Setup {
        robot,
        driver,
        thread: Some(thread),
        _sessions: (a, b),
    }
}

fn short_path() -> Arc<JointPath> {
    let mut end = arm::ready();
    end[0] += 0.05;
    Arc::new(JointPath::timed(vec![arm::ready(), end], 0.5))
}

#[test]
fn trajectory_and_grasp_goals_run_to_their_results() {
    let mut s = setup();
    let js = s.driver.joint_state().expect("fresh");
    assert_eq!(js.q, arm::ready());
    let path = short_path();
    s.driver.follow(path.clone()).expect("follow");
    let mut following = false;
    until(|| match s.driver.motion_status().expect("status") {
        MotionStatus::Following { .. } => {
            following = true;
            None
        }
        MotionStatus::Done => Some(()),
        MotionStatus::Idle => panic!("idle while a goal runs"),
    });
    assert!(following);
    let sent = s.robot.last.lock().expect("lock").clone().expect("a goal");
    let names: Vec<String> = (1..=7).map(|i| format!("fr3_joint{i}")).collect();
    assert_eq!(sent.joint_names, names);
    let last = sent.points.last().expect("points");
    assert!((last.time_from_start.as_secs_f64() - path.duration()).abs() < 1e-6);
    assert!((last.positions[0] - (arm::ready()[0] + 0.05)).abs() < 1e-9);
    assert!(
        sent.points
            .windows(2)
            .all(|w| w[0].time_from_start.as_secs_f64() < w[1].time_from_start.as_secs_f64())
    );

    s.driver.grip(Grip::Close).expect("grip");
    let done = until(|| match s.driver.grip_status().expect("grip status") {
        GripStatus::Done { grasped } => Some(grasped),
        _ => None,
    });
    assert!(done && s.driver.grasped());
}

#[test]
fn a_rejecting_controller_and_a_silent_robot_are_typed_errors() {
    let mut s = setup();
    s.robot.reject.store(true, Ordering::SeqCst);
    s.driver.follow(short_path()).expect("sent");
    let e = until(|| s.driver.motion_status().err());
    assert!(matches!(e, DriverError::Rejected(_)), "{e}");

    // The robot stops publishing: the state goes stale and nothing more
    // is commanded.
    s.robot.publish.store(false, Ordering::SeqCst);
    let e = until(|| s.driver.joint_state().err());
    assert!(
        matches!(e, DriverError::Stale { age_ms } if age_ms > 100.0),
        "{e}"
    );
    let before = s.robot.goals.load(Ordering::SeqCst);
    let e = s.driver.follow(short_path()).expect_err("stale");
    assert!(matches!(e, DriverError::Stale { .. }), "{e}");
    std::thread::sleep(Duration::from_millis(200));
    assert_eq!(s.robot.goals.load(Ordering::SeqCst), before);
}
