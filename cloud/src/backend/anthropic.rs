//! Anthropic: `POST {base_url}/messages` with the image as a base64 image
//! block. The messages API has no JSON mode; the prompt asks for JSON and
//! the parser copes with prose around it.

use base64::Engine as _;
use base64::engine::general_purpose::STANDARD as BASE64;
use proact_runtime::Secret;
use serde_json::{Value, json};

use super::ProviderSettings;
use super::http::HttpSettings;
use crate::backend::http::HttpClient;
use crate::backend::{
    Answer, BackendError, BoxFuture, Completion, Conversation, VlmBackend, usage_at,
};

/// The API version this backend speaks.
const ANTHROPIC_VERSION: &str = "2023-06-01";

#[derive(Debug)]
pub struct AnthropicBackend {
    http: HttpClient,
    url: String,
    model: String,
    key: Secret,
    temperature: f64,
    max_tokens: u32,
    max_concurrency: usize,
}

impl AnthropicBackend {
    pub fn new(p: &ProviderSettings, http: &HttpSettings, key: Secret) -> Result<Self, String> {
        Ok(Self {
            http: HttpClient::new(http)?.limited(p.max_tokens),
            url: format!("{}/messages", p.base_url.trim_end_matches('/')),
            model: p.model.clone(),
            key,
            temperature: p.temperature,
            max_tokens: p.max_tokens,
            max_concurrency: http.max_concurrency,
        })
    }

    fn body(&self, c: &Conversation<'_>) -> Value {
        let mut user = Vec::new();
        if let Some(img) = &c.prompt.image {
            user.push(json!({
                "type": "image",
                "source": { "type": "base64", "media_type": img.encoding.mime(), "data": BASE64.encode(&img.data.0) }
            }));
        }
        user.push(json!({ "type": "text", "text": c.prompt.user }));
        let mut messages = vec![json!({ "role": "user", "content": user })];
        for t in c.turns {
            messages.push(json!({ "role": "assistant", "content": t.answer }));
            messages.push(json!({ "role": "user", "content": t.feedback }));
        }
        json!({
            "model": self.model,
            "max_tokens": self.max_tokens,
            "temperature": self.temperature,
            "system": c.prompt.system,
            "messages": messages,
        })
    }

    async fn call(&self, c: Conversation<'_>) -> Result<Completion, BackendError> {
        let headers = [
            ("x-api-key", self.key.expose().to_owned()),
            ("anthropic-version", ANTHROPIC_VERSION.to_owned()),
        ];
        let response = self
            .http
            .post_json(&self.url, &headers, &self.body(&c))
            .await?;
        let blocks = response.get("content").and_then(Value::as_array);
        let text: Vec<&str> = blocks
            .into_iter()
            .flatten()
            .filter(|b| b.get("type").and_then(Value::as_str) == Some("text"))
            .filter_map(|b| b.get("text")?.as_str())
            .collect();
        if text.is_empty() {
            return Err(BackendError::Failed(format!(
                "POST {}: no text block in the response",
                self.url
            )));
        }
        Ok(Completion {
            answer: Answer::Text(text.join("")),
            usage: usage_at(&response, "usage", "input_tokens", "output_tokens"),
        })
    }
}

impl VlmBackend for AnthropicBackend {
    fn name(&self) -> &'static str {
        "anthropic"
    }

    fn model(&self) -> Option<&str> {
        Some(&self.model)
    }

    fn max_concurrency(&self) -> usize {
        self.max_concurrency
    }

    fn limiter(&self) -> Option<&std::sync::Arc<crate::limits::Limiter>> {
        self.http.limiter()
    }

    fn complete<'a>(
        &'a self,
        c: Conversation<'a>,
    ) -> BoxFuture<'a, Result<Completion, BackendError>> {
        Box::pin(self.call(c))
    }
}
