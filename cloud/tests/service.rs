//! The planner service over real Zenoh sessions on loopback (multicast
//! scouting off, every await under a timeout).

mod common;

use std::sync::Arc;
use std::time::Duration;

use common::{request, s2_replan, state};
use proact_cloud::backend::builtin::BuiltinBackend;
use proact_cloud::backend::replay::ReplayBackend;
use proact_cloud::backend::scripted::ScriptedBackend;
use proact_cloud::backend::{Answer, Completion, VlmBackend};
use proact_cloud::builtin;
use proact_cloud::planner::Planner;
use proact_cloud::record::PlannerRecorder;
use proact_cloud::scheduler::Limits;
use proact_cloud::service::{ServiceConfig, ServiceHandle, serve};
use proact_cloud::testkit::{free_port, loopback_session};
use proact_protocol::{
    ErrorCode, InstanceId, KeySpace, PlanReply, PlanRequest, Reason, ReplyStatus, RobotId, Stats,
    Strategy, TokenUsage, decode, encode,
};

const T: Duration = Duration::from_secs(20);

async fn within<F: IntoFuture>(f: F) -> F::Output {
    tokio::time::timeout(T, f.into_future())
        .await
        .expect("timed out")
}

async fn session(listen: Option<u16>, connect: Option<u16>) -> zenoh::Session {
    within(loopback_session(listen, connect))
        .await
        .expect("session opens")
}

struct Rig {
    client: zenoh::Session,
    planner: zenoh::Session,
    handle: ServiceHandle,
    keys: KeySpace,
}

impl Rig {
    async fn start(backend: Arc<dyn VlmBackend>, limits: Limits, dedup_ttl: Duration) -> Self {
        Self::start_recording(backend, limits, dedup_ttl, None).await
    }

