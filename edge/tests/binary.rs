//! `proact-edge` as a user deploys it: a separate process against a planner
//! service on another Zenoh session (here the builtin planner in the test
//! process, on loopback), one scenario episode, exit code and summary.

use std::process::Command;
use std::time::Duration;

use proact_cloud::service;

#[allow(dead_code)]
mod common;
use common::free_port;

/// The builtin planner service on a session in `mode` listening on `port`.
async fn planner(mode: &str, port: u16) -> (zenoh::Session, service::ServiceHandle) {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", &format!("\"{mode}\""))
        .expect("mode");
    c.insert_json5("listen/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]"))
        .expect("listen");
    c.insert_json5("scouting/multicast/enabled", "false")
        .expect("scouting");
    let session = tokio::time::timeout(Duration::from_secs(10), zenoh::open(c))
        .await
        .expect("in time")
        .expect("session");
    let handle = proact_cloud::testkit::builtin_service(&session, "test")
        .await
        .expect("serves");
    (session, handle)
}

/// `proact-edge` running scenario `scenario` as `robot`, a Zenoh `mode`
/// (peer or client) connecting to the planner on `port`.
fn edge(robot: &str, scenario: &str, mode: &str, port: u16) -> Command {
    let root = env!("CARGO_MANIFEST_DIR");
    let mut c = Command::new(env!("CARGO_BIN_EXE_proact-edge"));
    c.args(["--config", &format!("{root}/../config/edge.toml")])
        .args(["--robot", robot])
        .args([
            "--scenario",
            &format!("{root}/../config/scenarios/{scenario}.toml"),
        ])
        .args([
            "--set",
            &format!("zenoh.mode={mode}"),
            "--set",
            "zenoh.listen=[]",
        ])
        .args([
            "--set",
            &format!("zenoh.connect=[\"tcp/127.0.0.1:{port}\"]"),
        ])
        .env("RUST_LOG", "warn");
    c
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime")
}

#[test]
fn two_edge_clients_run_through_the_planner_in_router_mode() {
    // The deployment topology: the planner host is the router; every edge
    // is a Zenoh client of it (config/zenoh/router.json5, client.json5).
    let rt = runtime();
    let port = free_port();
    let (session, handle) = rt.block_on(planner("router", port));
    let client = |robot: &str, scenario: &str| {
        edge(robot, scenario, "client", port)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("starts")
    };
    let (a, b) = (client("r1", "S3"), client("r2", "S5"));
    for (child, name) in [(a, "S3"), (b, "S5")] {
        let out = child.wait_with_output().expect("waits");
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "{name}: {stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(
            stdout.contains(&format!("{name}: goal reached")),
            "{stdout}"
        );
    }
    assert!(
        handle.metrics().requests.get() >= 4,
        "both robots were planned for"
    );
    rt.block_on(async {
        handle.shutdown().await;
        let _ = session.close().await;
    });
}

#[test]
fn an_edge_process_runs_an_episode_against_a_remote_planner() {
    let rt = runtime();
    let port = free_port();
    let (session, handle) = rt.block_on(planner("peer", port));
    let root = env!("CARGO_MANIFEST_DIR");
    let out = edge("edge-7", "S3", "peer", port).output().expect("runs");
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

#[test]
fn bad_workcell_files_exit_2_naming_file_line_and_field() {
    let root = env!("CARGO_MANIFEST_DIR");
    let dir = tempfile::tempdir().expect("tempdir");
    let cases = [
        (
            "unknown-kind.toml",
            "[[container]]\nid = \"bin\"\nkind = \"crate\"\ncenter = [0.45, 0.3]\n",
            "unknown-kind.toml:3: container[1].kind",
        ),
        (
            "off-table.toml",
            "[[container]]\nid = \"bin\"\nkind = \"basket\"\ncenter = [0.45, 0.3]\n\n[[container]]\nid = \"far\"\nkind = \"basket\"\ncenter = [1.5, 0.0]\n",
            "off-table.toml:9: container[2].center",
        ),
        (
            "camera.toml",
            "[[container]]\nid = \"bin\"\nkind = \"basket\"\ncenter = [0.45, 0.3]\n[camera]\npose = { p = [1.0, 0.0, 1.0] }\n",
            "camera.toml:6: toml",
        ),
    ];
    for (name, text, want) in cases {
        let path = dir.path().join(name);
        std::fs::write(&path, text).expect("written");
        let out = Command::new(env!("CARGO_BIN_EXE_proact-edge"))
            .args(["--config", &format!("{root}/../config/edge.toml")])
            .arg("--workcell")
            .arg(&path)
            .output()
            .expect("runs");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(want), "{name}: {err}");
    }
    // A good one is read and shown with --check-config.
    let good = dir.path().join("cell.toml");
    std::fs::write(
        &good,
        "name = \"lab-2\"\n[[container]]\nid = \"bin\"\nkind = \"basket\"\ncenter = [0.45, 0.3]\n",
    )
    .expect("written");
    let out = Command::new(env!("CARGO_BIN_EXE_proact-edge"))
        .args(["--config", &format!("{root}/../config/edge.toml")])
        .arg("--workcell")
        .arg(&good)
        .arg("--check-config")
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("lab-2"));
}

#[test]
fn a_workcell_without_a_scenario_runs_an_empty_cell_once() {
    // The site's fixtures alone: nothing to sort, one (empty) plan, done.
    let rt = runtime();
    let port = free_port();
    let (session, handle) = rt.block_on(planner("peer", port));
    let root = env!("CARGO_MANIFEST_DIR");
    let out = Command::new(env!("CARGO_BIN_EXE_proact-edge"))
        .args(["--config", &format!("{root}/../config/edge.toml")])
        .args(["--workcell", &format!("{root}/../config/workcell.toml")])
        .arg("--once")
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
    assert!(stdout.contains("tabletop: goal reached"), "{stdout}");
    assert!(
        handle.metrics().requests.get() >= 1,
        "the planner was asked"
    );
    rt.block_on(async {
        handle.shutdown().await;
        let _ = session.close().await;
    });
}
