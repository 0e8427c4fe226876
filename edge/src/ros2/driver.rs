//! [`RobotDriver`] over ROS 2: joint state from `/joint_states`, motion as
//! FollowJointTrajectory goals, a stop as a new goal (the controller
//! replaces the running one) followed by a cancel of the old goal, the
//! gripper through franka_gripper Grasp and Move. Every reply arrives on a
//! Zenoh thread and lands in shared state; the agent's calls only read it
//! and never wait. Goals are never sent on a joint state older than
//! `ros2.stale_ms`.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use proact_model::panda::{DOF, Joints};
use proact_ros2::keys::Qos;
use proact_ros2::msg::{
    Action, FollowJointTrajectory, FollowJointTrajectoryGoal, FollowJointTrajectoryResult,
    GetResultResponse, Grasp, GraspGoal, GripperResult, JointState as RosJoints, JointTrajectory,
    JointTrajectoryPoint, Move, MoveGoal, Time, Uuid, fjt, status,
};
use proact_ros2::node::{ActionClient, Node, Subscription};

use crate::config::Ros2Raw;
use crate::driver::{DriverError, GripStatus, JointState, MotionStatus, RobotDriver};
use crate::motion::{Grip, JointPath};
use crate::runner::{Clock, SystemClock};

/// The latest joint state: the arm's positions and when they arrived.
#[derive(Debug, Clone, Copy)]
struct Latest {
    q: Joints,
    received_s: f64,
}

/// Where one goal is.
#[derive(Debug, Clone, PartialEq)]
enum Phase {
    Sent {
        at: f64,
    },
    Accepted {
        at: f64,
    },
    Succeeded,
    /// Grasp/Move only: the hand reported `success = false`.
    Unsuccessful(String),
    Failed(DriverError),
}

#[derive(Debug, Clone)]
struct Goal {
    id: Uuid,
    phase: Phase,
    /// The trajectory's duration (0 for the gripper).
    duration: f64,
}

type Slot = Arc<Mutex<Option<Goal>>>;

/// Sets the phase of goal `id` in `slot`, if it is still the current one.
fn set(slot: &Slot, id: Uuid, phase: Phase) {
    if let Ok(mut g) = slot.lock()
        && let Some(goal) = g.as_mut()
        && goal.id == id
    {
        goal.phase = phase;
    }
}

/// Sends goal `id` on `client`; its acceptance and then its result (the
/// phase `phase_of` reads from it) land in `slot`.
#[allow(clippy::too_many_arguments)]
fn run_goal<A: Action>(
    client: &Arc<ActionClient<A>>,
    slot: Slot,
    id: Uuid,
    goal: A::Goal,
    clock: SystemClock,
    timeout: Duration,
    result_timeout: Duration,
    what: &'static str,
    phase_of: fn(GetResultResponse<A::Result>) -> Phase,
) {
    let c = client.clone();
    client.send_goal(id, goal, timeout, move |r| match r {
        Ok(resp) if resp.accepted => {
            set(&slot, id, Phase::Accepted { at: clock.now() });
            c.get_result(id, result_timeout, move |r| {
                let phase = match r {
                    Ok(res) => phase_of(res),
                    Err(e) => Phase::Failed(DriverError::Fault(format!("no {what} result: {e}"))),
                };
                set(&slot, id, phase);
            });
        }
        Ok(_) => set(
            &slot,
            id,
            Phase::Failed(DriverError::Rejected(format!(
                "the {what} server rejected the goal"
            ))),
        ),
        Err(e) => set(
            &slot,
            id,
            Phase::Failed(DriverError::Fault(format!("{what} goal: {e}"))),
        ),
    });
}

/// A trajectory's end: succeeded, or a fault in the controller's words.
fn trajectory_phase(res: GetResultResponse<FollowJointTrajectoryResult>) -> Phase {
    if res.status == status::SUCCEEDED && res.result.error_code == fjt::SUCCESSFUL {
        return Phase::Succeeded;
    }
    Phase::Failed(DriverError::Fault(format!(
        "the trajectory ended {} ({} {}{})",
        status::name(res.status),
        fjt::name(res.result.error_code),
        res.result.error_code,
        if res.result.error_string.is_empty() {
            String::new()
        } else {
            format!(": {}", res.result.error_string)
        }
    )))
}

