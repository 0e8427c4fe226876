//! The planner saying no: refusals that end an episode after three, outages
//! that are waited out, and an `overloaded` reply's retry-after honoured.

use proact_edge::agent::{Outbound, PlanLink};
use proact_edge::monitor::MonitorMode;
use proact_protocol::{PlanReply, PlanRequest};

use crate::support::{Instant, config, rig, scenario};

/// A planner that refuses every request with `code`, or fails transiently
/// the first `transient` times and then plans.
struct Refusing {
    code: proact_protocol::ErrorCode,
    transient: usize,
    inner: Instant,
    asked: usize,
}

impl PlanLink for Refusing {
    fn request(&mut self, req: &PlanRequest) {
        self.asked += 1;
        if self.code == proact_protocol::ErrorCode::BackendError && self.asked > self.transient {
            self.inner.request(req);
            return;
        }
        self.inner.replies.push_back(proact_cloud::reply::planned(
            req,
            proact_cloud::reply::Answerer::BUILTIN,
            0.0,
            3,
            Err((self.code, "no valid plan after 3 attempt(s)".into())),
        ));
    }
    fn poll(&mut self) -> Option<PlanReply> {
        self.inner.poll()
    }
    fn publish(&mut self, out: Outbound<'_>) {
        self.inner.publish(out);
    }
}

#[test]
fn the_same_request_refused_three_times_ends_the_episode_but_outages_are_waited_out() {
    use proact_protocol::ErrorCode;
    let s = scenario("S1");
    let mut r = rig(config(MonitorMode::Continuous), &s);
    let mut link = Refusing {
        code: ErrorCode::InvalidPlan,
        transient: 0,
        inner: Instant::default(),
        asked: 0,
    };
    let o = r.run(&mut link);
    assert!(!o.success);
    assert_eq!(link.asked, 3, "asked three times, not until the time limit");
    assert!(o.time_s < 10.0, "{o:?}");
    let kinds: Vec<&str> = link.inner.events.iter().map(|e| e.body.kind()).collect();
    assert_eq!(kinds.iter().filter(|k| **k == "plan_failed").count(), 3);
    assert_eq!(kinds.last(), Some(&"episode_finished"), "{kinds:?}");
    // A backend that is down for a while is waited out (the backoff).
    let mut r = rig(config(MonitorMode::Continuous), &s);
    let mut link = Refusing {
        code: ErrorCode::BackendError,
        transient: 5,
        inner: Instant::default(),
        asked: 0,
    };
    let o = r.run(&mut link);
    assert!(o.success, "{o:?}");
    assert!(link.asked > 5);
}

/// Answers the first request `overloaded` with a retry-after hint, then
/// plans.
struct Busy {
    inner: Instant,
    asked: usize,
    retry_after_ms: u64,
}

impl PlanLink for Busy {
    fn request(&mut self, req: &PlanRequest) {
        self.asked += 1;
        if self.asked > 1 {
            self.inner.request(req);
            return;
        }
        let mut reply = proact_cloud::reply::planned(
            req,
            proact_cloud::reply::Answerer::BUILTIN,
            0.0,
            1,
            Err((
                proact_protocol::ErrorCode::Overloaded,
                "the backend's rate limit binds".into(),
            )),
        );
        if let Some(e) = &mut reply.error {
            e.retry_after_ms = Some(self.retry_after_ms);
        }
        self.inner.replies.push_back(reply);
    }
    fn poll(&mut self) -> Option<PlanReply> {
        self.inner.poll()
    }
    fn publish(&mut self, out: Outbound<'_>) {
        self.inner.publish(out);
    }
}

#[test]
fn an_overloaded_reply_s_retry_after_is_waited_before_asking_again() {
    let s = scenario("S1");
    let mut r = rig(config(MonitorMode::Continuous), &s);
    let mut link = Busy {
        inner: Instant::default(),
        asked: 0,
        retry_after_ms: 3000,
    };
    let o = r.run(&mut link);
    assert!(o.success, "{o:?}");
    let at = |kind: &str| {
        link.inner
            .events
            .iter()
            .find(|e| e.body.kind() == kind)
            .map(|e| e.stamp_ms)
            .unwrap_or_else(|| panic!("no {kind} event"))
    };
    let (failed, adopted) = (at("plan_failed"), at("plan_adopted"));
    // The edge's own backoff would have asked again after 250 ms.
    assert!(
        adopted >= failed + 3000 && adopted < failed + 3500,
        "asked again {} ms after the refusal",
        adopted - failed
    );
    assert_eq!(link.asked, 2, "one refusal, one answer");
}
