//! The planner service's configuration: `[planner]` and its subsections,
//! beside the shared `prefix` and `[zenoh]`. `config/cloud.toml` documents
//! every key; `docs/config.md` lists them all.
//!
//! Secrets are never config values: a backend's key is read from the
//! environment variable that `api_key_env` names, when the backend starts.

use std::fmt;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;

use proact_protocol::{InstanceId, KeySpace, Strategy};
use proact_runtime::secrets::check_env_var_name;
use proact_runtime::{Checker, ConfigDoc, ConfigError, ZenohRaw, ZenohSettings, key_space};
use serde::Deserialize;

use crate::backend::{VlmBackend, anthropic, builtin, flawed, gemini, openai, replay};

/// Which planner answers requests.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BackendKind {
    /// The optimal symbolic planner (an oracle, not a VLM); needs no key.
    Builtin,
    /// Any OpenAI-compatible chat-completions endpoint.
    OpenAi,
    Gemini,
    Anthropic,
    /// Answers from an MCAP recording, matched by request hash.
    Replay(PathBuf),
    /// The builtin planner with seeded faults (`[planner.flawed]`).
    Flawed,
}

impl BackendKind {
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "builtin" => Ok(Self::Builtin),
            "openai" => Ok(Self::OpenAi),
            "gemini" => Ok(Self::Gemini),
            "anthropic" => Ok(Self::Anthropic),
            "flawed" => Ok(Self::Flawed),
            other => match other.strip_prefix("replay:") {
                Some("") => Err("replay needs a file: replay:FILE.mcap".into()),
                Some(path) => Ok(Self::Replay(PathBuf::from(path))),
                None => Err(format!(
                    "unknown backend {other:?} (expected builtin, openai, gemini, anthropic, flawed or replay:FILE.mcap)"
                )),
            },
        }
    }

    /// The name replies carry in `backend`.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Builtin => "builtin",
            Self::OpenAi => "openai",
            Self::Gemini => "gemini",
            Self::Anthropic => "anthropic",
            Self::Replay(_) => "replay",
            Self::Flawed => "flawed",
        }
    }
}

impl fmt::Display for BackendKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Replay(p) => write!(f, "replay:{}", p.display()),
            other => f.write_str(other.name()),
        }
    }
}

/// `[planner]`, stage one.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlannerRaw {
    pub instance: String,
    pub backend: String,
    pub strategy: Strategy,
    pub max_attempts: u32,
    pub record: String,
    pub metrics_listen: String,
    pub pool: bool,
    pub workers: usize,
    pub scheduler: SchedulerRaw,
    pub http: HttpRaw,
    pub builtin: BuiltinRaw,
    pub openai: ProviderRaw,
    pub gemini: ProviderRaw,
    pub anthropic: ProviderRaw,
    pub flawed: FlawedRaw,
}

impl Default for PlannerRaw {
    fn default() -> Self {
        Self {
            instance: String::new(),
            backend: "builtin".into(),
            strategy: Strategy::Proact,
            max_attempts: 3,
            record: String::new(),
            metrics_listen: String::new(),
            pool: true,
            workers: 0,
            scheduler: SchedulerRaw::default(),
            http: HttpRaw::default(),
            builtin: BuiltinRaw::default(),
            openai: ProviderRaw::openai(),
            gemini: ProviderRaw::gemini(),
            anthropic: ProviderRaw::anthropic(),
            flawed: FlawedRaw::default(),
        }
    }
}

/// `[planner.builtin]`: a think time for load tests (a stand-in for a slow
/// VLM that is always right).
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BuiltinRaw {
    /// Answer after this long; 0: at once (the builtin planner as it is).
    pub latency_ms: u64,
    /// With a latency: calls in flight at once.
    pub max_concurrency: usize,
}

impl Default for BuiltinRaw {
    fn default() -> Self {
        Self {
            latency_ms: 0,
            max_concurrency: 8,
        }
    }
}

/// `[planner.scheduler]`, stage one.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SchedulerRaw {
    pub batch_window_ms: u64,
    pub max_batch: usize,
    pub max_queue: usize,
    pub max_concurrency: usize,
    pub dedup_ttl_ms: u64,
    /// How much of a re-sent request's `waited_ms` moves it up the queue.
    pub wait_credit_ms: u64,
}

