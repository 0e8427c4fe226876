//! `proact eval` as users and CI run it: the seven scenarios at both levels
//! with the builtin planner, the monitor-mode comparison of the paper's
//! pre-failure claim, bad arguments, and one scenario planned over HTTP by
//! an OpenAI-compatible server that is not ours (an in-process fake with
//! scripted answers and faults).

use std::path::{Path, PathBuf};
use std::process::Command;

use proact_cloud::testkit::{FakeVlm, Scripted};
use serde_json::Value;

fn proact() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_proact"));
    c.env_remove("RUST_LOG");
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn scenarios() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("config/scenarios")
}

/// Runs `proact eval ARGS --out X --markdown Y`; the JSON and Markdown.
fn eval(args: &[&str]) -> (Value, String) {
    let (v, md, code) = eval_code(args);
    assert_eq!(code, Some(0), "eval {args:?}");
    (v, md)
}

/// [`eval`] where trials may fail (exit 0 or 1, the JSON written).
fn eval_any(args: &[&str]) -> (Value, String) {
    let (v, md, code) = eval_code(args);
    assert!(matches!(code, Some(0 | 1)), "eval {args:?}: exit {code:?}");
    (v, md)
}

fn eval_code(args: &[&str]) -> (Value, String, Option<i32>) {
    let dir = tempfile::tempdir().expect("tempdir");
    let json = dir.path().join("eval.json");
    let md = dir.path().join("eval.md");
    let out = proact()
        .arg("eval")
        .args(args)
        .arg("--quiet")
        .arg("--out")
        .arg(&json)
        .arg("--markdown")
        .arg(&md)
        .output()
        .expect("runs");
    let shown = format!(
        "eval {args:?}: {}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&json).unwrap_or_else(|e| panic!("{e}: {shown}"));
    let v: Value = serde_json::from_str(&text).expect("valid JSON");
    conforms(&v);
    let md = std::fs::read_to_string(&md).expect("markdown written");
    if !out.status.success() {
        eprintln!("{shown}");
    }
    (v, md, out.status.code())
}

/// `v` (a report, or an array of them) conforms to the published schema.
fn conforms(v: &Value) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/schemas/EvalReport.json");
    let schema: Value =
        serde_json::from_str(&std::fs::read_to_string(&path).expect("the schema")).expect("JSON");
    let validator = jsonschema::validator_for(&schema).expect("a valid schema");
    let reports = match v {
        Value::Array(a) => a.iter().collect(),
        one => vec![one],
    };
    for r in reports {
        let errors: Vec<String> = validator.iter_errors(r).map(|e| e.to_string()).collect();
        assert!(errors.is_empty(), "{}: {errors:?}", path.display());
    }
}

/// Checks the §5 fields of one report; returns its scenarios by name.
fn scenarios_of(r: &Value) -> Vec<(String, Value)> {
    for key in [
        "level", "backend", "strategy", "monitor", "trials", "seed", "average",
    ] {
        assert!(r.get(key).is_some(), "missing {key}: {r}");
    }
    assert!(
        r.get("model").is_some(),
        "model is present (null for builtin)"
    );
    r["scenarios"]
        .as_array()
        .expect("scenarios")
        .iter()
        .map(|s| {
            for key in [
                "name",
                "trials",
                "success_rate",
                "efficiency",
                "replans",
                "vlm_calls",
                "wasted_actions",
                "detection_latency_ms",
                // §10
                "aborted_actions",
                "time_s",
                "longest_action_s",
                "missed_detections",
                "false_detections",
                "observer_failed",
            ] {
                assert!(s.get(key).is_some(), "missing {key}: {s}");
            }
            assert_eq!(
                s.get("first_attempt_success_rate").is_some(),
                r["level"] == "plan",
                "first_attempt_success_rate at plan level only: {s}"
            );
            (s["name"].as_str().expect("name").to_owned(), s.clone())
        })
        .collect()
}

