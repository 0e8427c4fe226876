//! The planner in process, as the agent's `PlanLink`: answers block the
//! trial's simulated clock, so they take no simulated time.

use super::*;

/// The planner under test, answering in process.
pub(crate) struct Backend {
    pub(crate) planner: Planner,
    pub(crate) rt: tokio::runtime::Handle,
    /// `planner.record`: every exchange, as the service records them (a
    /// `replay:` backend answers the same requests from it).
    pub(crate) recorder: Option<Arc<proact_cloud::record::PlannerRecorder>>,
}

/// A `PlanLink` that plans each request at once with `planner` (blocking
/// the trial's thread, not its simulated clock).
pub(crate) struct InProcess<'a> {
    pub(crate) backend: &'a Backend,
    pub(crate) replies: VecDeque<PlanReply>,
    /// Backend calls made (attempts, including re-asks after bad answers).
    pub(crate) calls: u32,
    /// Tokens the backend reported over those calls.
    pub(crate) tokens: Option<TokenUsage>,
    /// Whether to answer at all (plan level holds the captured request).
    pub(crate) hold: bool,
    /// Whether requests carry images (when the backend under test reads
    /// them).
    pub(crate) images: bool,
}

impl<'a> InProcess<'a> {
    pub(crate) fn new(backend: &'a Backend) -> Self {
        Self {
            backend,
            replies: VecDeque::new(),
            calls: 0,
            tokens: None,
            hold: false,
            images: backend.planner.backend().reads_prompt(),
        }
    }

    pub(crate) fn answer(&mut self, req: &PlanRequest) -> PlanReply {
        let started = Instant::now();
        let b = self.backend;
        let (mut attempts, mut usage) = (0, None);
        let result = match req.validate() {
            Err(e) => Err((ErrorCode::BadRequest, e.to_string())),
            Ok(()) => {
                let outcome = b.rt.block_on(b.planner.plan(req));
                if let Some(rec) = &b.recorder {
                    let backend = b.planner.backend();
                    let fingerprint = proact_cloud::fingerprint::fingerprint(req);
                    rec.exchange(req, fingerprint, backend.name(), backend.model(), &outcome);
                }
                attempts = outcome.attempts();
                usage = outcome.usage();
                self.calls += attempts;
                self.tokens = TokenUsage::add(self.tokens, usage);
                outcome.result
            }
        };
        let latency_ms = started.elapsed().as_secs_f64() * 1e3;
        let mut reply = proact_cloud::reply::planned(
            req,
            proact_cloud::reply::Answerer::of(&b.planner),
            latency_ms,
            attempts,
            result,
        );
        reply.usage = usage;
        if let Some(rec) = &b.recorder {
            rec.request(req);
            rec.reply(&reply);
        }
        reply
    }
}

impl PlanLink for InProcess<'_> {
    fn request(&mut self, req: &PlanRequest) {
        if self.hold {
            return;
        }
        let reply = self.answer(req);
        self.replies.push_back(reply);
    }
    fn poll(&mut self) -> Option<PlanReply> {
        self.replies.pop_front()
    }
    fn publish(&mut self, _out: Outbound<'_>) {}
    fn wants_images(&self) -> bool {
        self.images
    }
}

/// The builtin planner, answering in process on `rt`.
pub(crate) fn builtin(rt: &tokio::runtime::Runtime) -> Backend {
    Backend {
        planner: Planner::new(
            Arc::new(proact_cloud::backend::builtin::BuiltinBackend),
            1,
            Strategy::Proact,
        ),
        rt: rt.handle().clone(),
        recorder: None,
    }
}