impl Default for SchedulerRaw {
    fn default() -> Self {
        Self {
            batch_window_ms: 20,
            max_batch: 32,
            max_queue: 1024,
            max_concurrency: 64,
            dedup_ttl_ms: 2000,
            wait_credit_ms: 60_000,
        }
    }
}

/// `[planner.openai]`, `[planner.gemini]`, `[planner.anthropic]`: the
/// providers' own settings type.
pub use crate::backend::ProviderSettings as ProviderRaw;
/// `[planner.flawed]`: the flawed backend's own settings type.
pub use crate::backend::flawed::FlawedSettings as FlawedRaw;
/// `[planner.http]`: the HTTP backends' own settings type.
pub use crate::backend::http::HttpSettings as HttpRaw;

/// A whole `proact-cloud` config file, stage one.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CloudFile {
    pub prefix: Option<String>,
    pub zenoh: ZenohRaw,
    pub planner: PlannerRaw,
}

/// The validated planner configuration.
#[derive(Debug, Clone)]
pub struct PlannerConfig {
    pub keys: KeySpace,
    pub zenoh: ZenohSettings,
    pub instance: InstanceId,
    pub backend: BackendKind,
    pub record: Option<PathBuf>,
    pub metrics_listen: Option<SocketAddr>,
    pub raw: PlannerRaw,
}

impl PlannerConfig {
    /// Both stages on a `proact-cloud` config document.
    pub fn load(doc: &ConfigDoc) -> Result<Self, ConfigError> {
        let file: CloudFile = doc.deserialize()?;
        Self::from_parts(doc, file.prefix, file.zenoh, file.planner)
    }

