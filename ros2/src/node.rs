//! A ROS 2 node on a Zenoh session, the way rmw_zenoh maps one: a
//! liveliness token for the node and one for each publisher, subscription,
//! service server and client (so `ros2 node list` and `ros2 topic list`
//! see it); topics as Zenoh publications on the typed data keys, each
//! sample with the 33-byte attachment; services as queryables answered
//! with the request's sequence number and client GID; actions as their
//! three services (`_action/send_goal`, `_action/cancel_goal`,
//! `_action/get_result`) and the `_action/status` topic.
//!
//! Transient-local topics (`/tf_static`, [`Qos::LATCHED`]) are what
//! rmw_zenoh makes them: an advanced publisher with a cache of `depth`
//! samples that late subscribers can query, and an advanced subscriber
//! that queries the history of every publisher it detects — also those
//! that published before it joined (zenoh-ext). The cache is ordered by
//! sequence numbers, so the session needs no timestamping.
//!
//! Everything here is synchronous and never waits on the network: queries
//! answer through callbacks, servers queue requests for their owner to
//! poll. Callbacks run on Zenoh's threads and must be short.

use std::marker::PhantomData;
use std::sync::atomic::{AtomicI64, AtomicU32, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use zenoh::Wait;
use zenoh::liveliness::LivelinessToken;
use zenoh::qos::CongestionControl;
use zenoh::query::{ConsolidationMode, Query, QueryTarget};
use zenoh::{Session, pubsub};
use zenoh_ext::{
    AdvancedPublisher, AdvancedPublisherBuilderExt, AdvancedSubscriber,
    AdvancedSubscriberBuilderExt, CacheConfig, HistoryConfig, MissDetectionConfig,
};

use crate::cdr::CdrError;
use crate::keys::{
    self, Attachment, Durability, EntityKind, HashMode, Mapping, NodeName, Qos, TopicPart, gid_of,
    now_ns,
};
use crate::msg::{
    Action, CancelGoalRequest, CancelGoalResponse, GetResultRequest, GetResultResponse, GoalInfo,
    GoalStatusArray, Message, Payload, SendGoalRequest, SendGoalResponse, Uuid, decode, encode,
};

/// A Zenoh call that failed.
#[derive(Debug, Clone, thiserror::Error)]
#[error("zenoh: {0}")]
pub struct Ros2Error(pub String);

fn zerr(e: impl std::fmt::Display) -> Ros2Error {
    Ros2Error(e.to_string())
}

/// Where a node sits in the ROS graph.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeConfig {
    pub domain: u32,
    pub name: String,
    /// `/` for the root namespace.
    pub namespace: String,
    pub hash: HashMode,
    pub mapping: Mapping,
}

impl Default for NodeConfig {
    /// Domain 0, the root namespace, RIHS01 hashes, rmw_zenoh keys.
    fn default() -> Self {
        Self {
            domain: 0,
            name: "proact".into(),
            namespace: "/".into(),
            hash: HashMode::Rihs01,
            mapping: Mapping::RmwZenoh,
        }
    }
}

/// One ROS 2 node on a Zenoh session.
pub struct Node {
    session: Session,
    cfg: NodeConfig,
    ident: NodeName,
    next_id: AtomicU32,
    _token: Option<LivelinessToken>,
}

impl std::fmt::Debug for Node {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Node")
            .field("ident", &self.ident)
            .finish_non_exhaustive()
    }
}

impl Node {
    /// Declares the node (its liveliness token) on `session`.
    pub fn new(session: &Session, cfg: NodeConfig) -> Result<Arc<Node>, Ros2Error> {
        let ident = NodeName {
            domain: cfg.domain,
            zid: session.zid().to_string(),
            node_id: 0,
            namespace: cfg.namespace.clone(),
            name: cfg.name.clone(),
            enclave: "/".into(),
        };
        let mut node = Node {
            session: session.clone(),
            cfg,
            ident,
            next_id: AtomicU32::new(1),
            _token: None,
        };
        node._token = node.token(0, EntityKind::Node, None)?;
        Ok(Arc::new(node))
    }

    pub fn config(&self) -> &NodeConfig {
        &self.cfg
    }

    pub fn session(&self) -> &Session {
        &self.session
    }

