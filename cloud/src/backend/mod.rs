//! `VlmBackend`: what answers a planning prompt. The planner service owns the
//! trait; each backend lives in its own file beside it.
//!
//! - [`builtin`]: the optimal symbolic planner (needs no key, no network);
//! - [`scripted`]: scripted answers with a set latency, for tests and benches;
//! - HTTP backends (OpenAI-compatible, Gemini, Anthropic) and replay from a
//!   recording build on the same trait.

pub mod anthropic;
pub mod builtin;
pub mod gemini;
pub mod http;
pub mod openai;
pub mod replay;
pub mod scripted;

use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;

use proact_protocol::{Action, PlanRequest, Strategy};

use crate::config::{BackendKind, PlannerConfig};
use crate::prompt::Prompt;

/// A boxed future, so that backends can be trait objects.
pub type BoxFuture<'a, T> = Pin<Box<dyn Future<Output = T> + Send + 'a>>;

/// What a backend is asked: the request, its prompt, and the conversation so
/// far when an earlier answer was invalid and the model is asked again.
#[derive(Debug, Clone, Copy)]
pub struct Conversation<'a> {
    pub request: &'a PlanRequest,
    pub strategy: Strategy,
    pub prompt: &'a Prompt,
    /// Earlier answers and the feedback given on each, oldest first.
    pub turns: &'a [Turn],
}

/// One failed exchange: what the model said and what it was told.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Turn {
    pub answer: String,
    pub feedback: String,
}

/// A backend's answer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Answer {
    /// Text from a model, to be parsed, grounded and validated.
    Text(String),
    /// Actions from a symbolic planner (still validated).
    Actions(Vec<Action>),
}

/// Why a backend gave no answer.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum BackendError {
    /// The backend cannot plan this request at all (e.g. builtin without
    /// `goal.assign`); asking again will not help.
    #[error("{0}")]
    Unsupported(String),
    /// The call failed after the backend's own retries (HTTP status,
    /// timeout, refused connection, unreadable response).
    #[error("{0}")]
    Failed(String),
}

/// A planner backend.
pub trait VlmBackend: Send + Sync {
    /// The name replies carry in `backend` (`builtin`, `openai`, ...).
    fn name(&self) -> &'static str;

    /// The model replies carry in `model`, if there is one.
    fn model(&self) -> Option<&str>;

    /// How many calls to this backend may be in flight at once.
    fn max_concurrency(&self) -> usize;

    /// Whether the backend answers at once, without I/O (the builtin
    /// planner): the service then plans inline instead of in a task.
    fn is_instant(&self) -> bool {
        false
    }

    /// Whether the backend reads the prompt; a symbolic planner does not,
    /// so none is built for it.
    fn reads_prompt(&self) -> bool {
        true
    }

    /// Answers one turn of the conversation.
    fn complete<'a>(
        &'a self,
        conversation: Conversation<'a>,
    ) -> BoxFuture<'a, Result<Answer, BackendError>>;
}

/// The backend the config names. API keys are read here, from the
/// environment variables the config names.
pub fn from_config(config: &PlannerConfig) -> Result<Arc<dyn VlmBackend>, String> {
    let raw = &config.raw;
    let key = |p: &crate::config::ProviderRaw, name: &str| {
        proact_runtime::Secret::require(
            &p.api_key_env,
            &format!("planner.{name}.api_key_env"),
            name,
        )
        .map_err(|e| e.to_string())
    };
    Ok(match &config.backend {
        BackendKind::Builtin => Arc::new(builtin::BuiltinBackend),
        BackendKind::OpenAi => {
            let p = &raw.openai;
            let secret = proact_runtime::Secret::from_env(&p.api_key_env);
            if secret.is_none() && p.base_url.contains("api.openai.com") {
                key(p, "openai")?;
            }
            if secret.is_none() {
                tracing::warn!(
                    "{} is not set; calling {} without an API key",
                    p.api_key_env,
                    p.base_url
                );
            }
            Arc::new(openai::OpenAiBackend::new(p, &raw.http, secret)?)
        }
        BackendKind::Gemini => Arc::new(gemini::GeminiBackend::new(
            &raw.gemini,
            &raw.http,
            key(&raw.gemini, "gemini")?,
        )?),
        BackendKind::Anthropic => Arc::new(anthropic::AnthropicBackend::new(
            &raw.anthropic,
            &raw.http,
            key(&raw.anthropic, "anthropic")?,
        )?),
        BackendKind::Replay(path) => Arc::new(
            replay::ReplayBackend::load(path)
                .map_err(|e| format!("planner.backend replay: {e}"))?,
        ),
    })
}
