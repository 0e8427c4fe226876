//! [`RobotDriver`] over ROS 2: joint state from `/joint_states`, motion as
//! FollowJointTrajectory goals, a stop as a new goal (the controller
//! replaces the running one) followed by a cancel of the old goal, the
//! gripper through franka_gripper Grasp and Move. Every reply arrives on a
//! Zenoh thread and lands in shared state; the agent's calls only read it
//! and never wait. Goals are never sent on a joint state older than
//! `ros2.stale_ms`, its age counted from what its stamp says (not from its
//! arrival: a sample that waited in a queue is old), see [`Lag`].

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use proact_model::arm::{DOF, Joints};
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

/// The latest joint state: the arm's positions and the agent-clock time
/// they describe (see [`Lag`]).
#[derive(Debug, Clone, Copy)]
struct Latest {
    q: Joints,
    seen_s: f64,
    /// The distance between the fingers, when the message carries them.
    width: Option<f64>,
}

/// How far back the driver remembers the arm and the hand, seconds: more
/// than any camera frame is late.
const HISTORY_S: f64 = 2.0;

/// What the arm and the hand were, by time on the agent clock: joint
/// states by their header stamps, the hand by when its results arrived.
#[derive(Debug, Default)]
struct History {
    joints: VecDeque<(f64, Joints)>,
    /// (when, holding after): each gripper result.
    hand: VecDeque<(f64, bool)>,
    /// Holding before the oldest entry of `hand`.
    hand_before: bool,
}

impl History {
    fn push_joints(&mut self, t: f64, q: Joints) {
        if self.joints.back().is_some_and(|(last, _)| t < *last) {
            // Out of order (a reordered sample): not history.
            return;
        }
        self.joints.push_back((t, q));
        while self
            .joints
            .front()
            .is_some_and(|(t0, _)| t - t0 > HISTORY_S)
        {
            self.joints.pop_front();
        }
    }

    fn push_hand(&mut self, t: f64, holding: bool) {
        self.hand.push_back((t, holding));
        while self.hand.len() > 1 && self.hand.front().is_some_and(|(t0, _)| t - t0 > HISTORY_S) {
            if let Some((_, h)) = self.hand.pop_front() {
                self.hand_before = h;
            }
        }
    }

    /// Joint positions at `t`, interpolated between the samples around it
    /// (`None` outside the history).
    fn joints_at(&self, t: f64) -> Option<Joints> {
        let k = self.joints.partition_point(|(s, _)| *s <= t);
        if k == 0 || k == self.joints.len() {
            // Before the oldest or after the newest: the newest if `t` is
            // just past it (the next sample is on its way).
            let (s, q) = self.joints.back()?;
            return (k == self.joints.len() && t - s <= 0.05).then_some(*q);
        }
        let (t0, a) = self.joints[k - 1];
        let (t1, b) = self.joints[k];
        let u = if t1 > t0 { (t - t0) / (t1 - t0) } else { 1.0 };
        Some(std::array::from_fn(|j| a[j] + u * (b[j] - a[j])))
    }

    fn holding_at(&self, t: f64) -> bool {
        self.hand
            .iter()
            .rev()
            .find(|(s, _)| *s <= t)
            .map_or(self.hand_before, |(_, h)| *h)
    }
}

/// Agent-clock seconds of a ROS stamp: its age on the system clock taken
/// from `now` (a stamp from the future or older than 5 s counts as now:
/// the clocks disagree).
fn agent_time(clock: &SystemClock, stamp: Time) -> f64 {
    let ns = i64::from(stamp.sec) * 1_000_000_000 + i64::from(stamp.nanosec);
    let age = (proact_ros2::keys::now_ns() - ns) as f64 * 1e-9;
    clock.now() - if (0.0..5.0).contains(&age) { age } else { 0.0 }
}

