//! Google Gemini: `POST {base_url}/models/{model}:generateContent` with the
//! image as inline data. The key goes in the `x-goog-api-key` header, never
//! in the URL, so it cannot appear in an error message.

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
pub struct GeminiBackend {
    http: HttpClient,
    url: String,
    model: String,
    key: Secret,
    temperature: f64,
    max_tokens: u32,
    json_mode: bool,
    max_concurrency: usize,
}

impl GeminiBackend {
    pub fn new(p: &ProviderSettings, http: &HttpSettings, key: Secret) -> Result<Self, String> {
        Ok(Self {
            http: HttpClient::new(http)?.limited(p.max_tokens),
            url: format!(
                "{}/models/{}:generateContent",
                p.base_url.trim_end_matches('/'),
                p.model
            ),
            model: p.model.clone(),
            key,
            temperature: p.temperature,
            max_tokens: p.max_tokens,
            json_mode: p.json_mode,
            max_concurrency: http.max_concurrency,
        })
    }

    fn body(&self, c: &Conversation<'_>) -> Value {
        let mut parts = vec![json!({ "text": c.prompt.user })];
        if let Some(img) = &c.prompt.image {
            parts.push(json!({
                "inlineData": { "mimeType": img.encoding.mime(), "data": BASE64.encode(&img.data.0) }
            }));
        }
        let mut contents = vec![json!({ "role": "user", "parts": parts })];
        for t in c.turns {
            contents.push(json!({ "role": "model", "parts": [{ "text": t.answer }] }));
            contents.push(json!({ "role": "user", "parts": [{ "text": t.feedback }] }));
        }
        let mut config =
            json!({ "temperature": self.temperature, "maxOutputTokens": self.max_tokens });
        if self.json_mode {
            config["responseMimeType"] = json!("application/json");
        }
        json!({
            "systemInstruction": { "parts": [{ "text": c.prompt.system }] },
            "contents": contents,
            "generationConfig": config,
        })
    }

    async fn call(&self, c: Conversation<'_>) -> Result<Completion, BackendError> {
        let headers = [("x-goog-api-key", self.key.expose().to_owned())];
        let response = self
            .http
            .post_json(&self.url, &headers, &self.body(&c))
            .await?;
        let usage = usage_at(
            &response,
            "usageMetadata",
            "promptTokenCount",
            "candidatesTokenCount",
        );
        let text = text(&response).ok_or_else(|| {
            let reason = response
                .pointer("/candidates/0/finishReason")
                .and_then(Value::as_str)
                .unwrap_or("no candidates");
            BackendError::Failed(format!(
                "POST {}: no text in the response ({reason})",
                self.url
            ))
        })?;
        Ok(Completion {
            answer: Answer::Text(text),
            usage,
        })
    }
}

/// The text parts of `candidates[0].content`.
fn text(v: &Value) -> Option<String> {
    let parts = v.pointer("/candidates/0/content/parts")?.as_array()?;
    let text: Vec<&str> = parts
        .iter()
        .filter_map(|p| p.get("text")?.as_str())
        .collect();
    (!text.is_empty()).then(|| text.join(""))
}

impl VlmBackend for GeminiBackend {
    fn name(&self) -> &'static str {
        "gemini"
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
