//! A backend that answers from a script, after a set latency: the stand-in
//! for a VLM in tests and benchmarks (e.g. "1 s per call, cap C").

use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use crate::backend::{Answer, BackendError, BoxFuture, Completion, Conversation, VlmBackend};

/// What a scripted backend says to one call.
pub type Script = dyn Fn(Conversation<'_>, u64) -> Result<Answer, BackendError> + Send + Sync;

/// Answers each call with `script(conversation, call_index)` after `latency`.
pub struct ScriptedBackend {
    script: Box<Script>,
    latency: Duration,
    max_concurrency: usize,
    calls: AtomicU64,
    model: String,
    seen: Mutex<Vec<String>>,
    limiter: Option<std::sync::Arc<crate::limits::Limiter>>,
}

impl std::fmt::Debug for ScriptedBackend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ScriptedBackend")
            .field("latency", &self.latency)
            .field("calls", &self.calls.load(Ordering::Relaxed))
            .finish_non_exhaustive()
    }
}

impl ScriptedBackend {
    pub fn new(
        latency: Duration,
        max_concurrency: usize,
        script: impl Fn(Conversation<'_>, u64) -> Result<Answer, BackendError> + Send + Sync + 'static,
    ) -> Self {
        Self {
            script: Box::new(script),
            latency,
            max_concurrency,
            calls: AtomicU64::new(0),
            model: "scripted".into(),
            seen: Mutex::new(Vec::new()),
            limiter: None,
        }
    }

    /// Its calls go through `limiter` (provider limits in tests).
    pub fn limited(mut self, limiter: std::sync::Arc<crate::limits::Limiter>) -> Self {
        self.limiter = Some(limiter);
        self
    }

    /// Answers every call with the same text.
    pub fn fixed(latency: Duration, max_concurrency: usize, text: &str) -> Self {
        let text = text.to_owned();
        Self::new(latency, max_concurrency, move |_, _| {
            Ok(Answer::Text(text.clone()))
        })
    }

    /// Answers every call with the optimal plan, after `latency`: a "VLM"
    /// that is always right and takes its time.
    pub fn optimal(latency: Duration, max_concurrency: usize) -> Self {
        Self::new(latency, max_concurrency, |c, _| {
            crate::backend::builtin::answer(c)
        })
    }

    /// Calls made so far.
    pub fn calls(&self) -> u64 {
        self.calls.load(Ordering::Relaxed)
    }

    /// The last user message of every call, in order (for tests).
    pub fn seen(&self) -> Vec<String> {
        self.seen.lock().map(|s| s.clone()).unwrap_or_default()
    }
}

impl VlmBackend for ScriptedBackend {
    fn name(&self) -> &'static str {
        "scripted"
    }

    fn model(&self) -> Option<&str> {
        Some(&self.model)
    }

    fn max_concurrency(&self) -> usize {
        self.max_concurrency
    }

    fn limiter(&self) -> Option<&std::sync::Arc<crate::limits::Limiter>> {
        self.limiter.as_ref()
    }

    fn complete<'a>(
        &'a self,
        c: Conversation<'a>,
    ) -> BoxFuture<'a, Result<Completion, BackendError>> {
        Box::pin(async move {
            let n = self.calls.fetch_add(1, Ordering::Relaxed);
            if let Ok(mut seen) = self.seen.lock() {
                let last = c
                    .turns
                    .last()
                    .map(|t| t.feedback.clone())
                    .unwrap_or_else(|| c.prompt.user.clone());
                seen.push(last);
            }
            if !self.latency.is_zero() {
                tokio::time::sleep(self.latency).await;
            }
            (self.script)(c, n).map(Completion::from)
        })
    }
}
