//! `replay:FILE.mcap`: answers from a planner recording. Each request is
//! matched by its fingerprint to a recorded exchange, and turn k of the
//! conversation gets the answer recorded for turn k, so re-asks replay too.
//! An evaluation recorded once against a paid API can be re-run offline.

use std::collections::HashMap;
use std::path::Path;

use proact_protocol::TokenUsage;

use crate::backend::{Answer, BackendError, BoxFuture, Completion, Conversation, VlmBackend};
use crate::fingerprint::{fingerprint, hex};
use crate::record::{EXCHANGES, ExchangeRecord};

/// One recorded call: its answer (none where the call failed) and the
/// tokens it reported.
type RecordedTurn = (Option<String>, Option<TokenUsage>);

#[derive(Debug)]
pub struct ReplayBackend {
    /// Per fingerprint, each turn's call.
    answers: HashMap<String, Vec<RecordedTurn>>,
    backend: String,
    model: Option<String>,
    /// Whether the recorded backend read prompts (images were sent).
    read_prompts: bool,
}

impl ReplayBackend {
    /// Loads every exchange of the recording at `path`.
    pub fn load(path: &Path) -> Result<Self, String> {
        let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let stream = mcap::MessageStream::new(&bytes)
            .map_err(|e| format!("{}: not an MCAP file: {e}", path.display()))?;
        let mut answers = HashMap::new();
        let (mut backend, mut model) = (String::from("replay"), None);
        let mut read_prompts = false;
        for m in stream {
            let m = m.map_err(|e| format!("{}: {e}", path.display()))?;
            if m.channel.topic != EXCHANGES {
                continue;
            }
            let x: ExchangeRecord = serde_json::from_slice(&m.data).map_err(|e| {
                format!(
                    "{}: a {EXCHANGES} message does not parse: {e}",
                    path.display()
                )
            })?;
            backend = x.backend.clone();
            model = x.model.clone();
            read_prompts |= x.image.is_some() || !x.user.is_empty();
            answers.insert(
                x.fingerprint,
                x.turns.into_iter().map(|t| (t.answer, t.usage)).collect(),
            );
        }
        if answers.is_empty() {
            return Err(format!(
                "{}: no {EXCHANGES} messages; record one with planner.record = \"FILE.mcap\"",
                path.display()
            ));
        }
        tracing::info!(
            "replaying {} exchanges recorded from {backend}{}",
            answers.len(),
            model
                .as_deref()
                .map(|m| format!(" ({m})"))
                .unwrap_or_default()
        );
        Ok(Self {
            answers,
            backend,
            model,
            read_prompts,
        })
    }

    pub fn len(&self) -> usize {
        self.answers.len()
    }

    pub fn is_empty(&self) -> bool {
        self.answers.is_empty()
    }
}

impl VlmBackend for ReplayBackend {
    fn name(&self) -> &'static str {
        "replay"
    }

    fn model(&self) -> Option<&str> {
        self.model.as_deref()
    }

    fn max_concurrency(&self) -> usize {
        usize::MAX
    }

    /// As the recorded backend: a recording of a symbolic planner (no
    /// prompt, no image) is replayed without building prompts, so the
    /// requests match it (an image is part of the fingerprint).
    fn reads_prompt(&self) -> bool {
        self.read_prompts
    }

    fn complete<'a>(
        &'a self,
        c: Conversation<'a>,
    ) -> BoxFuture<'a, Result<Completion, BackendError>> {
        let fp = hex(fingerprint(c.request));
        let result = match self.answers.get(&fp) {
            None => Err(BackendError::Failed(format!(
                "no recorded answer for request {} (fingerprint {fp}) in the {} recording",
                c.request.request_id, self.backend
            ))),
            Some(turns) => match turns.get(c.turns.len()) {
                Some((Some(text), usage)) => Ok(Completion {
                    answer: Answer::Text(text.clone()),
                    usage: *usage,
                }),
                Some((None, _)) => Err(BackendError::Failed(format!(
                    "the recorded call {} of fingerprint {fp} had failed",
                    c.turns.len() + 1
                ))),
                None => Err(BackendError::Failed(format!(
                    "the recording has only {} answer(s) for fingerprint {fp}",
                    turns.len()
                ))),
            },
        };
        Box::pin(std::future::ready(result))
    }
}
