//! The fleet scheduler's decisions, as a plain state machine: jobs in,
//! decisions out, time passed in. No tasks, no channels, no network, so every
//! rule is unit-tested with a fake clock; `service` drives it.
//!
//! Rules:
//! - **Supersession.** A robot has at most one job queued and one running.
//!   A newer `seq` replaces its queued job (answered `superseded`) and cancels
//!   its running one (answered `superseded`); a job whose `seq` is not newer
//!   than the robot's queued or running one is itself `superseded`.
//! - **Batching, adaptively.** An idle planner (nothing running) dispatches
//!   at once, so a lone replan costs no more than the network round trip.
//!   A busy one lets jobs gather and dispatches them together when the
//!   batching window since the first of them has passed, or as soon as
//!   `max_batch` are waiting; within the window a robot's newer request
//!   replaces its older one before any backend call is spent on it.
//! - **Caps.** At most `max_concurrency` jobs run at once (the smaller of the
//!   global and the backend's cap); the rest wait.
//! - **Fairness.** Robots are served in the order they first asked, except
//!   that a robot holding still for its plan goes before robots that do not
//!   (`PlanRequest.background`) which asked less than
//!   [`crate::limits::HOLD_LEAD`] earlier; a robot whose queued job is
//!   replaced keeps its place, so nobody is starved. A re-sent request
//!   (`PlanRequest.waited_ms`: its robot's planner instance went away, or
//!   it asked again on its backoff) counts from its first send, up to
//!   [`Limits::wait_credit`], not from when this copy arrived.
//! - **Deadlines.** A queued job whose `deadline_ms` passes is answered
//!   `deadline_exceeded`.
//! - **Backpressure.** Beyond `max_queue` queued jobs a new one is answered
//!   `overloaded` rather than queued.

use std::collections::{HashMap, VecDeque};
use std::time::{Duration, Instant};

use proact_protocol::RobotId;

/// The default of [`Limits::wait_credit`]: enough for any failover or
/// backoff, not enough for one robot's claim to put it ahead of a whole busy
/// fleet for long.
pub const DEFAULT_WAIT_CREDIT: Duration = Duration::from_secs(60);

/// Identifies a job for the life of the service.
pub type JobId = u64;

/// What the scheduler needs to know about a job.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Ticket {
    pub id: JobId,
    pub robot: RobotId,
    pub seq: u64,
    pub deadline: Option<Instant>,
    /// The robot's arm holds still until this is answered: it goes before
    /// jobs of robots that do not hold which arrived less than
    /// [`crate::limits::HOLD_LEAD`] earlier.
    pub holding: bool,
    /// How long the robot had already waited for this request when this
    /// copy was sent (`PlanRequest.waited_ms`; zero on a first send).
    pub waited: Duration,
}

/// What the driver must do.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Decision {
    /// Answer this job `superseded` (it was queued, or it arrived stale).
    Superseded(JobId),
    /// Abort this running job and answer it `superseded`.
    Cancel(JobId),
    /// Answer `overloaded`.
    Overloaded(JobId),
    /// Answer `deadline_exceeded`.
    DeadlineExceeded(JobId),
    /// Start planning these jobs.
    Dispatch(Vec<JobId>),
}

/// The scheduler's limits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    pub batch_window: Duration,
    pub max_batch: usize,
    pub max_queue: usize,
    pub max_concurrency: usize,
    /// The most of a re-sent request's `waited_ms` that moves it up the
    /// queue (`planner.scheduler.wait_credit_ms`; zero: queued by arrival).
    pub wait_credit: Duration,
}

#[derive(Debug)]
pub struct Scheduler {
    limits: Limits,
    queued: HashMap<RobotId, Ticket>,
    /// Robots with a queued job, in service order: by arrival, a holding
    /// robot's moved [`crate::limits::HOLD_LEAD`] earlier.
    order: VecDeque<(Instant, RobotId)>,
    running: HashMap<RobotId, Ticket>,
    /// When the oldest queued job of the current batch arrived.
    window_start: Option<Instant>,
}

