//! The Zenoh link: the only edge module that touches zenoh or tokio.
//!
//! The synchronous hot loop talks to it through bounded channels and never
//! blocks: plan requests and publications go out through one bounded
//! queue (a full queue drops the message and counts it), replies come back
//! through another. An async task on a tokio runtime does the Zenoh work:
//! `put`s on the robot's keys (contract §2), a `get` per request on
//! `{prefix}/planner/{robot}/plan` — or, in a planner pool, on
//! `{prefix}/planner/{robot}/plan/{instance}` of the instance whose owner
//! token `{prefix}/planner/owner/{robot}/{instance}` is up, falling back to
//! the general key when that query gets no reply — the robot's liveliness
//! token, the goal key, and the planners' liveliness tokens. Which reply to adopt is the loop's decision (newest `seq` only).

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc as std_mpsc;
use std::time::Duration;

use proact_protocol::{KeySpace, PlanReply, PlanRequest, RobotId, decode, encode};
use tokio::sync::mpsc;

use crate::agent::{Outbound, PlanLink};

/// How long one plan `get` waits for its reply.
pub const QUERY_TIMEOUT: Duration = Duration::from_secs(30);

#[derive(Debug)]
enum Out {
    /// A plan request and when the agent handed it over.
    Request(Box<PlanRequest>, std::time::Instant),
    Put {
        key: String,
        bytes: Vec<u8>,
        encoding: &'static str,
    },
}

/// Counters of what did not fit.
#[derive(Debug, Default)]
pub struct LinkStats {
    pub dropped_out: AtomicU64,
    pub dropped_replies: AtomicU64,
    pub bad_replies: AtomicU64,
}

/// The hot loop's end of the link.
#[derive(Debug)]
pub struct ZenohLink {
    keys: KeySpace,
    robot: RobotId,
    out: mpsc::Sender<Out>,
    replies: std_mpsc::Receiver<PlanReply>,
    pub stats: Arc<LinkStats>,
    task: tokio::task::JoinHandle<()>,
    goal: Arc<std::sync::Mutex<Option<proact_protocol::Goal>>>,
    planners: Arc<std::sync::Mutex<std::collections::BTreeSet<String>>>,
    /// Instances whose owner token names this robot, oldest announcement
    /// first. More than one only during a handover (the new owner's token
    /// can arrive before the old one's is withdrawn); the newest is the
    /// assignment in force.
    owners: Arc<std::sync::Mutex<Vec<proact_protocol::InstanceId>>>,
    /// Set by `stop`: planners going away then are the shutdown, not news.
    closing: Arc<std::sync::atomic::AtomicBool>,
}