/// How long the arrival lags the sender's stamp beyond the least lag seen:
/// what makes a joint state that waited in a queue (a stalled link, a busy
/// host) as old as it is, not as fresh as its arrival.
///
/// The sender's clock and ours may be offset by any constant, so the stamp
/// is not compared with our clock directly: the smallest `arrival − stamp`
/// seen is that offset plus the least transport delay, and a sample's
/// excess over it is how long it waited. The minimum creeps up by
/// [`Lag::DRIFT`] so that clocks which drift apart are followed; a sender
/// clock that jumps back by more than [`Lag::JUMP_S`] re-anchors it.
/// Unstamped samples (stamp 0) count from their arrival.
#[derive(Debug, Default, Clone, Copy)]
struct Lag {
    /// (least lag, arrival it was updated at), seconds.
    min: Option<(f64, f64)>,
}

impl Lag {
    /// How fast the least lag may grow, seconds per second (100 ppm: more
    /// than unsynchronised quartz clocks drift).
    const DRIFT: f64 = 1e-4;
    /// An excess lag above this is a clock jump, not a queue, seconds.
    const JUMP_S: f64 = 5.0;

    /// The agent-clock time a sample stamped `stamp` and arriving at
    /// `arrival` describes.
    fn seen(&mut self, arrival: f64, stamp: Time) -> f64 {
        if stamp.sec == 0 && stamp.nanosec == 0 {
            return arrival;
        }
        let stamp_s = f64::from(stamp.sec) + f64::from(stamp.nanosec) * 1e-9;
        let lag = arrival - stamp_s;
        let least = match self.min {
            Some((m, at)) => {
                let m = m + Self::DRIFT * (arrival - at).max(0.0);
                if lag - m > Self::JUMP_S {
                    lag
                } else {
                    m.min(lag)
                }
            }
            None => lag,
        };
        self.min = Some((least, arrival));
        arrival - (lag - least)
    }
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
    on_end: impl FnOnce(&Phase, f64) + Send + 'static,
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
                on_end(&phase, clock.now());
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
/// (and at the end) with the trajectory's positions, velocities and
/// accelerations. A path that does not move holds its position for one
/// period (a goal's times must increase from 0).
pub fn trajectory_of(path: &JointPath, names: &[String], dt: f64) -> JointTrajectory {
    let end = path.duration();
    let span = end.max(dt);
    let n = (span / dt).ceil().max(1.0) as usize;
    let mut points = Vec::with_capacity(n + 1);
    for k in 0..=n {
        let t = (k as f64 * dt).min(span);
        let s = path.state(t.min(end));
        points.push(JointTrajectoryPoint {
            positions: s.q.to_vec(),
            velocities: s.dq.to_vec(),
            accelerations: s.ddq.to_vec(),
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
    /// How old the newest joint state was (by its stamp) each time a goal
    /// went out, ms: the age a command is based on (logged at the end).
    command_age_ms: Vec<f64>,
    _node: Arc<Node>,
    cfg: Ros2Raw,
    clock: SystemClock,
    latest: Arc<Mutex<Option<Latest>>>,
    /// Why the last joint-state message was refused, if it was.
    bad_joints: Arc<Mutex<Option<String>>>,
    history: Arc<Mutex<History>>,
    _joints: Subscription,
    arm: Arc<ActionClient<FollowJointTrajectory>>,
    grasp: Arc<ActionClient<Grasp>>,
    hand_move: Arc<ActionClient<Move>>,
    motion: Slot,
    grip: Slot,
    grip_is_close: bool,
    /// Holding after the last gripper result; `None` before the first
    /// (then read from the finger width: see [`Ros2Driver::grasped`]).
    grasped: Option<bool>,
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
        let history = Arc::new(Mutex::new(History::default()));
        let (l, b, n, h) = (latest.clone(), bad.clone(), names.clone(), history.clone());
        let fingers = cfg.finger_names();
        let holds = {
            let cfg = cfg.clone();
            move |w: f64| holding_width(&cfg, w)
        };
        let topic = cfg.joint_states_topic.clone();
        let lag = Mutex::new(Lag::default());
        let joints = node
            .subscribe::<RosJoints>(&cfg.joint_states_topic, Qos::SENSOR, move |m| {
                let r = m.map_err(|e| format!("{topic}: {e}")).and_then(|m| {
                    let q = arm_joints(&m, &n).map_err(|e| format!("{topic}: {e}"))?;
                    Ok((q, m.header.stamp, finger_width(&m, &fingers)))
                });
                match r {
                    Ok((q, stamp, width)) => {
                        if let Ok(mut h) = h.lock() {
                            h.push_joints(agent_time(&clock, stamp), q);
                            if h.hand.is_empty()
                                && let Some(w) = width
                            {
                                h.hand_before = holds(w);
                            }
                        }
                        if let Ok(mut g) = l.lock() {
                            *g = Some(Latest {
                                q,
                                seen_s: lag
                                    .lock()
                                    .map_or(clock.now(), |mut a| a.seen(clock.now(), stamp)),
                                width,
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
            command_age_ms: Vec::new(),
            _node: node.clone(),
            arm: Arc::new(node.action_client(&cfg.trajectory_action).map_err(err)?),
            grasp: Arc::new(node.action_client(&cfg.grasp_action).map_err(err)?),
            hand_move: Arc::new(node.action_client(&cfg.move_action).map_err(err)?),
            cfg: cfg.clone(),
            clock,
            latest,
            bad_joints: bad,
            history,
            _joints: joints,
            motion: Arc::new(Mutex::new(None)),
            grip: Arc::new(Mutex::new(None)),
            grip_is_close: false,
            grasped: None,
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
                let age_ms = (now - l.seen_s) * 1e3;
                if age_ms > self.cfg.stale_ms as f64 {
                    return Err(DriverError::Stale { age_ms });
                }
                Ok(JointState {
                    q: l.q,
                    stamp_s: l.seen_s,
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
        if let Some(t) = self
            .history
            .lock()
            .ok()
            .and_then(|h| h.joints.back().map(|(t, _)| *t))
            && self.command_age_ms.len() < 100_000
        {
            self.command_age_ms.push((now - t).max(0.0) * 1e3);
        }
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
            |_, _| {},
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
        // The hand's history: holding after a grasp that succeeded, empty
        // after anything else (a failed grasp, an opening).
        let history = self.history.clone();
        let close = g == Grip::Close;
        let on_end = move |phase: &Phase, t: f64| {
            if let Ok(mut h) = history.lock() {
                h.push_hand(t, close && *phase == Phase::Succeeded);
            }
        };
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
                    on_end,
                );
            }
            Grip::Open | Grip::Preshape { .. } => {
                let width = match g {
                    Grip::Preshape { mm } => (f64::from(mm) * 1e-3).min(self.cfg.open_width),
                    _ => self.cfg.open_width,
                };
                let goal = MoveGoal {
                    width,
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
                    on_end,
                );
            }
        }
        Ok(())
    }
}

/// Whether fingers `w` apart hold something: stopped inside the grasp
/// window, short of fully open.
fn holding_width(cfg: &Ros2Raw, w: f64) -> bool {
    w >= cfg.grasp_width_min && w <= cfg.grasp_width_max.min(cfg.open_width - 0.005)
}

/// The distance between the fingers (the sum of both finger joints), when
/// the message names them.
fn finger_width(m: &RosJoints, fingers: &[String; 2]) -> Option<f64> {
    let mut w = 0.0;
    for f in fingers {
        let i = m.name.iter().position(|n| n == f)?;
        let x = *m.position.get(i)?;
        if !x.is_finite() {
            return None;
        }
        w += x;
    }
    Some(w)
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
                self.grasped = Some(self.grip_is_close);
                Ok(GripStatus::Done {
                    grasped: self.grip_is_close,
                })
            }
            Phase::Unsuccessful(why) => {
                clear(&self.grip);
                self.grasped = Some(false);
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

    /// After a gripper result, what it said; before the first (the edge
    /// started with something in the hand, or not), the finger width: the
    /// fingers stopped between fully closed and fully open hold something.
    fn grasped(&self) -> bool {
        self.grasped.unwrap_or_else(|| {
            let width = self
                .latest
                .lock()
                .ok()
                .and_then(|g| g.and_then(|l| l.width));
            width.is_some_and(|w| self.holding_width(w))
        })
    }

    fn state_at(&self, stamp_s: f64) -> Option<(Joints, bool)> {
        let h = self.history.lock().ok()?;
        Some((h.joints_at(stamp_s)?, h.holding_at(stamp_s)))
    }
}

impl Drop for Ros2Driver {
    fn drop(&mut self) {
        let mut a = std::mem::take(&mut self.command_age_ms);
        if a.is_empty() {
            return;
        }
        a.sort_by(f64::total_cmp);
        let at = |q: f64| a[((a.len() - 1) as f64 * q).round() as usize];
        tracing::info!(
            "joint-state age at command time over {} trajectory goals: p50 {:.1} ms, p99 {:.1} ms, \
             max {:.1} ms",
            a.len(),
            at(0.5),
            at(0.99),
            a[a.len() - 1]
        );
    }
}

impl Ros2Driver {
    fn holding_width(&self, w: f64) -> bool {
        holding_width(&self.cfg, w)
    }

    /// Forgets goal `id` (it failed or timed out).
    fn clear(&self, id: Uuid) {
        if let Ok(mut g) = self.motion.lock()
            && g.as_ref().is_some_and(|g| g.id == id)
        {
            *g = None;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_joint_state_that_waited_in_a_queue_is_as_old_as_its_stamp() {
        let at = |s: f64| Time {
            sec: s.floor() as i32,
            nanosec: ((s - s.floor()) * 1e9).round() as u32,
        };
        let mut lag = Lag::default();
        // The sender's clock is 1,000.25 s ahead of ours; 1 ms transport.
        let off = 1000.25;
        for k in 0..100 {
            let sent = k as f64 * 0.01;
            let seen = lag.seen(sent + 0.001, at(sent + off));
            assert!((seen - (sent + 0.001)).abs() < 1e-6, "{k}: {seen}");
        }
        // A sample that waited 300 ms arrives as old as it is.
        let seen = lag.seen(1.3, at(1.0 + off));
        assert!((seen - 1.001).abs() < 1e-3, "{seen}");
        // Later prompt samples are fresh again.
        let seen = lag.seen(1.311, at(1.31 + off));
        assert!((seen - 1.311).abs() < 1e-3, "{seen}");
        // Unstamped samples count from their arrival.
        assert_eq!(lag.seen(2.0, Time::default()), 2.0);
        // The sender's clock jumps back 60 s: re-anchored, not stale forever.
        let seen = lag.seen(2.01, at(2.01 + off - 60.0));
        assert!((seen - 2.01).abs() < 1e-6, "{seen}");
        // Drift of 50 ppm for an hour is followed.
        let mut lag = Lag::default();
        for k in 0..3600 {
            let t = k as f64;
            let seen = lag.seen(t + 0.001, at(t * (1.0 - 50e-6) + off));
            assert!(t + 0.001 - seen < 0.01, "{k}: {}", t - seen);
        }
    }

    #[test]
    fn the_arm_at_a_frames_time_is_interpolated_from_the_joint_states_around_it() {
        let mut h = History::default();
        let q = |x: f64| -> Joints { [x; DOF] };
        for k in 0..=10 {
            h.push_joints(k as f64 * 0.01, q(k as f64));
        }
        // Halfway between the samples at 30 and 40 ms.
        let at = h.joints_at(0.035).expect("inside the history");
        assert!((at[0] - 3.5).abs() < 1e-9, "{at:?}");
        // Just past the newest sample: the newest; long past or before the
        // oldest: unknown.
        assert_eq!(h.joints_at(0.12), Some(q(10.0)));
        assert_eq!(h.joints_at(0.5), None);
        assert_eq!(h.joints_at(-0.1), None);
        // A reordered sample does not rewrite history.
        h.push_joints(0.02, q(99.0));
        assert_eq!(h.joints_at(0.1), Some(q(10.0)));
        // Old samples are forgotten.
        h.push_joints(5.0, q(0.0));
        assert_eq!(h.joints.len(), 1);
    }

    #[test]
    fn the_hand_at_a_frames_time_is_what_the_last_result_before_it_left() {
        let mut h = History::default();
        assert!(!h.holding_at(1.0));
        h.push_hand(1.0, true);
        h.push_hand(2.0, false);
        assert!(!h.holding_at(0.5));
        assert!(h.holding_at(1.5));
        assert!(!h.holding_at(2.5));
        // Forgetting keeps what the hand held before the oldest kept result.
        h.push_hand(3.5, true);
        h.push_hand(10.0, false);
        assert!(h.holding_at(9.0));
        assert!(!h.holding_at(11.0));
    }
}
