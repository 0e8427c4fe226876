//! Provider limits: requests and tokens per minute, a retry budget and a
//! spend budget, honoured by every call a backend makes (each attempt, each
//! HTTP retry), with the waiting calls served by priority.
//!
//! - [`Window`] is the accounting, a plain state machine with the time
//!   passed in (unit-tested with a fake clock).
//! - [`Limiter`] is the async gate on top: a call waits until the window
//!   admits it *and* no call of higher priority waits. Priority: a robot
//!   whose arm holds still for this plan goes before one that does not,
//!   unless that one has waited [`HOLD_LEAD`] longer, so nobody starves;
//!   within a class, the older first — by when its robot first asked
//!   ([`Limiter::admit_asked`]: the planner passes the time a request
//!   queued at the scheduler and the credited `waited_ms` of a re-sent one),
//!   so a call that waited in the queue, or was moved off a dead instance,
//!   is not put behind those that arrived since.
//! - **Shared across a pool**: the configured limits are the provider key's,
//!   for the whole pool; each instance enforces its share, the limit divided
//!   by the live instances it sees ([`crate::pool::PoolView`]). When an
//!   instance dies, the others' shares grow as soon as they see it go.
//!   Requests are not spread by the limits (the pool spreads robots evenly),
//!   so the shares match the load.

use std::collections::{BTreeMap, VecDeque};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use serde::Deserialize;
use tokio::sync::Notify;
use tokio::time::Instant;

use crate::pool::PoolView;

/// How much earlier a non-holding call must have arrived to go before a
/// holding one.
pub const HOLD_LEAD: Duration = Duration::from_secs(10);

/// A retry is always allowed up to this many per window, whatever the
/// ratio (so that a quiet service can still retry).
const MIN_RETRIES: usize = 3;

/// `[planner.limits]`: the provider's published limits for the API key and
/// what the operator will spend. Zero means no limit.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LimitSettings {
    /// Requests per minute (every attempt and retry is one).
    pub rpm: u32,
    /// Tokens per minute: prompt and answer, as reported, else estimated
    /// from the prompt's text and image size (see [`estimate_tokens`]).
    pub tpm: u64,
    /// Retries (HTTP 429/5xx/timeouts) allowed as a fraction of the calls in
    /// the last minute (at least 3 a minute); beyond it a call fails at
    /// once instead of retrying.
    pub retry_budget: f64,
    /// Dollars this instance may spend; past it calls are refused.
    pub spend_usd: f64,
    /// Prices in dollars per million tokens, prompt and answer.
    pub price_prompt_per_mtok: f64,
    pub price_answer_per_mtok: f64,
    /// A call that would wait longer than this for a limit is refused
    /// `overloaded` with a retry-after hint instead of waiting.
    pub max_wait_ms: u64,
    /// The window `rpm` and `tpm` count over: 60000 for the per-minute
    /// limits providers publish (shorter for per-second ones).
    pub window_ms: u64,
}

impl Default for LimitSettings {
    fn default() -> Self {
        Self {
            rpm: 0,
            tpm: 0,
            retry_budget: 0.2,
            spend_usd: 0.0,
            price_prompt_per_mtok: 0.0,
            price_answer_per_mtok: 0.0,
            max_wait_ms: 30_000,
            window_ms: 60_000,
        }
    }
}

impl LimitSettings {
    /// Whether any limit is set (else no limiter is built).
    pub fn any(&self) -> bool {
        self.rpm > 0 || self.tpm > 0 || self.spend_usd > 0.0
    }

    /// The share of a pool-wide limit one of `instances` enforces.
    fn share(limit: u64, instances: u32) -> u64 {
        if limit == 0 {
            0
        } else {
            (limit / u64::from(instances.max(1))).max(1)
        }
    }
}

/// Why a call may not go now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Refusal {
    /// A rate limit binds until this instant.
    Until(Instant),
    /// The spend budget is spent.
    Spent { usd: f64 },
}