impl ZenohLink {
    /// Starts the link's task on `rt` with `session`; declares the robot's
    /// liveliness token.
    pub fn spawn(
        rt: &tokio::runtime::Handle,
        session: zenoh::Session,
        keys: KeySpace,
        robot: RobotId,
        capacity: usize,
    ) -> Self {
        let (out_tx, mut out_rx) = mpsc::channel::<Out>(capacity.max(1));
        let (reply_tx, reply_rx) = std_mpsc::sync_channel::<PlanReply>(capacity.max(1));
        let stats = Arc::new(LinkStats::default());
        let plan_key = keys.planner_plan(&robot);
        let alive = keys.alive(&robot);
        let goal_key = keys.goal(&robot);
        let st = stats.clone();
        let goal = Arc::new(std::sync::Mutex::new(None));
        let goal_slot = goal.clone();
        let planners = Arc::new(std::sync::Mutex::new(std::collections::BTreeSet::new()));
        let seen = planners.clone();
        let closing = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let quiet = closing.clone();
        let planner_alive = keys.planner_alive_any();
        let owners = Arc::new(std::sync::Mutex::new(Vec::new()));
        let owner_seen = owners.clone();
        let owners_task = owners.clone();
        let owner_key = keys.planner_owner_any(&robot);
        let (keys_task, robot_task) = (keys.clone(), robot.clone());
        let task = rt.spawn(async move {
            let _token = match session.liveliness().declare_token(alive).await {
                Ok(t) => Some(t),
                Err(e) => {
                    tracing::error!("cannot declare the robot's liveliness token: {e}");
                    None
                }
            };
            // Goals: the latest valid one waits in a slot for the loop.
            let slot = goal_slot.clone();
            let _goals = session
                .declare_subscriber(&goal_key)
                .callback(move |sample| {
                    match decode::<proact_protocol::Goal>(&sample.payload().to_bytes()) {
                        Ok(g) => {
                            if let Ok(mut s) = slot.lock() {
                                *s = Some(g);
                            }
                        }
                        Err(e) => tracing::warn!("goal rejected: {e}"),
                    }
                })
                .await
                .map_err(|e| tracing::error!("cannot subscribe to {goal_key}: {e}"))
                .ok();
            // Planner instances come and go with their liveliness tokens.
            let _planners = session
                .liveliness()
                .declare_subscriber(&planner_alive)
                .history(true)
                .callback(move |sample| {
                    let key = sample.key_expr().as_str().to_owned();
                    let Ok(mut set) = seen.lock() else { return };
                    match sample.kind() {
                        zenoh::sample::SampleKind::Put => {
                            if set.insert(key.clone()) {
                                tracing::info!("planner up: {key}");
                            }
                        }
                        zenoh::sample::SampleKind::Delete => {
                            if set.remove(&key) {
                                if quiet.load(Ordering::Relaxed) {
                                    tracing::debug!("planner gone at shutdown: {key}");
                                } else {
                                    tracing::warn!("planner gone: {key} ({} left)", set.len());
                                }
                            }
                        }
                    }
                })
                .await
                .map_err(|e| tracing::error!("cannot watch {planner_alive}: {e}"))
                .ok();
            // The pool instance serving this robot, by its owner token.
            let k = keys_task.clone();
            let _owners = session
                .liveliness()
                .declare_subscriber(&owner_key)
                .history(true)
                .callback(move |sample| {
                    let Some(proact_protocol::Key::PlannerOwner { instance, .. }) =
                        k.parse(sample.key_expr().as_str())
                    else {
                        return;
                    };
                    let Ok(mut seen) = owner_seen.lock() else {
                        return;
                    };
                    seen.retain(|i| *i != instance);
                    if sample.kind() == zenoh::sample::SampleKind::Put {
                        tracing::debug!("served by planner {instance}");
                        seen.push(instance);
                    }
                })
                .await
                .map_err(|e| tracing::error!("cannot watch {owner_key}: {e}"))
                .ok();
            while let Some(msg) = out_rx.recv().await {
                match msg {
                    Out::Put {
                        key,
                        bytes,
                        encoding,
                    } => {
                        if let Err(e) = session.put(&key, bytes).encoding(encoding).await {
                            tracing::warn!("put {key}: {e}");
                        }
                    }
                    Out::Request(req, handed) => {
                        let bytes = match encode(&*req) {
                            Ok(b) => b,
                            Err(e) => {
                                tracing::error!("plan request not sent: {e}");
                                continue;
                            }
                        };
                        let session = session.clone();
                        let tx = reply_tx.clone();
                        let st = st.clone();
                        let general = plan_key.clone();
                        let (owners, keys, robot) =
                            (owners_task.clone(), keys_task.clone(), robot_task.clone());
                        tokio::spawn(async move {
                            // In a planner pool, the instance whose owner
                            // token names this robot; else (no pool, or not
                            // assigned yet) the general key.
                            let addressed = owners
                                .lock()
                                .ok()
                                .and_then(|o| o.last().cloned())
                                .map(|i| keys.planner_plan_at(&robot, &i));
                            let mut bytes = bytes;
                            if let Some(key) = addressed {
                                if ask(&session, &key, bytes.clone(), &tx, &st).await > 0 {
                                    return;
                                }
                                // Nobody answered there (the instance went
                                // away, or does not know the addressed key
                                // yet): the general key reaches any live one,
                                // told how long the request has waited so
                                // that it queues it by its first send.
                                tracing::debug!("no reply on {key}; asking {general}");
                                let waited = u64::try_from(handed.elapsed().as_millis())
                                    .unwrap_or(u64::MAX)
                                    .saturating_add(req.waited_ms.unwrap_or(0))
                                    .min(PlanRequest::MAX_WAITED_MS);
                                let again = PlanRequest {
                                    waited_ms: Some(waited),
                                    ..*req
                                };
                                match encode(&again) {
                                    Ok(b) => bytes = b,
                                    Err(e) => tracing::warn!("plan request re-encoded: {e}"),
                                }
                            }
                            ask(&session, &general, bytes, &tx, &st).await;
                        });
                    }
                }
            }
        });
        Self {
            keys,
            robot,
            out: out_tx,
            replies: reply_rx,
            stats,
            task,
            goal,
            planners,
            owners,
            closing,
        }
    }

