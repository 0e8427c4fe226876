//! Plan requests and replies: the paper's P′ (reason, disturbances, state,
//! image, actions done), the hold while the newest request waits, re-sends
//! with backoff (at once when a planner's liveliness comes back),
//! `planner_unreachable`, and adopting only the newest request's reply.

use proact_protocol::{
    Base64Bytes, Disturbance, EnvState, ErrorCode, EventBody, ImageData, ImageEncoding, Plan,
    PlanRequest, Reason, ReplyStatus, Strategy, V1,
};

use super::{Agent, Exec, Outbound, PlanLink};
use crate::perception::augment::{self, Encoding};

/// Seconds without any planner alive before the agent reports
/// `planner_unreachable` without waiting for the full timeout (liveliness
/// discovery takes a moment after start).
const NO_PLANNER_GRACE_S: f64 = 1.0;

impl Agent {
    /// The image for the planner: augmented (IDs drawn) for the strategies
    /// that ground by ID, the raw frame for the baselines that do not
    /// (llm3-image, vila). None without a frame.
    pub(super) fn image(&self) -> Option<ImageData> {
        if self.external || self.rgb.is_empty() {
            return None;
        }
        let raw = matches!(self.cfg.strategy, Strategy::Llm3Image | Strategy::Vila);
        let rgb = if raw {
            self.rgb.clone()
        } else {
            self.estimator.augmented(&self.rgb)
        };
        let c = self.estimator.camera();
        let bytes = augment::encode(&rgb, c.width, c.height, self.cfg.image).ok()?;
        Some(ImageData {
            encoding: match self.cfg.image {
                Encoding::Jpeg { .. } => ImageEncoding::Jpeg,
                Encoding::Png => ImageEncoding::Png,
            },
            data: Base64Bytes(bytes),
        })
    }

    pub(super) fn send_request(
        &mut self,
        link: &mut dyn PlanLink,
        state: &EnvState,
        reason: Reason,
        disturbances: Vec<Disturbance>,
    ) {
        if self.frozen && reason == Reason::Replan {
            // Plan level: the plan under test has run as far as it goes.
            let success = self.perceived_goal_reached(state);
            self.finish(link, success);
            return;
        }
        let Some(goal) = self.goal.clone() else {
            return;
        };
        // A goal that names a container the scene no longer has (taken
        // away, the operator's new instruction not yet given) cannot be
        // planned: asking would be refused every time. Hold still with
        // nothing asked; the goal change that follows asks again.
        let gone: Vec<&str> = goal
            .assign
            .iter()
            .flat_map(|a| a.values())
            .filter(|c| state.container(c.as_str()).is_none())
            .map(|c| c.as_str())
            .collect();
        if let Some(first) = gone.first() {
            let why = format!(
                "the goal puts objects into {first}, which is not in the scene; \
                 waiting for a new goal"
            );
            if !matches!(self.exec, Exec::Waiting { .. }) || self.pending.is_some() {
                tracing::warn!("{why}");
                self.event(link, EventBody::GoalBlocked { reason: why });
            }
            self.monitor.rebase(state, &goal);
            // A request in flight is dropped (its reply will be ignored);
            // `disturbances` already carries its disturbances (wait_tick
            // merges them), a block before this one its own.
            self.pending = None;
            let (first_reason, mut all) = self.blocked.take().unwrap_or((reason, Vec::new()));
            all.extend(disturbances);
            self.blocked = Some((first_reason, all));
            let t = self.now;
            self.exec = Exec::Waiting {
                since: t,
                next_retry: f64::INFINITY,
                backoff: self.cfg.retry.0,
                warned: true,
            };
            return;
        }
        let disturbances = net(disturbances, state);
        self.seq += 1;
        let image = if link.wants_images() {
            self.image()
        } else {
            None
        };
        let req = PlanRequest {
            v: V1,
            robot: self.cfg.robot.clone(),
            request_id: format!("{}-{}", self.cfg.robot, self.seq),
            seq: self.seq,
            reason,
            disturbances: disturbances.clone(),
            goal: goal.clone(),
            state: state.clone(),
            image,
            done: self.done.clone(),
            strategy: Some(self.cfg.strategy),
            deadline_ms: None,
            failure: self.failure.take(),
            background: false,
            waited_ms: None,
        };
        self.event(
            link,
            EventBody::ReplanRequested {
                request_id: req.request_id.clone(),
                seq: req.seq,
                reason,
                disturbances,
            },
        );
        link.request(&req);
        self.outcome.planner_calls += 1;
        if reason == Reason::Replan {
            self.outcome.replans += 1;
        }
        self.monitor.rebase(state, &goal);
        self.pending = Some(req);
        self.refusals = 0;
        self.planners_seen = link.planners_alive();
        let t = self.now;
        self.exec = Exec::Waiting {
            since: t,
            next_retry: t + self.cfg.retry.0,
            backoff: self.cfg.retry.0,
            warned: false,
        };
    }

