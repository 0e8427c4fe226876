//! The HTTP client the VLM backends share: rustls (ring), connect and read
//! timeouts, and retries with exponential backoff and full jitter on 429,
//! 5xx, timeouts and connection failures, honouring `Retry-After`.
//!
//! Errors name the URL and the HTTP status and quote the start of the body;
//! they never contain request headers, so an API key cannot leak through
//! them, through logs or into recordings.

use std::time::Duration;

use reqwest::StatusCode;
use reqwest::header::{HeaderMap, HeaderName, HeaderValue, RETRY_AFTER};
use serde_json::Value;

use crate::backend::BackendError;
use serde::Deserialize;

/// How much of an error body an error message quotes.
const BODY_QUOTE: usize = 300;

/// Retry and timeout policy, from `[planner.http]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RetryPolicy {
    pub max_retries: u32,
    pub backoff_initial: Duration,
    pub backoff_max: Duration,
}

impl RetryPolicy {
    /// The wait before retry `n` (0-based): uniformly random in
    /// `[0, min(max, initial · 2^n)]` ("full jitter"), or what the server's
    /// `Retry-After` asked for, capped at `backoff_max`.
    pub fn delay(&self, n: u32, retry_after: Option<Duration>) -> Duration {
        if let Some(d) = retry_after {
            return d.min(self.backoff_max);
        }
        let ceiling = self
            .backoff_initial
            .saturating_mul(1u32.checked_shl(n).unwrap_or(u32::MAX))
            .min(self.backoff_max);
        ceiling.mul_f64(fastrand::f64())
    }
}

/// A POST that failed in a way worth retrying, or not.
#[derive(Debug)]
enum Attempt {
    Retry {
        reason: String,
        retry_after: Option<Duration>,
    },
    Fail(String),
}

/// A JSON-over-HTTPS client with the retry policy.
#[derive(Debug, Clone)]
pub struct HttpClient {
    client: reqwest::Client,
    policy: RetryPolicy,
    limits: crate::limits::LimitSettings,
    /// Provider limits and the retry budget, once [`limited`](Self::limited).
    limiter: Option<std::sync::Arc<crate::limits::Limiter>>,
}

/// Installs rustls' crypto provider for this process; reqwest is built
/// without a default one, and building a client without it panics. Ring is
/// ours because it builds with a plain C compiler (aws-lc-rs needs cmake);
/// rustls marks it deprecated for lacking post-quantum key exchange, which
/// VLM APIs do not require. Calling it again is harmless.
pub fn install_crypto() {
    #[allow(deprecated)]
    let _ = rustls::crypto::ring::default_provider().install_default();
}

impl HttpClient {
    pub fn new(cfg: &HttpSettings) -> Result<Self, String> {
        install_crypto();
        let client = reqwest::Client::builder()
            .connect_timeout(Duration::from_millis(cfg.connect_timeout_ms))
            .timeout(Duration::from_millis(cfg.request_timeout_ms))
            .user_agent(concat!("proact-cloud/", env!("CARGO_PKG_VERSION")))
            .build()
            .map_err(|e| format!("cannot build the HTTP client: {e}"))?;
        Ok(Self {
            client,
            policy: RetryPolicy {
                max_retries: cfg.max_retries,
                backoff_initial: Duration::from_millis(cfg.backoff_initial_ms),
                backoff_max: Duration::from_millis(cfg.backoff_max_ms),
            },
            limits: cfg.limits,
            limiter: None,
        })
    }

    /// With `[planner.http.limits]` enforced (rates, spend, retry budget);
    /// `answer_tokens` is the provider's `max_tokens`, counted in estimates.
    pub fn limited(mut self, answer_tokens: u32) -> Self {
        self.limiter = Some(std::sync::Arc::new(crate::limits::Limiter::new(
            self.limits,
            answer_tokens,
        )));
        self
    }

    pub fn limiter(&self) -> Option<&std::sync::Arc<crate::limits::Limiter>> {
        self.limiter.as_ref()
    }