/// The sliding-window accounting of one backend's calls.
#[derive(Debug, Default)]
pub struct Window {
    /// (when, tokens) of each admitted call; tokens corrected on settling.
    calls: VecDeque<(Instant, u64)>,
    tokens: u64,
    retries: VecDeque<Instant>,
    spent_usd: f64,
}

impl Window {
    fn prune(&mut self, now: Instant, window: Duration) {
        while let Some((t, tok)) = self.calls.front().copied() {
            if now.saturating_duration_since(t) < window {
                break;
            }
            self.calls.pop_front();
            self.tokens = self.tokens.saturating_sub(tok);
        }
        while let Some(t) = self.retries.front().copied() {
            if now.saturating_duration_since(t) < window {
                break;
            }
            self.retries.pop_front();
        }
    }

    /// Whether a call of `tokens` may go at `now` under `rpm`/`tpm` (this
    /// instance's shares; 0 = none) and the spend budget.
    pub fn check(
        &mut self,
        now: Instant,
        window: Duration,
        (rpm, tpm): (u64, u64),
        tokens: u64,
        spend_usd: f64,
    ) -> Result<(), Refusal> {
        self.prune(now, window);
        if spend_usd > 0.0 && self.spent_usd >= spend_usd {
            return Err(Refusal::Spent {
                usd: self.spent_usd,
            });
        }
        let mut until = None::<Instant>;
        if rpm > 0 && self.calls.len() as u64 >= rpm {
            // The call that frees a slot is the (len - rpm + 1)-th oldest.
            let i = self.calls.len() - rpm as usize;
            until = Some(self.calls[i].0 + window);
        }
        // A call larger than the whole budget goes alone into an empty window.
        let tokens = if tpm > 0 { tokens.min(tpm) } else { tokens };
        if tpm > 0 && self.tokens + tokens > tpm {
            let mut freed = 0;
            let need = self.tokens + tokens - tpm;
            for (t, tok) in &self.calls {
                freed += tok;
                if freed >= need {
                    let u = *t + window;
                    until = Some(until.map_or(u, |x| x.max(u)));
                    break;
                }
            }
        }
        match until {
            Some(u) if u > now => Err(Refusal::Until(u)),
            _ => Ok(()),
        }
    }

    /// Counts an admitted call of `tokens` at `now`.
    pub fn record(&mut self, now: Instant, tokens: u64) {
        self.calls.push_back((now, tokens));
        self.tokens += tokens;
    }

    /// A call admitted at `at` with `estimated` tokens cost `actual`: the
    /// window (if the call is still in it) and the spend learn the real
    /// figure.
    pub fn settle(&mut self, at: Instant, estimated: u64, actual: u64, usd: f64) {
        if let Some(entry) = self
            .calls
            .iter_mut()
            .rev()
            .find(|(t, tok)| *t == at && *tok == estimated)
        {
            entry.1 = actual;
            self.tokens = self.tokens.saturating_sub(estimated) + actual;
        }
        self.spent_usd += usd;
    }

    /// Whether one more retry fits the budget (`ratio` of the calls in the
    /// window, at least `MIN_RETRIES`); counts it if so.
    pub fn retry(&mut self, now: Instant, window: Duration, ratio: f64) -> bool {
        self.prune(now, window);
        let allowed = ((self.calls.len() as f64 * ratio) as usize).max(MIN_RETRIES);
        if self.retries.len() >= allowed {
            return false;
        }
        self.retries.push_back(now);
        true
    }

    pub fn spent_usd(&self) -> f64 {
        self.spent_usd
    }
}

/// A call's place among the waiters: holding robots lead by [`HOLD_LEAD`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
struct Place {
    key: Instant,
    id: u64,
}

