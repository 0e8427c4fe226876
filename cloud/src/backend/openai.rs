//! Any OpenAI-compatible chat-completions endpoint: OpenAI, vLLM, Ollama,
//! LiteLLM, llama.cpp's server. `POST {base_url}/chat/completions` with the
//! image as a base64 data URL content part.

use std::sync::atomic::{AtomicBool, Ordering};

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

#[derive(Debug)]
pub struct OpenAiBackend {
    http: HttpClient,
    url: String,
    model: String,
    key: Option<Secret>,
    temperature: f64,
    max_tokens: u32,
    /// Cleared when the server refuses `response_format`.
    json_mode: AtomicBool,
    max_concurrency: usize,
}

impl OpenAiBackend {
    /// `key` may be absent for local servers that need none.
    pub fn new(
        p: &ProviderSettings,
        http: &HttpSettings,
        key: Option<Secret>,
    ) -> Result<Self, String> {
        Ok(Self {
            http: HttpClient::new(http)?.limited(p.max_tokens),
            url: format!("{}/chat/completions", p.base_url.trim_end_matches('/')),
            model: p.model.clone(),
            key,
            temperature: p.temperature,
            max_tokens: p.max_tokens,
            json_mode: AtomicBool::new(p.json_mode),
            max_concurrency: http.max_concurrency,
        })
    }

    fn body(&self, c: &Conversation<'_>, json_mode: bool) -> Value {
        let mut user = vec![json!({ "type": "text", "text": c.prompt.user })];
        if let Some(img) = &c.prompt.image {
            let url = format!(
                "data:{};base64,{}",
                img.encoding.mime(),
                BASE64.encode(&img.data.0)
            );
            user.push(json!({ "type": "image_url", "image_url": { "url": url } }));
        }
        let mut messages = vec![
            json!({ "role": "system", "content": c.prompt.system }),
            json!({ "role": "user", "content": user }),
        ];
        for t in c.turns {
            messages.push(json!({ "role": "assistant", "content": t.answer }));
            messages.push(json!({ "role": "user", "content": t.feedback }));
        }
        let mut body = json!({
            "model": self.model,
            "messages": messages,
            "temperature": self.temperature,
            "max_tokens": self.max_tokens,
        });
        if json_mode {
            body["response_format"] = json!({ "type": "json_object" });
        }
        body
    }

    async fn call(&self, c: Conversation<'_>) -> Result<Completion, BackendError> {
        let headers: Vec<(&'static str, String)> = self
            .key
            .iter()
            .map(|k| ("authorization", format!("Bearer {}", k.expose())))
            .collect();
        let json_mode = self.json_mode.load(Ordering::Relaxed);
        let response = match self
            .http
            .post_json(&self.url, &headers, &self.body(&c, json_mode))
            .await
        {
            // Servers without JSON mode refuse the field with a 400 or 422.
            Err(e)
                if json_mode
                    && matches!(e.status, Some(400 | 422))
                    && e.message.contains("response_format") =>
            {
                tracing::info!(
                    "{} does not support response_format; asking without it",
                    self.url
                );
                self.json_mode.store(false, Ordering::Relaxed);
                self.http
                    .post_json(&self.url, &headers, &self.body(&c, false))
                    .await?
            }
            other => other?,
        };
        let text = content(&response).ok_or_else(|| {
            BackendError::Failed(format!(
                "POST {}: no choices[0].message.content in the response",
                self.url
            ))
        })?;
        Ok(Completion {
            answer: Answer::Text(text),
            usage: usage_at(&response, "usage", "prompt_tokens", "completion_tokens"),
        })
    }
}

/// `choices[0].message.content`, as a string or as text parts.
fn content(v: &Value) -> Option<String> {
    let c = v.get("choices")?.get(0)?.get("message")?.get("content")?;
    match c {
        Value::String(s) => Some(s.clone()),
        Value::Array(parts) => {
            let text: Vec<&str> = parts
                .iter()
                .filter_map(|p| p.get("text")?.as_str())
                .collect();
            (!text.is_empty()).then(|| text.join(""))
        }
        _ => None,
    }
}

impl VlmBackend for OpenAiBackend {
    fn name(&self) -> &'static str {
        "openai"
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