    fn token(
        &self,
        id: u32,
        kind: EntityKind,
        topic: Option<TopicPart<'_>>,
    ) -> Result<Option<LivelinessToken>, Ros2Error> {
        if self.cfg.mapping == Mapping::Bridge {
            return Ok(None);
        }
        let key = keys::liveliness(&self.ident, id, kind, topic);
        self.session
            .liveliness()
            .declare_token(key)
            .wait()
            .map(Some)
            .map_err(zerr)
    }

    /// An entity: its id, GID and token.
    fn entity(
        &self,
        kind: EntityKind,
        name: &str,
        ros_type: &str,
        qos: Qos,
    ) -> Result<(u32, [u8; 16], Option<LivelinessToken>), Ros2Error> {
        let id = self.next_id.fetch_add(1, Ordering::Relaxed);
        let part = TopicPart {
            name,
            ros_type,
            hash: self.cfg.hash,
            qos,
        };
        let gid = gid_of(&keys::liveliness(&self.ident, id, kind, Some(part)));
        let token = self.token(id, kind, Some(part))?;
        Ok((id, gid, token))
    }

    /// The data key of `name` (a topic or service) of type `ros_type`.
    pub fn key(&self, name: &str, ros_type: &str) -> String {
        keys::data_key(
            self.cfg.domain,
            name,
            ros_type,
            self.cfg.hash,
            self.cfg.mapping,
        )
    }

    /// A publisher of `M` on `topic`.
    pub fn publisher<M: Message>(&self, topic: &str, qos: Qos) -> Result<Publisher<M>, Ros2Error> {
        let (_, gid, token) = self.entity(EntityKind::Publisher, topic, M::NAME, qos)?;
        let builder = self
            .session
            .declare_publisher(self.key(topic, M::NAME))
            .congestion_control(CongestionControl::Drop);
        let publisher = if qos.durability == Durability::TransientLocal {
            let depth = qos.depth.max(1) as usize;
            // Sequence numbers order the cache (no timestamping needed in
            // the session, as with Timestamp sequencing).
            Pub::Cached(
                builder
                    .sample_miss_detection(MissDetectionConfig::default())
                    .cache(CacheConfig::default().max_samples(depth))
                    .publisher_detection()
                    .wait()
                    .map_err(zerr)?,
            )
        } else {
            Pub::Plain(builder.wait().map_err(zerr)?)
        };
        Ok(Publisher {
            publisher,
            gid,
            seq: AtomicI64::new(1),
            attach: self.cfg.mapping == Mapping::RmwZenoh,
            _token: token,
            _m: PhantomData,
        })
    }

    /// Calls `f` with every `M` published on `topic` (or why its bytes
    /// are not one), on a Zenoh thread.
    pub fn subscribe<M: Message>(
        &self,
        topic: &str,
        qos: Qos,
        f: impl Fn(Result<M, CdrError>) + Send + Sync + 'static,
    ) -> Result<Subscription, Ros2Error> {
        let (_, _, token) = self.entity(EntityKind::Subscription, topic, M::NAME, qos)?;
        let builder = self.session.declare_subscriber(self.key(topic, M::NAME));
        let sub = if qos.durability == Durability::TransientLocal {
            // The history of every publisher, including those that
            // published before this subscription existed.
            let depth = qos.depth.max(1) as usize;
            Sub::History(
                builder
                    .history(
                        HistoryConfig::default()
                            .detect_late_publishers()
                            .max_samples(depth),
                    )
                    .callback(move |sample| {
                        let bytes = sample.payload().to_bytes();
                        f(decode::<M>(&bytes));
                    })
                    .wait()
                    .map_err(zerr)?,
            )
        } else {
            Sub::Plain(
                builder
                    .callback(move |sample| {
                        let bytes = sample.payload().to_bytes();
                        f(decode::<M>(&bytes));
                    })
                    .wait()
                    .map_err(zerr)?,
            )
        };
        Ok(Subscription {
            _sub: sub,
            _token: token,
        })
    }

