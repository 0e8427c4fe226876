//! The executor: where the agent is with its plan, and how one action runs
//! through the robot port — each motion segment a trajectory the driver
//! follows, each gripper segment a command whose result is checked, a
//! disturbance answered by a controlled stop — and the inspection of a held
//! object that the hand hides at the start.

use std::sync::Arc;

use proact_protocol::{Action, Disturbance, EnvState, EventBody, Reason};

use super::{Agent, EMPTY_GRASP, Io};
use crate::driver::{GripStatus, MotionStatus};
use crate::monitor::Moment;
use crate::motion::{self, Grip, JointPath, Motion, Segment};
use crate::perception::track::Seen;

/// How near the ready pose's TCP the arm is out of the camera's way, m.
const PARKED_WITHIN_M: f64 = 0.05;

/// Longest a stopped action waits for perception to see a grasp the
/// gripper reports before it asks for a plan anyway, seconds.
const HAND_WAIT_S: f64 = 0.5;

/// Where the executor is.
#[derive(Debug, Clone)]
pub enum Exec {
    /// No episode yet (waiting for a goal).
    Idle,
    /// Taking the initial scene over the estimator's first frames
    /// (`perception.initial_frames`), before the first plan request;
    /// since when (agent clock).
    Settling {
        since: f64,
    },
    /// Bringing a held object that the hand hides into view, before the
    /// first plan request.
    Inspecting {
        /// The move (none once it ended or could not be planned).
        path: Option<Arc<JointPath>>,
        /// A controlled stop is in progress (the object was seen).
        stopping: bool,
        /// Frames left to look after the move.
        settle: u32,
    },
    /// The plan ran out: moving the arm out of the camera's way (to the
    /// ready pose) before the end look, so that what it hid is seen before
    /// the goal is judged (generated G7-0943: a sugar box added during the
    /// last place, behind the hand as the camera saw it; the episode ended
    /// with the arm parked there and the box never seen).
    Parking {
        /// The move.
        path: Arc<JointPath>,
        /// A controlled stop is in progress (something changed).
        stopping: bool,
    },
    /// Waiting for the reply to the newest request, holding still.
    Waiting {
        since: f64,
        next_retry: f64,
        backoff: f64,
        warned: bool,
    },
    /// Running `plan[index]`: segment `segment` of `motion`, whose command
    /// has gone to the robot when `sent`; `elapsed` seconds of the motion's
    /// nominal time are behind (for progress). Shared, so that the per-tick
    /// copy of this state does not copy trajectories.
    Running {
        index: usize,
        motion: Arc<Motion>,
        segment: usize,
        sent: bool,
        /// Nominal seconds of the segments before this one.
        elapsed: f64,
        /// Seconds into this segment.
        t: f64,
        /// A controlled stop in progress, then a replan for these.
        stopping: Option<Vec<Disturbance>>,
    },
    /// After `plan[index]` failed: holding still until the full environment
    /// update asked for has run (or until `until`), so that the replan
    /// request carries a fresh look, not the estimate the failure came from.
    Reobserving {
        index: usize,
        until: f64,
        /// Wait for `until` (or a disturbance), not just the next full
        /// update: the grasp closed on nothing, and whether the object is
        /// gone takes the removal test's time to tell.
        settle: bool,
    },
    /// Between actions (the next one is planned on the next tick).
    Between {
        index: usize,
    },
    Finished,
}

impl Exec {
    /// The plan index being executed or next.
    pub fn index(&self) -> Option<usize> {
        match self {
            Exec::Running { index, .. } | Exec::Between { index } => Some(*index),
            _ => None,
        }
    }

    /// Whether the running action's effect is done: the last grip that
    /// closes on (pick) or releases (place) the object is behind it — or,
    /// for a release, under way (a stop lets a stroke that was sent end,
    /// and letting go cannot fail).
    pub fn committed(&self) -> bool {
        let Exec::Running {
            motion,
            segment,
            sent,
            ..
        } = self
        else {
            return false;
        };
        motion
            .segments
            .iter()
            .rposition(|s| matches!(s, Segment::Grip(Grip::Close | Grip::Open)))
            .is_some_and(|c| {
                *segment > c
                    || (*segment == c
                        && *sent
                        && matches!(motion.segments[c], Segment::Grip(Grip::Open)))
            })
    }