    /// Stage two, from sections that may sit in a larger file (`proact`'s).
    pub fn from_parts(
        doc: &ConfigDoc,
        prefix: Option<String>,
        zenoh: ZenohRaw,
        raw: PlannerRaw,
    ) -> Result<Self, ConfigError> {
        let c = Checker::new(doc);
        let instance = if raw.instance.is_empty() {
            default_instance()
        } else {
            c.parse("planner.instance", &raw.instance, |s| {
                InstanceId::new(s).map_err(|e| format!("expected an instance ID; {s:?} {e}"))
            })?
        };
        let backend = c.parse("planner.backend", &raw.backend, BackendKind::parse)?;
        let backend = match backend {
            BackendKind::Replay(p) => BackendKind::Replay(doc.base_dir("planner.backend").join(p)),
            other => other,
        };
        c.range("planner.max_attempts", raw.max_attempts, 1, 20)?;
        c.range("planner.workers", raw.workers, 0, 256)?;
        let record =
            (!raw.record.is_empty()).then(|| doc.base_dir("planner.record").join(&raw.record));
        let metrics_listen = if raw.metrics_listen.is_empty() {
            None
        } else {
            Some(c.parse("planner.metrics_listen", &raw.metrics_listen, |s| {
                s.parse::<SocketAddr>()
                    .map_err(|e| format!("expected HOST:PORT like 127.0.0.1:9464; {s:?}: {e}"))
            })?)
        };

        let s = &raw.scheduler;
        c.range(
            "planner.scheduler.batch_window_ms",
            s.batch_window_ms,
            0,
            10_000,
        )?;
        c.at_least_one("planner.scheduler.max_batch", s.max_batch)?;
        c.at_least_one("planner.scheduler.max_queue", s.max_queue)?;
        c.at_least_one("planner.scheduler.max_concurrency", s.max_concurrency)?;

        let h = &raw.http;
        c.at_least_one("planner.http.connect_timeout_ms", h.connect_timeout_ms)?;
        c.at_least_one("planner.http.request_timeout_ms", h.request_timeout_ms)?;
        c.range("planner.http.max_retries", h.max_retries, 0, 20)?;
        c.at_least_one("planner.http.backoff_initial_ms", h.backoff_initial_ms)?;
        c.range(
            "planner.http.backoff_max_ms",
            h.backoff_max_ms,
            h.backoff_initial_ms,
            u64::MAX,
        )?;
        c.at_least_one("planner.http.max_concurrency", h.max_concurrency)?;
        c.range(
            "planner.builtin.latency_ms",
            raw.builtin.latency_ms,
            0,
            600_000,
        )?;
        c.at_least_one(
            "planner.builtin.max_concurrency",
            raw.builtin.max_concurrency,
        )?;
        let l = &h.limits;
        c.range("planner.http.limits.rpm", l.rpm, 0, 10_000_000)?;
        c.range("planner.http.limits.retry_budget", l.retry_budget, 0.0, 1.0)?;
        c.range("planner.http.limits.spend_usd", l.spend_usd, 0.0, f64::MAX)?;
        c.range(
            "planner.http.limits.price_prompt_per_mtok",
            l.price_prompt_per_mtok,
            0.0,
            f64::MAX,
        )?;
        c.range(
            "planner.http.limits.price_answer_per_mtok",
            l.price_answer_per_mtok,
            0.0,
            f64::MAX,
        )?;
        c.at_least_one("planner.http.limits.max_wait_ms", l.max_wait_ms)?;
        c.at_least_one("planner.http.limits.window_ms", l.window_ms)?;

        for (name, p) in [
            ("openai", &raw.openai),
            ("gemini", &raw.gemini),
            ("anthropic", &raw.anthropic),
        ] {
            let key = |k: &str| format!("planner.{name}.{k}");
            if !(p.base_url.starts_with("http://") || p.base_url.starts_with("https://")) {
                return Err(c.fail(
                    &key("base_url"),
                    format!(
                        "expected an http:// or https:// URL, found {:?}",
                        p.base_url
                    ),
                ));
            }
            if p.model.trim().is_empty() {
                return Err(c.fail(&key("model"), "expected a model name"));
            }
            let k = key("api_key_env");
            check_env_var_name(doc.origin(&k), &k, &p.api_key_env)?;
            c.range(&key("temperature"), p.temperature, 0.0, 2.0)?;
            c.at_least_one(&key("max_tokens"), p.max_tokens)?;
        }

        let f = &raw.flawed;
        c.range("planner.flawed.rate", f.rate, 0.0, 1.0)?;
        if f.kinds.is_empty() {
            return Err(c.fail(
                "planner.flawed.kinds",
                format!(
                    "expected at least one of {}",
                    flawed::Flaw::ALL.map(|k| k.as_str()).join(", ")
                ),
            ));
        }

        Ok(Self {
            keys: key_space(doc, prefix)?,
            zenoh: zenoh.validate(doc)?,
            instance,
            backend,
            record,
            metrics_listen,
            raw,
        })
    }
}

impl PlannerConfig {
    /// The scheduler's limits and the service settings.
    pub fn service_config(&self) -> crate::service::ServiceConfig {
        let s = &self.raw.scheduler;
        crate::service::ServiceConfig {
            keys: self.keys.clone(),
            instance: self.instance.clone(),
            limits: crate::scheduler::Limits {
                batch_window: std::time::Duration::from_millis(s.batch_window_ms),
                max_batch: s.max_batch,
                max_queue: s.max_queue,
                max_concurrency: s.max_concurrency,
                wait_credit: std::time::Duration::from_millis(s.wait_credit_ms),
            },
            dedup_ttl: std::time::Duration::from_millis(s.dedup_ttl_ms),
            recorder: None,
            pool: self.raw.pool,
            workers: self.workers(),
        }
    }
}

impl PlannerConfig {
    /// Threads (and query tasks) for the request path: `planner.workers`,
    /// or every core when it is 0.
    pub fn workers(&self) -> usize {
        match self.raw.workers {
            0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
            n => n,
        }
    }
}

/// `planner-<pid>`: unique per process on a host, stable for its lifetime.
fn default_instance() -> InstanceId {
    InstanceId::new(format!("planner-{}", std::process::id()))
        .expect("\"planner-\" and digits form a valid instance ID")
}

