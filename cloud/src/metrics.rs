//! The planner's counters: served as `Stats` on `{prefix}/planner/stats` and
//! (later) as Prometheus text on `/metrics`. Shared between tasks: atomics
//! for counters, a small mutex-guarded window for latency percentiles.

use std::collections::{BTreeMap, HashSet, VecDeque};
use std::fmt::Write as _;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use proact_protocol::{ErrorCode, InstanceId, Latency, RobotId, Stats, TokenUsage, V1};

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

/// A Prometheus histogram with fixed upper bounds.
#[derive(Debug)]
pub struct Histogram {
    bounds: &'static [f64],
    counts: Vec<AtomicU64>,
    /// Sum in micro-units, so that it fits an atomic integer.
    sum_micros: AtomicU64,
    count: AtomicU64,
}

impl Histogram {
    pub fn new(bounds: &'static [f64]) -> Self {
        Self {
            bounds,
            counts: bounds.iter().map(|_| AtomicU64::new(0)).collect(),
            sum_micros: AtomicU64::new(0),
            count: AtomicU64::new(0),
        }
    }

    pub fn observe(&self, v: f64) {
        if let Some(i) = self.bounds.iter().position(|b| v <= *b) {
            self.counts[i].fetch_add(1, Ordering::Relaxed);
        }
        self.count.fetch_add(1, Ordering::Relaxed);
        self.sum_micros
            .fetch_add((v.max(0.0) * 1e6) as u64, Ordering::Relaxed);
    }

    fn render(&self, out: &mut String, name: &str, labels: &str) {
        use std::fmt::Write as _;
        let mut cumulative = 0;
        for (b, c) in self.bounds.iter().zip(&self.counts) {
            cumulative += c.load(Ordering::Relaxed);
            let _ = writeln!(out, "{name}_bucket{{{labels},le=\"{b}\"}} {cumulative}");
        }
        let count = self.count.load(Ordering::Relaxed);
        let _ = writeln!(out, "{name}_bucket{{{labels},le=\"+Inf\"}} {count}");
        let sum = self.sum_micros.load(Ordering::Relaxed) as f64 / 1e6;
        let _ = writeln!(out, "{name}_sum{{{labels}}} {sum}");
        let _ = writeln!(out, "{name}_count{{{labels}}} {count}");
    }
}