    /// The running action's progress, 0–1.
    pub fn progress(&self) -> Option<f64> {
        match self {
            Exec::Running {
                motion, elapsed, t, ..
            } => Some(((elapsed + t) / motion.duration().max(1e-9)).clamp(0.0, 1.0)),
            _ => None,
        }
    }
}

impl Agent {
    /// The executor's share of a tick, after Φ found `disturbances`.
    pub(super) fn execute(
        &mut self,
        io: &mut Io<'_>,
        state: &EnvState,
        disturbances: Vec<Disturbance>,
    ) {
        match self.exec.clone() {
            Exec::Idle | Exec::Finished | Exec::Settling { .. } | Exec::Inspecting { .. } => {}
            Exec::Parking { path, stopping } => {
                self.park_step(io, state, path, stopping, disturbances)
            }
            Exec::Waiting { .. } => self.wait_tick(io.link, state, disturbances),
            Exec::Reobserving {
                index,
                until,
                settle,
            } => {
                let seen = if settle {
                    !self.carry.is_empty() || !disturbances.is_empty()
                } else {
                    self.reobserved()
                };
                if seen || self.now >= until {
                    self.after_failure(io.link, index, state, disturbances);
                } else {
                    self.carry.extend(disturbances);
                }
            }
            Exec::Between { index } => {
                if !disturbances.is_empty() {
                    self.send_request(io.link, state, Reason::Replan, disturbances);
                    return;
                }
                if self.holding.is_some() {
                    // No fresh joint state: nothing is begun until the
                    // robot is back.
                    return;
                }
                if self.doubtful_pick(index) {
                    return;
                }
                self.begin_action(io, index, state);
            }
            Exec::Running {
                index,
                motion,
                segment,
                sent,
                elapsed,
                t,
                stopping,
            } => {
                if let Some(why) = stopping {
                    self.stop_tick(io, index, why);
                    return;
                }
                if !disturbances.is_empty() {
                    self.interrupt(io, index, &motion, segment, sent, disturbances, state);
                    return;
                }
                self.advance(io, index, motion, segment, sent, elapsed, t);
            }
        }
    }

    /// Stops a running action for `disturbances`: a moving arm within its
    /// deceleration limit (then a replan); a gripper finishes its stroke
    /// first (never left half-closed); an arm at rest at once.
    #[allow(clippy::too_many_arguments)]
    fn interrupt(
        &mut self,
        io: &mut Io<'_>,
        index: usize,
        motion: &Arc<Motion>,
        segment: usize,
        sent: bool,
        disturbances: Vec<Disturbance>,
        state: &EnvState,
    ) {
        match motion.segments.get(segment) {
            Some(Segment::Move(path)) if sent => {
                let t = match io.driver.motion_status() {
                    Ok(MotionStatus::Following { t }) => Some(t),
                    Ok(_) => None,
                    Err(e) => {
                        tracing::error!("motion status while stopping: {e}");
                        None
                    }
                };
                if let Some(t) = t {
                    let stop = Arc::new(path.stopping_from(t));
                    match self.guard.stop(io.driver, stop) {
                        Ok(()) => {
                            if let Exec::Running { stopping, .. } = &mut self.exec {
                                *stopping = Some(disturbances);
                            }
                            return;
                        }
                        Err(e) => tracing::error!("controlled stop refused: {e}"),
                    }
                }
                self.abort(io, index, "the scene changed", disturbances, state);
            }
            Some(Segment::Grip(_)) if sent => {
                // The stroke is short: let it end, then stop.
                if let Exec::Running { stopping, .. } = &mut self.exec {
                    *stopping = Some(disturbances);
                }
            }
            _ => self.abort(io, index, "the scene changed", disturbances, state),
        }
    }

