//! Test and benchmark support, shipped so that other crates' tests can use
//! it too: [`fixtures`] (states and requests like the paper's scenarios) and
//! [`FakeVlm`], an in-process fake VLM server for tests and demos without
//! network. The server
//! speaks the HTTP shapes of OpenAI-compatible chat completions, Gemini
//! `generateContent` and Anthropic `messages` on 127.0.0.1, answers from a
//! script (statuses, headers, bodies, delays: 429 with Retry-After, 500,
//! slow answers, malformed JSON, plans with hallucinated IDs) and records
//! every request it received.

use std::collections::VecDeque;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use axum::Router;
use axum::body::Bytes;
use axum::extract::State;
use axum::http::{HeaderMap, StatusCode, Uri};
use axum::response::{IntoResponse, Response};
use serde_json::{Value, json};
use tokio::task::JoinHandle;

/// One scripted response.
#[derive(Debug, Clone)]
pub struct Scripted {
    pub status: u16,
    pub headers: Vec<(String, String)>,
    pub body: String,
    pub delay: Duration,
}

impl Scripted {
    /// 200 with an OpenAI chat completion whose content is `text`.
    pub fn chat(text: &str) -> Self {
        Self::json(json!({
            "id": "chatcmpl-fake",
            "object": "chat.completion",
            "choices": [{ "index": 0, "finish_reason": "stop",
                          "message": { "role": "assistant", "content": text } }]
        }))
    }

    /// 200 with a Gemini response whose text is `text`.
    pub fn gemini(text: &str) -> Self {
        Self::json(json!({
            "candidates": [{ "content": { "role": "model", "parts": [{ "text": text }] },
                             "finishReason": "STOP" }]
        }))
    }

    /// 200 with an Anthropic message whose text is `text`.
    pub fn anthropic(text: &str) -> Self {
        Self::json(json!({
            "id": "msg_fake", "type": "message", "role": "assistant",
            "content": [{ "type": "text", "text": text }], "stop_reason": "end_turn"
        }))
    }

    /// The same answer with the provider's token counts in it, in the
    /// shape of whichever API the body is (OpenAI `usage`, Gemini
    /// `usageMetadata`, Anthropic `usage`). A body that is not JSON is left
    /// as it is.
    pub fn with_usage(mut self, prompt: u64, answer: u64) -> Self {
        if let Ok(mut v) = serde_json::from_str::<Value>(&self.body) {
            if v.get("candidates").is_some() {
                v["usageMetadata"] = json!({ "promptTokenCount": prompt,
                    "candidatesTokenCount": answer, "totalTokenCount": prompt + answer });
            } else if v.get("choices").is_some() {
                v["usage"] = json!({ "prompt_tokens": prompt, "completion_tokens": answer,
                    "total_tokens": prompt + answer });
            } else {
                v["usage"] = json!({ "input_tokens": prompt, "output_tokens": answer });
            }
            self.body = v.to_string();
        }
        self
    }

    pub fn json(v: Value) -> Self {
        Self {
            status: 200,
            headers: vec![("content-type".into(), "application/json".into())],
            body: v.to_string(),
            delay: Duration::ZERO,
        }
    }

    /// Any status with a plain body.
    pub fn status(status: u16, body: &str) -> Self {
        Self {
            status,
            headers: vec![],
            body: body.into(),
            delay: Duration::ZERO,
        }
    }

    pub fn with_header(mut self, name: &str, value: &str) -> Self {
        self.headers.push((name.into(), value.into()));
        self
    }

    pub fn after(mut self, delay: Duration) -> Self {
        self.delay = delay;
        self
    }
}

/// A request the server received.
#[derive(Debug, Clone)]
pub struct Received {
    pub path: String,
    pub headers: Vec<(String, String)>,
    pub body: Value,
    /// When it arrived.
    pub at: std::time::Instant,
}

impl Received {
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(n, _)| n.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }
}

type Fallback = dyn Fn(&Value) -> Scripted + Send + Sync;

#[derive(Default)]
struct Inner {
    script: VecDeque<Scripted>,
    fallback: Option<Box<Fallback>>,
    received: Vec<Received>,
}

/// The fake server. Stops when dropped.
pub struct FakeVlm {
    addr: SocketAddr,
    inner: Arc<Mutex<Inner>>,
    task: JoinHandle<()>,
}