/// What a waiting call is told when it may not wait.
#[derive(Debug, Clone, PartialEq)]
pub struct Refused {
    pub message: String,
    /// When to ask again, if a rate limit (not the spend budget) refused it.
    pub retry_after: Option<Duration>,
}

/// Counters for Stats and /metrics.
#[derive(Debug, Default)]
pub struct LimitCounters {
    /// Calls that had to wait for a limit.
    pub waits: AtomicU64,
    /// Calls refused (a wait beyond `max_wait_ms`, a spent budget).
    pub refused: AtomicU64,
    /// Retries the budget did not allow.
    pub retries_denied: AtomicU64,
    /// Calls waiting for a limit now.
    pub waiting: AtomicU64,
}

/// The async gate in front of one backend's calls.
#[derive(Debug)]
pub struct Limiter {
    settings: LimitSettings,
    window: Duration,
    answer_tokens: u32,
    /// The pool this instance belongs to, once the service runs.
    pool: std::sync::OnceLock<Arc<PoolView>>,
    state: Mutex<(Window, BTreeMap<Place, ()>)>,
    changed: Notify,
    next_id: AtomicU64,
    pub counters: LimitCounters,
}

enum Verdict {
    /// Admitted (and counted) at this instant.
    Go(Instant),
    Refuse(Refused),
    /// Admissible, but a call of higher priority waits.
    Turn,
    /// A rate limit binds until then.
    Limit(Instant),
}

/// A call admitted by the limiter; [`Limiter::settle`] it with what it cost.
#[derive(Debug, Clone, Copy)]
pub struct Admitted {
    estimated: u64,
    at: Instant,
}

impl Limiter {
    /// `answer_tokens`: the answer's budget (the provider's `max_tokens`),
    /// counted in each call's estimate.
    pub fn new(settings: LimitSettings, answer_tokens: u32) -> Self {
        Self {
            settings,
            window: Duration::from_millis(settings.window_ms.max(1)),
            answer_tokens,
            pool: std::sync::OnceLock::new(),
            state: Mutex::new((Window::default(), BTreeMap::new())),
            changed: Notify::new(),
            next_id: AtomicU64::new(0),
            counters: LimitCounters::default(),
        }
    }

    /// The tokens a call with `prompt` and the conversation so far is
    /// expected to cost ([`estimate_tokens`]).
    pub fn estimate(&self, prompt: &crate::prompt::Prompt, turns: &[crate::backend::Turn]) -> u64 {
        let chars = prompt.system.len()
            + prompt.user.len()
            + turns
                .iter()
                .map(|t| t.answer.len() + t.feedback.len())
                .sum::<usize>();
        let image = prompt
            .image
            .as_ref()
            .map(|i| image_size(&i.data.0).unwrap_or((640, 480)));
        estimate_tokens(chars, image, self.answer_tokens)
    }

    pub fn settings(&self) -> &LimitSettings {
        &self.settings
    }

    /// Enforce this instance's share of the pool-wide limits from now on.
    pub fn join_pool(&self, pool: Arc<PoolView>) {
        let _ = self.pool.set(pool);
    }

    fn shares(&self) -> (u64, u64) {
        let n = self.pool.get().map_or(1, |p| p.instances());
        (
            LimitSettings::share(u64::from(self.settings.rpm), n),
            LimitSettings::share(self.settings.tpm, n),
        )
    }

    /// Dollars spent so far.
    pub fn spent_usd(&self) -> f64 {
        self.state.lock().map_or(0.0, |s| s.0.spent_usd())
    }

    /// What the limits did so far, for Stats and /metrics.
    pub fn stats(&self) -> proact_protocol::LimitStats {
        let c = &self.counters;
        proact_protocol::LimitStats {
            waits: c.waits.load(Ordering::Relaxed),
            refused: c.refused.load(Ordering::Relaxed),
            retries_denied: c.retries_denied.load(Ordering::Relaxed),
            waiting: u32::try_from(c.waiting.load(Ordering::Relaxed)).unwrap_or(u32::MAX),
            spent_usd: self.spent_usd(),
        }
    }