    /// A controlled stop in progress: when the arm is at rest, report the
    /// aborted action and ask for a new plan.
    fn stop_tick(&mut self, io: &mut Io<'_>, index: usize, why: Vec<Disturbance>) {
        let moving = match io.driver.motion_status() {
            Ok(MotionStatus::Following { .. }) => true,
            Ok(_) => false,
            Err(e) => {
                tracing::error!("controlled stop: {e}");
                false
            }
        };
        let gripping = matches!(io.driver.grip_status(), Ok(GripStatus::Moving));
        if moving || gripping {
            return;
        }
        // A stop that let the fingers finish closing on the object: the
        // pick's effect is done (the new plan starts from the object in
        // the hand), and the plan is asked with a state that knows it — the
        // estimator sees the grasp on its next frame (generated G3-0024:
        // the request went with the hand believed empty, the new plan
        // picked another object with the mug still held).
        let grasped = !self.external && io.driver.grasped();
        if grasped
            && let Exec::Running {
                motion,
                segment,
                sent: true,
                ..
            } = &mut self.exec
            && matches!(
                motion.segments.get(*segment),
                Some(Segment::Grip(Grip::Close))
            )
        {
            *segment += 1;
        }
        let state = self.state_now();
        if grasped && state.gripper.holding.is_none() {
            let since = *self.hand_wait.get_or_insert(self.now);
            if self.now - since < HAND_WAIT_S {
                self.estimator.request_update();
                return;
            }
            tracing::warn!("the gripper holds something perception has not placed in the hand");
        }
        self.hand_wait = None;
        self.abort(
            io,
            index,
            "the scene changed: replanning before acting on a stale plan",
            why,
            &state,
        );
    }

    /// Stops the running action for `why` and asks for a new plan. An
    /// action whose effect is done — the place's release or the pick's
    /// grasp is behind it, only the retreat was cut short — is reported
    /// finished (a step executed), not aborted: the object is where the
    /// action put it, and the new plan starts from there.
    fn abort(
        &mut self,
        io: &mut Io<'_>,
        index: usize,
        reason: &str,
        why: Vec<Disturbance>,
        state: &EnvState,
    ) {
        if self.exec.committed() {
            tracing::debug!("step {}: stopped after its effect: finished", index + 1);
            self.finish_action(io.link, index);
        } else {
            let action = self.plan[index].clone();
            self.outcome.aborted_actions += 1;
            self.event(
                io.link,
                EventBody::ActionAborted {
                    step: self.done.len() as u32 + 1,
                    action,
                    reason: reason.into(),
                },
            );
        }
        let mut all = std::mem::take(&mut self.carry);
        all.extend(why);
        self.send_request(io.link, state, Reason::Replan, all);
    }

    /// Whether to hold off beginning `plan[index]`, a pick of an object
    /// whose place perception sees empty right now (its removal clock runs):
    /// in a moment it is reported gone (and the plan asked again) or seen
    /// again. Starting would be reaching for what is most likely gone.
    /// Monitoring modes that look before an action only (the reactive
    /// baselines do not); never longer than the removal timeout and half a
    /// second more, whatever perception says.
    fn doubtful_pick(&mut self, index: usize) -> bool {
        let Some(Action::Pick { object }) = self.plan.get(index) else {
            self.doubt_since = None;
            return false;
        };
        let absent = self
            .estimator
            .tracks()
            .iter()
            .any(|t| t.id == *object && t.seen == Seen::Absent);
        if !absent || !self.monitor.mode.checks_at(Moment::BeforeAction) {
            self.doubt_since = None;
            return false;
        }
        let since = *self.doubt_since.get_or_insert(self.now);
        let limit = self.estimator.params.removal_timeout_s + 0.5;
        if self.now - since >= limit {
            tracing::debug!("object {object} still unseen after {limit:.1} s: picking anyway");
            self.doubt_since = None;
            return false;
        }
        true
    }

