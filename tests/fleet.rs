//! `proact fleet`: several simulated robots, each on its own Zenoh session,
//! against one planner service; the report's per-robot outcomes and the
//! planner's stats (contract §5, `proact fleet --out`).

use std::process::Command;

#[test]
fn three_robots_share_one_planner_and_all_reach_their_goals() {
    let v = fleet_report(&["--robots", "3", "--scenarios", "S3", "S5"]);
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

/// Runs `proact fleet` with `args`; the parsed `--out` report.
fn fleet_report(args: &[&str]) -> serde_json::Value {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("fleet.json");
    let run = Command::new(env!("CARGO_BIN_EXE_proact"))
        .env_remove("RUST_LOG")
        .arg("fleet")
        .args(args)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("runs");
    assert!(
        run.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr)
    );
    serde_json::from_str(&std::fs::read_to_string(&out).expect("written")).expect("JSON")
}

/// What a soak must show: every episode succeeded, every request was
/// answered, nobody waited out the planner timeout, the planner answered
/// every request it received.
fn check_soak(v: &serde_json::Value, robots: usize) {
    let rs = v["robots"].as_array().expect("robots");
    assert_eq!(rs.len(), robots);
    let mut requests = 0;
    for r in rs {
        assert_eq!(r["success"], true, "{r}");
        assert!(r["episodes"].as_u64().is_some_and(|e| e >= 1), "{r}");
        assert_eq!(r["episodes"], r["episodes_ok"], "{r}");
        assert_eq!(r["unanswered"], 0, "a reply was lost: {r}");
        assert_eq!(r["planner_unreachable"], 0, "{r}");
        let (q, a) = (
            r["requests"].as_u64().unwrap_or(0),
            r["replies"].as_u64().unwrap_or(0),
        );
        assert!(q >= 1 && a >= q, "{r}");
        requests += q + r["resent"].as_u64().unwrap_or(0);
    }
    let p = &v["planner"];
    assert_eq!(p["requests"].as_u64(), Some(requests), "{p}");
    assert_eq!(
        p["replies_ok"].as_u64().unwrap_or(0) + p["superseded"].as_u64().unwrap_or(0),
        requests,
        "{p}"
    );
    let soak = &v["soak"];
    let samples = soak["rss_mib"].as_array().expect("memory samples");
    assert!(samples.len() >= 2, "{soak}");
    assert!(soak["rss_slope_mib_per_min"].as_f64().is_some(), "{soak}");
}

#[test]
fn a_short_soak_repeats_episodes_and_accounts_for_every_request() {
    let v = fleet_report(&[
        "--robots",
        "3",
        "--scenarios",
        "S1",
        "--soak",
        "3",
        "--observer",
        "truth",
    ]);
    check_soak(&v, 3);
    // One scenario each and one episode at least: every robot is warm.
    let soak = &v["soak"];
    assert_eq!(soak["warm_robots"], 3, "{soak}");
    assert!(soak["warm_s"].as_f64().is_some_and(|w| w > 0.0), "{soak}");
}

/// The soak of issue 8: 100 robots for 5 minutes against one planner.
/// `cargo nextest run -p proact --test fleet --run-ignored only` (about 6
/// minutes; numbers in docs/deployment.md).
#[test]
#[ignore = "5-minute soak; run on demand"]
fn soak_100_robots_for_5_minutes() {
    let v = fleet_report(&[
        "--robots",
        "100",
        "--scenarios",
        concat!(env!("CARGO_MANIFEST_DIR"), "/config/scenarios"),
        "--soak",
        "300",
        "--observer",
        "truth",
    ]);
    check_soak(&v, 100);
    let soak = &v["soak"];
    eprintln!("{}", serde_json::to_string_pretty(soak).unwrap_or_default());
    // Flat after warm-up: the trend under 5 MiB per minute (about 1 % of
    // the resident set; the samples scatter by ±25 MiB) and the last sample
    // within 10 % of the first one after warm-up.
    let slope = soak["rss_slope_mib_per_min"].as_f64().unwrap_or(f64::MAX);
    assert!(slope < 5.0, "memory grows {slope:.2} MiB/min: {soak}");
    let samples = soak["rss_mib"].as_array().expect("samples");
    let last = samples
        .last()
        .and_then(|s| s[1].as_f64())
        .unwrap_or(f64::MAX);
    let growth = soak["rss_growth_mib"].as_f64().unwrap_or(f64::MAX);
    assert!(
        growth < 0.1 * last,
        "grew {growth:.1} MiB of {last:.1}: {soak}"
    );
}