    /// A client of action `name` of type `A`.
    pub fn action_client<A: Action>(&self, name: &str) -> Result<ActionClient<A>, Ros2Error> {
        let part = |s: &str| format!("{}/_action/{s}", name.trim_end_matches('/'));
        let send_type = format!("{}_SendGoal", A::NAME);
        let result_type = format!("{}_GetResult", A::NAME);
        let cancel_type = "action_msgs/srv/CancelGoal";
        let mut tokens = Vec::new();
        let (_, gid, t) = self.entity(
            EntityKind::ServiceClient,
            &part("send_goal"),
            &send_type,
            Qos::DEFAULT,
        )?;
        tokens.extend(t);
        for (p, ty) in [("cancel_goal", cancel_type), ("get_result", &result_type)] {
            let (_, _, t) = self.entity(EntityKind::ServiceClient, &part(p), ty, Qos::DEFAULT)?;
            tokens.extend(t);
        }
        Ok(ActionClient {
            session: self.session.clone(),
            name: name.to_string(),
            send_goal: self.key(&part("send_goal"), &send_type),
            cancel: self.key(&part("cancel_goal"), cancel_type),
            get_result: self.key(&part("get_result"), &result_type),
            gid,
            seq: AtomicI64::new(1),
            _tokens: tokens,
            _a: PhantomData,
        })
    }

    /// A server of action `name` of type `A`: its requests queue up for
    /// [`ActionServer::try_recv`].
    pub fn action_server<A: Action>(&self, name: &str) -> Result<ActionServer<A>, Ros2Error> {
        let part = |s: &str| format!("{}/_action/{s}", name.trim_end_matches('/'));
        let send_type = format!("{}_SendGoal", A::NAME);
        let result_type = format!("{}_GetResult", A::NAME);
        let cancel_type = "action_msgs/srv/CancelGoal";
        let (tx, rx) = mpsc::channel();
        let mut tokens = Vec::new();
        let mut queryables = Vec::new();
        for (p, ty, which) in [
            ("send_goal", send_type.as_str(), Which::Goal),
            ("cancel_goal", cancel_type, Which::Cancel),
            ("get_result", result_type.as_str(), Which::Result),
        ] {
            let (_, _, t) = self.entity(EntityKind::ServiceServer, &part(p), ty, Qos::DEFAULT)?;
            tokens.extend(t);
            let tx = tx.clone();
            let q = self
                .session
                .declare_queryable(self.key(&part(p), ty))
                .complete(true)
                .callback(move |query| {
                    let _ = tx.send(ServerRequest::<A>::from_query(which, query));
                })
                .wait()
                .map_err(zerr)?;
            queryables.push(q);
        }
        let status = self.publisher::<GoalStatusArray>(
            &part("status"),
            Qos {
                depth: 1,
                ..Qos::LATCHED
            },
        )?;
        Ok(ActionServer {
            rx,
            status,
            _queryables: queryables,
            _tokens: tokens,
        })
    }
}

/// A plain publisher, or a cached one for transient-local topics.
enum Pub {
    Plain(pubsub::Publisher<'static>),
    Cached(AdvancedPublisher<'static>),
}

/// A plain subscriber, or one that also queries publishers' history.
#[allow(
    dead_code,
    reason = "held, never read: dropping it undeclares the subscriber"
)]
enum Sub {
    Plain(pubsub::Subscriber<()>),
    History(AdvancedSubscriber<()>),
}

/// Publishes `M` on one topic.
pub struct Publisher<M> {
    publisher: Pub,
    gid: [u8; 16],
    seq: AtomicI64,
    attach: bool,
    _token: Option<LivelinessToken>,
    _m: PhantomData<fn(M)>,
}

impl<M> std::fmt::Debug for Publisher<M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let key = match &self.publisher {
            Pub::Plain(p) => p.key_expr().as_str(),
            Pub::Cached(p) => p.key_expr().as_str(),
        };
        f.debug_struct("Publisher")
            .field("key", &key)
            .finish_non_exhaustive()
    }
}

impl<M: Message> Publisher<M> {
    /// Publishes `m` (dropped, not queued, when the network is congested).
    pub fn put(&self, m: &M) -> Result<(), Ros2Error> {
        self.put_bytes(encode(m))
    }

    /// Publishes an encoded `M`.
    pub fn put_bytes(&self, bytes: Vec<u8>) -> Result<(), Ros2Error> {
        let attachment = self.attach.then(|| {
            Attachment {
                sequence: self.seq.fetch_add(1, Ordering::Relaxed),
                stamp_ns: now_ns(),
                gid: self.gid,
            }
            .encode()
            .to_vec()
        });
        match &self.publisher {
            Pub::Plain(p) => p.put(bytes).attachment(attachment).wait().map_err(zerr),
            Pub::Cached(p) => p.put(bytes).attachment(attachment).wait().map_err(zerr),
        }
    }
}

