//! The driver task: one loop that owns the scheduler, starts planning jobs
//! on the backend as the scheduler decides, joins identical requests into
//! one flight, answers superseded and expired requests, and counts it all.

use super::*;

/// A job the driver knows about: queued, running, or waiting on a flight.
pub(super) struct Job {
    pub(super) req: PlanRequest,
    pub(super) received: Instant,
    pub(super) reply: oneshot::Sender<PlanReply>,
    pub(super) hash: u64,
    /// The flight this job waits on, once dispatched.
    pub(super) flight: Option<u64>,
}

/// One backend call in progress and the jobs waiting for it.
pub(super) struct Flight {
    pub(super) abort: AbortHandle,
    pub(super) waiters: Vec<JobId>,
    /// The request being planned, kept only when recording.
    pub(super) req: Option<PlanRequest>,
    pub(super) fingerprint: u64,
}

pub(super) struct Done {
    pub(super) hash: u64,
    pub(super) outcome: Outcome,
}

pub(super) struct Driver {
    pub(super) s: Arc<Shared>,
    pub(super) sched: Scheduler,
    pub(super) jobs: HashMap<JobId, Job>,
    pub(super) flights: HashMap<u64, Flight>,
    pub(super) cache: HashMap<u64, (Vec<Action>, Instant)>,
    pub(super) dedup_ttl: Duration,
    pub(super) next_id: JobId,
    pub(super) last_flush: Instant,
    pub(super) done_tx: mpsc::UnboundedSender<Done>,
    pub(super) done_rx: mpsc::UnboundedReceiver<Done>,
}

impl Driver {
    pub(super) fn new(s: Arc<Shared>, limits: Limits, dedup_ttl: Duration) -> Self {
        let (done_tx, done_rx) = mpsc::unbounded_channel();
        Self {
            s,
            sched: Scheduler::new(limits),
            jobs: HashMap::new(),
            flights: HashMap::new(),
            cache: HashMap::new(),
            dedup_ttl,
            next_id: 0,
            last_flush: Instant::now(),
            done_tx,
            done_rx,
        }
    }

    pub(super) async fn run(mut self, mut submit: mpsc::Receiver<Submit>) {
        loop {
            let wake = self.sched.next_wake();
            let decisions = tokio::select! {
                msg = submit.recv() => match msg {
                    Some(m) => self.submit(m),
                    None => break,
                },
                Some(done) = self.done_rx.recv() => self.done(done),
                () = sleep_until(wake) => self.sched.poll(Instant::now()),
            };
            self.apply(decisions);
            self.s.metrics.queued.set(self.sched.queued() as u64);
            self.s.metrics.in_flight.set(self.flights.len() as u64);
        }
    }

    fn submit(&mut self, m: Submit) -> Vec<Decision> {
        let id = self.next_id;
        self.next_id += 1;
        let deadline = m
            .req
            .deadline_ms
            .map(|ms| m.received + Duration::from_millis(ms));
        let ticket = Ticket {
            id,
            robot: m.req.robot.clone(),
            seq: m.req.seq,
            deadline,
            holding: !m.req.background,
            waited: Duration::from_millis(m.req.waited_ms.unwrap_or(0)),
        };
        // The fingerprint serves dedup and the recording; skip it otherwise.
        let hash = if self.dedup_ttl.is_zero() && self.s.recorder.is_none() {
            id
        } else {
            crate::fingerprint::fingerprint(&m.req)
        };
        self.jobs.insert(
            id,
            Job {
                req: m.req,
                received: m.received,
                reply: m.reply,
                hash,
                flight: None,
            },
        );
        self.sched.submit(ticket, Instant::now())
    }

    fn apply(&mut self, decisions: Vec<Decision>) {
        let mut pending = decisions;
        while !pending.is_empty() {
            let mut next = Vec::new();
            for d in pending {
                match d {
                    Decision::Superseded(id) => self.answer_status(id, ReplyStatus::Superseded),
                    Decision::Cancel(id) => {
                        self.leave_flight(id);
                        self.answer_status(id, ReplyStatus::Superseded);
                    }
                    Decision::Overloaded(id) => {
                        self.s.metrics.overloaded.inc();
                        self.answer_error(
                            id,
                            ErrorCode::Overloaded,
                            "the planner's queue is full; try again later".into(),
                        );
                    }
                    Decision::DeadlineExceeded(id) => self.answer_error(
                        id,
                        ErrorCode::DeadlineExceeded,
                        "the request's deadline passed while it was queued".into(),
                    ),
                    Decision::Dispatch(ids) => {
                        self.s.metrics.batches.inc();
                        self.s.metrics.batched_jobs.add(ids.len() as u64);
                        self.s.metrics.batch_size.observe(ids.len() as f64);
                        for id in ids {
                            next.extend(self.start(id));
                        }
                    }
                }
            }
            pending = next;
        }
    }