    fn send(&self, msg: Out) {
        if self.out.try_send(msg).is_err() {
            self.stats.dropped_out.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Planner instances whose liveliness tokens are up now.
    pub fn planners_alive(&self) -> usize {
        self.planners.lock().map_or(0, |s| s.len())
    }

    /// The pool instance this robot's queries go to now (its owner token's),
    /// if a pool serves it.
    pub fn planner_owner(&self) -> Option<proact_protocol::InstanceId> {
        self.owners.lock().ok().and_then(|o| o.last().cloned())
    }

    /// Stops the link's task (queued messages are dropped).
    pub fn stop(self) {
        self.closing.store(true, Ordering::Relaxed);
        self.task.abort();
    }
}

/// One plan `get` on `key`; its replies go to the loop. Returns how many
/// replies came (a query nobody answered comes back with none).
async fn ask(
    session: &zenoh::Session,
    key: &str,
    bytes: Vec<u8>,
    tx: &std_mpsc::SyncSender<PlanReply>,
    st: &LinkStats,
) -> usize {
    let replies = match session
        .get(key)
        .payload(bytes)
        .encoding("application/json")
        .timeout(QUERY_TIMEOUT)
        .await
    {
        Ok(r) => r,
        Err(e) => {
            tracing::warn!("get {key}: {e}");
            return 0;
        }
    };
    let mut n = 0;
    while let Ok(reply) = replies.recv_async().await {
        n += 1;
        let Ok(sample) = reply.result() else {
            st.bad_replies.fetch_add(1, Ordering::Relaxed);
            continue;
        };
        match decode::<PlanReply>(&sample.payload().to_bytes()) {
            Ok(r) => {
                if tx.try_send(r).is_err() {
                    st.dropped_replies.fetch_add(1, Ordering::Relaxed);
                }
            }
            Err(e) => {
                st.bad_replies.fetch_add(1, Ordering::Relaxed);
                tracing::warn!("planner reply rejected: {e}");
            }
        }
    }
    n
}

impl PlanLink for ZenohLink {
    fn request(&mut self, req: &PlanRequest) {
        self.send(Out::Request(
            Box::new(req.clone()),
            std::time::Instant::now(),
        ));
    }

    fn poll(&mut self) -> Option<PlanReply> {
        self.replies.try_recv().ok()
    }

    fn goal(&mut self) -> Option<proact_protocol::Goal> {
        self.goal.lock().ok().and_then(|mut g| g.take())
    }

    fn planners_alive(&self) -> Option<usize> {
        Some(ZenohLink::planners_alive(self))
    }

    fn publish(&mut self, out: Outbound<'_>) {
        let (key, bytes, encoding) = match out {
            Outbound::State(s) => (self.keys.state(&self.robot), encode(s), "application/json"),
            Outbound::Event(e) => (self.keys.events(&self.robot), encode(e), "application/json"),
            Outbound::Plan(p) => (self.keys.plan(&self.robot), encode(p), "application/json"),
            Outbound::Image { bytes, mime } => {
                (self.keys.image(&self.robot), Ok(bytes.to_vec()), mime)
            }
        };
        match bytes {
            Ok(bytes) => self.send(Out::Put {
                key,
                bytes,
                encoding,
            }),
            Err(e) => tracing::error!("not published: {e}"),
        }
    }
}
