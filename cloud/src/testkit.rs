//! An in-process fake VLM server for tests and demos without network: it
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
