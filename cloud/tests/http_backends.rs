//! The HTTP backends against the in-process fake VLM server: request shapes,
//! retries on 429 / 500 / timeouts with Retry-After honoured, malformed
//! answers and hallucinated IDs asked again, and no key in any error.

mod common;

use std::sync::Arc;
use std::time::{Duration, Instant};

use common::s2_replan;
use proact_cloud::backend::ProviderSettings as ProviderRaw;
use proact_cloud::backend::VlmBackend;
use proact_cloud::backend::anthropic::AnthropicBackend;
use proact_cloud::backend::gemini::GeminiBackend;
use proact_cloud::backend::http::HttpSettings as HttpRaw;
use proact_cloud::backend::openai::OpenAiBackend;
use proact_cloud::planner::{Outcome, Planner};
use proact_cloud::testkit::{FakeVlm, Scripted};
use proact_protocol::{ErrorCode, Strategy, TokenUsage};
use proact_runtime::Secret;

const KEY: &str = "sk-test-never-shown-0123456789";
const GOOD: &str = r#"{"Full Plan": ["pick(['2'], {})", "place(['2'], {'white_basket'})", "pick(['3'], {})", "place(['3'], {'red_basket'})", "pick(['4'], {})", "place(['4'], {'white_basket'})", "pick(['5'], {})", "place(['5'], {'red_basket'})"]}"#;

fn http() -> HttpRaw {
    HttpRaw {
        connect_timeout_ms: 1000,
        request_timeout_ms: 400,
        max_retries: 3,
        backoff_initial_ms: 10,
        backoff_max_ms: 1000,
        max_concurrency: 4,
        limits: Default::default(),
    }
}

fn openai(fake: &FakeVlm) -> Arc<dyn VlmBackend> {
    openai_with(fake, &http(), Some(Secret::from_value("TEST_KEY", KEY)))
}

/// The OpenAI-compatible backend against `fake` with HTTP settings `h`.
fn openai_with(fake: &FakeVlm, h: &HttpRaw, key: Option<Secret>) -> Arc<dyn VlmBackend> {
    let p = ProviderRaw {
        base_url: fake.base_url(),
        model: "fake-vl".into(),
        ..ProviderRaw::openai()
    };
    Arc::new(OpenAiBackend::new(&p, h, key).expect("client"))
}

async fn plan(backend: Arc<dyn VlmBackend>) -> Outcome {
    let planner = Planner::new(backend, 3, Strategy::Proact);
    tokio::time::timeout(
        Duration::from_secs(20),
        planner.plan(&s2_replan(Strategy::Proact)),
    )
    .await
    .expect("in time")
}

fn assert_no_key(o: &Outcome) {
    let text = format!("{:?}", o.result) + &format!("{:?}", o.exchanges);
    assert!(!text.contains(KEY), "the key leaked: {text}");
}

#[tokio::test]
async fn openai_request_shape_and_a_good_answer() {
    let fake = FakeVlm::start().await.expect("fake");
    fake.push(Scripted::chat(GOOD).with_usage(1234, 56));
    let o = plan(openai(&fake)).await;
    assert_eq!(o.result.as_ref().map(Vec::len), Ok(8), "{:?}", o.result);
    assert_eq!(o.attempts(), 1);
    assert_eq!(
        o.usage(),
        Some(TokenUsage {
            prompt: 1234,
            answer: 56
        }),
        "usage.prompt_tokens / completion_tokens"
    );
    let r = &fake.received()[0];
    assert_eq!(r.path, "/v1/chat/completions");
    assert_eq!(
        r.header("authorization"),
        Some(format!("Bearer {KEY}").as_str())
    );
    assert_eq!(r.body["model"], "fake-vl");
    assert_eq!(r.body["response_format"]["type"], "json_object");
    assert_eq!(r.body["messages"][0]["role"], "system");
    let user = &r.body["messages"][1]["content"];
    assert!(
        user[0]["text"]
            .as_str()
            .expect("text")
            .contains("Env_state(t)")
    );
    let url = user[1]["image_url"]["url"].as_str().expect("image part");
    assert!(url.starts_with("data:image/jpeg;base64,"), "{url}");
}

