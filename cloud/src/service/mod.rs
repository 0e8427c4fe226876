//! The planner service on Zenoh: a queryable on `{prefix}/planner/*/plan`, a
//! `stats` queryable, a liveliness token, and the task that drives the
//! [`Scheduler`] and runs the planning jobs it dispatches.
//!
//! ```text
//! query ──► handle_query (decode, check) ──Submit──► driver ──Dispatch──► plan task
//!   ▲                                                  │  ▲                    │
//!   └──────────────── reply (oneshot) ◄────────────────┘  └───── Done ─────────┘
//! ```
//!
//! A malformed query is answered `bad_request` by its own task and never
//! reaches the driver; nothing a client sends can stop the service. An
//! instant backend (the builtin planner: no I/O, ready on the first poll) is
//! planned and answered in Zenoh's queryable callback: there is nothing to
//! batch, supersede or cap when every request completes at once, and the
//! callbacks of different links run in parallel on Zenoh's threads.
//!
//! Identical requests (same state, goal, strategy, history and image; any
//! robot) share one backend call while it runs, and its `ok` answer for
//! `dedup_ttl` afterwards.
//!
//! Layout: this file (start, queries, checks, replies through
//! [`crate::reply`]) and `driver.rs` (the driver task).

use std::collections::HashMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use proact_protocol::{
    Action, ErrorCode, InstanceId, KeySpace, PlanReply, PlanRequest, ReplyStatus, RobotId,
    TokenUsage, decode, encode,
};
use tokio::sync::{mpsc, oneshot};
use tokio::task::{AbortHandle, JoinHandle};
use zenoh::Wait as _;
use zenoh::bytes::Encoding;
use zenoh::query::Query;

use crate::metrics::Metrics;
use crate::planner::{Outcome, Planner};
use crate::pool::PoolView;
use crate::record::PlannerRecorder;
use crate::reply;
use crate::scheduler::{Decision, JobId, Limits, Scheduler, Ticket};

mod driver;

use driver::Driver;

/// How many decoded requests may wait to reach the driver before new ones
/// are refused `overloaded`.
const SUBMIT_CAPACITY: usize = 4096;

/// The retry-after hint of an `overloaded` reply from a full queue.
const FULL_RETRY_AFTER_MS: u64 = 1000;

/// The robot name used in replies to queries that name no valid robot.
const UNKNOWN_ROBOT: &str = "unknown";

/// What the service needs besides the planner.
#[derive(Debug, Clone)]
pub struct ServiceConfig {
    pub keys: KeySpace,
    pub instance: InstanceId,
    pub limits: Limits,
    /// How long an `ok` answer is reused for identical requests; zero turns
    /// deduplication off.
    pub dedup_ttl: Duration,
    /// Where requests, replies and exchanges are recorded, if anywhere.
    pub recorder: Option<Arc<PlannerRecorder>>,
    /// Take part in a planner pool: watch membership and declare owner
    /// tokens for the robots this instance serves ([`crate::pool`]).
    pub pool: bool,
    /// Tasks taking queries off each queryable (at least 1) for backends
    /// that are not instant; with a multi-threaded runtime they decode and
    /// hand requests to the driver in parallel. (An instant backend answers
    /// in Zenoh's callbacks.)
    pub workers: usize,
}

/// A running service. Dropping it does not stop it; call [`shutdown`](Self::shutdown).
#[derive(Debug)]
pub struct ServiceHandle {
    tasks: Vec<JoinHandle<()>>,
    token: zenoh::liveliness::LivelinessToken,
    metrics: Arc<Metrics>,
    pool: Arc<PoolView>,
    /// Callback queryables (an instant backend's), undeclared on shutdown.
    queryables: Vec<zenoh::query::Queryable<()>>,
}

impl ServiceHandle {
    pub fn metrics(&self) -> &Arc<Metrics> {
        &self.metrics
    }

    /// What this instance knows of its pool.
    pub fn pool(&self) -> &Arc<PoolView> {
        &self.pool
    }

    /// Stops serving: queryables undeclared, token withdrawn, jobs aborted.
    /// Returns once the service's tasks are gone, so that what they held
    /// (the recorder, the session's queryables) is released: a recording is
    /// finished when the caller drops its own handle to it.
    pub async fn shutdown(self) {
        for t in &self.tasks {
            t.abort();
        }
        for t in self.tasks {
            // Cancelled (or already ended): either way it no longer runs.
            let _ = t.await;
        }
        for q in self.queryables {
            let _ = q.undeclare().await;
        }
        let _ = self.token.undeclare().await;
    }
}