const BATCH_BOUNDS: &[f64] = &[1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0, 256.0];
const LATENCY_BOUNDS: &[f64] = &[
    0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0,
    60.0,
];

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
    /// Tokens providers reported (prompt, answer).
    pub prompt_tokens: Counter,
    pub answer_tokens: Counter,
    pub batches: Counter,
    pub batched_jobs: Counter,
    /// Gauges, set by the scheduler task.
    pub queued: Counter,
    pub in_flight: Counter,
    /// Batch sizes dispatched.
    pub batch_size: Histogram,
    /// Request-to-reply latency of every reply, seconds.
    pub reply_latency: Histogram,
    /// Error replies by code.
    errors: Mutex<BTreeMap<&'static str, u64>>,
    latencies: Mutex<VecDeque<f64>>,
    robots: Mutex<HashSet<RobotId>>,
    /// The backend's provider limits, where it has any.
    pub limiter: std::sync::OnceLock<std::sync::Arc<crate::limits::Limiter>>,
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
            prompt_tokens: Counter::default(),
            answer_tokens: Counter::default(),
            batches: Counter::default(),
            batched_jobs: Counter::default(),
            queued: Counter::default(),
            in_flight: Counter::default(),
            limiter: std::sync::OnceLock::new(),
            batch_size: Histogram::new(BATCH_BOUNDS),
            reply_latency: Histogram::new(LATENCY_BOUNDS),
            errors: Mutex::new(BTreeMap::new()),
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

    /// Counts the backend calls made for one request and the tokens they
    /// reported.
    pub fn called(&self, attempts: u32, usage: Option<TokenUsage>) {
        self.backend_calls.add(u64::from(attempts));
        if let Some(u) = usage {
            self.prompt_tokens.add(u.prompt);
            self.answer_tokens.add(u.answer);
        }
    }

    /// Counts an error reply by its code.
    pub fn error(&self, code: ErrorCode) {
        if let Ok(mut e) = self.errors.lock() {
            *e.entry(code.as_str()).or_default() += 1;
        }
    }

    /// Prometheus text exposition of every metric, labelled with the backend.
    pub fn prometheus(&self, instance: &InstanceId, backend: &str) -> String {
        let labels = format!("instance=\"{instance}\",backend=\"{backend}\"");
        let mut out = String::new();
        let mut counter = |name: &str, help: &str, v: u64| {
            let _ = writeln!(
                out,
                "# HELP {name} {help}\n# TYPE {name} counter\n{name}{{{labels}}} {v}"
            );
        };
        counter(
            "proact_planner_requests_total",
            "Plan queries received, parsed or not.",
            self.requests.get(),
        );
        counter(
            "proact_planner_replies_ok_total",
            "Replies with status ok.",
            self.replies_ok.get(),
        );
        counter(
            "proact_planner_superseded_total",
            "Requests answered superseded.",
            self.superseded.get(),
        );
        counter(
            "proact_planner_deduplicated_total",
            "Requests answered without their own backend call.",
            self.deduplicated.get(),
        );
        counter(
            "proact_planner_backend_calls_total",
            "Completed backend calls.",
            self.backend_calls.get(),
        );
        counter(
            "proact_planner_prompt_tokens_total",
            "Prompt (input) tokens the backend reported.",
            self.prompt_tokens.get(),
        );
        counter(
            "proact_planner_answer_tokens_total",
            "Answer (output) tokens the backend reported.",
            self.answer_tokens.get(),
        );
        counter(
            "proact_planner_batches_total",
            "Batches dispatched.",
            self.batches.get(),
        );
        let _ = writeln!(
            out,
            "# HELP proact_planner_errors_total Error replies by code.\n# TYPE proact_planner_errors_total counter"
        );
        if let Ok(errors) = self.errors.lock() {
            for (code, n) in errors.iter() {
                let _ = writeln!(
                    out,
                    "proact_planner_errors_total{{{labels},code=\"{code}\"}} {n}"
                );
            }
        }
        for (name, help, v) in [
            (
                "proact_planner_queued",
                "Requests waiting for dispatch.",
                self.queued.get(),
            ),
            (
                "proact_planner_in_flight",
                "Backend calls in flight.",
                self.in_flight.get(),
            ),
        ] {
            let _ = writeln!(
                out,
                "# HELP {name} {help}\n# TYPE {name} gauge\n{name}{{{labels}}} {v}"
            );
        }
        let _ = writeln!(
            out,
            "# HELP proact_planner_batch_size Jobs per dispatched batch.\n# TYPE proact_planner_batch_size histogram"
        );
        self.batch_size
            .render(&mut out, "proact_planner_batch_size", &labels);
        let _ = writeln!(
            out,
            "# HELP proact_planner_reply_latency_seconds Query-to-reply latency.\n# TYPE proact_planner_reply_latency_seconds histogram"
        );
        self.reply_latency
            .render(&mut out, "proact_planner_reply_latency_seconds", &labels);
        if let Some(l) = self.limiter.get().map(|l| l.stats()) {
            for (name, kind, help, v) in [
                (
                    "proact_planner_limit_waits_total",
                    "counter",
                    "Backend calls that waited for a provider limit.",
                    l.waits as f64,
                ),
                (
                    "proact_planner_limit_refused_total",
                    "counter",
                    "Backend calls refused by a provider limit or the spend budget.",
                    l.refused as f64,
                ),
                (
                    "proact_planner_retries_denied_total",
                    "counter",
                    "Retries the retry budget did not allow.",
                    l.retries_denied as f64,
                ),
                (
                    "proact_planner_limit_waiting",
                    "gauge",
                    "Backend calls waiting for a provider limit now.",
                    f64::from(l.waiting),
                ),
                (
                    "proact_planner_spend_usd",
                    "gauge",
                    "Dollars spent at the configured prices.",
                    l.spent_usd,
                ),
            ] {
                let _ = writeln!(
                    out,
                    "# HELP {name} {help}\n# TYPE {name} {kind}\n{name}{{{labels}}} {v}"
                );
            }
        }
        out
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
        Latency::of_samples(self.latencies.lock().ok()?.iter().copied().collect())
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
            pool: None,
            limits: self.limiter.get().map(|l| l.stats()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prometheus_text() {
        let m = Metrics::default();
        m.requests.add(3);
        m.error(ErrorCode::BadRequest);
        m.error(ErrorCode::BadRequest);
        m.batch_size.observe(3.0);
        m.reply_latency.observe(0.002);
        let text = m.prometheus(&InstanceId::new("p1").expect("id"), "builtin");
        let l = "instance=\"p1\",backend=\"builtin\"";
        for line in [
            format!("proact_planner_requests_total{{{l}}} 3"),
            format!("proact_planner_errors_total{{{l},code=\"bad_request\"}} 2"),
            format!("proact_planner_batch_size_bucket{{{l},le=\"2\"}} 0"),
            format!("proact_planner_batch_size_bucket{{{l},le=\"4\"}} 1"),
            format!("proact_planner_reply_latency_seconds_bucket{{{l},le=\"0.0025\"}} 1"),
            format!("proact_planner_reply_latency_seconds_count{{{l}}} 1"),
        ] {
            assert!(
                text.lines().any(|x| x == line),
                "missing {line:?} in\n{text}"
            );
        }
    }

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