impl std::fmt::Debug for FakeVlm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FakeVlm")
            .field("addr", &self.addr)
            .finish_non_exhaustive()
    }
}

impl FakeVlm {
    /// Binds 127.0.0.1 on a free port and serves.
    pub async fn start() -> std::io::Result<Self> {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
        let addr = listener.local_addr()?;
        let inner = Arc::new(Mutex::new(Inner::default()));
        let app = Router::new().fallback(handle).with_state(inner.clone());
        let task = tokio::spawn(async move {
            let _ = axum::serve(listener, app).await;
        });
        Ok(Self { addr, inner, task })
    }

    /// `http://127.0.0.1:PORT/v1`, for `planner.openai.base_url`.
    pub fn base_url(&self) -> String {
        format!("http://{}/v1", self.addr)
    }

    /// Queues responses, answered in order.
    pub fn push(&self, s: Scripted) {
        if let Ok(mut i) = self.inner.lock() {
            i.script.push_back(s);
        }
    }

    /// What to answer once the queue is empty (default: 503).
    pub fn fallback(&self, f: impl Fn(&Value) -> Scripted + Send + Sync + 'static) {
        if let Ok(mut i) = self.inner.lock() {
            i.fallback = Some(Box::new(f));
        }
    }

    pub fn received(&self) -> Vec<Received> {
        self.inner
            .lock()
            .map(|i| i.received.clone())
            .unwrap_or_default()
    }
}

impl Drop for FakeVlm {
    fn drop(&mut self) {
        self.task.abort();
    }
}

async fn handle(
    State(inner): State<Arc<Mutex<Inner>>>,
    uri: Uri,
    headers: HeaderMap,
    body: Bytes,
) -> Response {
    let body: Value = serde_json::from_slice(&body).unwrap_or(Value::Null);
    let next = match inner.lock() {
        Ok(mut i) => {
            i.received.push(Received {
                path: uri.path().to_owned(),
                headers: headers
                    .iter()
                    .map(|(n, v)| (n.to_string(), v.to_str().unwrap_or_default().to_owned()))
                    .collect(),
                body: body.clone(),
                at: std::time::Instant::now(),
            });
            match i.script.pop_front() {
                Some(s) => s,
                None => match &i.fallback {
                    Some(f) => f(&body),
                    None => Scripted::status(503, "script exhausted"),
                },
            }
        }
        Err(_) => Scripted::status(500, "fake server state poisoned"),
    };
    if !next.delay.is_zero() {
        tokio::time::sleep(next.delay).await;
    }
    let status = StatusCode::from_u16(next.status).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR);
    let mut response = (status, next.body).into_response();
    for (n, v) in next.headers {
        if let (Ok(n), Ok(v)) = (
            axum::http::HeaderName::try_from(n.as_str()),
            axum::http::HeaderValue::try_from(v.as_str()),
        ) {
            response.headers_mut().insert(n, v);
        }
    }
    response
}

/// A Zenoh peer session on loopback with multicast scouting off, listening
/// on and/or connecting to `127.0.0.1:PORT`.
pub async fn loopback_session(
    listen: Option<u16>,
    connect: Option<u16>,
) -> zenoh::Result<zenoh::Session> {
    let ep = |p: Option<u16>| {
        p.map(|p| format!("[\"tcp/127.0.0.1:{p}\"]"))
            .unwrap_or_else(|| "[]".into())
    };
    let mut cfg = zenoh::Config::default();
    cfg.insert_json5("mode", "\"peer\"")?;
    cfg.insert_json5("listen/endpoints", &ep(listen))?;
    cfg.insert_json5("connect/endpoints", &ep(connect))?;
    cfg.insert_json5("scouting/multicast/enabled", "false")?;
    zenoh::open(cfg).await
}

/// The builtin planner service on `session` for tests: prefix `proact`,
/// instance `instance`, a 5 ms batch window, small queue and concurrency
/// caps, 5 s dedup.
pub async fn builtin_service(
    session: &zenoh::Session,
    instance: &str,
) -> Result<crate::service::ServiceHandle, zenoh::Error> {
    let cfg = crate::service::ServiceConfig {
        keys: proact_protocol::KeySpace::new("proact")?,
        instance: proact_protocol::InstanceId::new(instance)?,
        limits: crate::scheduler::Limits {
            batch_window: Duration::from_millis(5),
            max_batch: 8,
            max_queue: 64,
            max_concurrency: 4,
            wait_credit: crate::scheduler::DEFAULT_WAIT_CREDIT,
        },
        dedup_ttl: Duration::from_secs(5),
        recorder: None,
        pool: true,
        workers: 2,
    };
    let planner = crate::planner::Planner::new(
        Arc::new(crate::backend::builtin::BuiltinBackend),
        3,
        proact_protocol::Strategy::Proact,
    );
    crate::service::serve(session, cfg, planner).await
}