#[test]
fn a_fleet_runs_against_a_deployed_planner() {
    // `proact-cloud` on its own, in router mode, as README shows; the fleet
    // connects its robots to it instead of starting a planner.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port();
    let cloud = std::path::Path::new(env!("CARGO_BIN_EXE_proact")).with_file_name("proact-cloud");
    assert!(cloud.exists(), "{} is not built", cloud.display());
    let root = env!("CARGO_MANIFEST_DIR");
    let mut planner = Command::new(cloud)
        .args(["--config", &format!("{root}/config/cloud.toml")])
        .args(["--set", "zenoh.mode=router"])
        .args(["--set", &format!("zenoh.listen=[\"tcp/127.0.0.1:{port}\"]")])
        .args(["--set", "planner.instance=deployed"])
        .args(["--set", "planner.metrics_listen=\"\""])
        .env("RUST_LOG", "warn")
        .spawn()
        .expect("planner starts");
    std::thread::sleep(std::time::Duration::from_millis(1000));
    let v = fleet_report(&[
        "--robots",
        "2",
        "--scenarios",
        "S3",
        "--planner-at",
        &format!("tcp/127.0.0.1:{port}"),
    ]);
    let _ = planner.kill();
    let _ = planner.wait();
    for r in v["robots"].as_array().expect("robots") {
        assert_eq!(r["success"], true, "{r}");
    }
    assert_eq!(v["planner"]["instance"], "deployed", "{}", v["planner"]);
    assert!(
        v["planner"]["requests"].as_u64().is_some_and(|n| n >= 4),
        "{}",
        v["planner"]
    );
    // A bad endpoint is bad usage.
    let out = Command::new(env!("CARGO_BIN_EXE_proact"))
        .args(["fleet", "--scenarios", "S1", "--planner-at", "nowhere"])
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--planner-at \"nowhere\""));
}

