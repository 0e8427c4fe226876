//! `Stats`: the planner's counters, served by the `{prefix}/planner/stats`
//! queryable.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::ids::InstanceId;
use crate::validate::{Invalid, Path, Validate, finite, text};
use crate::version::V1;

/// Latency percentiles in milliseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Latency {
    pub p50: f64,
    pub p99: f64,
    pub max: f64,
}

impl Latency {
    /// p50, p99 and max of `samples` (nearest rank); `None` when empty.
    pub fn of_samples(mut samples: Vec<f64>) -> Option<Self> {
        if samples.is_empty() {
            return None;
        }
        samples.sort_by(f64::total_cmp);
        let at = |q: f64| samples[((samples.len() - 1) as f64 * q).round() as usize];
        Some(Self {
            p50: at(0.5),
            p99: at(0.99),
            max: samples[samples.len() - 1],
        })
    }
}

/// Counters since the planner instance started.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Stats {
    pub v: V1,
    pub instance: InstanceId,
    /// The configured backend (`builtin`, `openai`, ...).
    pub backend: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
    pub uptime_s: f64,
    /// Requests received, parsed or not.
    pub requests: u64,
    pub replies_ok: u64,
    pub replies_error: u64,
    /// Requests answered `superseded` because a newer one of the robot came.
    pub superseded: u64,
    /// Requests answered from the dedup cache without a backend call.
    pub deduplicated: u64,
    /// Requests refused with `overloaded`.
    pub overloaded: u64,
    /// Requests refused with `bad_request`.
    pub bad_requests: u64,
    /// Backend calls made (including asking again after invalid plans).
    pub backend_calls: u64,
    /// Batches dispatched.
    pub batches: u64,
    /// Requests waiting to be dispatched now.
    pub queued: u32,
    /// Backend calls in flight now.
    pub in_flight: u32,
    /// Distinct robots seen.
    pub robots: u32,
    /// Request-to-reply latency of `ok` replies; null before the first.
    pub latency_ms: Option<Latency>,
    /// This instance's view of its planner pool (absent from planners that
    /// predate pools).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pool: Option<PoolStats>,
    /// The backend's provider limits (absent where it has none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub limits: Option<LimitStats>,
}

/// What the provider limits did: calls that waited, calls refused (a wait
/// past `max_wait_ms`, a spent budget), retries the budget denied, calls
/// waiting now, and dollars spent at the configured prices.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LimitStats {
    pub waits: u64,
    pub refused: u64,
    pub retries_denied: u64,
    pub waiting: u32,
    pub spent_usd: f64,
}

/// A pool instance's view: how many instances it sees live (itself
/// included) and how many robots it declares it serves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PoolStats {
    pub instances: u32,
    pub owned_robots: u32,
}

impl Validate for Stats {
    fn validate_at(&self, at: Path<'_>) -> Result<(), Invalid> {
        text(at.field("backend"), &self.backend, 64, false)?;
        finite(at.field("uptime_s"), self.uptime_s)?;
        if let Some(l) = &self.latency_ms {
            let at = at.field("latency_ms");
            finite(at.field("p50"), l.p50)?;
            finite(at.field("p99"), l.p99)?;
            finite(at.field("max"), l.max)?;
        }
        if let Some(l) = &self.limits {
            finite(at.field("limits").field("spent_usd"), l.spent_usd)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::Latency;

    #[test]
    fn latency_of_samples_is_by_nearest_rank() {
        assert_eq!(Latency::of_samples(vec![]), None);
        let l = Latency::of_samples((1..=100).rev().map(f64::from).collect()).expect("some");
        assert_eq!((l.p50, l.p99, l.max), (51.0, 99.0, 100.0));
    }
}