/// A Grasp or Move's end: done, the hand's `success = false` (a grasp
/// on nothing), or a fault.
fn hand_phase(res: GetResultResponse<GripperResult>) -> Phase {
    match res.status {
        status::SUCCEEDED if res.result.success => Phase::Succeeded,
        status::SUCCEEDED | status::ABORTED => Phase::Unsuccessful(res.result.error),
        st => Phase::Failed(DriverError::Fault(format!(
            "the gripper goal ended {}: {}",
            status::name(st),
            res.result.error
        ))),
    }
}

/// A FollowJointTrajectory goal for `path`: points every `dt` seconds
/// (and at the end) with positions and velocities.
pub fn trajectory_of(path: &JointPath, names: &[String], dt: f64) -> JointTrajectory {
    let end = path.duration();
    let n = (end / dt).ceil().max(1.0) as usize;
    let mut points = Vec::with_capacity(n + 1);
    for k in 0..=n {
        let t = (k as f64 * dt).min(end);
        let (q, _) = path.at(t);
        let q2 = path.at((t + 1e-3).min(end)).0;
        let q0 = path.at((t - 1e-3).max(0.0)).0;
        let h = ((t + 1e-3).min(end) - (t - 1e-3).max(0.0)).max(1e-9);
        let v: Vec<f64> = if k == 0 || k == n {
            vec![0.0; DOF]
        } else {
            (0..DOF).map(|j| (q2[j] - q0[j]) / h).collect()
        };
        points.push(JointTrajectoryPoint {
            positions: q.to_vec(),
            velocities: v,
            accelerations: vec![],
            effort: vec![],
            time_from_start: Time::from_secs_f64(t),
        });
    }
    JointTrajectory {
        header: Default::default(),
        joint_names: names.to_vec(),
        points,
    }
}

/// A franka_ros2-style arm and hand on the ROS 2 graph.
pub struct Ros2Driver {
    _node: Arc<Node>,
    cfg: Ros2Raw,
    clock: SystemClock,
    latest: Arc<Mutex<Option<Latest>>>,
    /// Why the last joint-state message was refused, if it was.
    bad_joints: Arc<Mutex<Option<String>>>,
    _joints: Subscription,
    arm: Arc<ActionClient<FollowJointTrajectory>>,
    grasp: Arc<ActionClient<Grasp>>,
    hand_move: Arc<ActionClient<Move>>,
    motion: Slot,
    grip: Slot,
    grip_is_close: bool,
    grasped: bool,
    names: Vec<String>,
}

impl std::fmt::Debug for Ros2Driver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ros2Driver")
            .field("trajectory_action", &self.cfg.trajectory_action)
            .finish_non_exhaustive()
    }
}

impl Ros2Driver {
    /// Subscribes to the joint states and makes the action clients on
    /// `node`; `clock` is the agent's.
    pub fn new(node: &Arc<Node>, cfg: &Ros2Raw, clock: SystemClock) -> Result<Self, String> {
        let names = cfg.joint_names();
        let latest = Arc::new(Mutex::new(None));
        let bad = Arc::new(Mutex::new(None));
        let (l, b, n) = (latest.clone(), bad.clone(), names.clone());
        let topic = cfg.joint_states_topic.clone();
        let joints = node
            .subscribe::<RosJoints>(&cfg.joint_states_topic, Qos::SENSOR, move |m| {
                let r = m
                    .map_err(|e| format!("{topic}: {e}"))
                    .and_then(|m| arm_joints(&m, &n).map_err(|e| format!("{topic}: {e}")));
                match r {
                    Ok(q) => {
                        if let Ok(mut g) = l.lock() {
                            *g = Some(Latest {
                                q,
                                received_s: clock.now(),
                            });
                        }
                    }
                    Err(e) => {
                        if let Ok(mut g) = b.lock() {
                            *g = Some(e);
                        }
                    }
                }
            })
            .map_err(|e| e.to_string())?;
        let err = |e: proact_ros2::node::Ros2Error| e.to_string();
        Ok(Self {
            _node: node.clone(),
            arm: Arc::new(node.action_client(&cfg.trajectory_action).map_err(err)?),
            grasp: Arc::new(node.action_client(&cfg.grasp_action).map_err(err)?),
            hand_move: Arc::new(node.action_client(&cfg.move_action).map_err(err)?),
            cfg: cfg.clone(),
            clock,
            latest,
            bad_joints: bad,
            _joints: joints,
            motion: Arc::new(Mutex::new(None)),
            grip: Arc::new(Mutex::new(None)),
            grip_is_close: false,
            grasped: false,
            names,
        })
    }