/// A free TCP port on loopback (bound, then released).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .unwrap_or(0)
}

/// States and requests shaped like the paper's scenarios.
pub mod fixtures {
    use std::collections::BTreeMap;

    use proact_protocol::{
        Action, Base64Bytes, Container, ContainerId, Disturbance, DisturbanceKind, EnvState, Goal,
        Gripper, ImageData, ImageEncoding, Location, Object, PlanRequest, Pose, Reason, RobotId,
        Strategy, V1,
    };

    pub fn cid(s: &str) -> ContainerId {
        ContainerId::new(s).expect("valid container id")
    }

    /// A state with the paper's two baskets and `objects` as (id, label, location).
    pub fn state(objects: &[(u32, &str, &str)]) -> EnvState {
        let mut holding = None;
        EnvState {
            v: V1,
            robot: RobotId::new("r1").expect("valid"),
            seq: 7,
            stamp_ms: 4200,
            objects: objects
                .iter()
                .enumerate()
                .map(|(i, &(id, label, loc))| Object {
                    id,
                    label: label.into(),
                    pose: Pose::at([0.30 + 0.05 * i as f64, -0.1 + 0.04 * i as f64, 0.03]),
                    location: match loc {
                        "table" => Location::Table,
                        "gripper" => {
                            holding = Some(id);
                            Location::Gripper
                        }
                        c => Location::Container(cid(c)),
                    },
                    confidence: 0.95,
                    category: None,
                })
                .collect(),
            containers: vec![
                Container {
                    id: cid("red_basket"),
                    label: "basket".into(),
                    min: [0.329, 0.37, 0.0],
                    max: [0.59, 0.6, 0.1],
                },
                Container {
                    id: cid("white_basket"),
                    label: "basket".into(),
                    min: [0.329, -0.6, 0.0],
                    max: [0.59, -0.37, 0.1],
                },
            ],
            gripper: Gripper { holding },
        }
    }

    pub fn sort_goal() -> Goal {
        Goal {
            v: V1,
            text: "Sort out objects to shape or kitchen items: shape items into the red_basket, \
                   food items into the white_basket."
                .into(),
            assign: Some(BTreeMap::from([
                ("shape".into(), cid("red_basket")),
                ("food".into(), cid("white_basket")),
            ])),
        }
    }

    pub fn request(state: EnvState, reason: Reason, strategy: Strategy) -> PlanRequest {
        PlanRequest {
            v: V1,
            robot: state.robot.clone(),
            request_id: "r1-0001".into(),
            seq: 1,
            reason,
            disturbances: vec![],
            goal: sort_goal(),
            state,
            image: Some(ImageData {
                encoding: ImageEncoding::Jpeg,
                data: Base64Bytes(vec![0xff, 0xd8, 0xff, 0xd9]),
            }),
            done: vec![],
            strategy: Some(strategy),
            deadline_ms: None,
            failure: None,
            background: false,
            waited_ms: None,
        }
    }

    /// The S2 moment: a second cube was added while sorting; the first cube and
    /// nothing else is in the red basket.
    pub fn s2_replan(strategy: Strategy) -> PlanRequest {
        let s = state(&[
            (1, "cube", "red_basket"),
            (2, "banana", "table"),
            (3, "tennis_ball", "table"),
            (4, "mustard_bottle", "table"),
            (5, "cube", "table"),
        ]);
        let mut r = request(s, Reason::Replan, strategy);
        r.seq = 2;
        r.request_id = "r1-0002".into();
        r.disturbances = vec![Disturbance {
            kind: DisturbanceKind::ObjectAdded,
            object: Some(5),
            container: None,
        }];
        r.done = vec![
            Action::Pick { object: 1 },
            Action::Place {
                object: 1,
                target: cid("red_basket"),
            },
        ];
        r
    }
}