    async fn start_recording(
        backend: Arc<dyn VlmBackend>,
        limits: Limits,
        dedup_ttl: Duration,
        recorder: Option<Arc<PlannerRecorder>>,
    ) -> Self {
        let port = free_port();
        let planner = session(Some(port), None).await;
        let client = session(None, Some(port)).await;
        let keys = KeySpace::default();
        let cfg = ServiceConfig {
            keys: keys.clone(),
            instance: InstanceId::new("test-planner").expect("valid"),
            limits,
            dedup_ttl,
            recorder,
            pool: true,
            workers: 2,
        };
        let handle = within(serve(
            &planner,
            cfg,
            Planner::new(backend, 3, Strategy::Proact),
        ))
        .await
        .expect("serves");
        // Wait until the client sees the planner's liveliness token.
        within(async {
            loop {
                let replies = client
                    .liveliness()
                    .get(keys.planner_alive_any())
                    .await
                    .expect("liveliness get");
                if let Ok(r) = replies.recv_async().await
                    && r.result().is_ok()
                {
                    break;
                }
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
        })
        .await;
        Self {
            client,
            planner,
            handle,
            keys,
        }
    }

    async fn ask_raw(&self, key: &str, payload: Option<Vec<u8>>) -> PlanReply {
        let get = self.client.get(key).timeout(T);
        let replies = match payload {
            Some(p) => within(get.payload(p)).await,
            None => within(get).await,
        }
        .expect("get");
        let reply = within(replies.recv_async()).await.expect("a reply");
        let sample = reply.result().expect("an ok reply");
        decode(&sample.payload().to_bytes()).expect("a valid PlanReply")
    }

    async fn ask(&self, req: &PlanRequest) -> PlanReply {
        let key = self.keys.planner_plan(&req.robot);
        self.ask_raw(&key, Some(encode(req).expect("encodes")))
            .await
    }

    async fn stats(&self) -> Stats {
        let replies = within(self.client.get(self.keys.planner_stats()).timeout(T))
            .await
            .expect("get");
        let reply = within(replies.recv_async()).await.expect("a reply");
        decode(&reply.result().expect("ok").payload().to_bytes()).expect("valid Stats")
    }

    async fn stop(self) {
        self.handle.shutdown().await;
        let _ = self.client.close().await;
        let _ = self.planner.close().await;
    }
}

/// Stops a rig that test tasks shared, once they are done with it.
async fn stop_shared(rig: Arc<Rig>) {
    match Arc::try_unwrap(rig) {
        Ok(rig) => rig.stop().await,
        Err(_) => panic!("rig still shared"),
    }
}

fn limits() -> Limits {
    Limits {
        batch_window: Duration::from_millis(20),
        max_batch: 32,
        max_queue: 1024,
        max_concurrency: 64,
        wait_credit: proact_cloud::scheduler::DEFAULT_WAIT_CREDIT,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_request_gets_the_optimal_plan() {
    let rig = Rig::start(Arc::new(BuiltinBackend), limits(), Duration::ZERO).await;
    let req = s2_replan(Strategy::Proact);
    let reply = rig.ask(&req).await;
    assert_eq!(reply.status, ReplyStatus::Ok, "{reply:?}");
    assert_eq!(
        (reply.robot.as_str(), reply.seq, reply.request_id.as_str()),
        ("r1", 2, "r1-0002")
    );
    assert_eq!(
        reply.plan,
        builtin::plan(&req.state, &req.goal).expect("plans")
    );
    assert_eq!(reply.plan.len(), 8);
    assert_eq!((reply.backend.as_str(), reply.attempts), ("builtin", 1));
    // A backend that reports no tokens leaves the field out: replies are
    // what edges of before the field read.
    assert_eq!(reply.usage, None);
    let text = String::from_utf8(encode(&reply).expect("encodes")).expect("utf-8");
    assert!(!text.contains("usage"), "{text}");
    rig.stop().await;
}

/// The builtin plan, with the tokens a provider would report for it.
struct Metered;

impl VlmBackend for Metered {
    fn name(&self) -> &'static str {
        "metered"
    }
    fn model(&self) -> Option<&str> {
        None
    }
    fn max_concurrency(&self) -> usize {
        4
    }
    fn complete<'a>(
        &'a self,
        c: proact_cloud::backend::Conversation<'a>,
    ) -> proact_cloud::backend::BoxFuture<'a, Result<Completion, proact_cloud::backend::BackendError>>
    {
        let answer = proact_cloud::backend::builtin::answer(c).map(|answer| Completion {
            answer,
            usage: Some(TokenUsage {
                prompt: 1000,
                answer: 25,
            }),
        });
        Box::pin(std::future::ready(answer))
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_backend_s_token_counts_reach_the_reply_and_the_metrics() {
    let rig = Rig::start(Arc::new(Metered), limits(), Duration::ZERO).await;
    let mut req = s2_replan(Strategy::Proact);
    let reply = rig.ask(&req).await;
    assert_eq!(reply.status, ReplyStatus::Ok, "{reply:?}");
    let want = TokenUsage {
        prompt: 1000,
        answer: 25,
    };
    assert_eq!(reply.usage, Some(want));
    req.seq += 1;
    req.request_id = "r1-0003".into();
    assert_eq!(rig.ask(&req).await.usage, Some(want));
    let text = rig
        .handle
        .metrics()
        .prometheus(&InstanceId::new("test-planner").expect("id"), "metered");
    for line in [
        "proact_planner_prompt_tokens_total{instance=\"test-planner\",backend=\"metered\"} 2000",
        "proact_planner_answer_tokens_total{instance=\"test-planner\",backend=\"metered\"} 50",
    ] {
        assert!(text.contains(line), "{line} in\n{text}");
    }
    rig.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn malformed_queries_get_bad_request_and_the_service_keeps_serving() {
    let rig = Rig::start(Arc::new(BuiltinBackend), limits(), Duration::ZERO).await;
    let good = encode(&s2_replan(Strategy::Proact)).expect("encodes");
    let mut wrong_version: serde_json::Value = serde_json::from_slice(&good).expect("json");
    wrong_version["v"] = 2.into();
    let mut unknown_object = s2_replan(Strategy::Proact);
    unknown_object.disturbances[0].object = Some(42);
    let unknown_object = serde_json::to_vec(&unknown_object).expect("serializes");
    let cases: Vec<(&str, Option<Vec<u8>>, &str)> = vec![
        (
            "proact/planner/r1/plan",
            None,
            "carries no PlanRequest payload",
        ),
        (
            "proact/planner/r1/plan",
            Some(b"not json".to_vec()),
            "not valid JSON",
        ),
        (
            "proact/planner/r1/plan",
            Some(b"{}".to_vec()),
            "missing field `v`",
        ),
        (
            "proact/planner/r1/plan",
            Some(wrong_version.to_string().into_bytes()),
            "unsupported protocol version 2",
        ),
        (
            "proact/planner/r1/plan",
            Some(unknown_object),
            "object 42 was added but is not in state.objects",
        ),
        (
            "proact/planner/r2/plan",
            Some(good.clone()),
            "the query key names robot \"r2\"",
        ),
    ];
    for (key, payload, expected) in cases {
        let reply = rig.ask_raw(key, payload).await;
        assert_eq!(reply.status, ReplyStatus::Error, "{key}: {reply:?}");
        let error = reply.error.expect("error");
        assert_eq!(error.code, ErrorCode::BadRequest);
        assert!(error.message.contains(expected), "{}", error.message);
    }
    let reply = rig.ask_raw("proact/planner/r1/plan", Some(good)).await;
    assert_eq!(reply.status, ReplyStatus::Ok, "still serving: {reply:?}");
    let stats = rig.stats().await;
    assert_eq!(
        (stats.requests, stats.bad_requests, stats.replies_ok),
        (7, 6, 1)
    );
    rig.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fifty_robots_each_get_their_newest_seq_answered() {
    // A slow scripted backend so that a robot's requests overlap.
    let backend = Arc::new(ScriptedBackend::optimal(Duration::from_millis(150), 64));
    let rig = Arc::new(Rig::start(backend.clone(), limits(), Duration::ZERO).await);
    let mut tasks = Vec::new();
    for r in 0..50 {
        let rig = rig.clone();
        tasks.push(tokio::spawn(async move {
            let robot = RobotId::new(format!("robot-{r}")).expect("valid");
            let mut s = state(&[(1, "cube", "table"), (2, "banana", "table")]);
            s.robot = robot.clone();
            let mut gets = Vec::new();
            for seq in 1..=3u64 {
                let mut req = request(s.clone(), Reason::Initial, Strategy::Proact);
                req.robot = robot.clone();
                req.seq = seq;
                req.request_id = format!("{robot}-{seq}");
                let rig = rig.clone();
                gets.push(tokio::spawn(async move { rig.ask(&req).await }));
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
            let mut replies = Vec::new();
            for g in gets {
                replies.push(g.await.expect("joined"));
            }
            replies
        }));
    }
    for t in tasks {
        let replies = within(t).await.expect("joined");
        for (i, reply) in replies.iter().enumerate() {
            let seq = i as u64 + 1;
            assert_eq!(reply.seq, seq, "{reply:?}");
            if seq == 3 {
                assert_eq!(reply.status, ReplyStatus::Ok, "{reply:?}");
                assert_eq!(reply.plan.len(), 4);
            } else {
                assert_eq!(reply.status, ReplyStatus::Superseded, "{reply:?}");
                assert!(reply.plan.is_empty());
            }
        }
    }
    let stats = rig.stats().await;
    assert_eq!(
        (stats.requests, stats.replies_ok, stats.superseded),
        (150, 50, 100)
    );
    assert_eq!(stats.robots, 50);
    // Cancelled calls may have started; at most one completed call per robot.
    assert!(
        backend.calls() >= 50 && backend.calls() <= 150,
        "{}",
        backend.calls()
    );
    assert_eq!(
        stats.backend_calls, 50,
        "only the newest requests' calls complete"
    );
    stop_shared(rig).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn identical_requests_share_one_backend_call() {
    let backend = Arc::new(ScriptedBackend::optimal(Duration::from_millis(200), 64));
    let rig = Arc::new(Rig::start(backend.clone(), limits(), Duration::from_secs(5)).await);
    let mut tasks = Vec::new();
    for r in 0..10 {
        let rig = rig.clone();
        tasks.push(tokio::spawn(async move {
            let mut req = s2_replan(Strategy::Proact);
            req.robot = RobotId::new(format!("twin-{r}")).expect("valid");
            req.state.robot = req.robot.clone();
            rig.ask(&req).await
        }));
    }
    for t in tasks {
        let reply = within(t).await.expect("joined");
        assert_eq!(reply.status, ReplyStatus::Ok, "{reply:?}");
        assert_eq!(reply.plan.len(), 8);
    }
    assert_eq!(backend.calls(), 1, "ten identical requests, one call");
    // And afterwards, from the cache.
    let again = rig.ask(&s2_replan(Strategy::Proact)).await;
    assert_eq!((again.status, again.attempts), (ReplyStatus::Ok, 0));
    assert_eq!(backend.calls(), 1);
    assert_eq!(rig.stats().await.deduplicated, 10);
    stop_shared(rig).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_queue_answers_overloaded_and_deadlines_are_honoured() {
    let backend = Arc::new(ScriptedBackend::optimal(Duration::from_millis(300), 1));
    let small = Limits {
        max_queue: 2,
        max_concurrency: 1,
        ..limits()
    };
    let rig = Arc::new(Rig::start(backend, small, Duration::ZERO).await);
    let mut tasks = Vec::new();
    for r in 0..6 {
        let rig = rig.clone();
        tasks.push(tokio::spawn(async move {
            let mut req = s2_replan(Strategy::Proact);
            req.robot = RobotId::new(format!("q-{r}")).expect("valid");
            req.state.robot = req.robot.clone();
            req.deadline_ms = Some(if r == 5 { 100 } else { 10_000 });
            tokio::time::sleep(Duration::from_millis(10 * r)).await;
            rig.ask(&req).await
        }));
    }
    let mut codes = Vec::new();
    for t in tasks {
        let reply = within(t).await.expect("joined");
        codes.push(reply.error.map(|e| e.code));
    }
    assert!(codes.contains(&Some(ErrorCode::Overloaded)), "{codes:?}");
    assert!(
        codes.iter().filter(|c| c.is_none()).count() >= 2,
        "{codes:?}"
    );
    stop_shared(rig).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_binding_rate_limit_answers_overloaded_with_when_to_ask_again() {
    use proact_cloud::limits::{LimitSettings, Limiter};
    let limiter = Arc::new(Limiter::new(
        LimitSettings {
            rpm: 1,
            window_ms: 10_000,
            max_wait_ms: 1000,
            ..LimitSettings::default()
        },
        0,
    ));
    let backend = Arc::new(ScriptedBackend::optimal(Duration::ZERO, 4).limited(limiter));
    let rig = Rig::start(backend, limits(), Duration::ZERO).await;
    let mut first = s2_replan(Strategy::Proact);
    first.robot = RobotId::new("first").expect("valid");
    first.state.robot = first.robot.clone();
    let ok = rig.ask(&first).await;
    assert_eq!(ok.status, ReplyStatus::Ok, "{:?}", ok.error);
    let mut second = s2_replan(Strategy::Proact);
    second.robot = RobotId::new("second").expect("valid");
    second.state.robot = second.robot.clone();
    let refused = rig.ask(&second).await;
    let e = refused.error.expect("refused");
    assert_eq!(e.code, ErrorCode::Overloaded);
    assert!(e.message.contains("rate limit"), "{}", e.message);
    let after = e.retry_after_ms.expect("a retry-after hint");
    assert!((9000..=10_000).contains(&after), "{after} ms");
    let stats = rig.stats().await;
    let l = stats.limits.expect("limit stats");
    assert_eq!((l.refused, l.waiting), (1, 0), "{l:?}");
    assert_eq!(stats.pool.map(|p| p.instances), Some(1));
    rig.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn traffic_is_recorded_and_replays() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("planner.mcap");
    let recorder = Arc::new(PlannerRecorder::create(&path).expect("recorder"));
    // A "VLM" that first hallucinates, then answers in the paper's format.
    let backend = Arc::new(ScriptedBackend::new(Duration::ZERO, 8, |c, _| {
        if c.turns.is_empty() {
            return Ok(Answer::Text(
                r#"{"Full Plan": ["pick(['77'], {})"]}"#.into(),
            ));
        }
        let plan = builtin::plan(&c.request.state, &c.request.goal).expect("plans");
        let steps: Vec<String> = plan.iter().map(ToString::to_string).collect();
        Ok(Answer::Text(
            serde_json::json!({ "Full Plan": steps }).to_string(),
        ))
    }));
    let rig = Rig::start_recording(backend, limits(), Duration::ZERO, Some(recorder.clone())).await;
    let req = s2_replan(Strategy::Proact);
    let live = rig.ask(&req).await;
    assert_eq!(
        (live.status, live.attempts),
        (ReplyStatus::Ok, 2),
        "{live:?}"
    );
    let bad = rig
        .ask_raw("proact/planner/r1/plan", Some(b"{oops".to_vec()))
        .await;
    assert_eq!(bad.status, ReplyStatus::Error);
    rig.stop().await;
    // A query's own task may still be letting go of the service state (and
    // its recorder) just after its reply went out: the recording is
    // finished when the last handle is dropped.
    let t0 = std::time::Instant::now();
    while Arc::strong_count(&recorder) > 1 && t0.elapsed() < Duration::from_secs(5) {
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    assert_eq!(
        Arc::strong_count(&recorder),
        1,
        "the service let go of the recorder"
    );
    drop(recorder);

    let bytes = std::fs::read(&path).expect("recording");
    let mut topics = std::collections::BTreeMap::<String, usize>::new();
    for m in mcap::MessageStream::new(&bytes).expect("mcap") {
        let m = m.expect("message");
        assert_eq!(m.channel.message_encoding, "json");
        let schema = m.channel.schema.as_ref().expect("schema");
        assert_eq!(schema.encoding, "jsonschema");
        *topics.entry(m.channel.topic.clone()).or_default() += 1;
    }
    assert_eq!(
        topics,
        [
            ("/planner/exchanges", 1),
            ("/planner/rejected", 1),
            ("/planner/replies", 2),
            ("/planner/requests", 1)
        ]
        .into_iter()
        .map(|(t, n)| (t.to_owned(), n))
        .collect()
    );

    let replay = Arc::new(ReplayBackend::load(&path).expect("loads"));
    let planner = Planner::new(replay, 3, Strategy::Proact);
    let again = within(planner.plan(&req)).await;
    assert_eq!(
        again.result,
        Ok(live.plan.clone()),
        "the same two turns replayed"
    );
    assert_eq!(again.attempts(), 2);
    let mut other = req.clone();
    other.done.pop();
    let missing = within(planner.plan(&other)).await;
    let (code, msg) = missing.result.expect_err("not recorded");
    assert_eq!(code, ErrorCode::BackendError);
    assert!(msg.contains("no recorded answer"), "{msg}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_two_instances_each_request_is_planned_once() {
    let (pa, pb) = (free_port(), free_port());
    let a = session(Some(pa), None).await;
    let b = session(Some(pb), Some(pa)).await;
    let client = session(None, Some(pa)).await;
    let keys = KeySpace::default();
    let mut handles = Vec::new();
    for (s, name) in [(&a, "planner-a"), (&b, "planner-b")] {
        let cfg = ServiceConfig {
            keys: keys.clone(),
            instance: InstanceId::new(name).expect("valid"),
            limits: limits(),
            dedup_ttl: Duration::ZERO,
            recorder: None,
            pool: true,
            workers: 2,
        };
        let planner = Planner::new(Arc::new(BuiltinBackend), 3, Strategy::Proact);
        handles.push(within(serve(s, cfg, planner)).await.expect("serves"));
    }
    // Both tokens visible to the client.
    within(async {
        loop {
            let replies = client
                .liveliness()
                .get(keys.planner_alive_any())
                .await
                .expect("get");
            let mut n = 0;
            while let Ok(r) = replies.recv_async().await {
                n += usize::from(r.result().is_ok());
            }
            if n == 2 {
                break;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    })
    .await;
    for seq in 1..=20u64 {
        let mut req = s2_replan(Strategy::Proact);
        req.seq = seq;
        let replies = within(
            client
                .get(keys.planner_plan(&req.robot))
                .payload(encode(&req).expect("encodes"))
                .timeout(T),
        )
        .await
        .expect("get");
        let mut got = Vec::new();
        while let Ok(r) = within(replies.recv_async()).await {
            got.push(r);
        }
        assert_eq!(got.len(), 1, "seq {seq}: one reply, from one instance");
    }
    let served: u64 = handles.iter().map(|h| h.metrics().requests.get()).sum();
    assert_eq!(served, 20, "no instance planned a request another one did");
    for h in handles {
        h.shutdown().await;
    }
    for s in [client, a, b] {
        let _ = s.close().await;
    }
}