    fn goal_timeout(&self) -> f64 {
        self.cfg.goal_timeout_ms as f64 * 1e-3
    }

    /// The joint state, refused when older than `ros2.stale_ms`.
    fn fresh(&self) -> Result<JointState, DriverError> {
        let latest = self.latest.lock().ok().and_then(|g| *g);
        let now = self.clock.now();
        match latest {
            Some(l) => {
                let age_ms = (now - l.received_s) * 1e3;
                if age_ms > self.cfg.stale_ms as f64 {
                    return Err(DriverError::Stale { age_ms });
                }
                Ok(JointState {
                    q: l.q,
                    stamp_s: l.received_s,
                })
            }
            None => {
                let why = self.bad_joints.lock().ok().and_then(|g| g.clone());
                Err(DriverError::Fault(match why {
                    Some(w) => format!("no usable joint state: {w}"),
                    None => format!("no joint state on {} yet", self.cfg.joint_states_topic),
                }))
            }
        }
    }

    /// Sends `path` as a new trajectory goal, the current one replaced.
    fn send(&mut self, path: &JointPath) -> Result<Uuid, DriverError> {
        self.fresh()?;
        let id = Uuid::random();
        let now = self.clock.now();
        let duration = path.duration();
        if let Ok(mut g) = self.motion.lock() {
            *g = Some(Goal {
                id,
                phase: Phase::Sent { at: now },
                duration,
            });
        }
        let goal = FollowJointTrajectoryGoal {
            trajectory: trajectory_of(path, &self.names, self.cfg.trajectory_dt_ms as f64 * 1e-3),
            ..Default::default()
        };
        run_goal(
            &self.arm,
            self.motion.clone(),
            id,
            goal,
            self.clock,
            Duration::from_millis(self.cfg.goal_timeout_ms),
            Duration::from_secs_f64(duration + 30.0),
            "trajectory",
            trajectory_phase,
        );
        Ok(id)
    }

    fn gripper(&mut self, g: Grip) -> Result<(), DriverError> {
        let id = Uuid::random();
        let now = self.clock.now();
        if let Ok(mut s) = self.grip.lock() {
            *s = Some(Goal {
                id,
                phase: Phase::Sent { at: now },
                duration: 0.0,
            });
        }
        self.grip_is_close = g == Grip::Close;
        let (slot, clock) = (self.grip.clone(), self.clock);
        let timeout = Duration::from_millis(self.cfg.goal_timeout_ms);
        let result_timeout = Duration::from_secs(30);
        match g {
            Grip::Close => {
                let half = (self.cfg.grasp_width_max - self.cfg.grasp_width_min) / 2.0;
                let goal = GraspGoal {
                    width: self.cfg.grasp_width_min + half,
                    epsilon_inner: half,
                    epsilon_outer: half,
                    speed: self.cfg.grasp_speed,
                    force: self.cfg.grasp_force,
                };
                run_goal(
                    &self.grasp,
                    slot,
                    id,
                    goal,
                    clock,
                    timeout,
                    result_timeout,
                    "gripper",
                    hand_phase,
                );
            }
            Grip::Open => {
                let goal = MoveGoal {
                    width: self.cfg.open_width,
                    speed: self.cfg.grasp_speed,
                };
                run_goal(
                    &self.hand_move,
                    slot,
                    id,
                    goal,
                    clock,
                    timeout,
                    result_timeout,
                    "gripper",
                    hand_phase,
                );
            }
        }
        Ok(())
    }
}

/// The arm's seven positions from a JointState, by name (the message may
/// carry the fingers and other joints too, in any order).
fn arm_joints(m: &RosJoints, names: &[String]) -> Result<Joints, String> {
    if m.position.len() != m.name.len() {
        return Err(format!(
            "{} names but {} positions",
            m.name.len(),
            m.position.len()
        ));
    }
    let mut q = [0.0; DOF];
    for (j, want) in names.iter().enumerate() {
        let Some(i) = m.name.iter().position(|n| n == want) else {
            return Err(format!(
                "no joint {want} (has {}); check ros2.joint_prefix",
                m.name.join(", ")
            ));
        };
        if !m.position[i].is_finite() {
            return Err(format!("{want} = {}", m.position[i]));
        }
        q[j] = m.position[i];
    }
    Ok(q)
}

