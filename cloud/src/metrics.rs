//! The planner's counters: served as `Stats` on `{prefix}/planner/stats` and
//! (later) as Prometheus text on `/metrics`. Shared between tasks: atomics
//! for counters, a small mutex-guarded window for latency percentiles.

use std::collections::{HashSet, VecDeque};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use proact_protocol::{InstanceId, Latency, RobotId, Stats, V1};

/// How many recent latencies the percentiles are computed over.
const LATENCY_WINDOW: usize = 4096;

#[derive(Debug, Default)]
pub struct Counter(AtomicU64);

impl Counter {
    pub fn inc(&self) {
        self.add(1);
    }

    pub fn add(&self, n: u64) {
        self.0.fetch_add(n, Ordering::Relaxed);
    }

    pub fn get(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }

    pub fn set(&self, n: u64) {
        self.0.store(n, Ordering::Relaxed);
    }
}

/// Everything the service counts.
#[derive(Debug)]
pub struct Metrics {
    started: Instant,
    pub requests: Counter,
    pub replies_ok: Counter,
    pub replies_error: Counter,
    pub superseded: Counter,
    pub deduplicated: Counter,
    pub overloaded: Counter,
    pub bad_requests: Counter,
    pub backend_calls: Counter,
    pub batches: Counter,
    pub batched_jobs: Counter,
    /// Gauges, set by the scheduler task.
    pub queued: Counter,
    pub in_flight: Counter,
    latencies: Mutex<VecDeque<f64>>,
    robots: Mutex<HashSet<RobotId>>,
}

impl Default for Metrics {
    fn default() -> Self {
        Self {
            started: Instant::now(),
            requests: Counter::default(),
            replies_ok: Counter::default(),
            replies_error: Counter::default(),
            superseded: Counter::default(),
            deduplicated: Counter::default(),
            overloaded: Counter::default(),
            bad_requests: Counter::default(),
            backend_calls: Counter::default(),
            batches: Counter::default(),
            batched_jobs: Counter::default(),
            queued: Counter::default(),
            in_flight: Counter::default(),
            latencies: Mutex::new(VecDeque::with_capacity(LATENCY_WINDOW)),
            robots: Mutex::new(HashSet::new()),
        }
    }
}

impl Metrics {
    pub fn saw_robot(&self, robot: &RobotId) {
        if let Ok(mut r) = self.robots.lock()
            && !r.contains(robot)
        {
            r.insert(robot.clone());
        }
    }

    /// Records the latency of an `ok` reply.
    pub fn ok_latency(&self, ms: f64) {
        if let Ok(mut l) = self.latencies.lock() {
            if l.len() == LATENCY_WINDOW {
                l.pop_front();
            }
            l.push_back(ms);
        }
    }

    pub fn latency(&self) -> Option<Latency> {
        let mut v: Vec<f64> = self.latencies.lock().ok()?.iter().copied().collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
        Some(Latency {
            p50: at(0.5),
            p99: at(0.99),
            max: v[v.len() - 1],
        })
    }

    pub fn snapshot(&self, instance: &InstanceId, backend: &str, model: Option<&str>) -> Stats {
        let robots = self.robots.lock().map(|r| r.len()).unwrap_or(0);
        Stats {
            v: V1,
            instance: instance.clone(),
            backend: backend.to_owned(),
            model: model.map(str::to_owned),
            uptime_s: self.started.elapsed().as_secs_f64(),
            requests: self.requests.get(),
            replies_ok: self.replies_ok.get(),
            replies_error: self.replies_error.get(),
            superseded: self.superseded.get(),
            deduplicated: self.deduplicated.get(),
            overloaded: self.overloaded.get(),
            bad_requests: self.bad_requests.get(),
            backend_calls: self.backend_calls.get(),
            batches: self.batches.get(),
            queued: u32::try_from(self.queued.get()).unwrap_or(u32::MAX),
            in_flight: u32::try_from(self.in_flight.get()).unwrap_or(u32::MAX),
            robots: u32::try_from(robots).unwrap_or(u32::MAX),
            latency_ms: self.latency(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_over_the_window() {
        let m = Metrics::default();
        assert_eq!(m.latency(), None);
        for i in 1..=100 {
            m.ok_latency(f64::from(i));
        }
        let l = m.latency().expect("some");
        assert_eq!((l.p50, l.p99, l.max), (51.0, 99.0, 100.0));
        for _ in 0..LATENCY_WINDOW {
            m.ok_latency(1.0);
        }
        assert_eq!(m.latency().expect("some").max, 1.0, "old samples age out");
    }
}
