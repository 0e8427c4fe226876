//! The real-robot path end to end, as separate processes through a Zenoh
//! router on loopback (the topology of a lab with rmw_zenoh's router):
//! `proact sim-robot` plays franka_ros2 + realsense2_camera, `proact-cloud`
//! plans, and `proact-edge` runs with `edge.driver = "ros2"` and
//! `edge.camera = "ros2"` — it sees the simulated world only through ROS 2
//! topics and moves it only through FollowJointTrajectory and the gripper
//! actions. Judged on the simulator's truth (the sim-robot's exit code).
//!
//! Real time: S2 takes about a minute and a half. The tests run one at a
//! time, each with the machine to itself (`.config/nextest.toml`, group
//! `ros2-robot`, all test threads).

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use proact_protocol::{Event, EventBody};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn binary(name: &str) -> PathBuf {
    let p = Path::new(env!("CARGO_BIN_EXE_proact")).with_file_name(name);
    assert!(
        p.exists(),
        "{} is not built (cargo build --workspace --bins; `cargo nextest run --workspace` does)",
        p.display()
    );
    p
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// Child processes killed when the test ends, however it ends.
#[derive(Default)]
struct Procs(Vec<(&'static str, Child)>);

impl Procs {
    fn spawn(&mut self, name: &'static str, c: &mut Command) -> usize {
        let child = c
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("{name} starts: {e}"));
        self.0.push((name, child));
        self.0.len() - 1
    }

    /// Waits for process `k` to exit, at most `limit`.
    fn wait(&mut self, k: usize, limit: Duration) -> Option<ExitStatus> {
        let t0 = Instant::now();
        while t0.elapsed() < limit {
            if let Ok(Some(s)) = self.0[k].1.try_wait() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        None
    }

    /// Everything process `k` wrote (after it exited or was killed).
    fn output(&mut self, k: usize) -> String {
        let _ = self.0[k].1.kill();
        let _ = self.0[k].1.wait();
        let mut s = String::new();
        if let Some(mut o) = self.0[k].1.stdout.take() {
            let _ = o.read_to_string(&mut s);
        }
        if let Some(mut e) = self.0[k].1.stderr.take() {
            let _ = e.read_to_string(&mut s);
        }
        s
    }

    fn kill(&mut self, k: usize) {
        let _ = self.0[k].1.kill();
        let _ = self.0[k].1.wait();
    }

    fn running(&mut self, k: usize) -> bool {
        matches!(self.0[k].1.try_wait(), Ok(None))
    }
}

impl Drop for Procs {
    fn drop(&mut self) {
        for (_, c) in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn client(port: u16) -> [String; 6] {
    [
        "--set".into(),
        "zenoh.mode=\"client\"".into(),
        "--set".into(),
        format!("zenoh.connect=[\"tcp/127.0.0.1:{port}\"]"),
        "--set".into(),
        "zenoh.listen=[]".into(),
    ]
}

/// A router, the planner service and the sim-robot on `scenario`.
fn site(procs: &mut Procs, port: u16, scenario: &Path, robot: &str) -> usize {
    procs.spawn(
        "router",
        Command::new(binary("proact")).args([
            "router",
            "--listen",
            &format!("tcp/127.0.0.1:{port}"),
        ]),
    );
    std::thread::sleep(Duration::from_millis(300));
    procs.spawn(
        "proact-cloud",
        Command::new(binary("proact-cloud"))
            .arg("--config")
            .arg(root().join("config/cloud.toml"))
            .args(client(port))
            .args(["--set", "planner.metrics_listen=\"\""])
            .env("RUST_LOG", "warn"),
    );
    procs.spawn(
        "sim-robot",
        Command::new(binary("proact"))
            .arg("--config")
            .arg(root().join("config/edge.toml"))
            .args(client(port))
            .args([
                "sim-robot",
                "--robot",
                robot,
                "--timeout",
                "300",
                "--scenario",
            ])
            .arg(scenario)
            .env("RUST_LOG", "warn"),
    )
}

/// `proact-edge --workcell SCENARIO --once` on the ROS 2 driver and camera,
/// with `sets` on top.
fn edge(port: u16, scenario: &Path, robot: &str, journal: &Path, sets: &[&str]) -> Command {
    let mut c = Command::new(binary("proact-edge"));
    c.arg("--config")
        .arg(root().join("config/edge.toml"))
        .args(client(port))
        .args(["--robot", robot, "--once", "--workcell"])
        .arg(scenario)
        .arg("--journal")
        .arg(journal)
        .args([
            "--set",
            "edge.driver=\"ros2\"",
            "--set",
            "edge.camera=\"ros2\"",
            "--set",
            "ros2.sim_truth_topic=\"/proact_sim/instance\"",
        ])
        .args(sets.iter().flat_map(|s| ["--set", s]))
        .env(
            "RUST_LOG",
            std::env::var("PROACT_TEST_EDGE_LOG")
                .unwrap_or_else(|_| "warn,proact_edge=info".into()),
        );
    c
}

fn journal(path: &Path) -> Vec<Event> {
    let Ok(f) = std::fs::File::open(path) else {
        return Vec::new();
    };
    BufReader::new(f)
        .lines()
        .map_while(Result::ok)
        .filter_map(|l| {
            let v: serde_json::Value = serde_json::from_str(&l).ok()?;
            serde_json::from_value(v.get("event").cloned().unwrap_or(v)).ok()
        })
        .collect()
}

fn scenario(name: &str) -> PathBuf {
    root().join(format!("config/scenarios/{name}.toml"))
}

/// One episode of scenario file `scenario` over ROS 2, the edge with
/// `sets`; returns the sim-robot's and the edge's output and the edge's events.
fn episode(scenario: &Path, sets: &[&str]) -> (String, String, Vec<Event>) {
    let dir = tempfile::tempdir().expect("temp dir");
    let port = free_port();
    let name = scenario.file_stem().and_then(|s| s.to_str()).unwrap_or("x");
    let robot = format!("ros2-{}", name.to_lowercase());
    let mut procs = Procs::default();
    let sim = site(&mut procs, port, scenario, &robot);
    // The robot is up (and has published /tf_static) before the edge.
    std::thread::sleep(Duration::from_millis(1500));
    let jpath = dir.path().join("journal.jsonl");
    let e = procs.spawn(
        "proact-edge",
        &mut edge(port, scenario, &robot, &jpath, sets),
    );
    let edge_status = procs.wait(e, Duration::from_secs(300));
    let sim_status = procs.wait(sim, Duration::from_secs(10));
    let (edge_out, sim_out) = (procs.output(e), procs.output(sim));
    let events = journal(&jpath);
    let ok = edge_status.is_some_and(|s| s.success()) && sim_status.is_some_and(|s| s.success());
    // A failed episode keeps its journal for the report.
    let kept = if ok {
        String::new()
    } else {
        let to = std::env::temp_dir().join(format!("proact-sim-robot-{robot}-{}.jsonl", port));
        match std::fs::copy(&jpath, &to) {
            Ok(_) => format!("\n--- the edge's journal: {}", to.display()),
            Err(e) => format!("\n--- the edge's journal could not be kept: {e}"),
        }
    };
    assert!(
        ok,
        "{name}: edge {edge_status:?}, sim-robot {sim_status:?}\n--- edge\n{edge_out}\n--- \
         sim-robot\n{sim_out}{kept}"
    );
    (sim_out, edge_out, events)
}

/// The first events of an episode, one a line with the edge's clock: where
/// a detection landed against the actions' starts and ends.
fn timeline(events: &[Event]) -> String {
    let t0 = events.first().map_or(0, |e| e.stamp_ms);
    events
        .iter()
        .take(40)
        .map(|e| {
            let body = serde_json::to_string(&e.body).unwrap_or_default();
            let body: String = body.chars().take(160).collect();
            format!("{:>8} ms {body}", e.stamp_ms.saturating_sub(t0))
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn count(events: &[Event], kind: &str) -> usize {
    events.iter().filter(|e| e.body.kind() == kind).count()
}

#[test]
fn s2_over_ros2_reaches_the_goal_and_a_disturbance_stops_a_trajectory_mid_motion() {
    // S2 with its cube added at 23 % of the first pick's motion instead of
    // Table I's 50 %, and the arm at a quarter of the Franka's limits. At a
    // quarter the first pick is transit 1.13 s, descent 1.83 s, grip 0.3 s,
    // lift 1.83 s (5.09 s; the edge logs the segments at debug). A stop
    // preempts a trajectory only while one runs: a detection that lands in
    // the grip lets the stroke end, and one that lands the instant the
    // transit has ended and before the descent is sent finds the arm at
    // rest and aborts at once (stop 38: the cube added at 15 %, 0.76 s, was
    // seen 0.38 s later, at 1.14 s, between the two). At 23 % the cube
    // appears at 1.17 s, as the descent begins, so any detection latency
    // from 0 to 1.79 s lands mid-descent (0.4–0.6 s measured here, under the
    // suite's load up to about 1 s); the test has the machine to itself
    // (.config/nextest.toml).
    let dir = tempfile::tempdir().expect("temp dir");
    let text = std::fs::read_to_string(scenario("S2")).expect("S2");
    let early = text.replace(
        "when = { action = 1, progress = 0.5 }",
        "when = { action = 1, progress = 0.23 }",
    );
    assert_ne!(early, text, "S2's disturbance moved: update this test");
    let s2 = dir.path().join("S2.toml");
    std::fs::write(&s2, early).expect("S2 copy");
    let (sim, edge, events) = episode(&s2, &["motion.speed_scale=0.25"]);
    // Shown with a failure: where the detection landed against the motion.
    eprintln!("--- the edge's first events\n{}", timeline(&events));
    assert!(sim.contains("the goal holds"), "{sim}");
    // The sim-robot published /tf_static once, before the edge started:
    // the edge got it from the publisher's cache (transient local).
    assert!(edge.contains("pose from /tf_static"), "{edge}");
    // The cube added mid-pick aborted the pick: the driver replaced the
    // running trajectory with a stop (the old goal preempted).
    assert!(count(&events, "action_aborted") >= 1, "{events:#?}");
    let preempted = sim
        .split("trajectories: ")
        .nth(1)
        .and_then(|s| s.split(" preempted").next())
        .and_then(|s| s.rsplit(' ').next())
        .and_then(|n| n.parse::<u32>().ok())
        .unwrap_or(0);
    // An abort "the scene changed" alone came without a stop: the arm was
    // at rest between two segments when the detection landed.
    let aborts: Vec<_> = events
        .iter()
        .filter_map(|e| match &e.body {
            EventBody::ActionAborted { reason, .. } => Some(reason.as_str()),
            _ => None,
        })
        .collect();
    assert!(
        preempted >= 1,
        "a goal preempted mid-motion (aborts: {aborts:?}): {sim}"
    );
    // Every action the edge began, the robot ran through ROS 2.
    assert!(count(&events, "action_finished") >= 6, "{events:#?}");
    assert!(
        events.iter().any(|e| matches!(
            &e.body,
            EventBody::ActionStarted { motion_ms: Some(ms), .. } if *ms > 0
        )),
        "action_started carries the motion's length"
    );
}

#[test]
fn s5_over_ros2_reaches_the_goal() {
    let (sim, _, _) = episode(&scenario("S5"), &[]);
    assert!(sim.contains("the goal holds"), "{sim}");
}

#[test]
fn s7_over_ros2_reaches_the_goal() {
    let (sim, _, _) = episode(&scenario("S7"), &[]);
    assert!(sim.contains("the goal holds"), "{sim}");
}

#[test]
fn a_robot_that_goes_away_mid_action_is_held_and_never_commanded_on_a_stale_state() {
    use proact_ros2::msg::FollowJointTrajectory;
    use proact_ros2::node::{Node, NodeConfig, ServerRequest};

    let dir = tempfile::tempdir().expect("temp dir");
    let port = free_port();
    let robot = "ros2-gone";
    let mut procs = Procs::default();
    let s7 = scenario("S7");
    let sim = site(&mut procs, port, &s7, robot);
    let jpath = dir.path().join("journal.jsonl");
    let e = procs.spawn("proact-edge", &mut edge(port, &s7, robot, &jpath, &[]));
    // Mid-action: after the first action_started.
    let t0 = Instant::now();
    while count(&journal(&jpath), "action_started") == 0 {
        assert!(
            t0.elapsed() < Duration::from_secs(90) && procs.running(e),
            "no action started:\n{}",
            procs.output(e)
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_millis(800));
    procs.kill(sim);
    // The sim-robot's last joint state is stamped before this.
    let killed_ns = proact_ros2::keys::now_ns();
    // Whoever serves the trajectory action from now on sees every goal the
    // edge sends. One sent within `ros2.stale_ms` of the last joint state
    // is allowed (the state was fresh) and may still reach the spy if it
    // was slow to be routed; any later one was sent on a stale state.
    let stale_ns = 100_000_000 + 20_000_000;
    let rt = tokio::runtime::Runtime::new().expect("runtime");
    let session = rt.block_on(async {
        let mut c = zenoh::Config::default();
        c.insert_json5("mode", "\"client\"").expect("mode");
        c.insert_json5("connect/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]"))
            .expect("connect");
        c.insert_json5("scouting/multicast/enabled", "false")
            .expect("scouting");
        zenoh::open(c).await.expect("spy session")
    });
    let node = Node::new(
        &session,
        NodeConfig {
            name: "spy".into(),
            ..NodeConfig::default()
        },
    )
    .expect("spy node");
    let spy = node
        .action_server::<FollowJointTrajectory>("/fr3_arm_controller/follow_joint_trajectory")
        .expect("spy server");
    let mut stale_goals = Vec::new();
    let t1 = Instant::now();
    while t1.elapsed() < Duration::from_secs(4) {
        while let Some(r) = spy.try_recv() {
            if let Ok(ServerRequest::Goal { reply, .. }) = r {
                match reply.sent_ns() {
                    Some(t) if t <= killed_ns + stale_ns => {}
                    sent => stale_goals.push(sent.map(|t| (t - killed_ns) as f64 * 1e-6)),
                }
                reply.error("the spy takes no goals");
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let events = journal(&jpath);
    let still_running = procs.running(e);
    let out = procs.output(e);
    assert!(still_running, "the edge keeps running:\n{out}");
    assert!(
        stale_goals.is_empty(),
        "trajectory goals on a stale joint state, sent this many ms after the \
         sim-robot was killed: {stale_goals:?}\n{out}"
    );
    let holding = events
        .iter()
        .find_map(|e| match &e.body {
            EventBody::RobotHolding { reason } => Some(reason.clone()),
            _ => None,
        })
        .unwrap_or_else(|| panic!("robot_holding reported: {events:#?}\n{out}"));
    assert!(holding.contains("joint state"), "{holding}");
    assert_eq!(
        count(&events, "episode_finished"),
        0,
        "the edge holds, not gives up"
    );
    drop(spy);
    drop(node);
    rt.block_on(async {
        let _ = session.close().await;
    });
}