/// A live subscription; dropping it ends it.
pub struct Subscription {
    _sub: Sub,
    _token: Option<LivelinessToken>,
}

impl std::fmt::Debug for Subscription {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Subscription")
    }
}

/// Calls a one-shot callback exactly once: with the first reply, or with
/// "no reply" when the query ends without one.
type OnceFn<T> = Box<dyn FnOnce(Result<T, String>) + Send>;

struct Once<T> {
    f: Mutex<Option<OnceFn<T>>>,
    what: String,
}

impl<T> Once<T> {
    fn call(&self, r: Result<T, String>) {
        let f = self.f.lock().ok().and_then(|mut g| g.take());
        if let Some(f) = f {
            f(r);
        }
    }
}

impl<T> Drop for Once<T> {
    fn drop(&mut self) {
        let f = self.f.get_mut().ok().and_then(|g| g.take());
        if let Some(f) = f {
            f(Err(format!("no answer from {}", self.what)));
        }
    }
}

/// A client of one action server.
pub struct ActionClient<A> {
    session: Session,
    name: String,
    send_goal: String,
    cancel: String,
    get_result: String,
    gid: [u8; 16],
    seq: AtomicI64,
    _tokens: Vec<LivelinessToken>,
    _a: PhantomData<fn(A)>,
}

impl<A> std::fmt::Debug for ActionClient<A> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ActionClient")
            .field("name", &self.name)
            .finish_non_exhaustive()
    }
}

impl<A: Action> ActionClient<A> {
    pub fn name(&self) -> &str {
        &self.name
    }

    fn call<Req: Payload, Resp: Payload + Send + 'static>(
        &self,
        key: &str,
        what: &str,
        req: &Req,
        timeout: Duration,
        f: impl FnOnce(Result<Resp, String>) + Send + 'static,
    ) {
        let once = Arc::new(Once::<Resp> {
            f: Mutex::new(Some(Box::new(f))),
            what: format!("{} ({what})", self.name),
        });
        let att = Attachment {
            sequence: self.seq.fetch_add(1, Ordering::Relaxed),
            stamp_ns: now_ns(),
            gid: self.gid,
        };
        let cb = once.clone();
        let sent = self
            .session
            .get(key)
            .payload(encode(req))
            .attachment(att.encode().to_vec())
            .target(QueryTarget::AllComplete)
            .consolidation(ConsolidationMode::None)
            .timeout(timeout)
            .callback(move |reply| {
                let r = match reply.result() {
                    Ok(sample) => decode::<Resp>(&sample.payload().to_bytes())
                        .map_err(|e| format!("bad reply: {e}")),
                    Err(e) => Err(format!(
                        "error reply: {}",
                        String::from_utf8_lossy(&e.payload().to_bytes())
                    )),
                };
                cb.call(r);
            })
            .wait();
        if let Err(e) = sent {
            once.call(Err(format!("cannot send the query: {e}")));
        }
    }

    /// Sends goal `id`; `f` gets the server's answer (accepted or not).
    pub fn send_goal(
        &self,
        id: Uuid,
        goal: A::Goal,
        timeout: Duration,
        f: impl FnOnce(Result<SendGoalResponse, String>) + Send + 'static,
    ) {
        let req = SendGoalRequest { goal_id: id, goal };
        self.call(&self.send_goal, "send_goal", &req, timeout, f);
    }

    /// Asks for goal `id`'s result; `f` gets it when the goal ends.
    pub fn get_result(
        &self,
        id: Uuid,
        timeout: Duration,
        f: impl FnOnce(Result<GetResultResponse<A::Result>, String>) + Send + 'static,
    ) {
        let req = GetResultRequest { goal_id: id };
        self.call(&self.get_result, "get_result", &req, timeout, f);
    }

    /// Asks the server to cancel goal `id`.
    pub fn cancel(
        &self,
        id: Uuid,
        timeout: Duration,
        f: impl FnOnce(Result<CancelGoalResponse, String>) + Send + 'static,
    ) {
        let req = CancelGoalRequest {
            goal_info: GoalInfo {
                goal_id: id,
                ..Default::default()
            },
        };
        self.call(&self.cancel, "cancel_goal", &req, timeout, f);
    }
}