#[tokio::test]
async fn retries_429_with_retry_after_and_500s() {
    let fake = FakeVlm::start().await.expect("fake");
    fake.push(Scripted::status(429, "slow down").with_header("retry-after", "0.3"));
    fake.push(Scripted::status(500, "oops"));
    fake.push(Scripted::status(503, "busy"));
    fake.push(Scripted::chat(GOOD));
    let started = Instant::now();
    let o = plan(openai(&fake)).await;
    assert!(o.result.is_ok(), "{:?}", o.result);
    assert_eq!(fake.received().len(), 4, "three retries, one answer");
    assert_eq!(o.usage(), None, "no usage block in the answers, no tokens");
    assert_eq!(
        o.attempts(),
        1,
        "retries are HTTP-level, not new model turns"
    );
    assert!(
        started.elapsed() >= Duration::from_millis(300),
        "Retry-After was honoured"
    );
}

#[tokio::test]
async fn gives_up_after_max_retries_with_backend_error() {
    let fake = FakeVlm::start().await.expect("fake");
    fake.fallback(|_| Scripted::status(500, "always broken"));
    let o = plan(openai(&fake)).await;
    let (code, message) = o.result.clone().expect_err("fails");
    assert_eq!(code, ErrorCode::BackendError);
    assert!(
        message.contains("HTTP 500") && message.contains("gave up after 3 retries"),
        "{message}"
    );
    assert_eq!(fake.received().len(), 4);
    assert_no_key(&o);
}

#[tokio::test]
async fn a_slow_answer_times_out_and_is_retried() {
    let fake = FakeVlm::start().await.expect("fake");
    fake.push(Scripted::chat(GOOD).after(Duration::from_millis(1500)));
    fake.push(Scripted::chat(GOOD));
    let o = plan(openai(&fake)).await;
    assert!(o.result.is_ok(), "{:?}", o.result);
    assert_eq!(fake.received().len(), 2);
}

#[tokio::test]
async fn a_malformed_http_body_is_a_backend_error_not_a_crash() {
    let fake = FakeVlm::start().await.expect("fake");
    fake.push(Scripted::status(200, "<html>proxy error</html>"));
    let o = plan(openai(&fake)).await;
    let (code, message) = o.result.clone().expect_err("fails");
    assert_eq!(code, ErrorCode::BackendError);
    assert!(message.contains("not JSON"), "{message}");
}

#[tokio::test]
async fn malformed_and_hallucinated_plans_are_asked_again_with_the_error() {
    let fake = FakeVlm::start().await.expect("fake");
    fake.push(Scripted::chat(
        r#"{"Full Plan": ["pick(['2'], {})", "place(['2'], {'white_basket'"#,
    ));
    fake.push(Scripted::chat(
        r#"{"Full Plan": ["pick(['9'], {})", "place(['9'], {'red_basket'})"]}"#,
    ));
    fake.push(Scripted::chat(GOOD));
    let o = plan(openai(&fake)).await;
    assert!(o.result.is_ok(), "{:?}", o.result);
    assert_eq!(o.attempts(), 3);
    let third = &fake.received()[2].body["messages"];
    let turns = third.as_array().expect("messages");
    assert_eq!(
        turns.len(),
        6,
        "system, user, and two assistant/feedback pairs"
    );
    assert_eq!(turns[4]["role"], "assistant");
    let feedback = turns[5]["content"].as_str().expect("feedback");
    assert!(
        feedback.contains("object 9 is not in the environment"),
        "{feedback}"
    );
}