    /// A tick while waiting: a disturbance asks again; a reply for the
    /// newest request is adopted; otherwise re-send on the backoff (or at
    /// once when a planner came back) and report `planner_unreachable`.
    pub(super) fn wait_tick(
        &mut self,
        link: &mut dyn PlanLink,
        state: &EnvState,
        disturbances: Vec<Disturbance>,
    ) {
        let Exec::Waiting {
            since,
            mut next_retry,
            mut backoff,
            mut warned,
        } = self.exec
        else {
            return;
        };
        if !disturbances.is_empty() {
            // The world changed while we waited: ask again.
            let (reason, mut all) = match (&self.pending, self.blocked.take()) {
                (Some(p), _) => (Reason::Replan, p.disturbances.clone()),
                (None, Some(b)) => b,
                (None, None) => (Reason::Replan, Vec::new()),
            };
            all.extend(disturbances);
            self.send_request(link, state, reason, all);
            return;
        }
        if self.pending.is_none() {
            // Blocked on the goal (`goal_blocked`): nothing is asked.
            return;
        }
        self.poll(link, state);
        if !self.waiting() {
            return;
        }
        let t = self.now;
        if let Some(not_before) = self.retry_not_before.take() {
            // The planner said when to ask again (a provider limit binds).
            next_retry = next_retry.max(not_before);
            backoff = backoff.max(not_before - t);
        }
        // A planner came (back) up: its queryable did not see what was sent
        // while it was away; ask now instead of at the next backoff step.
        let alive = link.planners_alive();
        let back = matches!((self.planners_seen, alive), (Some(0), Some(n)) if n > 0);
        self.planners_seen = alive;
        // A re-send says how long this request has waited, so that the
        // planner (maybe another instance) queues it by its first send.
        let again = |req: &PlanRequest| PlanRequest {
            waited_ms: Some(((t - since).max(0.0) * 1e3) as u64),
            ..req.clone()
        };
        if back && let Some(req) = &self.pending {
            link.request(&again(req));
            next_retry = t + self.cfg.retry.0;
            backoff = self.cfg.retry.0;
        } else if t >= next_retry
            && let Some(req) = &self.pending
        {
            link.request(&again(req));
            backoff = (backoff * 2.0).min(self.cfg.retry.1);
            next_retry = t + backoff;
        }
        let nobody =
            alive == Some(0) && t - since >= NO_PLANNER_GRACE_S.min(self.cfg.planner_timeout_s);
        if !warned && (t - since >= self.cfg.planner_timeout_s || nobody) {
            let seq = self.seq;
            self.event(
                link,
                EventBody::PlannerUnreachable {
                    seq,
                    waited_ms: ((t - since) * 1e3) as u64,
                },
            );
            warned = true;
        }
        self.exec = Exec::Waiting {
            since,
            next_retry,
            backoff,
            warned,
        };
    }

    /// Takes the link's replies: adopts one for the newest request, reports
    /// older ones, keeps holding after an error (asking again on the backoff).
    fn poll(&mut self, link: &mut dyn PlanLink, state: &EnvState) {
        let reply = loop {
            let Some(reply) = link.poll() else {
                return;
            };
            if reply.seq == self.seq {
                break reply;
            }
            self.event(
                link,
                EventBody::ReplyIgnored {
                    seq: reply.seq,
                    newest_seq: self.seq,
                    status: reply.status,
                },
            );
        };
        self.retry_not_before = None;
        match reply.status {
            ReplyStatus::Ok => {
                self.event(
                    link,
                    EventBody::PlanAdopted {
                        seq: reply.seq,
                        actions: reply.plan.clone(),
                        backend: reply.backend.clone(),
                        latency_ms: reply.latency_ms,
                    },
                );
                let plan = Plan {
                    v: V1,
                    robot: self.cfg.robot.clone(),
                    seq: reply.seq,
                    actions: reply.plan.clone(),
                };
                link.publish(Outbound::Plan(&plan));
                if self.outcome.first_plan_len == 0 {
                    self.outcome.first_plan_len = reply.plan.len() as u32;
                }
                self.pending = None;
                self.plan = reply.plan;
                // The plan starts from the state the request carried: what
                // was still under way then (a place whose release came
                // while the planner thought) is done now.
                let done = self
                    .plan
                    .iter()
                    .take_while(|a| already_done(a, state))
                    .count();
                if done > 0 {
                    tracing::debug!(
                        "plan {}: {:?} already done as perceived; starting after it",
                        reply.seq,
                        &self.plan[..done]
                    );
                    self.plan.drain(..done);
                }
                self.end_looked = false;
                self.parked = false;
                // An empty plan ends at the next tick, after the end look
                // (with the arm out of the camera's way).
                self.exec = Exec::Between { index: 0 };
            }
            ReplyStatus::Superseded => {}
            ReplyStatus::Error => {
                let (code, message, retry_after_ms) = reply
                    .error
                    .map(|e| (e.code, e.message, e.retry_after_ms))
                    .unwrap_or((ErrorCode::Internal, "no detail".into(), None));
                if let Some(ms) = retry_after_ms {
                    // Asking sooner would only be refused again.
                    self.retry_not_before = Some(self.now + ms as f64 / 1e3);
                }
                self.event(
                    link,
                    EventBody::PlanFailed {
                        seq: reply.seq,
                        code,
                        message: message.clone(),
                    },
                );
                tracing::warn!("plan {} failed: {message}", reply.seq);
                // Transient failures (a backend down, a full queue, a
                // deadline) are asked again on the backoff for as long as it
                // takes; a refusal of the request itself ends the episode
                // once it repeats.
                if matches!(
                    code,
                    ErrorCode::InvalidPlan | ErrorCode::Unsupported | ErrorCode::BadRequest
                ) {
                    self.refusals += 1;
                    if self.refusals >= super::MAX_REFUSALS {
                        tracing::error!(
                            "the planner refused request {} {} times ({code}: {message}); giving up",
                            reply.seq,
                            self.refusals
                        );
                        self.finish(link, false);
                    }
                }
            }
        }
    }
}