    pub(super) fn begin_action(&mut self, io: &mut Io<'_>, index: usize, state: &EnvState) {
        // A retreat stopped part way (a disturbance) reported nothing.
        self.failing = None;
        if index >= self.plan.len() {
            if !self.parked && !self.external {
                self.parked = true;
                if self.begin_park(io, state) {
                    return;
                }
            }
            self.plan_done(io.link, state);
            return;
        }
        let before = self.look(io.link, Moment::BeforeAction, state);
        if !before.is_empty() {
            self.send_request(io.link, state, Reason::Replan, before);
            return;
        }
        // A place whose object left the hand since its pick ended.
        if !self.plan[index].is_pick()
            && let Some(why) = self.lost_from_hand(io, index)
        {
            self.action_failed(io, index, why, state);
            return;
        }
        let action = self.plan[index].clone();
        let step = self.done.len() as u32 + 1;
        let q = self.joints;
        // Refused twice in a row for a collision with a perceived object,
        // the second time after a fresh look: the poses' error may explain
        // the overlap (a neighbour's box a few millimetres into where the
        // fingers go). The next tries may come that far into the perceived
        // boxes, never into the table or a container.
        let tolerant = self.refused_by_object
            && self.cfg.motion.pose_tolerance > 0.0
            && matches!(&self.repeated, Some((a, n)) if *a == action && *n >= 2);
        let planner = if tolerant {
            tracing::info!(
                "{action:?}: refused twice for a collision with a perceived object; \
                 planning with {:.0} mm of pose tolerance",
                self.cfg.motion.pose_tolerance * 1e3
            );
            self.planner.tolerant()
        } else {
            self.planner
        };
        let motion = match &action {
            Action::Pick { object } => planner.pick(&q, state, *object),
            Action::Place { object, target } => {
                let label = state
                    .object(*object)
                    .map(|o| o.label.clone())
                    .unwrap_or_default();
                match state.container(target.as_str()) {
                    Some(c) => planner.place(&q, state, &label, motion::hang_of(&label), c),
                    None => Err(motion::MotionError::UnknownContainer(target.to_string())),
                }
            }
        };
        // The motion's planned length goes with the event: a robot
        // simulator elsewhere reads the action's progress from it.
        let motion_ms = motion
            .as_ref()
            .ok()
            .map(|m| (m.duration() * 1e3).round() as u64);
        self.event(
            io.link,
            EventBody::ActionStarted {
                step,
                action: action.clone(),
                motion_ms,
            },
        );
        match motion {
            Ok(m) => {
                self.refused_by_object = false;
                tracing::debug!(
                    "step {step}: segments {:?} s",
                    m.segments
                        .iter()
                        .map(|s| (s.duration() * 100.0).round() / 100.0)
                        .collect::<Vec<_>>()
                );
                self.exec = Exec::Running {
                    index,
                    motion: Arc::new(m),
                    segment: 0,
                    sent: false,
                    elapsed: 0.0,
                    t: 0.0,
                    stopping: None,
                };
                if let Exec::Running { motion, .. } = self.exec.clone() {
                    self.advance(io, index, motion, 0, false, 0.0, 0.0);
                }
            }
            Err(e) => {
                self.refused_by_object = e.hits_perceived_object();
                self.action_failed(io, index, e.to_string(), state)
            }
        }
    }