#[test]
fn with_the_described_hand_the_seven_scenarios_succeed_touching_nothing() {
    // The planner checking the robot description's hand body and fingers
    // (Franka's), tilting away from basket walls where it must; the
    // simulator's contact judge with the same hand sees no contact, and
    // counts contacts as failures.
    let dir = scenarios();
    let dir = dir.to_str().expect("utf-8 path");
    let (v, _) = eval(&[
        "--scenarios",
        dir,
        "--trials",
        "1",
        "--set",
        "motion.hand=described",
        "--set",
        "motion.hand_fallback=false",
        "--set",
        "sim.contacts_fail=true",
    ]);
    for (name, s) in &scenarios_of(&v) {
        assert_eq!(s["success_rate"], 100.0, "{name}: {s}");
        assert_eq!(s["efficiency"], 100.0, "{name}: {s}");
        assert_eq!(s["contacts"], 0.0, "{name}: {}", s["contact_pairs"]);
    }
}

#[test]
fn the_seven_scenarios_succeed_at_full_efficiency_at_both_levels() {
    let dir = scenarios();
    let dir = dir.to_str().expect("utf-8 path");
    for level in ["episode", "plan"] {
        let (v, md) = eval(&["--scenarios", dir, "--level", level, "--trials", "1"]);
        assert_eq!(v["level"], level);
        assert_eq!(v["backend"], "builtin");
        assert_eq!(v["strategy"], "proact");
        assert_eq!(v["monitor"], "continuous");
        let got = scenarios_of(&v);
        let names: Vec<&str> = got.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["S1", "S2", "S3", "S4", "S5", "S6", "S7"]);
        for (name, s) in &got {
            assert_eq!(s["success_rate"], 100.0, "{level} {name}: {s}");
            assert_eq!(s["efficiency"], 100.0, "{level} {name}: {s}");
            if level == "episode" {
                assert_eq!(
                    s["wasted_actions"], 0.0,
                    "{name}: continuous wastes nothing"
                );
            }
        }
        // Each disturbance is paired with the report of it, by kind: none
        // missed, none false (clean perception), each latency in its kind.
        let kinds: [&[&str]; 7] = [
            &[],
            &["object_added"],
            &["object_added"],
            &["object_added"],
            &["object_removed"],
            &["goal_changed"],
            &["goal_changed", "object_added"],
        ];
        for ((name, s), want) in got.iter().zip(kinds) {
            assert_eq!(s["missed_detections"], 0.0, "{level} {name}: {s}");
            assert_eq!(s["false_detections"], 0.0, "{level} {name}: {s}");
            assert_eq!(s["observer_failed"], 0, "{level} {name}: {s}");
            let lat = &s["detection_latency_ms"];
            let by_kind: Vec<&str> = lat["by_kind"]
                .as_object()
                .map(|m| m.keys().map(String::as_str).collect())
                .unwrap_or_default();
            assert_eq!(by_kind, want, "{level} {name}: {lat}");
            for k in want {
                let max = lat["by_kind"][k]["max"].as_f64().expect("max");
                assert!(max <= lat["max"].as_f64().expect("max"), "{lat}");
            }
            // Additions are seen within a second of the simulated clock (0:
            // in the frame the object appeared, an environment update's).
            if want.contains(&"object_added") {
                let added = lat["by_kind"]["object_added"]["max"].as_f64();
                assert!(
                    added.is_some_and(|m| (0.0..1000.0).contains(&m)),
                    "{name}: {lat}"
                );
            }
            let (time, longest) = (s["time_s"].as_f64(), s["longest_action_s"].as_f64());
            assert!(
                matches!((time, longest), (Some(t), Some(l)) if l > 0.0 && l < t),
                "{level} {name}: {s}"
            );
            // The arm moves like a Franka: no action over 8 s simulated,
            // S7 (8 actions, two replans) within 45 s.
            if level == "episode" {
                assert!(longest.is_some_and(|l| l <= 8.0), "{name}: {s}");
                if name == "S7" {
                    assert!(time.is_some_and(|t| t <= 45.0), "{name}: {s}");
                }
            }
            if level == "plan" {
                assert_eq!(s["first_attempt_success_rate"], 100.0, "{name}: {s}");
            }
        }
        assert!(got[0].1["detection_latency_ms"].is_null(), "S1 has none");
        assert_eq!(v["average"]["success_rate"], 100.0);
        assert_eq!(v["average"]["efficiency"], 100.0);
        assert!(md.contains("| S7 |") && md.contains("**Avg.**"), "{md}");
    }
}