/// Whether `action`'s effect holds in `state` already: a place's object is
/// in its container and not in the hand. (A pick is never taken as done: the
/// hand closed on its object is not yet a lift — a pick stopped after the
/// grasp is redone from where the arm is.)
fn already_done(action: &proact_protocol::Action, state: &EnvState) -> bool {
    match action {
        proact_protocol::Action::Pick { .. } => false,
        proact_protocol::Action::Place { object, target } => {
            state.gripper.holding != Some(*object)
                && state
                    .object(*object)
                    .is_some_and(|o| o.location.container() == Some(target))
        }
    }
}

/// What changed since the last plan, each change once. An object seen and
/// gone again before any plan took it in (added, then removed while a
/// request was out — a hand passing through, a false detection the tracker
/// dropped) changed nothing the planner needs to hear of, and an addition
/// the state does not hold is refused (contract §4): both go.
fn net(disturbances: Vec<Disturbance>, state: &EnvState) -> Vec<Disturbance> {
    use proact_protocol::DisturbanceKind::{ObjectAdded, ObjectRemoved};
    let transient: Vec<_> = disturbances
        .iter()
        .filter(|d| d.kind == ObjectAdded)
        .filter_map(|d| d.object)
        .filter(|&id| state.object(id).is_none())
        .collect();
    let mut out: Vec<Disturbance> = Vec::with_capacity(disturbances.len());
    for d in disturbances {
        let passing = matches!(d.kind, ObjectAdded | ObjectRemoved)
            && d.object.is_some_and(|id| transient.contains(&id));
        if !passing && !out.contains(&d) {
            out.push(d);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use proact_protocol::{Action, ContainerId, Disturbance, DisturbanceKind, EnvState};

    use super::{already_done, net};

    #[test]
    fn an_object_added_and_gone_before_a_plan_is_no_change() {
        let (added, removed) = (DisturbanceKind::ObjectAdded, DisturbanceKind::ObjectRemoved);
        let s = state(r#""table""#, "null");
        let got = net(
            vec![
                Disturbance::object(added, 9),
                Disturbance::goal_changed(),
                Disturbance::object(removed, 9),
                Disturbance::object(added, 1),
                Disturbance::goal_changed(),
                Disturbance::object(removed, 4),
            ],
            &s,
        );
        assert_eq!(
            got,
            vec![
                Disturbance::goal_changed(),
                Disturbance::object(added, 1),
                Disturbance::object(removed, 4),
            ]
        );
        // What the request then says passes the planner's validation.
        assert!(net(vec![Disturbance::object(added, 9)], &s).is_empty());
    }

    fn state(location: &str, holding: &str) -> EnvState {
        serde_json::from_str(&format!(
            r#"{{"v":1,"robot":"r1","seq":1,"stamp_ms":0,
            "objects":[{{"id":1,"label":"cube","pose":{{"p":[0.5,0.3,0.03],"q":[0,0,0,1]}},
              "location":{location},"confidence":1.0}}],
            "containers":[{{"id":"red_basket","label":"basket","min":[0.4,0.2,0],"max":[0.6,0.4,0.1]}}],
            "gripper":{{"holding":{holding}}}}}"#
        ))
        .expect("a state")
    }

    #[test]
    fn only_a_place_released_where_it_goes_is_already_done() {
        let red = ContainerId::new("red_basket").expect("id");
        let place = Action::Place {
            object: 1,
            target: red.clone(),
        };
        let inside = r#""red_basket""#;
        assert!(already_done(&place, &state(inside, "null")));
        assert!(!already_done(&place, &state(r#""gripper""#, "1")));
        assert!(!already_done(&place, &state(r#""table""#, "null")));
        // The hand closed on its object is not yet a lift.
        assert!(!already_done(
            &Action::Pick { object: 1 },
            &state(r#""gripper""#, "1")
        ));
    }
}