#[tokio::test]
async fn k_invalid_answers_end_in_invalid_plan() {
    let fake = FakeVlm::start().await.expect("fake");
    fake.fallback(|_| Scripted::chat(r#"{"Full Plan": ["pick(['9'], {})"]}"#));
    let o = plan(openai(&fake)).await;
    let (code, message) = o.result.clone().expect_err("fails");
    assert_eq!(code, ErrorCode::InvalidPlan);
    assert!(message.contains("after 3 attempt(s)"), "{message}");
    assert_eq!(fake.received().len(), 3);
}

#[tokio::test]
async fn servers_without_json_mode_are_asked_without_it() {
    let fake = FakeVlm::start().await.expect("fake");
    fake.push(Scripted::status(
        400,
        r#"{"error": "response_format is not supported by this model"}"#,
    ));
    fake.push(Scripted::chat(GOOD));
    fake.push(Scripted::chat(GOOD));
    let backend = openai(&fake);
    assert!(plan(backend.clone()).await.result.is_ok());
    assert!(plan(backend).await.result.is_ok());
    let r = fake.received();
    assert!(r[0].body.get("response_format").is_some());
    assert!(r[1].body.get("response_format").is_none());
    assert!(r[2].body.get("response_format").is_none(), "remembered");
}

#[tokio::test]
async fn an_auth_failure_is_not_retried_and_does_not_show_the_key() {
    let fake = FakeVlm::start().await.expect("fake");
    fake.push(Scripted::status(401, r#"{"error": "invalid api key"}"#));
    let o = plan(openai(&fake)).await;
    let (code, message) = o.result.clone().expect_err("fails");
    assert_eq!(code, ErrorCode::BackendError);
    assert!(message.contains("HTTP 401"), "{message}");
    assert_eq!(fake.received().len(), 1);
    assert_no_key(&o);
}

#[tokio::test]
async fn gemini_request_shape() {
    let fake = FakeVlm::start().await.expect("fake");
    fake.push(Scripted::gemini(GOOD).with_usage(900, 33));
    let p = ProviderRaw {
        base_url: fake.base_url(),
        model: "gemini-fake".into(),
        ..ProviderRaw::gemini()
    };
    let b = GeminiBackend::new(&p, &http(), Secret::from_value("G", KEY)).expect("client");
    let o = plan(Arc::new(b)).await;
    assert!(o.result.is_ok(), "{:?}", o.result);
    assert_eq!(
        o.usage(),
        Some(TokenUsage {
            prompt: 900,
            answer: 33
        }),
        "usageMetadata"
    );
    let r = &fake.received()[0];
    assert_eq!(r.path, "/v1/models/gemini-fake:generateContent");
    assert_eq!(r.header("x-goog-api-key"), Some(KEY));
    assert_eq!(
        r.body["contents"][0]["parts"][1]["inlineData"]["mimeType"],
        "image/jpeg"
    );
    assert_eq!(
        r.body["generationConfig"]["responseMimeType"],
        "application/json"
    );
    assert!(
        r.body["systemInstruction"]["parts"][0]["text"]
            .as_str()
            .is_some()
    );
}

#[tokio::test]
async fn anthropic_request_shape() {
    let fake = FakeVlm::start().await.expect("fake");
    // A first answer in prose (asked again), then the plan: the usage of
    // both calls is summed.
    fake.push(Scripted::anthropic("I would sort the cube first.").with_usage(800, 7));
    fake.push(
        Scripted::anthropic(&format!("Here is the plan:\n```json\n{GOOD}\n```"))
            .with_usage(850, 40),
    );
    let p = ProviderRaw {
        base_url: fake.base_url(),
        model: "claude-fake".into(),
        ..ProviderRaw::anthropic()
    };
    let b = AnthropicBackend::new(&p, &http(), Secret::from_value("A", KEY)).expect("client");
    let o = plan(Arc::new(b)).await;
    assert!(o.result.is_ok(), "{:?}", o.result);
    assert_eq!(o.attempts(), 2);
    assert_eq!(
        o.usage(),
        Some(TokenUsage {
            prompt: 1650,
            answer: 47
        }),
        "usage.input_tokens / output_tokens over both calls"
    );
    let r = &fake.received()[0];
    assert_eq!(r.path, "/v1/messages");
    assert_eq!(r.header("x-api-key"), Some(KEY));
    assert_eq!(r.header("anthropic-version"), Some("2023-06-01"));
    assert_eq!(r.body["messages"][0]["content"][0]["type"], "image");
    assert_eq!(
        r.body["messages"][0]["content"][0]["source"]["media_type"],
        "image/jpeg"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn rate_limits_hold_across_retries_and_holding_robots_go_first() {
    use proact_cloud::limits::LimitSettings;
    let fake = FakeVlm::start().await.expect("fake");
    // The first two calls are refused (429), every other one answered.
    fake.push(Scripted::status(429, "slow down").with_header("retry-after", "0.1"));
    fake.push(Scripted::status(429, "slow down").with_header("retry-after", "0.1"));
    fake.fallback(|_| Scripted::chat(GOOD));
    let mut h = http();
    h.request_timeout_ms = 5000;
    h.limits = LimitSettings {
        rpm: 3,
        window_ms: 1000,
        max_wait_ms: 20_000,
        ..LimitSettings::default()
    };
    let backend = openai_with(&fake, &h, None);
    let planner = Planner::new(backend.clone(), 3, Strategy::Proact);
    let done = Arc::new(std::sync::Mutex::new(Vec::<(String, Instant)>::new()));
    let ask = |name: String, background: bool| {
        let (planner, done) = (planner.clone(), done.clone());
        tokio::spawn(async move {
            let mut req = s2_replan(Strategy::Proact);
            req.background = background;
            let o = planner.plan(&req).await;
            assert!(o.result.is_ok(), "{name}: {:?}", o.result);
            done.lock().expect("lock").push((name, Instant::now()));
        })
    };
    // Six robots planning ahead, one after the other (so bg0-bg2 get the
    // window's room and the two 429s, bg3-bg5 wait), then three whose arms
    // hold still.
    let mut tasks = Vec::new();
    for i in 0..6 {
        tasks.push(ask(format!("bg{i}"), true));
        tokio::time::sleep(Duration::from_millis(15)).await;
    }
    tokio::time::sleep(Duration::from_millis(100)).await;
    tasks.extend((0..3).map(|i| ask(format!("hold{i}"), false)));
    for t in tasks {
        tokio::time::timeout(Duration::from_secs(30), t)
            .await
            .expect("in time")
            .expect("joined");
    }
    // Never more than 3 calls in any second, the retries after 429 included.
    let times: Vec<Instant> = fake.received().iter().map(|r| r.at).collect();
    assert_eq!(times.len(), 9 + 2, "nine plans, two retries");
    for (i, a) in times.iter().enumerate() {
        let n = times
            .iter()
            .filter(|b| **b >= *a && b.duration_since(*a) < Duration::from_millis(990))
            .count();
        assert!(n <= 3, "{n} calls within a second of call {i}");
    }
    // The holding robots went before the planning-ahead ones still waiting:
    // none in a later second of the window than any of those (calls let
    // through in the same second finish in any order; two retries share
    // the holding robots' priority).
    let done = done.lock().expect("lock").clone();
    let at = |n: &str| done.iter().find(|d| d.0 == n).map(|d| d.1).expect("done");
    let last_hold = (0..3)
        .map(|i| at(&format!("hold{i}")))
        .max()
        .expect("three");
    let first_bg = (3..6).map(|i| at(&format!("bg{i}"))).min().expect("three");
    assert!(
        last_hold <= first_bg + Duration::from_millis(500),
        "the last holding robot was answered {:?} after the first waiting bg: {done:?}",
        last_hold.duration_since(first_bg)
    );
    let l = backend.limiter().expect("the HTTP backend has a limiter");
    assert!(l.counters.waits.load(std::sync::atomic::Ordering::Relaxed) >= 3);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_request_that_waited_elsewhere_goes_before_later_ones_at_the_rate_limit() {
    use proact_cloud::limits::LimitSettings;
    let fake = FakeVlm::start().await.expect("fake");
    fake.fallback(|_| Scripted::chat(GOOD));
    let mut h = http();
    h.limits = LimitSettings {
        rpm: 1,
        window_ms: 300,
        max_wait_ms: 20_000,
        ..LimitSettings::default()
    };
    let backend = openai_with(&fake, &h, None);
    let planner = Planner::new(backend, 3, Strategy::Proact);
    let done = Arc::new(std::sync::Mutex::new(Vec::<String>::new()));
    let ask = |name: &'static str, waited_ms: u64| {
        let (planner, done) = (planner.clone(), done.clone());
        tokio::spawn(async move {
            let o = planner
                .plan_after(
                    &s2_replan(Strategy::Proact),
                    Duration::from_millis(waited_ms),
                )
                .await;
            assert!(o.result.is_ok(), "{name}: {:?}", o.result);
            done.lock().expect("lock").push(name.to_owned());
        })
    };
    // One call takes the window; two robots queue behind it; then one that
    // had waited 5 s for its plan on an instance that died.
    let mut tasks = vec![ask("first", 0)];
    tokio::time::sleep(Duration::from_millis(50)).await;
    for (name, waited) in [("a", 0), ("b", 0), ("moved, waited 5 s", 5000)] {
        tasks.push(ask(name, waited));
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    for t in tasks {
        tokio::time::timeout(Duration::from_secs(20), t)
            .await
            .expect("in time")
            .expect("joined");
    }
    assert_eq!(
        *done.lock().expect("lock"),
        vec!["first", "moved, waited 5 s", "a", "b"],
        "served by first ask, not by arrival"
    );
}