struct Shared {
    keys: KeySpace,
    instance: InstanceId,
    planner: Planner,
    metrics: Arc<Metrics>,
    recorder: Option<Arc<PlannerRecorder>>,
    pool: Arc<PoolView>,
}

/// How often the recording's current chunk is flushed at most.
const RECORD_FLUSH: Duration = Duration::from_secs(1);

struct Submit {
    req: PlanRequest,
    received: Instant,
    reply: oneshot::Sender<PlanReply>,
}

/// Starts the service on `session`.
pub async fn serve(
    session: &zenoh::Session,
    cfg: ServiceConfig,
    planner: Planner,
) -> Result<ServiceHandle, zenoh::Error> {
    let metrics = Arc::new(Metrics::default());
    let pool = Arc::new(PoolView::default());
    let shared = Arc::new(Shared {
        keys: cfg.keys.clone(),
        instance: cfg.instance.clone(),
        planner,
        metrics: metrics.clone(),
        recorder: cfg.recorder.clone(),
        pool: pool.clone(),
    });
    let stats = session.declare_queryable(cfg.keys.planner_stats()).await?;

    if let Some(l) = shared.planner.backend().limiter() {
        // Provider limits are the pool's; this instance enforces its share.
        l.join_pool(pool.clone());
        let _ = metrics.limiter.set(l.clone());
    }
    let (submit_tx, submit_rx) = mpsc::channel(SUBMIT_CAPACITY);
    let limits = Limits {
        max_concurrency: cfg
            .limits
            .max_concurrency
            .min(shared.planner.backend().max_concurrency()),
        ..cfg.limits
    };
    let driver = Driver::new(shared.clone(), limits, cfg.dedup_ttl);
    let mut tasks = vec![tokio::spawn(driver.run(submit_rx))];

    // Complete: this instance answers every robot, so a `get` with the
    // default target (BestMatching) goes to one planner, not to all of them.
    // Besides the general key, the queries addressed to this instance by
    // the robots it serves in a pool.
    let keys = [
        cfg.keys.planner_plan_queryable(),
        cfg.keys.planner_plan_at_queryable(&cfg.instance),
    ];
    let mut queryables = Vec::new();
    if shared.planner.backend().is_instant() {
        // Microseconds of CPU, no waiting: answered in Zenoh's callback.
        for key in keys {
            let s = shared.clone();
            queryables.push(
                session
                    .declare_queryable(key)
                    .complete(true)
                    .callback(move |q| answer_in_callback(&q, &s))
                    .await?,
            );
        }
    } else {
        for key in keys {
            let queryable = Arc::new(session.declare_queryable(key).complete(true).await?);
            for _ in 0..cfg.workers.max(1) {
                let (s, submit_tx, q) = (shared.clone(), submit_tx.clone(), queryable.clone());
                tasks.push(tokio::spawn(async move {
                    while let Ok(query) = q.recv_async().await {
                        tokio::spawn(handle_query(query, s.clone(), submit_tx.clone()));
                    }
                }));
            }
        }
    }
    // Up only once it can answer: a client that sees the token may ask.
    let token = session
        .liveliness()
        .declare_token(cfg.keys.planner_alive(&cfg.instance))
        .await?;
    if cfg.pool {
        let (session, keys, me, view) = (
            session.clone(),
            cfg.keys.clone(),
            cfg.instance.clone(),
            pool.clone(),
        );
        tasks.push(tokio::spawn(async move {
            if let Err(e) = crate::pool::run(session, keys, me, view).await {
                tracing::error!("the planner pool's membership watch failed: {e}");
            }
        }));
    }
    let s = shared.clone();
    tasks.push(tokio::spawn(async move {
        while let Ok(query) = stats.recv_async().await {
            let p = s.planner.backend();
            let mut snapshot = s.metrics.snapshot(&s.instance, p.name(), p.model());
            snapshot.pool = Some(proact_protocol::PoolStats {
                instances: s.pool.instances(),
                owned_robots: s.pool.owned(),
            });
            match encode(&snapshot) {
                Ok(bytes) => {
                    let sent = query
                        .reply(s.keys.planner_stats(), bytes)
                        .encoding(Encoding::APPLICATION_JSON)
                        .await;
                    if let Err(e) = sent {
                        tracing::warn!("stats reply failed: {e}");
                    }
                }
                Err(e) => tracing::error!("stats do not encode: {e}"),
            }
        }
    }));
    tracing::info!(
        instance = %cfg.instance,
        backend = shared.planner.backend().name(),
        "planner serving {}",
        cfg.keys.planner_plan_queryable()
    );
    Ok(ServiceHandle {
        tasks,
        token,
        metrics,
        pool,
        queryables,
    })
}

