//! The builtin planner as a backend. It ignores the prompt: it reads the
//! request's state and `goal.assign` and answers the optimal plan at once.

use crate::backend::{Answer, BackendError, BoxFuture, Completion, Conversation, VlmBackend};
use crate::builtin;

/// The optimal symbolic planner. An oracle, not a VLM.
#[derive(Debug, Clone, Default)]
pub struct BuiltinBackend;

impl VlmBackend for BuiltinBackend {
    fn name(&self) -> &'static str {
        "builtin"
    }

    fn model(&self) -> Option<&str> {
        None
    }

    fn max_concurrency(&self) -> usize {
        usize::MAX
    }

    fn is_instant(&self) -> bool {
        true
    }

    fn reads_prompt(&self) -> bool {
        false
    }

    fn complete<'a>(
        &'a self,
        c: Conversation<'a>,
    ) -> BoxFuture<'a, Result<Completion, BackendError>> {
        Box::pin(std::future::ready(answer(c).map(Completion::from)))
    }
}

/// The optimal plan for the conversation's request, as a backend answer
/// ([`builtin::replan`]: after a pick failed on an object in the way,
/// that object first).
pub fn answer(c: Conversation<'_>) -> Result<Answer, BackendError> {
    let r = c.request;
    builtin::replan(&r.state, &r.goal, r.failure.as_ref(), &r.done)
        .map(Answer::Actions)
        .map_err(|e| BackendError::Unsupported(e.to_string()))
}