#[derive(Debug, Clone, Copy)]
enum Which {
    Goal,
    Cancel,
    Result,
}

/// Answers one request with the request's sequence number and the
/// client's GID.
pub struct Responder {
    query: Query,
    attachment: Option<Attachment>,
}

impl std::fmt::Debug for Responder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Responder")
            .field("key", &self.query.key_expr().as_str())
            .finish_non_exhaustive()
    }
}

impl Responder {
    fn new(query: Query) -> Self {
        let attachment = query
            .attachment()
            .and_then(|a| Attachment::decode(&a.to_bytes()).ok());
        Self { query, attachment }
    }

    /// When the client sent the request, nanoseconds since the Unix epoch
    /// on the client's clock (its attachment's source timestamp); `None`
    /// for a request without the rmw_zenoh attachment.
    pub fn sent_ns(&self) -> Option<i64> {
        self.attachment.map(|a| a.stamp_ns)
    }

    /// Replies `p`.
    pub fn send<P: Payload>(self, p: &P) {
        let key = self.query.key_expr().clone();
        let reply = self.query.reply(key, encode(p));
        let r = match self.attachment {
            Some(a) => reply
                .attachment(
                    Attachment {
                        stamp_ns: now_ns(),
                        ..a
                    }
                    .encode()
                    .to_vec(),
                )
                .wait(),
            None => reply.wait(),
        };
        if let Err(e) = r {
            tracing::warn!("cannot reply on {}: {e}", self.query.key_expr());
        }
    }

    /// Replies an error.
    pub fn error(self, why: &str) {
        if let Err(e) = self.query.reply_err(why.to_string()).wait() {
            tracing::warn!("cannot reply on {}: {e}", self.query.key_expr());
        }
    }
}

/// A request to an action server.
#[derive(Debug)]
pub enum ServerRequest<A: Action> {
    Goal {
        id: Uuid,
        goal: A::Goal,
        reply: Responder,
    },
    Cancel {
        info: GoalInfo,
        reply: Responder,
    },
    Result {
        id: Uuid,
        reply: Responder,
    },
}

impl<A: Action> ServerRequest<A> {
    /// The request in `query`; a request that does not decode is answered
    /// with an error at once.
    fn from_query(which: Which, query: Query) -> Result<Self, String> {
        let bytes = query
            .payload()
            .map(|p| p.to_bytes().to_vec())
            .unwrap_or_default();
        let reply = Responder::new(query);
        let bad = |e: CdrError, reply: Responder| {
            let why = format!("{} request: {e}", A::NAME);
            reply.error(&why);
            Err(why)
        };
        match which {
            Which::Goal => match decode::<SendGoalRequest<A::Goal>>(&bytes) {
                Ok(r) => Ok(Self::Goal {
                    id: r.goal_id,
                    goal: r.goal,
                    reply,
                }),
                Err(e) => bad(e, reply),
            },
            Which::Cancel => match decode::<CancelGoalRequest>(&bytes) {
                Ok(r) => Ok(Self::Cancel {
                    info: r.goal_info,
                    reply,
                }),
                Err(e) => bad(e, reply),
            },
            Which::Result => match decode::<GetResultRequest>(&bytes) {
                Ok(r) => Ok(Self::Result {
                    id: r.goal_id,
                    reply,
                }),
                Err(e) => bad(e, reply),
            },
        }
    }
}

/// One action server's requests, for its owner to poll.
pub struct ActionServer<A: Action> {
    rx: mpsc::Receiver<Result<ServerRequest<A>, String>>,
    status: Publisher<GoalStatusArray>,
    _queryables: Vec<zenoh::query::Queryable<()>>,
    _tokens: Vec<LivelinessToken>,
}

impl<A: Action> std::fmt::Debug for ActionServer<A> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("ActionServer")
    }
}

impl<A: Action> ActionServer<A> {
    /// The next request, if one came; `Err` names a request that did not
    /// decode (already answered with an error).
    pub fn try_recv(&self) -> Option<Result<ServerRequest<A>, String>> {
        self.rx.try_recv().ok()
    }

    /// Publishes the goals' statuses.
    pub fn publish_status(&self, s: &GoalStatusArray) {
        if let Err(e) = self.status.put(s) {
            tracing::warn!("cannot publish the action status: {e}");
        }
    }
}
