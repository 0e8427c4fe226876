//! `proact fleet`: several simulated robots, each on its own Zenoh session,
//! against one planner service; the report's per-robot outcomes and the
//! planner's stats (contract §5, `proact fleet --out`).

use std::process::Command;

#[test]
fn three_robots_share_one_planner_and_all_reach_their_goals() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("fleet.json");
    let run = Command::new(env!("CARGO_BIN_EXE_proact"))
        .env_remove("RUST_LOG")
        .args(["fleet", "--robots", "3", "--scenarios", "S3", "S5", "--out"])
        .arg(&out)
        .output()
        .expect("runs");
    assert!(
        run.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr)
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).expect("written")).expect("JSON");
    let robots = v["robots"].as_array().expect("robots");
    let got: Vec<(&str, &str)> = robots
        .iter()
        .map(|r| {
            (
                r["robot"].as_str().unwrap_or(""),
                r["scenario"].as_str().unwrap_or(""),
            )
        })
        .collect();
    assert_eq!(got, [("r1", "S3"), ("r2", "S5"), ("r3", "S3")]);
    let mut calls = 0;
    for r in robots {
        assert_eq!(r["success"], true, "{r}");
        assert!(r["steps"].as_u64().is_some_and(|s| s >= 2), "{r}");
        assert!(r["replans"].as_u64().is_some_and(|n| n >= 1), "{r}");
        calls += r["planner_calls"].as_u64().unwrap_or(0);
    }
    // The planner saw every robot's requests (a retry may add some).
    let p = &v["planner"];
    assert_eq!(p["backend"], "builtin", "{p}");
    assert!(
        p["requests"].as_u64().is_some_and(|n| n >= calls),
        "{p} vs {calls}"
    );
    assert!(p["replies_ok"].as_u64().is_some_and(|n| n >= calls), "{p}");
}

#[test]
fn zero_robots_is_bad_usage() {
    let run = Command::new(env!("CARGO_BIN_EXE_proact"))
        .args(["fleet", "--robots", "0", "--scenarios", "S1"])
        .output()
        .expect("runs");
    assert_eq!(run.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&run.stderr).contains("--robots"));
}