    /// Waits until a call of `tokens` may go; `holding`: the robot's arm
    /// holds still for this plan. Refused at once when the spend budget is
    /// spent or the wait would pass `max_wait_ms` (or `deadline`).
    pub async fn admit(
        &self,
        tokens: u64,
        holding: bool,
        deadline: Option<Instant>,
    ) -> Result<Admitted, Refused> {
        self.admit_asked(tokens, holding, Instant::now(), deadline)
            .await
    }

    /// [`Self::admit`] for a call whose robot first asked at `asked`
    /// (before now: it waited in the scheduler's queue, or was sent again):
    /// its place among the waiters is by `asked`, not by when it came here.
    /// `max_wait_ms` still counts from now.
    pub async fn admit_asked(
        &self,
        tokens: u64,
        holding: bool,
        asked: Instant,
        deadline: Option<Instant>,
    ) -> Result<Admitted, Refused> {
        let arrived = Instant::now();
        let asked = asked.min(arrived);
        let place = Place {
            key: if holding {
                asked.checked_sub(HOLD_LEAD).unwrap_or(asked)
            } else {
                asked
            },
            id: self.next_id.fetch_add(1, Ordering::Relaxed),
        };
        let max_wait = Duration::from_millis(self.settings.max_wait_ms);
        let give_up = deadline.map_or(arrived + max_wait, |d| d.min(arrived + max_wait));
        if let Ok(mut s) = self.state.lock() {
            s.1.insert(place, ());
        }
        let mut waited = false;
        let result = loop {
            let notified = self.changed.notified();
            let now = Instant::now();
            let verdict = self.verdict(place, tokens, now, give_up);
            match verdict {
                Verdict::Go(at) => {
                    break Ok(Admitted {
                        estimated: tokens,
                        at,
                    });
                }
                Verdict::Refuse(r) => break Err(r),
                Verdict::Turn => notified.await,
                Verdict::Limit(until) => {
                    waited = true;
                    self.counters.waiting.fetch_add(1, Ordering::Relaxed);
                    tokio::select! {
                        () = notified => {}
                        () = tokio::time::sleep_until(until) => {}
                    }
                    self.counters.waiting.fetch_sub(1, Ordering::Relaxed);
                }
            }
        };
        if let Ok(mut s) = self.state.lock() {
            s.1.remove(&place);
        }
        self.changed.notify_waiters();
        if waited {
            self.counters.waits.fetch_add(1, Ordering::Relaxed);
        }
        if result.is_err() {
            self.counters.refused.fetch_add(1, Ordering::Relaxed);
        }
        result
    }

    /// What the call at `place` does now.
    fn verdict(&self, place: Place, tokens: u64, now: Instant, give_up: Instant) -> Verdict {
        let Ok(mut s) = self.state.lock() else {
            return Verdict::Refuse(Refused {
                message: "the limiter's state is poisoned".into(),
                retry_after: None,
            });
        };
        let (rpm, tpm) = self.shares();
        match s.0.check(
            now,
            self.window,
            (rpm, tpm),
            tokens,
            self.settings.spend_usd,
        ) {
            Err(Refusal::Spent { usd }) => Verdict::Refuse(Refused {
                message: format!(
                    "the spend budget of ${:.2} is spent (${usd:.2})",
                    self.settings.spend_usd
                ),
                retry_after: None,
            }),
            Ok(()) if s.1.keys().next() == Some(&place) => {
                s.0.record(now, tokens);
                Verdict::Go(now)
            }
            // Someone ahead goes first; wake when things change.
            Ok(()) => Verdict::Turn,
            Err(Refusal::Until(until)) => {
                // Each call ahead takes one more slot of the window.
                let ahead = s.1.range(..place).count() as u32;
                let per_call = if rpm > 0 {
                    self.window / u32::try_from(rpm).unwrap_or(u32::MAX)
                } else {
                    Duration::ZERO
                };
                let expected = until + per_call * ahead;
                if expected > give_up {
                    let wait = expected.saturating_duration_since(now);
                    Verdict::Refuse(Refused {
                        message: format!(
                            "the backend's rate limit (this instance's share: {} requests and \
                             {} tokens per minute, 0 = none) binds for {:.1} s more",
                            rpm,
                            tpm,
                            wait.as_secs_f64()
                        ),
                        retry_after: Some(wait),
                    })
                } else {
                    Verdict::Limit(until)
                }
            }
        }
    }