/// Issue 16's robustness target as a test: every detector and depth error
/// model on at once (10 % missed detections, 5 % look-alike labels, masks
/// ±2 px, 1 mm depth noise), S1–S7 × 5 trials at a fixed seed, episode
/// level: at least 97 % of the episodes reach their goals (one failure in
/// 35 at most), with no false report and no wasted action. Measured at
/// 100 %, 0 and 0 here and over 70 trials at seeds 5 and 100 (session 28).
#[test]
fn under_noisy_perception_at_least_97_percent_of_episodes_reach_their_goals() {
    let dir = scenarios();
    let dir = dir.to_str().expect("utf-8 path");
    let (v, md) = eval_any(&[
        "--scenarios",
        dir,
        "--trials",
        "5",
        "--seed",
        "16",
        "--set",
        "perception.sim.miss_rate=0.1",
        "--set",
        "perception.sim.confusion_rate=0.05",
        "--set",
        "perception.sim.mask_jitter_px=2",
        "--set",
        "sim.depth_noise_m=0.001",
    ]);
    let rows = scenarios_of(&v);
    assert_eq!(rows.len(), 7, "S1–S7");
    let success = v["average"]["success_rate"].as_f64().expect("a number");
    assert!(success >= 97.0, "{success} % under noise:\n{md}");
    // Issue 16's targets: no false reports (an object missed in the first
    // frame, a look-alike label, reported added) and no wasted actions.
    for (name, s) in &rows {
        assert_eq!(s["false_detections"], 0.0, "{name} under noise: {s}");
        assert_eq!(s["wasted_actions"], 0.0, "{name} under noise: {s}");
    }
}

#[test]
fn reactive_monitors_waste_actions_on_removal_where_continuous_does_not() {
    let (v, md) = eval(&[
        "--scenarios",
        "S5",
        "--monitor",
        "continuous,post-execution,on-failure",
        "--trials",
        "1",
    ]);
    let reports = v.as_array().expect("one report per monitor mode");
    assert_eq!(reports.len(), 3);
    for r in reports {
        let (_, s5) = &scenarios_of(r)[0];
        let wasted = s5["wasted_actions"].as_f64().expect("number");
        match r["monitor"].as_str() {
            Some("continuous") => {
                assert_eq!(wasted, 0.0, "{r}");
                assert_eq!(s5["efficiency"], 100.0);
            }
            Some(m) => {
                assert!(wasted >= 1.0, "{m} wastes an action on S5: {r}");
                assert_eq!(s5["success_rate"], 100.0, "{m} still finishes");
                assert!(
                    s5["efficiency"].as_f64().is_some_and(|e| e < 100.0),
                    "{m}: {r}"
                );
            }
            None => panic!("monitor: {r}"),
        }
    }
    assert!(md.contains("post-execution"), "{md}");
}