    /// Starts (or joins, or answers from cache) one dispatched job.
    fn start(&mut self, id: JobId) -> Vec<Decision> {
        let Some(job) = self.jobs.get(&id) else {
            return vec![];
        };
        let hash = job.hash;
        let dedup = !self.dedup_ttl.is_zero();
        if dedup {
            let now = Instant::now();
            self.cache.retain(|_, (_, expires)| *expires > now);
            if let Some((plan, _)) = self.cache.get(&hash) {
                let plan = plan.clone();
                self.s.metrics.deduplicated.inc();
                return self.finish_job(id, Ok(plan), (0, None), None);
            }
            if let Some(f) = self.flights.get_mut(&hash) {
                self.s.metrics.deduplicated.inc();
                f.waiters.push(id);
                if let Some(job) = self.jobs.get_mut(&id) {
                    job.flight = Some(hash);
                }
                return vec![];
            }
        }
        // Not deduplicating: make the flight key unique to this job.
        let key = if dedup {
            hash
        } else {
            hash ^ id.rotate_left(17)
        };
        let req = job.req.clone();
        let remaining = job
            .req
            .deadline_ms
            .map(|ms| Duration::from_millis(ms).saturating_sub(job.received.elapsed()));
        // How long the robot has waited when its calls start: here, and
        // before (a re-sent copy's credited `waited_ms`), so that provider
        // limits serve it by its first ask as the queue did.
        let waited = job.received.elapsed()
            + self
                .sched
                .credit(Duration::from_millis(job.req.waited_ms.unwrap_or(0)));
        let planner = self.s.planner.clone();
        let done = self.done_tx.clone();
        let recorded = self.s.recorder.as_ref().map(|_| req.clone());
        let task = tokio::spawn(async move {
            let outcome = match remaining {
                None => planner.plan_after(&req, waited).await,
                Some(left) => {
                    match tokio::time::timeout(left, planner.plan_after(&req, waited)).await {
                        Ok(o) => o,
                        Err(_) => deadline_outcome(&planner, &req),
                    }
                }
            };
            let _ = done.send(Done { hash: key, outcome });
        });
        self.flights.insert(
            key,
            Flight {
                abort: task.abort_handle(),
                waiters: vec![id],
                req: recorded,
                fingerprint: hash,
            },
        );
        if let Some(job) = self.jobs.get_mut(&id) {
            job.flight = Some(key);
        }
        vec![]
    }

    fn done(&mut self, d: Done) -> Vec<Decision> {
        let Some(flight) = self.flights.remove(&d.hash) else {
            return vec![];
        };
        let attempts = d.outcome.attempts();
        let usage = d.outcome.usage();
        self.s.metrics.called(attempts, usage);
        if let (Some(rec), Some(req)) = (&self.s.recorder, &flight.req) {
            let b = self.s.planner.backend();
            rec.exchange(req, flight.fingerprint, b.name(), b.model(), &d.outcome);
            if self.last_flush.elapsed() >= RECORD_FLUSH {
                rec.flush();
                self.last_flush = Instant::now();
            }
        }
        if let (Ok(plan), false) = (&d.outcome.result, self.dedup_ttl.is_zero()) {
            self.cache
                .insert(d.hash, (plan.clone(), Instant::now() + self.dedup_ttl));
        }
        let mut out = Vec::new();
        for id in flight.waiters {
            out.extend(self.finish_job(
                id,
                d.outcome.result.clone(),
                (attempts, usage),
                d.outcome.retry_after,
            ));
        }
        out
    }

    /// Answers a job that ran (or was answered from the cache) and frees its slot.
    fn finish_job(
        &mut self,
        id: JobId,
        result: Result<Vec<Action>, (ErrorCode, String)>,
        spent: (u32, Option<TokenUsage>),
        retry_after: Option<Duration>,
    ) -> Vec<Decision> {
        let Some(job) = self.jobs.remove(&id) else {
            return vec![];
        };
        let mut reply = planned_reply(&self.s, &job.req, job.received, result, spent);
        if let Some(e) = &mut reply.error {
            e.retry_after_ms = retry_after.map(|d| d.as_millis() as u64);
        }
        let _ = job.reply.send(reply);
        self.sched.finished(&job.req.robot, id, Instant::now())
    }

    /// A cancelled job stops waiting; a flight nobody waits for is aborted.
    fn leave_flight(&mut self, id: JobId) {
        let Some(key) = self.jobs.get(&id).and_then(|j| j.flight) else {
            return;
        };
        if let Some(f) = self.flights.get_mut(&key) {
            f.waiters.retain(|w| *w != id);
            if f.waiters.is_empty() {
                f.abort.abort();
                self.flights.remove(&key);
            }
        }
    }

    fn answer_status(&mut self, id: JobId, status: ReplyStatus) {
        if let Some(job) = self.jobs.remove(&id) {
            if status == ReplyStatus::Superseded {
                self.s.metrics.superseded.inc();
            }
            let mut reply = reply::to(
                job.req.robot.clone(),
                &job.req.request_id,
                job.req.seq,
                answerer(&self.s),
                ms_since(job.received),
            );
            reply.status = status;
            let _ = job.reply.send(reply);
        }
    }

    fn answer_error(&mut self, id: JobId, code: ErrorCode, message: String) {
        if let Some(job) = self.jobs.remove(&id) {
            self.s.metrics.replies_error.inc();
            let reply = error_reply(
                &self.s,
                job.req.robot.clone(),
                &job.req.request_id,
                job.req.seq,
                job.received,
                code,
                message,
            );
            let _ = job.reply.send(reply);
        }
    }
}

fn deadline_outcome(planner: &Planner, req: &PlanRequest) -> Outcome {
    let strategy = req.strategy.unwrap_or_default();
    Outcome {
        strategy,
        prompt: crate::prompt::build(req, strategy),
        exchanges: vec![],
        result: Err((
            ErrorCode::DeadlineExceeded,
            format!(
                "the {} backend did not answer within the request's deadline of {} ms",
                planner.backend().name(),
                req.deadline_ms.unwrap_or_default()
            ),
        )),
        retry_after: None,
    }
}

async fn sleep_until(t: Option<Instant>) {
    match t {
        Some(t) => tokio::time::sleep_until(tokio::time::Instant::from_std(t)).await,
        None => std::future::pending().await,
    }
}