/// `proact_planner_in_flight` from a planner's /metrics on `port` (0 when
/// it does not answer yet).
fn in_flight(port: u16) -> u64 {
    use std::io::{Read as _, Write as _};
    let Ok(mut c) = std::net::TcpStream::connect(("127.0.0.1", port)) else {
        return 0;
    };
    let _ = c.write_all(b"GET /metrics HTTP/1.0\r\nHost: localhost\r\n\r\n");
    let mut body = String::new();
    let _ = c.read_to_string(&mut body);
    body.lines()
        .find(|l| l.starts_with("proact_planner_in_flight{"))
        .and_then(|l| l.rsplit(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
}

/// A free loopback port.
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}

#[test]
fn a_fleet_spreads_over_a_pool_of_planner_processes_and_survives_one_s_death() {
    // A site: `proact router`, three `proact-cloud` processes connected to
    // it (a 2 s think time), nine robots. One instance is SIGKILLed while
    // the robots' first requests are in flight: every robot still reaches
    // its goal, every request is answered, the dead instance's within one
    // more think time, and the survivors split the fleet.
    let port = free_port();
    let router_at = format!("tcp/127.0.0.1:{port}");
    let root = env!("CARGO_MANIFEST_DIR");
    let mut router = Command::new(env!("CARGO_BIN_EXE_proact"))
        .args(["router", "--listen", &router_at])
        .env("RUST_LOG", "warn")
        .spawn()
        .expect("router starts");
    std::thread::sleep(std::time::Duration::from_millis(500));
    let cloud = std::path::Path::new(env!("CARGO_BIN_EXE_proact")).with_file_name("proact-cloud");
    let metrics_port = free_port();
    let instance = |name: &str, metrics: Option<u16>| {
        let listen = metrics.map_or("\"\"".to_owned(), |p| format!("127.0.0.1:{p}"));
        Command::new(&cloud)
            .args(["--config", &format!("{root}/config/cloud.toml")])
            .args(["--set", "zenoh.mode=client"])
            .args(["--set", &format!("zenoh.connect=[\"{router_at}\"]")])
            .args(["--set", &format!("planner.instance={name}")])
            .args(["--set", &format!("planner.metrics_listen={listen}")])
            .args(["--set", "planner.builtin.latency_ms=2000"])
            .env("RUST_LOG", "warn")
            .spawn()
            .expect("planner starts")
    };
    let mut pool: Vec<std::process::Child> = vec![
        instance("pool-a", None),
        instance("pool-b", None),
        instance("pool-c", Some(metrics_port)),
    ];
    std::thread::sleep(std::time::Duration::from_millis(1000));
    let out = tempfile::NamedTempFile::new().expect("temp");
    let mut fleet = Command::new(env!("CARGO_BIN_EXE_proact"))
        .args(["fleet", "--robots", "9", "--scenarios", "S2", "S4", "S6"])
        .args([
            "--observer",
            "truth",
            "--soak",
            "6",
            "--planner-at",
            &router_at,
        ])
        .args(["--out", out.path().to_str().expect("utf-8")])
        .env("RUST_LOG", "warn")
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("fleet runs");
    // Kill pool-c once it has requests in flight (its /metrics says so).
    let t0 = std::time::Instant::now();
    while in_flight(metrics_port) == 0 {
        assert!(
            t0.elapsed() < std::time::Duration::from_secs(20),
            "pool-c got no work"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let _ = pool[2].kill();
    let _ = pool[2].wait();
    let status = fleet.wait().expect("fleet ends");
    for p in pool.iter_mut().chain(std::iter::once(&mut router)) {
        let _ = p.kill();
        let _ = p.wait();
    }
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.path()).expect("report")).expect("json");
    assert!(status.success(), "{v}");
    for r in v["robots"].as_array().expect("robots") {
        assert_eq!(r["success"], true, "{r}");
        assert_eq!(r["unanswered"], 0, "{r}");
    }
    // The two survivors answered the stats query and share the nine.
    let planners = v["planners"].as_array().expect("planners");
    let names: Vec<&str> = planners
        .iter()
        .filter_map(|p| p["instance"].as_str())
        .collect();
    assert_eq!(names, ["pool-a", "pool-b"], "{v}");
    let owned: Vec<u64> = planners
        .iter()
        .map(|p| p["pool"]["owned_robots"].as_u64().unwrap_or(0))
        .collect();
    assert_eq!(owned.iter().sum::<u64>(), 9, "{owned:?}");
    assert!(owned.iter().all(|n| (4..=5).contains(n)), "{owned:?}");
    for p in planners {
        assert_eq!(p["pool"]["instances"], 2, "{p}");
        assert!(p["requests"].as_u64().is_some_and(|n| n > 0), "{p}");
    }
    // The dead instance's robots asked again at once: their answers came
    // one think time (2 s) after the kill, not after a timeout (the link's
    // query timeout is 30 s).
    let w = &v["reply_wait_ms"];
    assert!(
        w["max"]
            .as_f64()
            .is_some_and(|ms| ms > 2000.0 && ms < 4500.0),
        "{v}"
    );
    // The report's failover figure: pool-c's robots (3 of the 9) saw their
    // owner go, and each had its next answer a think time after that
    // moment, as above, not after a query timeout.
    let f = &v["failover"];
    assert!(
        f["robots"].as_u64().is_some_and(|n| (3..=9).contains(&n)),
        "{f}"
    );
    assert!(f["answers"].as_u64() >= f["robots"].as_u64(), "{f}");
    assert!(
        f["wait_ms"]["max"].as_f64().is_some_and(|ms| ms < 4500.0),
        "{f}"
    );
}
