//! Recording the planner's traffic to MCAP (`planner.record`): every
//! request and reply, every rejected payload, and for each planned request
//! the exchange itself — prompt, model, raw answers, parse errors, the plan,
//! timings. `replay:FILE.mcap` answers from the exchanges.
//!
//! Channels (JSON with JSON Schema):
//! - `/planner/requests` — `PlanRequest`
//! - `/planner/replies` — `PlanReply`
//! - `/planner/exchanges` — [`ExchangeRecord`]
//! - `/planner/rejected` — [`RejectedRecord`]

use std::path::Path;

use proact_protocol::{Action, PlanReply, PlanRequest, ReplyError, TokenUsage};
use proact_runtime::record::{ChannelId, RecordError, Recorder};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::planner::Outcome;

pub const REQUESTS: &str = "/planner/requests";
pub const REPLIES: &str = "/planner/replies";
pub const EXCHANGES: &str = "/planner/exchanges";
pub const REJECTED: &str = "/planner/rejected";

/// The longest rejected payload kept, in bytes.
const MAX_REJECTED: usize = 64 * 1024;

/// One backend call of an exchange.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TurnRecord {
    /// The model's raw answer (or the symbolic plan, rendered).
    pub answer: Option<String>,
    /// Why it was not used.
    pub error: Option<String>,
    pub elapsed_ms: f64,
    /// Tokens the provider reported for the call.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub usage: Option<TokenUsage>,
}

/// A planned request: what was asked and what came back.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ExchangeRecord {
    pub robot: String,
    pub request_id: String,
    pub seq: u64,
    /// The request's fingerprint (16 hex digits); replay matches on it.
    pub fingerprint: String,
    pub backend: String,
    pub model: Option<String>,
    pub strategy: String,
    pub system: String,
    pub user: String,
    /// The attached image's MIME type and size (the bytes are in the request).
    pub image: Option<(String, usize)>,
    pub turns: Vec<TurnRecord>,
    pub plan: Option<Vec<Action>>,
    pub error: Option<ReplyError>,
}

/// A query that was refused `bad_request`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct RejectedRecord {
    pub key: String,
    pub error: String,
    /// The payload as UTF-8 (lossy), at most 64 KiB.
    pub payload: String,
}

/// The planner's recording.
#[derive(Debug)]
pub struct PlannerRecorder {
    rec: Recorder,
    requests: ChannelId,
    replies: ChannelId,
    exchanges: ChannelId,
    rejected: ChannelId,
}

fn schema_of<T: JsonSchema>() -> String {
    serde_json::to_string(&schemars::schema_for!(T)).unwrap_or_else(|_| "{}".into())
}

impl PlannerRecorder {
    pub fn create(path: &Path) -> Result<Self, RecordError> {
        let rec = Recorder::create(path)?;
        let schemas = proact_protocol::schema::all();
        let find = |name: &str| {
            schemas
                .iter()
                .find(|(n, _)| *n == name)
                .map(|(_, s)| s.clone())
                .unwrap_or_else(|| "{}".into())
        };
        Ok(Self {
            requests: rec.json_channel(REQUESTS, "proact.PlanRequest", &find("PlanRequest"))?,
            replies: rec.json_channel(REPLIES, "proact.PlanReply", &find("PlanReply"))?,
            exchanges: rec.json_channel(
                EXCHANGES,
                "proact.Exchange",
                &schema_of::<ExchangeRecord>(),
            )?,
            rejected: rec.json_channel(
                REJECTED,
                "proact.Rejected",
                &schema_of::<RejectedRecord>(),
            )?,
            rec,
        })
    }

    fn put<T: Serialize>(&self, ch: ChannelId, value: &T) {
        let result = serde_json::to_vec(value)
            .map_err(|e| e.to_string())
            .and_then(|bytes| self.rec.write_now(ch, &bytes).map_err(|e| e.to_string()));
        if let Err(e) = result {
            tracing::warn!("planner recording: {e}");
        }
    }

    pub fn request(&self, req: &PlanRequest) {
        self.put(self.requests, req);
    }

    pub fn reply(&self, reply: &PlanReply) {
        self.put(self.replies, reply);
    }

    pub fn rejected(&self, key: &str, error: &str, payload: &[u8]) {
        let payload = &payload[..payload.len().min(MAX_REJECTED)];
        self.put(
            self.rejected,
            &RejectedRecord {
                key: key.to_owned(),
                error: error.to_owned(),
                payload: String::from_utf8_lossy(payload).into_owned(),
            },
        );
    }

    pub fn exchange(
        &self,
        req: &PlanRequest,
        fingerprint: u64,
        backend: &str,
        model: Option<&str>,
        o: &Outcome,
    ) {
        let (plan, error) = match &o.result {
            Ok(p) => (Some(p.clone()), None),
            Err((code, message)) => (
                None,
                Some(ReplyError {
                    code: *code,
                    message: message.clone(),
                    retry_after_ms: None,
                }),
            ),
        };
        self.put(
            self.exchanges,
            &ExchangeRecord {
                robot: req.robot.to_string(),
                request_id: req.request_id.clone(),
                seq: req.seq,
                fingerprint: crate::fingerprint::hex(fingerprint),
                backend: backend.to_owned(),
                model: model.map(str::to_owned),
                strategy: o.strategy.to_string(),
                system: o.prompt.system.clone(),
                user: o.prompt.user.clone(),
                image: o
                    .prompt
                    .image
                    .as_ref()
                    .map(|i| (i.encoding.mime().to_owned(), i.data.0.len())),
                turns: o
                    .exchanges
                    .iter()
                    .map(|e| TurnRecord {
                        answer: e.answer.clone(),
                        error: e.error.clone(),
                        elapsed_ms: e.elapsed_ms,
                        usage: e.usage,
                    })
                    .collect(),
                plan,
                error,
            },
        );
    }

    pub fn flush(&self) {
        if let Err(e) = self.rec.flush() {
            tracing::warn!("planner recording: {e}");
        }
    }

    /// Writes the summary and closes the file (dropping it does the same,
    /// with a logged warning on failure).
    pub fn finish(&self) -> Result<(), RecordError> {
        self.rec.finish()
    }
}