/// What the intake made of a query: an answer now, or a request for the
/// driver.
enum Intake {
    Answered(PlanReply),
    Schedule(PlanRequest),
}

/// Decodes and checks one query; a refusal, or an instant backend's plan,
/// is answered at once (no I/O, no waiting: safe in a Zenoh callback).
fn intake(query: &Query, s: &Shared, received: Instant) -> Intake {
    s.metrics.requests.inc();
    let key_robot = s.keys.parse_planner_plan(query.key_expr().as_str());
    match check(query, key_robot.as_ref()) {
        Err((robot, message)) => {
            s.metrics.bad_requests.inc();
            tracing::debug!("bad request on {}: {message}", query.key_expr());
            if let Some(rec) = &s.recorder {
                let payload = query
                    .payload()
                    .map(|p| p.to_bytes().into_owned())
                    .unwrap_or_default();
                rec.rejected(query.key_expr().as_str(), &message, &payload);
            }
            Intake::Answered(error_reply(
                s,
                robot,
                "",
                0,
                received,
                ErrorCode::BadRequest,
                message,
            ))
        }
        Ok(req) if s.planner.backend().is_instant() => {
            // An instant backend (the builtin planner) has nothing to
            // schedule: plan here, with no hop through the driver.
            s.metrics.saw_robot(&req.robot);
            if let Some(rec) = &s.recorder {
                rec.request(&req);
            }
            Intake::Answered(match plan_now(&s.planner, &req) {
                Some(outcome) => {
                    let attempts = outcome.attempts();
                    let usage = outcome.usage();
                    s.metrics.called(attempts, usage);
                    if let Some(rec) = &s.recorder {
                        let b = s.planner.backend();
                        let fp = crate::fingerprint::fingerprint(&req);
                        rec.exchange(&req, fp, b.name(), b.model(), &outcome);
                    }
                    planned_reply(s, &req, received, outcome.result, (attempts, usage))
                }
                None => error_reply(
                    s,
                    req.robot.clone(),
                    &req.request_id,
                    req.seq,
                    received,
                    ErrorCode::Internal,
                    "an instant backend did not answer at once".into(),
                ),
            })
        }
        Ok(req) => {
            s.metrics.saw_robot(&req.robot);
            if let Some(rec) = &s.recorder {
                rec.request(&req);
            }
            Intake::Schedule(req)
        }
    }
}

/// Counts and records `reply`, and the key and bytes it goes out as: the
/// key asked (the general one, or the one addressed to this instance).
fn outgoing(query: &Query, s: &Shared, reply: &PlanReply) -> Option<(String, Vec<u8>)> {
    if let Some(rec) = &s.recorder {
        rec.reply(reply);
    }
    s.metrics.reply_latency.observe(reply.latency_ms / 1e3);
    if let Some(e) = &reply.error {
        s.metrics.error(e.code);
    }
    let key = match s.keys.parse(query.key_expr().as_str()) {
        Some(proact_protocol::Key::PlannerPlanAt { robot, instance }) if robot == reply.robot => {
            s.keys.planner_plan_at(&robot, &instance)
        }
        // Robot "owner" asking instance `instance` (the key also spells
        // robot "plan"'s owner token).
        Some(proact_protocol::Key::PlannerOwner { instance, .. })
            if reply.robot.as_str() == "owner" =>
        {
            s.keys.planner_plan_at(&reply.robot, &instance)
        }
        _ => s.keys.planner_plan(&reply.robot),
    };
    match encode(reply) {
        Ok(bytes) => Some((key, bytes)),
        Err(e) => {
            tracing::error!("a reply does not encode: {e}");
            None
        }
    }
}

/// An instant backend's query, answered in Zenoh's callback: no channel, no
/// task to wake, and Zenoh runs the callbacks of different links in
/// parallel, so the request path uses every core Zenoh's runtime has.
fn answer_in_callback(query: &Query, s: &Shared) {
    let received = Instant::now();
    let Intake::Answered(reply) = intake(query, s, received) else {
        tracing::error!("an instant backend's request reached the scheduler path");
        return;
    };
    if let Some((key, bytes)) = outgoing(query, s, &reply)
        && let Err(e) = query
            .reply(key, bytes)
            .encoding(Encoding::APPLICATION_JSON)
            .wait()
    {
        tracing::warn!("reply to {} failed: {e}", reply.robot);
    }
}