impl RobotDriver for Ros2Driver {
    fn joint_state(&self) -> Result<JointState, DriverError> {
        self.fresh()
    }

    fn follow(&mut self, path: Arc<JointPath>) -> Result<(), DriverError> {
        self.send(&path).map(|_| ())
    }

    fn motion_status(&mut self) -> Result<MotionStatus, DriverError> {
        let now = self.clock.now();
        let goal = self.motion.lock().ok().and_then(|g| g.clone());
        let Some(goal) = goal else {
            return Ok(MotionStatus::Idle);
        };
        match goal.phase {
            Phase::Sent { at } => {
                if now - at > self.goal_timeout() {
                    self.clear(goal.id);
                    return Err(DriverError::Timeout(self.goal_timeout()));
                }
                self.fresh()?;
                Ok(MotionStatus::Following { t: 0.0 })
            }
            Phase::Accepted { at } => {
                let t = now - at;
                if t > goal.duration + 30.0 {
                    self.clear(goal.id);
                    return Err(DriverError::Timeout(t));
                }
                if let Err(e) = self.fresh() {
                    // The robot went quiet mid-motion: ask it to stop, hold.
                    self.arm.cancel(
                        goal.id,
                        Duration::from_millis(self.cfg.goal_timeout_ms),
                        |_| {},
                    );
                    self.clear(goal.id);
                    return Err(e);
                }
                Ok(MotionStatus::Following {
                    t: t.min(goal.duration),
                })
            }
            Phase::Succeeded => Ok(MotionStatus::Done),
            Phase::Unsuccessful(why) => {
                self.clear(goal.id);
                Err(DriverError::Fault(why))
            }
            Phase::Failed(e) => {
                self.clear(goal.id);
                Err(e)
            }
        }
    }

    fn stop(&mut self, stop: Arc<JointPath>) -> Result<(), DriverError> {
        let old = self
            .motion
            .lock()
            .ok()
            .and_then(|g| g.as_ref().map(|g| g.id));
        self.send(&stop)?;
        // The controller replaced the old goal with the stop; cancel the
        // old one for servers that run goals side by side.
        if let Some(old) = old {
            self.arm
                .cancel(old, Duration::from_millis(self.cfg.goal_timeout_ms), |_| {});
        }
        Ok(())
    }

    fn grip(&mut self, g: Grip) -> Result<(), DriverError> {
        self.gripper(g)
    }

    fn grip_status(&mut self) -> Result<GripStatus, DriverError> {
        let now = self.clock.now();
        let goal = self.grip.lock().ok().and_then(|g| g.clone());
        let Some(goal) = goal else {
            return Ok(GripStatus::Idle);
        };
        let clear = |s: &Slot| {
            if let Ok(mut g) = s.lock() {
                *g = None;
            }
        };
        match goal.phase {
            Phase::Sent { at } if now - at > self.goal_timeout() => {
                clear(&self.grip);
                Err(DriverError::Timeout(self.goal_timeout()))
            }
            Phase::Sent { .. } | Phase::Accepted { .. } => Ok(GripStatus::Moving),
            Phase::Succeeded => {
                clear(&self.grip);
                self.grasped = self.grip_is_close;
                Ok(GripStatus::Done {
                    grasped: self.grasped,
                })
            }
            Phase::Unsuccessful(why) => {
                clear(&self.grip);
                self.grasped = false;
                if self.grip_is_close {
                    // A grasp that caught nothing (the Franka hand then
                    // reports failure): an empty hand, not a fault.
                    tracing::info!("grasp caught nothing: {why}");
                    Ok(GripStatus::Done { grasped: false })
                } else {
                    Err(DriverError::Fault(format!(
                        "the gripper did not open: {why}"
                    )))
                }
            }
            Phase::Failed(e) => {
                clear(&self.grip);
                Err(e)
            }
        }
    }

    fn grasped(&self) -> bool {
        self.grasped
    }
}

impl Ros2Driver {
    /// Forgets goal `id` (it failed or timed out).
    fn clear(&self, id: Uuid) {
        if let Ok(mut g) = self.motion.lock()
            && g.as_ref().is_some_and(|g| g.id == id)
        {
            *g = None;
        }
    }
}
