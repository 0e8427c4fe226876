//! `proact-edge` as a user deploys it: a separate process against a planner
//! service on another Zenoh session (here the builtin planner in the test
//! process, on loopback), one scenario episode, exit code and summary.

use std::process::Command;
use std::sync::Arc;
use std::time::Duration;

use proact_cloud::backend::builtin::BuiltinBackend;
use proact_cloud::planner::Planner;
use proact_cloud::service::{self, ServiceConfig};
use proact_protocol::{InstanceId, KeySpace, Strategy};

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}

#[test]
fn an_edge_process_runs_an_episode_against_a_remote_planner() {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    let port = free_port();
    let (session, handle) = rt.block_on(async {
        let mut c = zenoh::Config::default();
        c.insert_json5("mode", "\"peer\"").expect("mode");
        c.insert_json5("listen/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]"))
            .expect("listen");
        c.insert_json5("scouting/multicast/enabled", "false")
            .expect("scouting");
        let session = tokio::time::timeout(Duration::from_secs(10), zenoh::open(c))
            .await
            .expect("in time")
            .expect("session");
        let cfg = ServiceConfig {
            keys: KeySpace::new("proact").expect("prefix"),
            instance: InstanceId::new("test").expect("id"),
            limits: proact_cloud::scheduler::Limits {
                batch_window: Duration::from_millis(5),
                max_batch: 8,
                max_queue: 64,
                max_concurrency: 4,
            },
            dedup_ttl: Duration::from_secs(5),
            recorder: None,
        };
        let planner = Planner::new(Arc::new(BuiltinBackend), 3, Strategy::Proact);
        let handle = service::serve(&session, cfg, planner)
            .await
            .expect("serves");
        (session, handle)
    });
    let root = env!("CARGO_MANIFEST_DIR");
    let out = Command::new(env!("CARGO_BIN_EXE_proact-edge"))
        .args(["--config", &format!("{root}/../config/edge.toml")])
        .args(["--robot", "edge-7"])
        .args(["--scenario", &format!("{root}/../config/scenarios/S3.toml")])
        .args(["--set", "zenoh.mode=peer", "--set", "zenoh.listen=[]"])
        .args([
            "--set",
            &format!("zenoh.connect=[\"tcp/127.0.0.1:{port}\"]"),
        ])
        .env("RUST_LOG", "warn")
        .output()
        .expect("runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("S3: goal reached"), "{stdout}");
    assert!(
        handle.metrics().requests.get() >= 2,
        "the remote planner was asked"
    );
    // A scenario file that does not exist: exit 2, named.
    let out = Command::new(env!("CARGO_BIN_EXE_proact-edge"))
        .args(["--config", &format!("{root}/../config/edge.toml")])
        .args(["--scenario", "/nonexistent/S9.toml"])
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("S9.toml"));
    rt.block_on(async {
        handle.shutdown().await;
        let _ = session.close().await;
    });
}