impl Scheduler {
    pub fn new(limits: Limits) -> Self {
        Self {
            limits: Limits {
                max_batch: limits.max_batch.max(1),
                max_concurrency: limits.max_concurrency.max(1),
                ..limits
            },
            queued: HashMap::new(),
            order: VecDeque::new(),
            running: HashMap::new(),
            window_start: None,
        }
    }

    pub fn queued(&self) -> usize {
        self.queued.len()
    }

    pub fn running(&self) -> usize {
        self.running.len()
    }

    /// How much of a re-sent request's `waited` counts toward its place:
    /// at most [`Limits::wait_credit`].
    pub fn credit(&self, waited: Duration) -> Duration {
        waited.min(self.limits.wait_credit)
    }

    /// A new job arrived at `now`.
    pub fn submit(&mut self, t: Ticket, now: Instant) -> Vec<Decision> {
        let mut out = Vec::new();
        let newest_known = [self.queued.get(&t.robot), self.running.get(&t.robot)]
            .into_iter()
            .flatten()
            .map(|k| k.seq)
            .max();
        if newest_known.is_some_and(|s| s >= t.seq) {
            out.push(Decision::Superseded(t.id));
            return out;
        }
        if let Some(old) = self.running.remove(&t.robot) {
            out.push(Decision::Cancel(old.id));
        }
        if let Some(old) = self.queued.get_mut(&t.robot) {
            out.push(Decision::Superseded(old.id));
            *old = t;
        } else if self.queued.len() >= self.limits.max_queue {
            out.push(Decision::Overloaded(t.id));
            return out;
        } else {
            let asked = now.checked_sub(self.credit(t.waited)).unwrap_or(now);
            let key = if t.holding {
                asked.checked_sub(crate::limits::HOLD_LEAD).unwrap_or(asked)
            } else {
                asked
            };
            let at = self.order.partition_point(|(k, _)| *k <= key);
            self.order.insert(at, (key, t.robot.clone()));
            self.queued.insert(t.robot.clone(), t);
            self.window_start.get_or_insert(now);
        }
        out.extend(self.dispatch(now));
        out
    }

    /// A running job ended (answered, failed or cancelled).
    pub fn finished(&mut self, robot: &RobotId, id: JobId, now: Instant) -> Vec<Decision> {
        if self.running.get(robot).is_some_and(|t| t.id == id) {
            self.running.remove(robot);
        }
        self.dispatch(now).into_iter().collect()
    }

    /// Time passed: expire deadlines, dispatch a batch whose window closed.
    pub fn poll(&mut self, now: Instant) -> Vec<Decision> {
        let mut out = Vec::new();
        let expired: Vec<RobotId> = self
            .queued
            .values()
            .filter(|t| t.deadline.is_some_and(|d| d <= now))
            .map(|t| t.robot.clone())
            .collect();
        for robot in expired {
            if let Some(t) = self.queued.remove(&robot) {
                self.order.retain(|(_, r)| *r != robot);
                out.push(Decision::DeadlineExceeded(t.id));
            }
        }
        if self.queued.is_empty() {
            self.window_start = None;
        }
        out.extend(self.dispatch(now));
        out
    }

    /// When `poll` next has something to do.
    pub fn next_wake(&self) -> Option<Instant> {
        let window = self
            .window_start
            .filter(|_| !self.queued.is_empty() && self.running.len() < self.limits.max_concurrency)
            .map(|w| w + self.limits.batch_window);
        let deadline = self.queued.values().filter_map(|t| t.deadline).min();
        match (window, deadline) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }

