//! `proact-cloud` as a user runs it: a config on the command line, queried
//! over Zenoh on loopback, /metrics over HTTP, SIGTERM to stop, and the
//! recording readable afterwards.

use std::process::{Command, Stdio};
use std::time::Duration;

use proact_protocol::{PlanReply, ReplyStatus, decode, encode};

mod common;

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}

/// A Zenoh client of the planner listening on `zport`, retried until it
/// listens.
async fn connect(zport: u16) -> zenoh::Session {
    let mut cfg = zenoh::Config::default();
    cfg.insert_json5("mode", "\"client\"").expect("mode");
    cfg.insert_json5("connect/endpoints", &format!("[\"tcp/127.0.0.1:{zport}\"]"))
        .expect("connect");
    cfg.insert_json5("scouting/multicast/enabled", "false")
        .expect("scouting");
    tokio::time::timeout(Duration::from_secs(20), async {
        loop {
            if let Ok(s) = zenoh::open(cfg.clone()).await {
                return s;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    })
    .await
    .expect("connects")
}

/// The names of process `pid`'s threads (Linux).
fn thread_names(pid: u32) -> Vec<String> {
    std::fs::read_dir(format!("/proc/{pid}/task"))
        .expect("a Linux /proc")
        .flatten()
        .filter_map(|t| std::fs::read_to_string(t.path().join("comm")).ok())
        .map(|n| n.trim().to_owned())
        .collect()
}

/// Kills the child if the test fails before it stops it.
struct Reap(Option<std::process::Child>);

impl Drop for Reap {
    fn drop(&mut self) {
        if let Some(c) = self.0.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn serves_records_exports_metrics_and_stops_on_sigterm() {
    proact_cloud::backend::http::install_crypto();
    let dir = tempfile::tempdir().expect("tempdir");
    let (zport, mport) = (free_port(), free_port());
    let record = dir.path().join("planner.mcap");
    let child = Command::new(env!("CARGO_BIN_EXE_proact-cloud"))
        .args(["--set", "zenoh.mode=peer"])
        .args([
            "--set",
            &format!("zenoh.listen=[\"tcp/127.0.0.1:{zport}\"]"),
        ])
        .args([
            "--set",
            &format!("planner.metrics_listen=127.0.0.1:{mport}"),
        ])
        .args([
            "--set",
            &format!("planner.record={:?}", record.display().to_string()),
        ])
        .args(["--set", "planner.instance=bin-test"])
        .stderr(Stdio::piped())
        .spawn()
        .expect("starts");
    let mut reap = Reap(Some(child));

    let client = connect(zport).await;

    let req = common::s2_replan(proact_protocol::Strategy::Proact);
    let reply: PlanReply = tokio::time::timeout(Duration::from_secs(20), async {
        loop {
            let replies = client
                .get("proact/planner/r1/plan")
                .payload(encode(&req).expect("encodes"))
                .timeout(Duration::from_secs(5))
                .await
                .expect("get");
            if let Ok(r) = replies.recv_async().await
                && let Ok(sample) = r.result()
            {
                return decode(&sample.payload().to_bytes()).expect("valid reply");
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    })
    .await
    .expect("answered");
    assert_eq!(reply.status, ReplyStatus::Ok, "{reply:?}");
    assert_eq!(reply.plan.len(), 8);

    let metrics = reqwest::get(format!("http://127.0.0.1:{mport}/metrics"))
        .await
        .expect("metrics reachable")
        .text()
        .await
        .expect("text");
    assert!(
        metrics.contains(
            "proact_planner_replies_ok_total{instance=\"bin-test\",backend=\"builtin\"} 1"
        ),
        "{metrics}"
    );
    // Zenoh's network reads run on the application pool (ZENOH_RUNTIME
    // unset: proact-cloud's default), not on threads of their own.
    let pid = reap
        .0
        .as_ref()
        .map(std::process::Child::id)
        .expect("running");
    let threads = thread_names(pid);
    assert!(
        threads.iter().any(|t| t.starts_with("app-"))
            && !threads.iter().any(|t| t.starts_with("rx-")),
        "{threads:?}"
    );
    let _ = client.close().await;

    let child = reap.0.take().expect("still running");
    let pid = child.id().to_string();
    let killed = Command::new("kill")
        .args(["-TERM", &pid])
        .status()
        .expect("kill");
    assert!(killed.success());
    let status = tokio::task::spawn_blocking(move || child.wait_with_output())
        .await
        .expect("joined")
        .expect("exits");
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );

    let bytes = std::fs::read(&record).expect("recording written");
    let topics: Vec<String> = mcap::MessageStream::new(&bytes)
        .expect("a finished MCAP file")
        .map(|m| m.expect("message").channel.topic.clone())
        .collect();
    assert!(
        topics.contains(&"/planner/requests".to_owned()),
        "{topics:?}"
    );
    assert!(
        topics.contains(&"/planner/exchanges".to_owned()),
        "{topics:?}"
    );
}

#[test]
fn bad_config_and_unavailable_keys_exit_2() {
    let out = Command::new(env!("CARGO_BIN_EXE_proact-cloud"))
        .args([
            "--set",
            "planner.backend=gemini",
            "--set",
            "planner.gemini.api_key_env=PROACT_TEST_UNSET_KEY",
        ])
        .env_remove("PROACT_TEST_UNSET_KEY")
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("set the environment variable PROACT_TEST_UNSET_KEY"),
        "{err}"
    );
    let out = Command::new(env!("CARGO_BIN_EXE_proact-cloud"))
        .args(["--set", "planner.backend=replay:/nonexistent.mcap"])
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent.mcap"));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn zenoh_runtime_set_by_the_user_is_kept() {
    let zport = free_port();
    let child = Command::new(env!("CARGO_BIN_EXE_proact-cloud"))
        .args(["--set", "zenoh.mode=peer"])
        .args([
            "--set",
            &format!("zenoh.listen=[\"tcp/127.0.0.1:{zport}\"]"),
        ])
        .args(["--set", "planner.metrics_listen=\"\""])
        .env("ZENOH_RUNTIME", "(rx: (worker_threads: 1))")
        .stderr(Stdio::null())
        .spawn()
        .expect("starts");
    let reap = Reap(Some(child));
    let pid = reap
        .0
        .as_ref()
        .map(std::process::Child::id)
        .expect("running");
    let client = connect(zport).await;
    // The connection is read by the user's own rx pool.
    let found = tokio::time::timeout(Duration::from_secs(10), async {
        loop {
            let threads = thread_names(pid);
            if threads.iter().any(|t| t == "rx-0") {
                return threads;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    })
    .await;
    assert!(found.is_ok(), "no rx-0 thread: {:?}", thread_names(pid));
    let _ = client.close().await;
}