    /// Drives the action's segments through the robot: sends each one's
    /// command, follows its status, moves on when it is done, fails the
    /// action on a fault, a refused trajectory or an empty grasp.
    #[allow(clippy::too_many_arguments)]
    fn advance(
        &mut self,
        io: &mut Io<'_>,
        index: usize,
        motion: Arc<Motion>,
        mut segment: usize,
        mut sent: bool,
        mut elapsed: f64,
        mut t: f64,
    ) {
        let fail = |agent: &mut Agent, io: &mut Io<'_>, why: String| {
            let state = agent.state_now();
            agent.action_failed(io, index, why, &state);
        };
        loop {
            let Some(seg) = motion.segments.get(segment) else {
                match self.failing.take() {
                    Some(why) => fail(self, io, why),
                    None => {
                        // A pick ends with its object in the hand.
                        let lost = if self.plan[index].is_pick() {
                            self.lost_from_hand(io, index)
                        } else {
                            None
                        };
                        match lost {
                            Some(why) => fail(self, io, why),
                            None => self.finish_action(io.link, index),
                        }
                    }
                }
                return;
            };
            match seg {
                Segment::Move(path) => {
                    if !sent {
                        if let Err(e) = self.guard.follow(io.driver, Arc::new(path.clone())) {
                            fail(self, io, format!("driver: {e}"));
                            return;
                        }
                        sent = true;
                        t = 0.0;
                        break;
                    }
                    match io.driver.motion_status() {
                        Ok(MotionStatus::Following { t: now }) => {
                            t = now.min(path.duration());
                            break;
                        }
                        Ok(MotionStatus::Done) => {}
                        Ok(MotionStatus::Idle) => {
                            fail(self, io, "driver: the robot stopped the trajectory".into());
                            return;
                        }
                        Err(e) => {
                            fail(self, io, format!("driver: {e}"));
                            return;
                        }
                    }
                }
                Segment::Grip(g) => {
                    if !sent {
                        if let Err(e) = io.driver.grip(*g) {
                            fail(self, io, format!("gripper: {e}"));
                            return;
                        }
                        if *g == Grip::Open {
                            self.estimator.letting_go();
                        }
                        sent = true;
                        t = 0.0;
                        break;
                    }
                    match io.driver.grip_status() {
                        Ok(GripStatus::Moving) => {
                            t = (t + 1.0 / self.cfg.tick_hz).min(motion::GRIP_TIME);
                            break;
                        }
                        Ok(GripStatus::Done { grasped }) => {
                            if *g == Grip::Close && !grasped && self.failing.is_none() {
                                // Nothing there (taken away, or never where
                                // it was seen): open, rise out of the way
                                // along the rest of the motion so the camera
                                // sees the spot, then fail.
                                let mut rest = vec![Segment::Grip(Grip::Open)];
                                rest.extend(
                                    motion.segments[segment + 1..]
                                        .iter()
                                        .filter(|s| matches!(s, Segment::Move(_)))
                                        .cloned(),
                                );
                                self.failing = Some(EMPTY_GRASP.to_owned());
                                if let Some(Action::Pick { object }) = self.plan.get(index) {
                                    self.estimator.grasp_missed(*object);
                                }
                                self.exec = Exec::Running {
                                    index,
                                    motion: Arc::new(Motion {
                                        segments: rest,
                                        end: motion.end,
                                    }),
                                    segment: 0,
                                    sent: false,
                                    elapsed: elapsed + seg.duration(),
                                    t: 0.0,
                                    stopping: None,
                                };
                                return;
                            }
                        }
                        Ok(GripStatus::Idle) => {
                            fail(self, io, "gripper: no result for the command".into());
                            return;
                        }
                        Err(e) => {
                            fail(self, io, format!("gripper: {e}"));
                            return;
                        }
                    }
                }
            }
            // This segment is done: on to the next one in the same tick.
            elapsed += seg.duration();
            segment += 1;
            sent = false;
            t = 0.0;
        }
        let stopping = match &self.exec {
            Exec::Running { stopping, .. } => stopping.clone(),
            _ => None,
        };
        self.exec = Exec::Running {
            index,
            motion,
            segment,
            sent,
            elapsed,
            t,
            stopping,
        };
    }

    /// Why `plan[index]`, a pick whose motion has ended or a place about to
    /// begin, cannot go on: the gripper is not closed on anything. After a
    /// pick the object was taken from the hand (or dropped) on the way; a
    /// place needs its object in the hand whatever perception believes.
    /// The gripper says so at once, before the camera can: the action
    /// fails rather than a place setting off with nothing (what the
    /// observer would not start, a wasted action), and an object believed
    /// in the hand needs a detection to be believed again
    /// ([`crate::perception::Estimator::grasp_missed`]). Not where the
    /// state comes from elsewhere: the hand is then what that state says.
    pub(super) fn lost_from_hand(&mut self, io: &mut Io<'_>, index: usize) -> Option<String> {
        let object = self.plan.get(index).map(Action::object)?;
        if self.external || io.driver.grasped() {
            return None;
        }
        let believed = self.latest.as_ref().and_then(|s| s.gripper.holding) == Some(object);
        if self.plan[index].is_pick() || believed {
            self.estimator.grasp_missed(object);
            Some(format!(
                "object {object} is no longer in the hand (taken from it, or dropped)"
            ))
        } else {
            Some(format!(
                "the hand holds nothing to place (object {object} is not in it)"
            ))
        }
    }

    fn finish_action(&mut self, link: &mut dyn super::PlanLink, index: usize) {
        let action = self.plan[index].clone();
        let step = self.done.len() as u32 + 1;
        self.event(
            link,
            EventBody::ActionFinished {
                step,
                action: action.clone(),
            },
        );
        self.done.push(action);
        self.outcome.steps += 1;
        self.repeated = None;
        self.stalled.clear();
        self.exec = Exec::Between { index: index + 1 };
    }

    /// Moves the arm to the ready pose (its TCP), out of the camera's way,
    /// unless it is there already or holds something. Returns whether a
    /// move began.
    fn begin_park(&mut self, io: &mut Io<'_>, state: &EnvState) -> bool {
        let ready = proact_model::arm::tcp(&proact_model::arm::ready())
            .translation
            .vector;
        let tcp = proact_model::arm::tcp(&self.joints).translation.vector;
        if state.gripper.holding.is_some() || (tcp - ready).norm() < PARKED_WITHIN_M {
            return false;
        }
        let scene = crate::collision::Scene::from_state(state, &[]);
        let path =
            match self
                .planner
                .move_to(&self.joints, ready, "clear the camera's view", &scene, None)
            {
                Ok(m) => m.segments.into_iter().find_map(|s| match s {
                    Segment::Move(p) => Some(Arc::new(p)),
                    Segment::Grip(_) => None,
                }),
                Err(e) => {
                    tracing::debug!("out of the camera's way: {e}; judging from here");
                    None
                }
            };
        let Some(path) = path else {
            return false;
        };
        if let Err(e) = self.guard.follow(io.driver, path.clone()) {
            tracing::warn!("out of the camera's way: {e}");
            return false;
        }
        self.exec = Exec::Parking {
            path,
            stopping: false,
        };
        true
    }

    /// One tick of the move out of the camera's way: a change seen stops it
    /// (within the deceleration limit) and asks for a plan once the arm is
    /// still; at its end the plan's end look follows.
    fn park_step(
        &mut self,
        io: &mut Io<'_>,
        state: &EnvState,
        path: Arc<JointPath>,
        stopping: bool,
        disturbances: Vec<Disturbance>,
    ) {
        self.carry.extend(disturbances);
        let status = match io.driver.motion_status() {
            Ok(s) => s,
            Err(e) => {
                tracing::warn!("out of the camera's way: {e}");
                MotionStatus::Idle
            }
        };
        if let MotionStatus::Following { t } = status {
            if !self.carry.is_empty() && !stopping {
                let stop = Arc::new(path.stopping_from(t));
                if let Err(e) = self.guard.stop(io.driver, stop) {
                    tracing::warn!("out of the camera's way: {e}");
                }
                self.exec = Exec::Parking {
                    path,
                    stopping: true,
                };
            }
            return;
        }
        self.exec = Exec::Between {
            index: self.plan.len(),
        };
        if !self.carry.is_empty() {
            let found = std::mem::take(&mut self.carry);
            self.send_request(io.link, state, Reason::Replan, found);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Running segment `segment` of a move, `grip`, move (`sent`: its
    /// command has gone to the robot).
    fn running(grip: Grip, segment: usize, sent: bool) -> Exec {
        let q = proact_model::arm::ready();
        let mut b = q;
        b[0] += 0.1;
        let path = || Segment::Move(JointPath::timed(vec![q, b], 1.0));
        Exec::Running {
            index: 0,
            motion: Arc::new(Motion {
                segments: vec![path(), Segment::Grip(grip), path()],
                end: b,
            }),
            segment,
            sent,
            elapsed: 0.0,
            t: 0.0,
            stopping: None,
        }
    }

    #[test]
    fn a_release_under_way_is_committed_a_closing_grip_only_once_behind_it() {
        // A place stopped while its release stroke runs is finished (the
        // stop lets the stroke end, and letting go cannot fail): S5's
        // banana was otherwise neither counted nor redone.
        assert!(!running(Grip::Open, 0, true).committed());
        assert!(!running(Grip::Open, 1, false).committed());
        assert!(running(Grip::Open, 1, true).committed());
        assert!(running(Grip::Open, 2, false).committed());
        // Closing may still find nothing between the fingers: a pick is
        // done only once its grip is behind it.
        assert!(!running(Grip::Close, 1, true).committed());
        assert!(running(Grip::Close, 2, false).committed());
        assert!(!Exec::Idle.committed());
    }
}
