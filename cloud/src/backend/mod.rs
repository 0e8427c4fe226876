//! `VlmBackend`: what answers a planning prompt. The planner service owns the
//! trait; each backend lives in its own file beside it.
//!
//! - [`builtin`]: the optimal symbolic planner (needs no key, no network);
//! - [`scripted`]: scripted answers with a set latency, for tests and benches;
//! - [`flawed`]: the builtin plan with seeded faults of the kinds VLM
//!   answers have (synthetic, for stress tests);
//! - HTTP backends (OpenAI-compatible, Gemini, Anthropic) and replay from a
//!   recording build on the same trait.

pub mod anthropic;
pub mod builtin;
pub mod flawed;
pub mod gemini;
pub mod http;
pub mod openai;
pub mod replay;
pub mod scripted;

use std::future::Future;
use std::pin::Pin;

use proact_protocol::{Action, PlanRequest, Strategy, TokenUsage};

use crate::prompt::Prompt;
use serde::Deserialize;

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

/// A backend's answer to one call, with the tokens it cost where the
/// provider reports them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Completion {
    pub answer: Answer,
    pub usage: Option<TokenUsage>,
}

impl From<Answer> for Completion {
    fn from(answer: Answer) -> Self {
        Self {
            answer,
            usage: None,
        }
    }
}

/// Reads a provider's token counts from `v[block][prompt]` and
/// `v[block][answer]`; `None` unless both are present.
pub(crate) fn usage_at(
    v: &serde_json::Value,
    block: &str,
    prompt: &str,
    answer: &str,
) -> Option<TokenUsage> {
    let u = v.get(block)?;
    Some(TokenUsage {
        prompt: u.get(prompt)?.as_u64()?,
        answer: u.get(answer)?.as_u64()?,
    })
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
    /// The provider limits this backend's calls go through, if any
    /// (`[planner.limits]`; the HTTP backends and test backends).
    fn limiter(&self) -> Option<&std::sync::Arc<crate::limits::Limiter>> {
        None
    }

    fn complete<'a>(
        &'a self,
        conversation: Conversation<'a>,
    ) -> BoxFuture<'a, Result<Completion, BackendError>>;
}

/// One provider's endpoint, model and key variable (`[planner.openai]`,
/// `[planner.gemini]`, `[planner.anthropic]`).
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ProviderSettings {
    pub base_url: String,
    pub model: String,
    pub api_key_env: String,
    pub temperature: f64,
    pub max_tokens: u32,
    pub json_mode: bool,
}

impl ProviderSettings {
    fn with(base_url: &str, model: &str, api_key_env: &str) -> Self {
        Self {
            base_url: base_url.into(),
            model: model.into(),
            api_key_env: api_key_env.into(),
            temperature: 0.0,
            max_tokens: 1024,
            json_mode: true,
        }
    }

    pub fn openai() -> Self {
        Self::with("https://api.openai.com/v1", "gpt-4o", "OPENAI_API_KEY")
    }

    pub fn gemini() -> Self {
        Self::with(
            "https://generativelanguage.googleapis.com/v1beta",
            "gemini-2.5-pro",
            "GEMINI_API_KEY",
        )
    }

    pub fn anthropic() -> Self {
        Self {
            // The messages API has no JSON response format.
            json_mode: false,
            ..Self::with(
                "https://api.anthropic.com/v1",
                "claude-opus-4-20250514",
                "ANTHROPIC_API_KEY",
            )
        }
    }
}

impl Default for ProviderSettings {
    fn default() -> Self {
        Self::openai()
    }
}