    /// An admitted call is done: what it really cost (`None`: the estimate).
    pub fn settle(&self, admitted: Admitted, actual: Option<(u64, u64)>) {
        let (prompt, answer) = actual.unwrap_or((admitted.estimated, 0));
        let usd = (prompt as f64 * self.settings.price_prompt_per_mtok
            + answer as f64 * self.settings.price_answer_per_mtok)
            / 1e6;
        if let Ok(mut s) = self.state.lock() {
            s.0.settle(admitted.at, admitted.estimated, prompt + answer, usd);
        }
        self.changed.notify_waiters();
    }

    /// Whether one more retry is within the retry budget (counted if so).
    pub fn retry(&self) -> bool {
        let ok = self
            .state
            .lock()
            .map(|mut s| {
                s.0.retry(Instant::now(), self.window, self.settings.retry_budget)
            })
            .unwrap_or(false);
        if !ok {
            self.counters.retries_denied.fetch_add(1, Ordering::Relaxed);
        }
        ok
    }
}

/// Tokens a call is expected to cost before the provider says: about four
/// characters of text a token, the image by OpenAI's published rule for
/// high detail (fit within 2048 × 2048, shortest side at most 768, then
/// 170 tokens per 512-pixel tile plus 85), and the answer's `max_tokens`.
pub fn estimate_tokens(text_chars: usize, image: Option<(u32, u32)>, max_answer: u32) -> u64 {
    let text = text_chars.div_ceil(4) as u64;
    let image = image.map_or(0, |(w, h)| {
        let (mut w, mut h) = (f64::from(w.max(1)), f64::from(h.max(1)));
        let fit = (2048.0 / w.max(h)).min(1.0);
        w *= fit;
        h *= fit;
        let short = (768.0 / w.min(h)).min(1.0);
        w *= short;
        h *= short;
        let tiles = (w / 512.0).ceil() * (h / 512.0).ceil();
        85 + 170 * tiles as u64
    });
    text + image + u64::from(max_answer)
}