/// Decodes and checks one query, hands it to the driver, and sends the reply.
async fn handle_query(query: Query, s: Arc<Shared>, submit: mpsc::Sender<Submit>) {
    let received = Instant::now();
    let reply = match intake(&query, &s, received) {
        Intake::Answered(reply) => reply,
        Intake::Schedule(req) => {
            let (tx, rx) = oneshot::channel();
            let (robot, id, seq) = (req.robot.clone(), req.request_id.clone(), req.seq);
            match submit.try_send(Submit {
                req,
                received,
                reply: tx,
            }) {
                Ok(()) => match rx.await {
                    Ok(reply) => reply,
                    Err(_) => error_reply(
                        &s,
                        robot,
                        &id,
                        seq,
                        received,
                        ErrorCode::Internal,
                        "the planner stopped before answering".into(),
                    ),
                },
                Err(_) => {
                    s.metrics.overloaded.inc();
                    error_reply(
                        &s,
                        robot,
                        &id,
                        seq,
                        received,
                        ErrorCode::Overloaded,
                        "the planner's intake is full; try again later".into(),
                    )
                }
            }
        }
    };
    if let Some((key, bytes)) = outgoing(&query, &s, &reply)
        && let Err(e) = query
            .reply(key, bytes)
            .encoding(Encoding::APPLICATION_JSON)
            .await
    {
        tracing::warn!("reply to {} failed: {e}", reply.robot);
    }
}

fn unknown_robot() -> RobotId {
    RobotId::new(UNKNOWN_ROBOT).expect("UNKNOWN_ROBOT is a valid robot ID")
}

/// The request in the query, or the robot to answer and why it is refused.
fn check(query: &Query, key_robot: Option<&RobotId>) -> Result<PlanRequest, (RobotId, String)> {
    let robot = key_robot.cloned().unwrap_or_else(unknown_robot);
    let Some(key_robot) = key_robot else {
        return Err((
            robot,
            format!(
                "query key {} is not {{prefix}}/planner/{{robot}}/plan with a valid robot ID",
                query.key_expr()
            ),
        ));
    };
    let Some(payload) = query.payload() else {
        return Err((robot, "the query carries no PlanRequest payload".into()));
    };
    let req: PlanRequest =
        decode(&payload.to_bytes()).map_err(|e| (robot.clone(), e.to_string()))?;
    if req.robot != *key_robot {
        return Err((
            robot,
            format!(
                "PlanRequest.robot is {:?} but the query key names robot {:?}",
                req.robot.as_str(),
                key_robot.as_str()
            ),
        ));
    }
    Ok(req)
}

fn answerer(s: &Shared) -> reply::Answerer<'_> {
    reply::Answerer::of(&s.planner)
}

fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// The reply to a planned request; counts it.
fn planned_reply(
    s: &Shared,
    req: &PlanRequest,
    received: Instant,
    result: Result<Vec<Action>, (ErrorCode, String)>,
    (attempts, usage): (u32, Option<TokenUsage>),
) -> PlanReply {
    match &result {
        Ok(_) => {
            s.metrics.replies_ok.inc();
            s.metrics.ok_latency(ms_since(received));
        }
        Err(_) => s.metrics.replies_error.inc(),
    }
    let mut reply = reply::planned(req, answerer(s), ms_since(received), attempts, result);
    reply.usage = usage;
    reply
}

/// Plans `req` at once if the backend is instant (no I/O): its future is
/// ready on the first poll.
fn plan_now(planner: &Planner, req: &PlanRequest) -> Option<Outcome> {
    if !planner.backend().is_instant() {
        return None;
    }
    let mut cx = std::task::Context::from_waker(std::task::Waker::noop());
    match Future::poll(std::pin::pin!(planner.plan(req)), &mut cx) {
        std::task::Poll::Ready(o) => Some(o),
        std::task::Poll::Pending => None,
    }
}

fn error_reply(
    s: &Shared,
    robot: RobotId,
    request_id: &str,
    seq: u64,
    received: Instant,
    code: ErrorCode,
    message: String,
) -> PlanReply {
    let mut reply = reply::refused(
        robot,
        request_id,
        seq,
        answerer(s),
        ms_since(received),
        code,
        message,
    );
    if code == ErrorCode::Overloaded
        && let Some(e) = &mut reply.error
    {
        // A full queue or intake: the edge waits this long before asking
        // again rather than adding to the crowd.
        e.retry_after_ms = Some(FULL_RETRY_AFTER_MS);
    }
    reply
}