impl PlannerConfig {
    /// The backend the config names. API keys are read here, from the
    /// environment variables the config names.
    pub fn backend(&self) -> Result<Arc<dyn VlmBackend>, String> {
        let config = self;
        let raw = &config.raw;
        let key = |p: &ProviderRaw, name: &str| {
            proact_runtime::Secret::require(
                &p.api_key_env,
                &format!("planner.{name}.api_key_env"),
                name,
            )
            .map_err(|e| e.to_string())
        };
        Ok(match &config.backend {
            BackendKind::Builtin if raw.builtin.latency_ms > 0 => {
                Arc::new(crate::backend::scripted::ScriptedBackend::optimal(
                    std::time::Duration::from_millis(raw.builtin.latency_ms),
                    raw.builtin.max_concurrency,
                ))
            }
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
            BackendKind::Flawed => Arc::new(flawed::FlawedBackend::new(raw.flawed.clone())),
            BackendKind::Replay(path) => Arc::new(
                replay::ReplayBackend::load(path)
                    .map_err(|e| format!("planner.backend replay: {e}"))?,
            ),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(sets: &[&str]) -> Result<PlannerConfig, ConfigError> {
        let mut doc = ConfigDoc::default();
        for s in sets {
            doc.apply_set(s)?;
        }
        PlannerConfig::load(&doc)
    }

    #[test]
    fn defaults_validate() {
        let c = load(&[]).expect("defaults are valid");
        assert_eq!(c.backend, BackendKind::Builtin);
        assert!(c.instance.as_str().starts_with("planner-"));
        assert_eq!(c.raw.strategy, Strategy::Proact);
        assert_eq!(c.metrics_listen, None);
    }

    #[test]
    fn contract_keys_can_be_set() {
        let c = load(&[
            "planner.backend=openai",
            "planner.strategy=llm3-image",
            "planner.openai.base_url=http://127.0.0.1:4000/v1",
            "planner.openai.model=qwen2.5-vl",
            "planner.openai.api_key_env=LOCAL_KEY",
        ])
        .expect("valid");
        assert_eq!(c.backend, BackendKind::OpenAi);
        assert_eq!(c.raw.strategy, Strategy::Llm3Image);
        assert_eq!(c.raw.openai.base_url, "http://127.0.0.1:4000/v1");
        let r = load(&["planner.backend=replay:runs/a.mcap"]).expect("valid");
        assert_eq!(r.backend, BackendKind::Replay("runs/a.mcap".into()));
    }

    #[test]
    fn errors_name_the_key() {
        let cases = [
            (
                "planner.backend=gpt5",
                "key `planner.backend`: unknown backend \"gpt5\"",
            ),
            ("planner.backend=replay:", "replay needs a file"),
            ("planner.strategy=best", "key `planner.strategy`"),
            ("planner.max_attempts=0", "key `planner.max_attempts`"),
            (
                "planner.openai.base_url=localhost:4000",
                "key `planner.openai.base_url`",
            ),
            (
                "planner.openai.api_key_env=sk-live-123",
                "never goes in a config file",
            ),
            (
                "planner.openai.api_key=sk-123",
                "key `planner.openai.api_key`: unknown key",
            ),
            (
                "planner.metrics_listen=9464",
                "key `planner.metrics_listen`",
            ),
            ("edge.robot=r1", "key `edge`: unknown key"),
        ];
        for (set, expected) in cases {
            let e = load(&[set]).expect_err(set).to_string();
            assert!(e.contains(expected), "{set}: {e}");
        }
    }
}

#[cfg(test)]
mod shipped {
    use std::path::Path;

    use super::*;

    #[test]
    fn config_cloud_toml_validates_and_states_the_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/cloud.toml");
        let doc = ConfigDoc::from_file(&path).expect("readable");
        let c = PlannerConfig::load(&doc).expect("config/cloud.toml is valid");
        let d = PlannerConfig::load(&ConfigDoc::default()).expect("defaults");
        // Everything but metrics_listen (off by default, on in the file).
        let mut raw = c.raw.clone();
        raw.metrics_listen = String::new();
        assert_eq!(format!("{raw:?}"), format!("{:?}", d.raw));
        assert_eq!(
            c.metrics_listen,
            Some("127.0.0.1:9464".parse().expect("addr"))
        );
    }
}