    fn dispatch(&mut self, now: Instant) -> Option<Decision> {
        let start = self.window_start?;
        let due = self.running.is_empty()
            || self.queued.len() >= self.limits.max_batch
            || now >= start + self.limits.batch_window;
        let room = self
            .limits
            .max_concurrency
            .saturating_sub(self.running.len());
        if !due || room == 0 {
            return None;
        }
        let mut batch = Vec::new();
        while batch.len() < room.min(self.limits.max_batch) {
            let Some((_, robot)) = self.order.pop_front() else {
                break;
            };
            if let Some(t) = self.queued.remove(&robot) {
                batch.push(t.id);
                self.running.insert(robot, t);
            }
        }
        if self.queued.is_empty() {
            self.window_start = None;
        }
        (!batch.is_empty()).then_some(Decision::Dispatch(batch))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const WINDOW: Duration = Duration::from_millis(20);

    fn limits() -> Limits {
        Limits {
            batch_window: WINDOW,
            max_batch: 4,
            max_queue: 8,
            max_concurrency: 3,
            wait_credit: DEFAULT_WAIT_CREDIT,
        }
    }

    fn t(id: JobId, robot: &str, seq: u64) -> Ticket {
        Ticket {
            id,
            robot: RobotId::new(robot).expect("valid"),
            seq,
            deadline: None,
            holding: false,
            waited: Duration::ZERO,
        }
    }

    fn r(s: &str) -> RobotId {
        RobotId::new(s).expect("valid")
    }

    /// Puts one job of robot "busy" in flight so that later jobs batch.
    fn busy(s: &mut Scheduler, now: Instant) {
        assert_eq!(
            s.submit(t(100, "busy", 1), now),
            vec![Decision::Dispatch(vec![100])]
        );
    }

    #[test]
    fn an_idle_planner_dispatches_at_once() {
        let mut s = Scheduler::new(limits());
        let t0 = Instant::now();
        assert_eq!(
            s.submit(t(1, "a", 1), t0),
            vec![Decision::Dispatch(vec![1])]
        );
        assert_eq!(s.next_wake(), None);
    }

    #[test]
    fn a_busy_planner_batches_within_the_window() {
        let mut s = Scheduler::new(limits());
        let t0 = Instant::now();
        busy(&mut s, t0);
        assert_eq!(s.submit(t(1, "a", 1), t0), vec![]);
        assert_eq!(
            s.submit(t(2, "b", 1), t0 + Duration::from_millis(5)),
            vec![]
        );
        assert_eq!(s.next_wake(), Some(t0 + WINDOW));
        assert_eq!(s.poll(t0 + Duration::from_millis(19)), vec![]);
        assert_eq!(s.poll(t0 + WINDOW), vec![Decision::Dispatch(vec![1, 2])]);
        assert_eq!((s.queued(), s.running()), (0, 3));
        assert_eq!(s.next_wake(), None);
    }

    #[test]
    fn a_full_batch_goes_at_once_within_the_cap() {
        let mut s = Scheduler::new(limits());
        let t0 = Instant::now();
        busy(&mut s, t0);
        for (i, robot) in ["a", "b", "c"].iter().enumerate() {
            assert_eq!(s.submit(t(i as u64, robot, 1), t0), vec![]);
        }
        // The fourth fills the batch; the cap of 3 leaves room for two.
        assert_eq!(
            s.submit(t(3, "d", 1), t0),
            vec![Decision::Dispatch(vec![0, 1])]
        );
        assert_eq!((s.queued(), s.running()), (2, 3));
        // The window passed, but there is no room.
        assert_eq!(s.poll(t0 + WINDOW), vec![]);
        assert_eq!(s.next_wake(), None);
        // Room frees up: the window has passed, so c goes at once.
        assert_eq!(
            s.finished(&r("b"), 1, t0 + WINDOW),
            vec![Decision::Dispatch(vec![2])]
        );
    }

    #[test]
    fn a_newer_seq_supersedes_the_queued_job_and_keeps_the_robots_place() {
        let mut s = Scheduler::new(limits());
        let t0 = Instant::now();
        busy(&mut s, t0);
        s.submit(t(1, "a", 1), t0);
        s.submit(t(2, "b", 1), t0);
        assert_eq!(s.submit(t(3, "a", 2), t0), vec![Decision::Superseded(1)]);
        assert_eq!(s.poll(t0 + WINDOW), vec![Decision::Dispatch(vec![3, 2])]);
    }

    #[test]
    fn a_newer_seq_cancels_the_running_job() {
        let mut s = Scheduler::new(limits());
        let t0 = Instant::now();
        assert_eq!(
            s.submit(t(1, "a", 1), t0),
            vec![Decision::Dispatch(vec![1])]
        );
        let t1 = t0 + 2 * WINDOW;
        // Cancelling leaves the planner idle, so the newer job goes at once.
        assert_eq!(
            s.submit(t(2, "a", 2), t1),
            vec![Decision::Cancel(1), Decision::Dispatch(vec![2])]
        );
        // The cancelled job reporting back changes nothing.
        assert_eq!(s.finished(&r("a"), 1, t1 + WINDOW), vec![]);
        assert_eq!(s.running(), 1);
    }

    #[test]
    fn stale_and_repeated_seqs_are_superseded() {
        let mut s = Scheduler::new(limits());
        let t0 = Instant::now();
        busy(&mut s, t0);
        s.submit(t(1, "a", 5), t0);
        assert_eq!(s.submit(t(2, "a", 4), t0), vec![Decision::Superseded(2)]);
        assert_eq!(s.submit(t(3, "a", 5), t0), vec![Decision::Superseded(3)]);
        s.poll(t0 + WINDOW);
        assert_eq!(
            s.submit(t(4, "a", 5), t0 + WINDOW),
            vec![Decision::Superseded(4)]
        );
    }

    #[test]
    fn backpressure_refuses_beyond_the_queue_bound() {
        let mut s = Scheduler::new(Limits {
            max_queue: 2,
            max_batch: 100,
            ..limits()
        });
        let t0 = Instant::now();
        busy(&mut s, t0);
        assert_eq!(s.submit(t(1, "a", 1), t0), vec![]);
        assert_eq!(s.submit(t(2, "b", 1), t0), vec![]);
        assert_eq!(s.submit(t(3, "c", 1), t0), vec![Decision::Overloaded(3)]);
        // Replacing a queued job is not growth.
        assert_eq!(s.submit(t(4, "a", 2), t0), vec![Decision::Superseded(1)]);
    }

    #[test]
    fn deadlines_expire_in_the_queue() {
        let mut s = Scheduler::new(Limits {
            max_concurrency: 1,
            ..limits()
        });
        let t0 = Instant::now();
        assert_eq!(
            s.submit(t(1, "a", 1), t0),
            vec![Decision::Dispatch(vec![1])]
        );
        let mut late = t(2, "b", 1);
        late.deadline = Some(t0 + Duration::from_millis(50));
        s.submit(late, t0);
        // b cannot run (cap 1); its deadline is the next wake.
        assert_eq!(s.next_wake(), Some(t0 + Duration::from_millis(50)));
        assert_eq!(
            s.poll(t0 + Duration::from_millis(50)),
            vec![Decision::DeadlineExceeded(2)]
        );
        assert_eq!(s.queued(), 0);
    }

    #[test]
    fn robots_are_served_in_arrival_order_under_a_cap() {
        let mut s = Scheduler::new(Limits {
            max_concurrency: 1,
            max_batch: 10,
            ..limits()
        });
        let t0 = Instant::now();
        let mut first = Vec::new();
        for (i, robot) in ["a", "b", "c"].iter().enumerate() {
            first.extend(s.submit(t(i as u64, robot, 1), t0));
        }
        let now = t0 + WINDOW;
        assert_eq!(first, vec![Decision::Dispatch(vec![0])]);
        assert_eq!(
            s.finished(&r("a"), 0, now),
            vec![Decision::Dispatch(vec![1])]
        );
        // A chatty robot comes straight back; it queues behind c.
        assert_eq!(s.submit(t(10, "a", 2), now), vec![]);
        assert_eq!(
            s.finished(&r("b"), 1, now),
            vec![Decision::Dispatch(vec![2])]
        );
        assert_eq!(
            s.finished(&r("c"), 2, now),
            vec![Decision::Dispatch(vec![10])]
        );
    }

    #[test]
    fn a_holding_robot_goes_before_robots_planning_ahead_but_not_forever() {
        let mut s = Scheduler::new(Limits {
            max_concurrency: 1,
            max_batch: 10,
            ..limits()
        });
        let t0 = Instant::now();
        let bg = |id, robot: &str| Ticket {
            holding: false,
            ..t(id, robot, 1)
        };
        let hold = |id, robot: &str| Ticket {
            holding: true,
            ..t(id, robot, 1)
        };
        assert_eq!(
            s.submit(bg(0, "busy"), t0),
            vec![Decision::Dispatch(vec![0])]
        );
        // Two robots planning ahead queue; then one holding still comes.
        let _ = (s.submit(bg(1, "a"), t0), s.submit(bg(2, "b"), t0));
        let t1 = t0 + Duration::from_secs(1);
        assert_eq!(s.submit(hold(3, "h"), t1), vec![]);
        assert_eq!(
            s.finished(&r("busy"), 0, t1),
            vec![Decision::Dispatch(vec![3])],
            "the holding robot first"
        );
        // One holding still long after a robot planning ahead queued
        // (beyond HOLD_LEAD) waits its turn: nobody starves.
        let late = t0 + crate::limits::HOLD_LEAD + Duration::from_secs(5);
        assert_eq!(s.submit(hold(4, "h2"), late), vec![]);
        assert_eq!(
            s.finished(&r("h"), 3, late),
            vec![Decision::Dispatch(vec![1])]
        );
        assert_eq!(
            s.finished(&r("a"), 1, late),
            vec![Decision::Dispatch(vec![2])]
        );
        assert_eq!(
            s.finished(&r("b"), 2, late),
            vec![Decision::Dispatch(vec![4])]
        );
    }

    #[test]
    fn a_request_sent_again_queues_by_its_first_send_up_to_the_credit() {
        let mut s = Scheduler::new(Limits {
            max_concurrency: 1,
            max_batch: 10,
            ..limits()
        });
        let t0 = Instant::now() + Duration::from_secs(600);
        let hold = |id, robot: &str, waited_s: u64| Ticket {
            holding: true,
            waited: Duration::from_secs(waited_s),
            ..t(id, robot, 1)
        };
        assert_eq!(
            s.submit(hold(0, "busy", 0), t0),
            vec![Decision::Dispatch(vec![0])]
        );
        // Two robots queue; then, 1 s later, a robot whose instance died
        // after it had waited 3 s sends its request here.
        let _ = (s.submit(hold(1, "a", 0), t0), s.submit(hold(2, "b", 0), t0));
        let t1 = t0 + Duration::from_secs(1);
        assert_eq!(s.submit(hold(3, "moved", 3), t1), vec![]);
        // A claim beyond the credit counts as the credit only: one that
        // says it waited an hour goes after one that waited the credit
        // and a second longer.
        let credit = DEFAULT_WAIT_CREDIT.as_secs();
        let _ = s.submit(hold(4, "hour", 3600), t1);
        let _ = s.submit(hold(5, "credit", credit + 1), t1 + Duration::from_secs(1));
        let mut order = Vec::new();
        let mut running = (r("busy"), 0);
        let robots = ["", "a", "b", "moved", "hour", "credit"];
        for _ in 0..5 {
            let d = s.finished(&running.0, running.1, t1);
            let [Decision::Dispatch(ids)] = d.as_slice() else {
                panic!("one dispatch: {d:?}");
            };
            let id = ids[0];
            order.push(robots[id as usize]);
            running = (r(robots[id as usize]), id);
        }
        assert_eq!(order, ["hour", "credit", "moved", "a", "b"], "{order:?}");
        // With no credit (`planner.scheduler.wait_credit_ms = 0`), by arrival.
        let mut s = Scheduler::new(Limits {
            max_concurrency: 1,
            wait_credit: Duration::ZERO,
            ..limits()
        });
        let _ = s.submit(hold(0, "busy", 0), t0);
        let _ = s.submit(hold(1, "a", 0), t0);
        let _ = s.submit(hold(3, "moved", 3), t1);
        assert_eq!(
            s.finished(&r("busy"), 0, t1),
            vec![Decision::Dispatch(vec![1])]
        );
    }
}