/// The pixel size of a PNG or JPEG, from its header (no decoding).
pub fn image_size(bytes: &[u8]) -> Option<(u32, u32)> {
    if bytes.len() >= 24 && bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
        let w = u32::from_be_bytes(bytes[16..20].try_into().ok()?);
        let h = u32::from_be_bytes(bytes[20..24].try_into().ok()?);
        return Some((w, h));
    }
    if bytes.starts_with(&[0xff, 0xd8]) {
        let mut i = 2;
        while i + 9 < bytes.len() {
            if bytes[i] != 0xff {
                return None;
            }
            let marker = bytes[i + 1];
            let len = usize::from(u16::from_be_bytes([bytes[i + 2], bytes[i + 3]]));
            // SOF0..SOF15 but DHT (c4), JPG (c8) and DAC (cc).
            if (0xc0..=0xcf).contains(&marker) && ![0xc4, 0xc8, 0xcc].contains(&marker) {
                let h = u32::from(u16::from_be_bytes([bytes[i + 5], bytes[i + 6]]));
                let w = u32::from(u16::from_be_bytes([bytes[i + 7], bytes[i + 8]]));
                return Some((w, h));
            }
            i += 2 + len;
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: Duration = Duration::from_secs(60);

    fn settings(rpm: u32, tpm: u64) -> LimitSettings {
        LimitSettings {
            rpm,
            tpm,
            ..LimitSettings::default()
        }
    }

    #[test]
    fn a_window_admits_rpm_calls_and_names_when_the_next_may_go() {
        let t0 = Instant::now();
        let mut w = Window::default();
        for i in 0..3u64 {
            let now = t0 + Duration::from_secs(i);
            assert_eq!(w.check(now, W, (3, 0), 10, 0.0), Ok(()));
            w.record(now, 10);
        }
        let now = t0 + Duration::from_secs(5);
        // The oldest call leaves the window at t0 + 60 s.
        assert_eq!(
            w.check(now, W, (3, 0), 10, 0.0),
            Err(Refusal::Until(t0 + W))
        );
        assert_eq!(w.check(t0 + W, W, (3, 0), 10, 0.0), Ok(()));
    }

    #[test]
    fn tokens_per_minute_count_the_reported_cost_not_the_estimate() {
        let t0 = Instant::now();
        let mut w = Window::default();
        w.record(t0, 600);
        assert!(w.check(t0, W, (0, 1000), 600, 0.0).is_err());
        // The call cost 200, not the 600 estimated: room for 600 more.
        w.settle(t0, 600, 200, 0.0);
        assert_eq!(w.check(t0, W, (0, 1000), 600, 0.0), Ok(()));
        w.record(t0, 600);
        let later = t0 + Duration::from_secs(1);
        match w.check(later, W, (0, 1000), 600, 0.0) {
            Err(Refusal::Until(t)) => assert_eq!(t, t0 + W),
            other => panic!("{other:?}"),
        }
        // A call bigger than the whole budget goes alone into an empty window.
        assert_eq!(w.check(t0 + W, W, (0, 1000), 5000, 0.0), Ok(()));
    }

    #[test]
    fn the_retry_budget_is_a_share_of_the_calls_with_a_floor() {
        let t0 = Instant::now();
        let mut w = Window::default();
        for _ in 0..MIN_RETRIES {
            assert!(w.retry(t0, W, 0.2));
        }
        assert!(!w.retry(t0, W, 0.2), "past the floor with no calls");
        for _ in 0..30 {
            w.record(t0, 0);
        }
        // 20 % of 30 calls: 6 retries in the window.
        assert!(w.retry(t0, W, 0.2));
        assert!(w.retry(t0, W, 0.2));
        assert!(w.retry(t0, W, 0.2));
        assert!(!w.retry(t0, W, 0.2));
        assert!(w.retry(t0 + W, W, 0.2), "a new window");
    }

    #[test]
    fn a_spent_budget_refuses_every_call() {
        let t0 = Instant::now();
        let mut w = Window::default();
        w.record(t0, 1000);
        w.settle(t0, 1000, 1000, 0.75);
        assert_eq!(w.check(t0, W, (0, 0), 1, 1.0), Ok(()));
        w.record(t0, 1000);
        w.settle(t0, 1000, 1000, 0.30);
        assert!(matches!(
            w.check(t0, W, (0, 0), 1, 1.0),
            Err(Refusal::Spent { usd }) if (usd - 1.05).abs() < 1e-9
        ));
    }

    #[test]
    fn token_estimates_follow_the_image_tiles() {
        // 640 × 480: 2 tiles; 2048 × 2048 fits, shortest side to 768: 4.
        assert_eq!(estimate_tokens(400, Some((640, 480)), 100), 100 + 425 + 100);
        assert_eq!(estimate_tokens(0, Some((2048, 2048)), 0), 85 + 170 * 4);
        assert_eq!(estimate_tokens(7, None, 0), 2);
        let png = [
            0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n', 0, 0, 0, 13, b'I', b'H', b'D', b'R',
            0, 0, 2, 128, 0, 0, 1, 224,
        ];
        assert_eq!(image_size(&png), Some((640, 480)));
        // JPEG: SOI, an APP0 segment, then SOF0 with height 480, width 640.
        let mut jpeg = vec![0xff, 0xd8, 0xff, 0xe0, 0, 4, 0, 0];
        jpeg.extend([0xff, 0xc0, 0, 17, 8, 1, 224, 2, 128, 3, 0, 0, 0]);
        assert_eq!(image_size(&jpeg), Some((640, 480)));
        assert_eq!(image_size(b"not an image at all"), None);
    }

    fn limiter(rpm: u32, window_ms: u64, max_wait_ms: u64) -> Arc<Limiter> {
        Arc::new(Limiter::new(
            LimitSettings {
                window_ms,
                max_wait_ms,
                ..settings(rpm, 0)
            },
            0,
        ))
    }

    /// `n` callers (`holding` each) started in order; the order they were
    /// admitted in and when.
    async fn race(l: &Arc<Limiter>, holding: &[bool]) -> Vec<(usize, Instant)> {
        let order = Arc::new(Mutex::new(Vec::new()));
        let mut tasks = Vec::new();
        for (i, h) in holding.iter().copied().enumerate() {
            let (l, order) = (l.clone(), order.clone());
            tasks.push(tokio::spawn(async move {
                let a = l.admit(10, h, None).await.expect("admitted");
                order.lock().expect("lock").push((i, Instant::now()));
                l.settle(a, None);
            }));
            // Arrival order is the spawn order.
            tokio::task::yield_now().await;
        }
        for t in tasks {
            t.await.expect("joined");
        }
        order.lock().expect("lock").clone()
    }

    #[tokio::test(start_paused = true)]
    async fn holding_robots_go_first_and_the_rate_is_never_exceeded() {
        let l = limiter(2, 1000, 60_000);
        // Fill the window so that everyone below has to wait.
        for _ in 0..2 {
            let a = l.admit(10, true, None).await.expect("room");
            l.settle(a, None);
        }
        let t0 = Instant::now();
        // Three background callers arrive first, then three holding ones.
        let got = race(&l, &[false, false, false, true, true, true]).await;
        let who: Vec<usize> = got.iter().map(|(i, _)| *i).collect();
        assert_eq!(&who[..3], &[3, 4, 5], "holding first: {who:?}");
        assert_eq!(&who[3..], &[0, 1, 2], "then by arrival: {who:?}");
        // Never more than 2 admissions in any 1 s window (the first two at t0-).
        let times: Vec<Instant> = std::iter::repeat_n(t0, 2)
            .chain(got.iter().map(|(_, t)| *t))
            .collect();
        for (i, a) in times.iter().enumerate() {
            let in_window = times[i..]
                .iter()
                .filter(|b| b.duration_since(*a) < Duration::from_secs(1))
                .count();
            assert!(in_window <= 2, "{in_window} calls within 1 s of call {i}");
        }
        assert!(l.counters.waits.load(Ordering::Relaxed) >= 6);
    }

    #[tokio::test(start_paused = true)]
    async fn a_long_waiting_background_call_is_not_starved() {
        let l = limiter(1, 1000, 120_000);
        let a = l.admit(10, true, None).await.expect("room");
        l.settle(a, None);
        let order = Arc::new(Mutex::new(Vec::new()));
        let t0 = Instant::now();
        let call = |name: String, holding: bool| {
            let (l, order) = (l.clone(), order.clone());
            tokio::spawn(async move {
                let a = l.admit(10, holding, None).await.expect("admitted");
                order.lock().expect("lock").push(name);
                l.settle(a, None);
            })
        };
        // A background call waits, and holding calls keep coming twice as
        // fast as the limit lets any through, for 16 s.
        let mut tasks = vec![call("background".into(), false)];
        tokio::task::yield_now().await;
        for i in 0..32u64 {
            tokio::time::sleep(Duration::from_millis(500)).await;
            // Later than HOLD_LEAD (10 s) after the background call.
            let late = Instant::now().duration_since(t0) > Duration::from_secs(10);
            tasks.push(call(format!("holding {i} late {late}"), true));
        }
        for t in tasks {
            t.await.expect("joined");
        }
        let order = order.lock().expect("lock").clone();
        let bg = order
            .iter()
            .position(|n| n == "background")
            .expect("served");
        // Holding calls that arrived within HOLD_LEAD after it went first;
        // none that came later did.
        assert!(
            order[..bg].iter().all(|n| n.ends_with("late false")),
            "served after later holding calls: {order:?}"
        );
        assert!(order[..bg].len() >= 15, "holding ones first: {order:?}");
    }

    #[tokio::test(start_paused = true)]
    async fn a_call_whose_robot_asked_earlier_goes_before_later_arrivals() {
        let l = limiter(1, 1000, 60_000);
        let a = l.admit(10, true, None).await.expect("room");
        l.settle(a, None);
        let order = Arc::new(Mutex::new(Vec::new()));
        let call = |name: &'static str, holding: bool, waited_s: u64| {
            let (l, order) = (l.clone(), order.clone());
            let asked = Instant::now()
                .checked_sub(Duration::from_secs(waited_s))
                .expect("a paused clock starts late enough");
            tokio::spawn(async move {
                let a = l
                    .admit_asked(10, holding, asked, None)
                    .await
                    .expect("admitted");
                order.lock().expect("lock").push(name);
                l.settle(a, None);
            })
        };
        // Two holding calls arrive, then one whose robot asked 3 s ago (moved
        // off a dead instance: 13 s ahead with the holding lead), then a
        // background call that waited 12 s in the queue (more than
        // HOLD_LEAD: before holding calls that just came), then a fresh
        // holding call. By arrival alone the order would be the spawn order.
        let mut tasks = Vec::new();
        for (name, holding, waited) in [
            ("first", true, 0),
            ("second", true, 0),
            ("moved", true, 3),
            ("background, 12 s", false, 12),
            ("fresh", true, 0),
        ] {
            tasks.push(call(name, holding, waited));
            tokio::task::yield_now().await;
        }
        for t in tasks {
            t.await.expect("joined");
        }
        let order = order.lock().expect("lock").clone();
        assert_eq!(
            order,
            vec!["moved", "background, 12 s", "first", "second", "fresh"],
            "by first ask, holding ones {HOLD_LEAD:?} ahead"
        );
    }

    #[tokio::test(start_paused = true)]
    async fn a_wait_beyond_the_limit_is_refused_with_when_to_ask_again() {
        let l = limiter(1, 10_000, 3_000);
        let a = l.admit(10, true, None).await.expect("room");
        l.settle(a, None);
        let refused = l.admit(10, true, None).await.expect_err("a 10 s wait");
        let after = refused.retry_after.expect("a hint");
        assert!(
            after > Duration::from_secs(9) && after <= Duration::from_secs(10),
            "{after:?}"
        );
        assert!(
            refused.message.contains("rate limit"),
            "{}",
            refused.message
        );
        assert_eq!(l.counters.refused.load(Ordering::Relaxed), 1);
    }

    #[tokio::test(start_paused = true)]
    async fn each_instance_of_a_pool_takes_its_share_of_the_limit() {
        let l = limiter(6, 1000, 60_000);
        l.join_pool(Arc::new(PoolView::with_instances(3)));
        let t0 = Instant::now();
        let got = race(&l, &[true; 4]).await;
        // 6 per second for the pool: 2 for this instance, so the 3rd waits.
        assert_eq!(got[1].1, t0);
        assert!(
            got[2].1 >= t0 + Duration::from_secs(1),
            "{:?}",
            got[2].1 - t0
        );
    }
}