    /// POSTs `body` as JSON and returns the JSON response, retrying as the
    /// policy says. `headers` are sent but never appear in errors.
    pub async fn post_json(
        &self,
        url: &str,
        headers: &[(&'static str, String)],
        body: &Value,
    ) -> Result<Value, HttpError> {
        let mut header_map = HeaderMap::new();
        for (name, value) in headers {
            let value = HeaderValue::from_str(value).map_err(|_| HttpError {
                status: None,
                message: format!("header {name} has a value that cannot be sent"),
            })?;
            header_map.insert(HeaderName::from_static(name), value);
        }
        let mut retries = 0;
        loop {
            match self.attempt(url, &header_map, body).await {
                Ok(v) => return Ok(v),
                Err((status, Attempt::Fail(message))) => return Err(HttpError { status, message }),
                Err((
                    status,
                    Attempt::Retry {
                        reason,
                        retry_after,
                    },
                )) => {
                    if retries >= self.policy.max_retries {
                        return Err(HttpError {
                            status,
                            message: format!("{reason} (gave up after {} retries)", retries),
                        });
                    }
                    if let Some(l) = &self.limiter
                        && !l.retry()
                    {
                        return Err(HttpError {
                            status,
                            message: format!(
                                "{reason} (not retried: the retry budget of {:.0} % of the \
                                 calls in the last minute is spent)",
                                l.settings().retry_budget * 100.0
                            ),
                        });
                    }
                    let wait = self.policy.delay(retries, retry_after);
                    tracing::debug!("POST {url}: {reason}; retrying in {wait:?}");
                    tokio::time::sleep(wait).await;
                    // A retry is one more request against the rate limit.
                    if let Some(l) = &self.limiter {
                        match l.admit(0, true, None).await {
                            Ok(a) => l.settle(a, Some((0, 0))),
                            Err(refused) => {
                                return Err(HttpError {
                                    status,
                                    message: format!("{reason} (not retried: {})", refused.message),
                                });
                            }
                        }
                    }
                    retries += 1;
                }
            }
        }
    }

    async fn attempt(
        &self,
        url: &str,
        headers: &HeaderMap,
        body: &Value,
    ) -> Result<Value, (Option<u16>, Attempt)> {
        let response = self
            .client
            .post(url)
            .headers(headers.clone())
            .json(body)
            .send()
            .await
            .map_err(|e| {
                let what = if e.is_timeout() {
                    "timed out"
                } else if e.is_connect() {
                    "could not connect"
                } else {
                    "failed"
                };
                (
                    None,
                    Attempt::Retry {
                        reason: format!("POST {url} {what}: {}", without_url(&e)),
                        retry_after: None,
                    },
                )
            })?;
        let status = response.status();
        let retry_after = retry_after(response.headers());
        let text = response.text().await.map_err(|e| {
            (
                Some(status.as_u16()),
                Attempt::Retry {
                    reason: format!(
                        "POST {url}: reading the response failed: {}",
                        without_url(&e)
                    ),
                    retry_after: None,
                },
            )
        })?;
        if status.is_success() {
            return serde_json::from_str(&text).map_err(|e| {
                (
                    Some(status.as_u16()),
                    Attempt::Fail(format!(
                        "POST {url}: the response is not JSON ({e}): {}",
                        quote(&text)
                    )),
                )
            });
        }
        let message = format!("POST {url}: HTTP {status}: {}", quote(&text));
        if status == StatusCode::TOO_MANY_REQUESTS || status.is_server_error() {
            Err((
                Some(status.as_u16()),
                Attempt::Retry {
                    reason: message,
                    retry_after,
                },
            ))
        } else {
            Err((Some(status.as_u16()), Attempt::Fail(message)))
        }
    }
}

/// A failed POST: the final HTTP status (if there was a response) and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HttpError {
    pub status: Option<u16>,
    pub message: String,
}

impl From<HttpError> for BackendError {
    fn from(e: HttpError) -> Self {
        BackendError::Failed(e.message)
    }
}

/// `Retry-After` in seconds (the HTTP-date form is rare from APIs; treated as absent).
fn retry_after(headers: &HeaderMap) -> Option<Duration> {
    let v = headers.get(RETRY_AFTER)?.to_str().ok()?.trim();
    v.parse::<f64>()
        .ok()
        .filter(|s| s.is_finite() && *s >= 0.0)
        .map(Duration::from_secs_f64)
}

fn quote(body: &str) -> String {
    let body = body.trim();
    match body.char_indices().nth(BODY_QUOTE) {
        Some((i, _)) => format!("{}…", &body[..i]),
        None => body.to_owned(),
    }
}

/// reqwest errors print the URL, which is already in our message.
fn without_url(e: &reqwest::Error) -> String {
    let mut s = e.to_string();
    if let Some(url) = e.url() {
        s = s.replace(&format!(" for url ({url})"), "");
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_is_jittered_exponential_and_capped() {
        let p = RetryPolicy {
            max_retries: 5,
            backoff_initial: Duration::from_millis(100),
            backoff_max: Duration::from_millis(1000),
        };
        for n in 0..10 {
            let ceiling = Duration::from_millis((100u64 << n.min(10)).min(1000));
            for _ in 0..50 {
                assert!(p.delay(n, None) <= ceiling);
            }
        }
        assert_eq!(
            p.delay(0, Some(Duration::from_millis(300))),
            Duration::from_millis(300)
        );
        assert_eq!(
            p.delay(0, Some(Duration::from_secs(60))),
            Duration::from_millis(1000)
        );
    }

    #[test]
    fn retry_after_seconds() {
        let mut h = HeaderMap::new();
        h.insert(RETRY_AFTER, HeaderValue::from_static("2"));
        assert_eq!(retry_after(&h), Some(Duration::from_secs(2)));
        h.insert(
            RETRY_AFTER,
            HeaderValue::from_static("Wed, 21 Oct 2015 07:28:00 GMT"),
        );
        assert_eq!(retry_after(&h), None);
    }
}

/// How the HTTP backends call their APIs (`[planner.http]`).
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HttpSettings {
    pub connect_timeout_ms: u64,
    pub request_timeout_ms: u64,
    pub max_retries: u32,
    pub backoff_initial_ms: u64,
    pub backoff_max_ms: u64,
    pub max_concurrency: usize,
    /// `[planner.http.limits]`: the provider's rate limits, retry and
    /// spend budgets (crate::limits).
    pub limits: crate::limits::LimitSettings,
}

impl Default for HttpSettings {
    fn default() -> Self {
        Self {
            connect_timeout_ms: 5_000,
            request_timeout_ms: 60_000,
            max_retries: 4,
            backoff_initial_ms: 500,
            backoff_max_ms: 8_000,
            max_concurrency: 8,
            limits: crate::limits::LimitSettings::default(),
        }
    }
}