#[test]
fn bad_arguments_are_refused_with_exit_2() {
    // A goal given only as text: nothing could judge success on it (any
    // end state would score 100 %).
    let dir = tempfile::tempdir().expect("tempdir");
    let s1 = std::fs::read_to_string(scenarios().join("S1.toml")).expect("S1");
    let assign = "assign = { shape = \"red_basket\", food = \"white_basket\" }";
    assert!(s1.contains(assign), "S1's goal changed: update this test");
    let text_only = dir.path().join("text-only.toml");
    std::fs::write(&text_only, s1.replace(&format!(",\n         {assign}"), "")).expect("written");
    for (args, needle) in [
        (
            vec!["--scenarios", "no/such/file.toml"],
            "no/such/file.toml",
        ),
        (
            vec!["--scenarios", "S1", "--monitor", "sometimes"],
            "--monitor",
        ),
        (
            vec!["--scenarios", "S1", "--strategy", "magic"],
            "--strategy",
        ),
        (vec!["--scenarios", "S1", "--trials", "0"], "--trials"),
        (
            vec!["--scenarios", "S1", "--reask", "50"],
            "--reask 50: at most 19",
        ),
        (
            vec!["--scenarios", text_only.to_str().expect("utf-8")],
            "text-only.toml: goal.assign: missing",
        ),
    ] {
        let out = proact().arg("eval").args(&args).output().expect("runs");
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

/// The plan an optimal model would give for a prompt: every object the
/// prompt names, shape items to the red basket, food to the white one.
fn answer_from_prompt(body: &Value) -> Scripted {
    let user = body["messages"]
        .as_array()
        // The prompt (later user turns carry the planner's feedback).
        .and_then(|m| m.iter().find(|m| m["role"] == "user"))
        .map(|m| match &m["content"] {
            Value::String(s) => s.clone(),
            Value::Array(parts) => parts
                .iter()
                .filter_map(|p| p["text"].as_str())
                .collect::<Vec<_>>()
                .join("\n"),
            _ => String::new(),
        })
        .unwrap_or_default()
        .to_lowercase();
    let mut steps = Vec::new();
    for part in user.split("the object with id ").skip(1) {
        let Some((id, rest)) = part.split_once(" is ") else {
            continue;
        };
        let Ok(id) = id.trim().parse::<u32>() else {
            continue;
        };
        if steps
            .iter()
            .any(|s: &String| s.contains(&format!("[{id}]")))
        {
            continue;
        }
        let shape = ["cube", "tennis ball", "baseball"].iter().any(|k| {
            rest.trim_start_matches("a ")
                .trim_start_matches("an ")
                .starts_with(k)
        });
        let target = if shape { "red_basket" } else { "white_basket" };
        steps.push(format!(
            "\"pick([{id}], {{}})\", \"place([{id}], {{'{target}'}})\""
        ));
    }
    // As a provider would: tokens for the prompt (image included) and the
    // answer.
    Scripted::chat(&format!("{{\"Full Plan\": [{}]}}", steps.join(", "))).with_usage(1200, 40)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_scenario_planned_over_http_by_an_openai_compatible_server() {
    let vlm = FakeVlm::start().await.expect("fake server");
    // A server error first (the client retries), then a model that answers
    // prose (the planner asks again with the error), then real plans.
    vlm.push(Scripted::status(503, "{\"error\": \"overloaded\"}"));
    vlm.push(Scripted::chat("I would start with the cube, then the banana.").with_usage(1100, 10));
    vlm.fallback(answer_from_prompt);
    let base = vlm.base_url();
    let (v, _) = tokio::task::spawn_blocking(move || {
        eval(&[
            "--scenarios",
            "S1",
            "--level",
            "plan",
            "--backend",
            "openai",
            "--model",
            "fake-gpt",
            "--trials",
            "2",
            "--reask",
            "2",
            "--set",
            &format!("planner.openai.base_url={base:?}"),
            "--set",
            "planner.http.backoff_initial_ms=10",
        ])
    })
    .await
    .expect("joins");
    assert_eq!(v["backend"], "openai");
    assert_eq!(v["model"], "fake-gpt");
    let (_, s1) = &scenarios_of(&v)[0];
    assert_eq!(s1["success_rate"], 100.0, "{v}");
    assert_eq!(s1["efficiency"], 100.0, "{v}");
    // 2 trials; the first needed a re-ask after the prose answer: a
    // success, but not at the first attempt.
    assert_eq!(s1["vlm_calls"], 1.5, "{v}");
    assert_eq!(s1["first_attempt_success_rate"], 50.0, "{v}");
    // Tokens as the server reported them, per trial: (1100 + 1200) and
    // 1200 prompt tokens, (10 + 40) and 40 answer tokens.
    assert_eq!(s1["tokens"]["prompt"], 1750.0, "{v}");
    assert_eq!(s1["tokens"]["answer"], 45.0, "{v}");
    let got = vlm.received();
    assert_eq!(got.len(), 4, "503, prose, two plans");
    for r in &got {
        assert!(r.path.ends_with("/chat/completions"), "{}", r.path);
        assert_eq!(r.body["model"], "fake-gpt");
        let text = r.body.to_string();
        assert!(
            text.contains("image/jpeg;base64,"),
            "the augmented image is sent"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn plan_level_gives_the_backend_one_shot_by_default() {
    // As the paper's Tables II/III: an invalid first answer is a failed
    // trial, not a re-ask.
    let vlm = FakeVlm::start().await.expect("fake server");
    vlm.push(Scripted::chat("First the cube, then the banana."));
    vlm.fallback(answer_from_prompt);
    let base = vlm.base_url();
    let dir = tempfile::tempdir().expect("tempdir");
    let rec = dir.path().join("openai.mcap");
    let rec_set = format!("planner.record={:?}", rec.to_str().expect("utf-8"));
    let (v, _) = tokio::task::spawn_blocking(move || {
        eval_any(&[
            "--set",
            &rec_set,
            "--scenarios",
            "S1",
            "--level",
            "plan",
            "--backend",
            "openai",
            "--model",
            "fake-gpt",
            "--trials",
            "2",
            "--set",
            &format!("planner.openai.base_url={base:?}"),
        ])
    })
    .await
    .expect("joins");
    let (_, s1) = &scenarios_of(&v)[0];
    assert_eq!(s1["success_rate"], 50.0, "{v}");
    assert_eq!(s1["first_attempt_success_rate"], 50.0, "{v}");
    assert_eq!(s1["vlm_calls"], 1.0, "one call per trial: {v}");
    assert_eq!(s1["efficiency"], 100.0, "over the successful trial: {v}");
    // The prose answer reported no usage; the plan 1200 + 40.
    assert_eq!(s1["tokens"]["prompt"], 600.0, "{v}");
    assert_eq!(s1["tokens"]["answer"], 20.0, "{v}");
    assert_eq!(vlm.received().len(), 2);
    assert!(rec.exists(), "planner.record wrote nothing");

    // The recording of a model that reads images replays offline to the
    // same results, tokens included, without the server.
    drop(vlm);
    let replay = format!("replay:{}", rec.to_str().expect("utf-8"));
    let (replayed, _) = tokio::task::spawn_blocking(move || {
        eval_any(&[
            "--scenarios",
            "S1",
            "--level",
            "plan",
            "--backend",
            &replay,
            "--trials",
            "2",
        ])
    })
    .await
    .expect("joins");
    assert_eq!(replayed["scenarios"], v["scenarios"], "{replayed}\n{v}");
}

#[test]
fn a_flawed_backend_recorded_in_eval_replays_to_the_same_results() {
    let dir = tempfile::tempdir().expect("tempdir");
    let rec = dir.path().join("flawed.mcap");
    let rec_set = format!("planner.record={:?}", rec.to_str().expect("utf-8"));
    // The fault draw's seed: one whose faults fall on these plan requests
    // (which requests an episode makes depends on the edge, so a seed that
    // gave re-asks once may give none after an edge change; seed 11 did so
    // in session 17 — then pick another, the replay check is the point).
    let base = [
        "--scenarios",
        "S2",
        "S5",
        "--trials",
        "2",
        "--set",
        "planner.flawed.rate=0.5",
        "--set",
        "planner.flawed.seed=3",
    ];
    let mut args = base.to_vec();
    args.extend(["--backend", "flawed", "--set", &rec_set]);
    let (flawed, _) = eval_any(&args);
    assert_eq!(flawed["backend"], "flawed");
    assert!(
        flawed["model"]
            .as_str()
            .is_some_and(|m| m.contains("50 % faults")),
        "{flawed}"
    );
    // Half the answers are faulty: the planner re-asks (at episode level,
    // planner.max_attempts), so there are more calls than plan requests.
    let calls: f64 = scenarios_of(&flawed)
        .iter()
        .map(|(_, s)| {
            s["vlm_calls"].as_f64().unwrap_or(0.0) - s["replans"].as_f64().unwrap_or(0.0) - 1.0
        })
        .sum();
    assert!(calls > 0.0, "no re-asks at a 50 % fault rate: {flawed}");
    assert!(rec.exists(), "planner.record wrote nothing");

    let replay = format!("replay:{}", rec.to_str().expect("utf-8"));
    let mut args = base.to_vec();
    args.extend(["--backend", &replay]);
    let (replayed, _) = eval_any(&args);
    assert_eq!(replayed["backend"], "replay");
    // Every per-scenario measure is simulated and seeded: the same.
    assert_eq!(
        replayed["scenarios"], flawed["scenarios"],
        "{replayed}\n{flawed}"
    );
    assert_eq!(replayed["simulated_s"], flawed["simulated_s"]);
}

#[test]
fn the_relevance_filter_saves_the_replan_for_an_addition_already_in_place() {
    // S3: a baseball added into the red basket, where the goal wants shapes.
    let (v, md) = eval(&[
        "--scenarios",
        "S3",
        "--monitor",
        "continuous,continuous+relevance",
        "--trials",
        "1",
    ]);
    let reports = v.as_array().expect("one report per monitor");
    let monitors: Vec<&str> = reports
        .iter()
        .filter_map(|r| r["monitor"].as_str())
        .collect();
    assert_eq!(monitors, ["continuous", "continuous+relevance"]);
    let (_, plain) = &scenarios_of(&reports[0])[0];
    let (_, filtered) = &scenarios_of(&reports[1])[0];
    for s in [plain, filtered] {
        assert_eq!(s["success_rate"], 100.0, "{s}");
        assert_eq!(s["efficiency"], 100.0, "{s}");
    }
    assert_eq!(plain["filtered_replans"], 0.0, "{plain}");
    assert_eq!(filtered["filtered_replans"], 1.0, "{filtered}");
    let calls = |s: &Value| s["vlm_calls"].as_f64().unwrap_or(0.0);
    assert_eq!(calls(filtered), calls(plain) - 1.0, "{plain}\n{filtered}");
    assert!(md.contains("continuous+relevance"), "{md}");
    // An unknown mode names the suffix.
    let out = proact()
        .args([
            "eval",
            "--scenarios",
            "S3",
            "--monitor",
            "continuous+sometimes",
        ])
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("+relevance"));
}

#[test]
fn plan_level_failures_are_counted_by_kind() {
    for (kind, named) in [
        ("wrong_container", "wrong_container"),
        ("truncated", "malformed"),
    ] {
        let kinds = format!("planner.flawed.kinds=[{kind:?}]");
        let (v, _) = eval_any(&[
            "--scenarios",
            "S2",
            "--level",
            "plan",
            "--backend",
            "flawed",
            "--set",
            "planner.flawed.rate=1.0",
            "--set",
            &kinds,
            "--trials",
            "2",
        ]);
        let (_, s2) = &scenarios_of(&v)[0];
        assert_eq!(s2["success_rate"], 0.0, "{kind}: {s2}");
        assert_eq!(s2["plan_failures"][named], 2, "{kind}: {s2}");
    }
}
