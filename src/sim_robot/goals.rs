//! The bookkeeping every action server of the simulated robot shares, as
//! rclcpp_action's server keeps it: one goal executing at a time (a new
//! one preempts it), results kept for goals that ended, result requests
//! answered when their goal ends, cancel requests answered with the ROS 2
//! return codes, and the status array.

use std::collections::VecDeque;

use proact_ros2::msg::{
    CancelGoalResponse, GetResultResponse, GoalInfo, GoalStatusArray, Payload, Time, Uuid, cancel,
    status,
};
use proact_ros2::node::Responder;

/// How many ended goals keep their results for late result requests.
const KEEP_ENDED: usize = 32;

/// One action server's goals.
#[derive(Debug)]
pub struct Goals<R> {
    /// The executing goal.
    active: Option<GoalInfo>,
    /// Ended goals: id, terminal status, result (newest last).
    ended: VecDeque<(GoalInfo, i8, R)>,
    /// Result requests for goals that have not ended.
    waiting: Vec<(Uuid, Responder)>,
}

impl<R> Default for Goals<R> {
    fn default() -> Self {
        Self {
            active: None,
            ended: VecDeque::new(),
            waiting: Vec::new(),
        }
    }
}

/// What a cancel request asked of the executing goal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cancelled {
    /// The executing goal is to stop now (it was named, or all were).
    Active(Uuid),
    /// Nothing executing was named.
    None,
}

impl<R: Payload + Clone + Default> Goals<R> {
    /// The executing goal's ID.
    pub fn active(&self) -> Option<Uuid> {
        self.active.map(|g| g.goal_id)
    }

    /// `id` starts executing; returns the goal it preempts.
    pub fn accept(&mut self, id: Uuid) -> Option<Uuid> {
        let old = self.active();
        self.active = Some(GoalInfo {
            goal_id: id,
            stamp: Time::now(),
        });
        old
    }

    /// Goal `id` ended with `status` and `result`: waiting result requests
    /// are answered.
    pub fn end(&mut self, id: Uuid, st: i8, result: R) {
        let info = match self.active {
            Some(g) if g.goal_id == id => {
                self.active = None;
                g
            }
            _ => GoalInfo {
                goal_id: id,
                stamp: Time::now(),
            },
        };
        let mut k = 0;
        while k < self.waiting.len() {
            if self.waiting[k].0 == id {
                let (_, reply) = self.waiting.swap_remove(k);
                reply.send(&GetResultResponse {
                    status: st,
                    result: result.clone(),
                });
            } else {
                k += 1;
            }
        }
        self.ended.push_back((info, st, result));
        while self.ended.len() > KEEP_ENDED {
            self.ended.pop_front();
        }
    }

    /// A result request: answered now if the goal ended, when it ends if it
    /// is executing, with status UNKNOWN if the server never heard of it.
    pub fn result(&mut self, id: Uuid, reply: Responder) {
        if let Some((_, st, r)) = self.ended.iter().rev().find(|(g, _, _)| g.goal_id == id) {
            reply.send(&GetResultResponse {
                status: *st,
                result: r.clone(),
            });
        } else if self.active() == Some(id) {
            self.waiting.push((id, reply));
        } else {
            reply.send(&GetResultResponse {
                status: status::UNKNOWN,
                result: R::default(),
            });
        }
    }

    /// A cancel request (`goal_id` all zeros and stamp zero: every goal),
    /// answered with the ROS 2 return codes.
    pub fn cancel(&mut self, info: GoalInfo, reply: Responder) -> Cancelled {
        let all = info.goal_id == Uuid::default() && info.stamp == Time::default();
        match self.active {
            Some(g) if all || g.goal_id == info.goal_id => {
                reply.send(&CancelGoalResponse {
                    return_code: cancel::ERROR_NONE,
                    goals_canceling: vec![g],
                });
                Cancelled::Active(g.goal_id)
            }
            _ => {
                let ended = self.ended.iter().any(|(g, _, _)| g.goal_id == info.goal_id);
                reply.send(&CancelGoalResponse {
                    return_code: if all {
                        cancel::ERROR_NONE
                    } else if ended {
                        cancel::ERROR_GOAL_TERMINATED
                    } else {
                        cancel::ERROR_UNKNOWN_GOAL_ID
                    },
                    goals_canceling: Vec::new(),
                });
                Cancelled::None
            }
        }
    }

    /// The status array: the executing goal and the ended ones kept.
    pub fn status(&self) -> GoalStatusArray {
        let mut list: Vec<(GoalInfo, i8)> = self.ended.iter().map(|(g, s, _)| (*g, *s)).collect();
        if let Some(g) = self.active {
            list.push((g, status::EXECUTING));
        }
        GoalStatusArray { status_list: list }
    }
}
