//! The start of an episode: the initial scene taken over the estimator's
//! first frames ([`Exec::Settling`]), a held object the hand hides shown to
//! the camera ([`Exec::Inspecting`]), then the first plan request.

use std::sync::Arc;

use proact_protocol::{EnvState, Reason};

use super::executor::Exec;
use super::{Agent, Io, Outbound};
use crate::driver::MotionStatus;
use crate::motion::Segment;

/// Where the TCP shows a held object to the camera when the hand hides it.
const INSPECT_AT: [f64; 3] = [0.60, 0.0, 0.32];

/// Seconds the initial scene may take ([`Exec::Settling`]): a camera that
/// delivers no frames is reported and the first plan asked for what
/// perception has, not waited for in silence.
pub const SETTLE_MAX_S: f64 = 3.0;

impl Agent {
    /// The initial scene is taken: the first plan request (after showing a
    /// held object the hand hides to the camera).
    pub(super) fn begin(&mut self, io: &mut Io<'_>, state: &EnvState) {
        tracing::debug!(
            "t = {:.2} s: the initial scene: {}",
            self.now - self.started,
            state
                .objects
                .iter()
                .map(|o| format!(
                    "{} {} ({:.2}) {:?} at {:.3?}",
                    o.id, o.label, o.confidence, o.location, o.pose.p
                ))
                .collect::<Vec<_>>()
                .join("; ")
        );
        if io.driver.grasped() && state.gripper.holding.is_none() && !self.external {
            self.begin_inspect(io, state);
            return;
        }
        self.ask_initial(io, state);
    }

    /// The first plan request, for `state`.
    fn ask_initial(&mut self, io: &mut Io<'_>, state: &EnvState) {
        io.link.publish(Outbound::State(state));
        self.send_request(io.link, state, Reason::Initial, Vec::new());
    }

    /// One tick of taking the initial scene, begun at `since`: the first
    /// plan once the estimator has it (or at once for a state perceived
    /// elsewhere), or after [`SETTLE_MAX_S`] with a warning.
    pub(super) fn settle_step(&mut self, io: &mut Io<'_>, state: &EnvState, since: f64) {
        let late = self.now - since >= SETTLE_MAX_S;
        if late && !self.external && self.estimator.settling() {
            tracing::warn!(
                "robot {}: the initial scene is not taken after {:.0} s ({} camera \
                 frame(s) perceived); asking for a plan on what perception has — \
                 check the camera",
                self.cfg.robot,
                self.now - since,
                self.estimator.frames()
            );
        }
        if self.external || !self.estimator.settling() || late {
            self.begin(io, state);
        }
    }

    /// The gripper is closed on something the camera cannot see (the hand
    /// hides it): bring it into view below the hand, as an operator would
    /// have the robot do, until perception has it.
    pub(super) fn begin_inspect(&mut self, io: &mut Io<'_>, state: &EnvState) {
        let scene = crate::collision::Scene::from_state(state, &[]);
        let path = match self.planner.move_to(
            &self.joints,
            INSPECT_AT.into(),
            "show the held object",
            &scene,
            None,
        ) {
            Ok(m) => m.segments.into_iter().find_map(|s| match s {
                Segment::Move(p) => Some(Arc::new(p)),
                Segment::Grip(_) => None,
            }),
            Err(e) => {
                tracing::warn!("showing the held object: {e}");
                None
            }
        };
        let path = match path {
            Some(p) => match self.guard.follow(io.driver, p.clone()) {
                Ok(()) => Some(p),
                Err(e) => {
                    tracing::warn!("showing the held object: {e}");
                    None
                }
            },
            None => None,
        };
        self.exec = Exec::Inspecting {
            path,
            stopping: false,
            settle: self.cfg.perception.update_every.max(1) * 2,
        };
    }

    /// One tick of the inspection: stop once the held object is seen, look
    /// a few more frames after the move, then ask for the first plan.
    pub(super) fn inspect_step(&mut self, io: &mut Io<'_>, state: &EnvState) {
        let Exec::Inspecting {
            path,
            stopping,
            settle,
        } = self.exec.clone()
        else {
            return;
        };
        let seen = state.gripper.holding.is_some();
        let status = match io.driver.motion_status() {
            Ok(s) => s,
            Err(e) => {
                tracing::warn!("showing the held object: {e}");
                MotionStatus::Idle
            }
        };
        let moving = matches!(status, MotionStatus::Following { .. });
        if moving {
            if seen
                && !stopping
                && let (Some(p), MotionStatus::Following { t }) = (&path, status)
            {
                let stop = Arc::new(p.stopping_from(t));
                if let Err(e) = self.guard.stop(io.driver, stop) {
                    tracing::warn!("showing the held object: {e}");
                }
                self.exec = Exec::Inspecting {
                    path,
                    stopping: true,
                    settle,
                };
            }
            return;
        }
        if !seen && settle > 0 {
            self.estimator.request_update();
            self.exec = Exec::Inspecting {
                path: None,
                stopping,
                settle: settle - 1,
            };
            return;
        }
        self.ask_initial(io, state);
    }
}
