//! One request, planned: prompt → backend → parse → ground → validate, and
//! asking again with the error fed back, at most K times.

use std::sync::Arc;
use std::time::Instant;

use proact_protocol::{Action, ErrorCode, PlanRequest, Strategy, TokenUsage};

use crate::backend::{Answer, BackendError, Completion, Conversation, Turn, VlmBackend};
use crate::parse::{self, PlanError};
use crate::prompt::{self, Prompt};

/// One backend call and what came of it, for recordings.
#[derive(Debug, Clone, PartialEq)]
pub struct Exchange {
    /// The model's raw text (or the symbolic plan, rendered).
    pub answer: Option<String>,
    /// Why the answer was not used, if it was not.
    pub error: Option<String>,
    pub elapsed_ms: f64,
    /// Tokens the provider reported for this call.
    pub usage: Option<TokenUsage>,
}

/// The result of planning one request.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub strategy: Strategy,
    pub prompt: Prompt,
    pub exchanges: Vec<Exchange>,
    pub result: Result<Vec<Action>, (ErrorCode, String)>,
    /// With an `overloaded` result from a provider limit: when to ask again.
    pub retry_after: Option<std::time::Duration>,
}

impl Outcome {
    /// Backend calls made.
    pub fn attempts(&self) -> u32 {
        u32::try_from(self.exchanges.len()).unwrap_or(u32::MAX)
    }

    /// Tokens reported over all calls; `None` if no call reported any.
    pub fn usage(&self) -> Option<TokenUsage> {
        self.exchanges
            .iter()
            .fold(None, |sum, e| TokenUsage::add(sum, e.usage))
    }
}

/// Plans requests with one backend.
#[derive(Clone)]
pub struct Planner {
    backend: Arc<dyn VlmBackend>,
    max_attempts: u32,
    default_strategy: Strategy,
}

impl std::fmt::Debug for Planner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Planner")
            .field("backend", &self.backend.name())
            .field("max_attempts", &self.max_attempts)
            .field("default_strategy", &self.default_strategy)
            .finish()
    }
}

impl Planner {
    pub fn new(
        backend: Arc<dyn VlmBackend>,
        max_attempts: u32,
        default_strategy: Strategy,
    ) -> Self {
        Self {
            backend,
            max_attempts: max_attempts.max(1),
            default_strategy,
        }
    }

    pub fn backend(&self) -> &Arc<dyn VlmBackend> {
        &self.backend
    }

    /// Plans `req`. Never panics on a bad answer: a backend failure is
    /// `backend_error`, a goal it cannot plan is `unsupported`, K invalid
    /// answers are `invalid_plan`.
    pub async fn plan(&self, req: &PlanRequest) -> Outcome {
        self.plan_after(req, std::time::Duration::ZERO).await
    }

    /// [`Self::plan`] for a request whose robot has already waited `waited`
    /// for it (queued at the scheduler, the credited `waited_ms` of a
    /// re-sent copy): where a provider limit binds, its calls take their
    /// place among the waiting ones by that first ask.
    pub async fn plan_after(&self, req: &PlanRequest, waited: std::time::Duration) -> Outcome {
        let asked = tokio::time::Instant::now()
            .checked_sub(waited)
            .unwrap_or_else(tokio::time::Instant::now);
        let strategy = req.strategy.unwrap_or(self.default_strategy);
        let prompt = if self.backend.reads_prompt() {
            prompt::build(req, strategy)
        } else {
            Prompt {
                system: String::new(),
                user: String::new(),
                image: None,
            }
        };
        let mut turns: Vec<Turn> = Vec::new();
        let mut exchanges = Vec::new();
        let mut last_error = String::new();
        let deadline = req
            .deadline_ms
            .map(|ms| tokio::time::Instant::now() + std::time::Duration::from_millis(ms));
        for _ in 0..self.max_attempts {
            // Provider limits: every attempt is a call; wait for its turn.
            let admitted = match self.backend.limiter() {
                Some(l) => {
                    let tokens = l.estimate(&prompt, &turns);
                    match l
                        .admit_asked(tokens, !req.background, asked, deadline)
                        .await
                    {
                        Ok(a) => Some((l, a)),
                        Err(refused) => {
                            return Outcome {
                                strategy,
                                prompt,
                                exchanges,
                                result: Err((ErrorCode::Overloaded, refused.message)),
                                retry_after: refused.retry_after,
                            };
                        }
                    }
                }
                None => None,
            };
            let started = Instant::now();
            let answer = self
                .backend
                .complete(Conversation {
                    request: req,
                    strategy,
                    prompt: &prompt,
                    turns: &turns,
                })
                .await;
            let elapsed_ms = started.elapsed().as_secs_f64() * 1e3;
            let usage = answer.as_ref().ok().and_then(|c| c.usage);
            if let Some((l, a)) = admitted {
                l.settle(a, usage.map(|u| (u.prompt, u.answer)));
            }
            let (text, checked) = match answer.map(|c: Completion| c.answer) {
                Err(e) => {
                    exchanges.push(Exchange {
                        answer: None,
                        error: Some(e.to_string()),
                        elapsed_ms,
                        usage: None,
                    });
                    let code = match e {
                        BackendError::Unsupported(_) => ErrorCode::Unsupported,
                        BackendError::Failed(_) => ErrorCode::BackendError,
                    };
                    return Outcome {
                        strategy,
                        prompt,
                        exchanges,
                        result: Err((code, e.to_string())),
                        retry_after: None,
                    };
                }
                Ok(Answer::Actions(actions)) => {
                    let text = actions
                        .iter()
                        .map(ToString::to_string)
                        .collect::<Vec<_>>()
                        .join(", ");
                    let checked = parse::validate(&actions, &req.state).map(|()| actions);
                    (text, checked)
                }
                Ok(Answer::Text(text)) => {
                    let checked = check_text(&text, req, strategy);
                    (text, checked)
                }
            };
            match checked {
                Ok(actions) => {
                    exchanges.push(Exchange {
                        answer: Some(text),
                        error: None,
                        elapsed_ms,
                        usage,
                    });
                    return Outcome {
                        strategy,
                        prompt,
                        exchanges,
                        result: Ok(actions),
                        retry_after: None,
                    };
                }
                Err(e) => {
                    last_error = e.to_string();
                    exchanges.push(Exchange {
                        answer: Some(text.clone()),
                        error: Some(last_error.clone()),
                        elapsed_ms,
                        usage,
                    });
                    turns.push(Turn {
                        answer: text,
                        feedback: prompt::feedback(&e),
                    });
                }
            }
        }
        let n = exchanges.len();
        Outcome {
            strategy,
            prompt,
            exchanges,
            result: Err((
                ErrorCode::InvalidPlan,
                format!("no valid plan after {n} attempt(s); last: {last_error}"),
            )),
            retry_after: None,
        }
    }
}

fn check_text(text: &str, req: &PlanRequest, strategy: Strategy) -> Result<Vec<Action>, PlanError> {
    let steps = parse::parse_answer(text)?;
    let actions = parse::ground(&steps, &req.state, strategy)?;
    parse::validate(&actions, &req.state)?;
    Ok(actions)
}
