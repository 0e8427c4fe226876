//! The network-fault suite: a Zenoh router (`proact router`), the planner
//! service (`proact-cloud`) and an edge agent (`proact-edge`, simulated arm,
//! real time) in three network namespaces joined by veth pairs:
//!
//! ```text
//!   planner ns  10.91.1.2 ──veth── 10.91.1.1  router ns  10.91.2.1 ──veth── 10.91.2.2  edge ns
//! ```
//!
//! Faults: a partition (nftables drops everything on the edge's side), random
//! packet loss (`numgen random mod 100 < P`), the planner and the router
//! killed (SIGKILL) and restarted. Each episode takes its fault twice: once
//! while the robot executes a plan that is still valid (window A), once while
//! it must replan (window B: the scenario's disturbance fires while the fault
//! is on). What every episode must show, read from the edge's own journal
//! (`--journal`, written on the edge's disk whatever the network does):
//! - no motion on a plan older than the newest request: every
//!   `action_started` comes after the `plan_adopted` of the newest
//!   `replan_requested`;
//! - no stale plan adopted: every `plan_adopted` is for the newest request;
//! - while the robot cannot reach the planner it holds (no `action_started`
//!   from the moment it asked until the fault heals);
//! - it resumes after the heal (time from heal to the next `action_started`
//!   printed) and the episode succeeds.
//!
//! A partition longer than `planner_timeout` (and than Zenoh's lease, so the
//! session drops and reconnects): `planner_unreachable`, still holding.
//!
//! Needs root (CAP_NET_ADMIN), `ip` and `nft`; without them each test says
//! why and skips, unless PROACT_REQUIRE_NETNS=1 (CI as root) makes that a
//! failure.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use proact_edge::journal::{self, Entry};
use proact_protocol::{EventBody, Reason};

const ROUTER_TO_PLANNER: &str = "10.91.1.1";
const PLANNER_ADDR: &str = "10.91.1.2";
const ROUTER_TO_EDGE: &str = "10.91.2.1";
const EDGE_ADDR: &str = "10.91.2.2";

/// A scenario made for the suite (not one of S1–S7): three objects on the
/// table, a fourth added while the third action runs.
const SCENARIO: &str = r#"
name = "faults"
description = "Three objects to sort; a fourth is added during action 3."
goal = { text = "Sort the objects: shape items into the red_basket, food items into the white_basket.",
         assign = { shape = "red_basket", food = "white_basket" } }

[[container]]
id = "red_basket"
kind = "basket"
color = [200, 40, 40]
center = [0.45, 0.40]
size = [0.26, 0.22, 0.10]

[[container]]
id = "white_basket"
kind = "basket"
color = [235, 235, 235]
center = [0.45, -0.40]
size = [0.26, 0.22, 0.10]

[[object]]
kind = "cube"
at = [0.42, 0.12]

[[object]]
kind = "banana"
at = [0.40, -0.12]
yaw_deg = 30

[[object]]
kind = "apple"
at = [0.56, 0.02]

[[disturbance]]
when = { action = 3, progress = 0.5 }
add = { kind = "tennis_ball", at = [0.33, 0.22] }
"#;

fn now_ms() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

/// Runs `program args` and fails with its stderr when it fails.
fn sh(program: &str, args: &[&str]) -> Result<(), String> {
    let out = Command::new(program)
        .args(args)
        .output()
        .map_err(|e| format!("{program}: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "{program} {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// `None` when the suite can run here, else why not.
fn unsupported() -> Option<String> {
    for tool in ["ip", "nft"] {
        let found = Command::new(tool)
            .arg("-V")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok();
        if !found {
            return Some(format!(
                "`{tool}` not found (Debian: apt-get install iproute2 nftables)"
            ));
        }
    }
    let probe = format!("pfprobe{}", std::process::id());
    match sh("ip", &["netns", "add", &probe]) {
        Ok(()) => {
            let _ = sh("ip", &["netns", "del", &probe]);
            None
        }
        Err(e) => Some(format!(
            "cannot create network namespaces (needs root / CAP_NET_ADMIN): {e}"
        )),
    }
}

/// Skips the calling test with a message, or fails under
/// PROACT_REQUIRE_NETNS=1.
macro_rules! require_netns {
    () => {
        if let Some(why) = unsupported() {
            assert!(
                std::env::var_os("PROACT_REQUIRE_NETNS").is_none(),
                "network-fault suite required but cannot run: {why}"
            );
            eprintln!("SKIPPED: network-fault suite: {why}");
            return;
        }
    };
}

/// Three namespaces and their veth links; removed on drop.
struct Net {
    router: String,
    planner: String,
    edge: String,
}

impl Net {
    fn new(tag: &str) -> Result<Self, String> {
        let base = format!("pf{}{tag}", std::process::id());
        let net = Net {
            router: format!("{base}r"),
            planner: format!("{base}p"),
            edge: format!("{base}e"),
        };
        for ns in [&net.router, &net.planner, &net.edge] {
            sh("ip", &["netns", "add", ns])?;
            sh("ip", &["-n", ns, "link", "set", "lo", "up"])?;
        }
        let (rp, pr, re, er) = (
            format!("{base}rp"),
            format!("{base}pr"),
            format!("{base}re"),
            format!("{base}er"),
        );
        #[rustfmt::skip]
        let steps: [&[&str]; 10] = [
            &["link", "add", &rp, "netns", &net.router, "type", "veth", "peer", "name", &pr, "netns", &net.planner],
            &["link", "add", &re, "netns", &net.router, "type", "veth", "peer", "name", &er, "netns", &net.edge],
            &["-n", &net.router, "addr", "add", &format!("{ROUTER_TO_PLANNER}/24"), "dev", &rp],
            &["-n", &net.planner, "addr", "add", &format!("{PLANNER_ADDR}/24"), "dev", &pr],
            &["-n", &net.router, "addr", "add", &format!("{ROUTER_TO_EDGE}/24"), "dev", &re],
            &["-n", &net.edge, "addr", "add", &format!("{EDGE_ADDR}/24"), "dev", &er],
            &["-n", &net.router, "link", "set", &rp, "up"],
            &["-n", &net.planner, "link", "set", &pr, "up"],
            &["-n", &net.router, "link", "set", &re, "up"],
            &["-n", &net.edge, "link", "set", &er, "up"],
        ];
        for args in steps {
            sh("ip", args)?;
        }
        Ok(net)
    }

    /// Loads an nftables table into namespace `ns` (the edge's or the
    /// planner's): its traffic to and from the router goes through it.
    fn nft(&self, ns: &str, rule: &str) {
        let script = format!(
            "table inet proact_fault {{\n\
               chain input {{ type filter hook input priority 0; policy accept; iifname != \"lo\" {rule}; }}\n\
               chain output {{ type filter hook output priority 0; policy accept; oifname != \"lo\" {rule}; }}\n\
             }}\n"
        );
        let dir = tempfile::tempdir().expect("tempdir");
        let file = dir.path().join("fault.nft");
        std::fs::write(&file, script).expect("nft script");
        let file = file.to_string_lossy().into_owned();
        sh("ip", &["netns", "exec", ns, "nft", "-f", &file]).expect("nft rules load");
    }

    fn heal_network(&self, ns: &str) {
        sh(
            "ip",
            &[
                "netns",
                "exec",
                ns,
                "nft",
                "delete",
                "table",
                "inet",
                "proact_fault",
            ],
        )
        .expect("nft table removed");
    }
}

impl Drop for Net {
    fn drop(&mut self) {
        for ns in [&self.edge, &self.planner, &self.router] {
            let _ = sh("ip", &["netns", "del", ns]);
        }
    }
}

/// The workspace's binaries, next to `proact`.
fn binary(name: &str) -> PathBuf {
    let proact = Path::new(env!("CARGO_BIN_EXE_proact"));
    let path = proact.with_file_name(name);
    assert!(
        path.exists(),
        "{} is not built: build the workspace's binaries first \
         (cargo build --workspace --bins; `cargo nextest run --workspace` does)",
        path.display()
    );
    path
}

fn root() -> &'static str {
    env!("CARGO_MANIFEST_DIR")
}

/// A process in a namespace, its output in a file.
struct Proc {
    name: &'static str,
    child: Child,
    log: PathBuf,
}

impl Proc {
    fn spawn(name: &'static str, ns: &str, program: &Path, args: &[String], log: PathBuf) -> Self {
        let file = std::fs::File::create(&log).expect("log file");
        let err = file.try_clone().expect("log file");
        let child = Command::new("ip")
            .args(["netns", "exec", ns])
            .arg(program)
            .args(args)
            .env("RUST_LOG", "warn")
            .stdout(file)
            .stderr(err)
            .spawn()
            .expect("process starts");
        Proc { name, child, log }
    }

    fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    fn output(&self) -> String {
        format!(
            "--- {} ---\n{}",
            self.name,
            std::fs::read_to_string(&self.log).unwrap_or_default()
        )
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.kill();
    }
}

/// What an episode throws at the robot.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Fault {
    /// The edge cut off from the router.
    Partition,
    /// The planner host cut off from the router (the robot's network is fine).
    PartitionPlanner,
    Loss(u32),
    KillPlanner,
    KillRouter,
}

impl Fault {
    /// Whether the robot cannot reach the planner at all while it lasts
    /// (so it must hold).
    fn cuts_off(self) -> bool {
        !matches!(self, Fault::Loss(_))
    }
}

/// The deployment under test.
/// Fields drop in this order: the processes first, then the namespaces.
struct Cell {
    edge: Proc,
    /// More planner instances, for failover.
    spare: Vec<Proc>,
    planner: Proc,
    router: Proc,
    net: Net,
    dir: tempfile::TempDir,
    journal: PathBuf,
}

impl Cell {
    fn start(tag: &str, edge_sets: &[&str]) -> Result<Self, String> {
        let net = Net::new(tag)?;
        let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
        let scenario = dir.path().join("faults.toml");
        std::fs::write(&scenario, SCENARIO).map_err(|e| e.to_string())?;
        let journal = dir.path().join("journal.jsonl");
        let router = Self::router(&net, dir.path());
        // The planner first, so that the robot's first request finds it.
        let planner = Self::planner(&net, dir.path());
        std::thread::sleep(Duration::from_millis(1500));
        let mut args: Vec<String> = [
            "--config",
            &format!("{}/config/edge.toml", root()),
            "--robot",
            "r1",
            "--scenario",
            &scenario.to_string_lossy(),
            "--journal",
            &journal.to_string_lossy(),
            "--set",
            "sim.realtime=true",
            "--set",
            &format!("zenoh.connect=[\"tcp/{ROUTER_TO_EDGE}:7447\"]"),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        for s in edge_sets {
            args.extend(["--set".to_owned(), (*s).to_owned()]);
        }
        let edge = Proc::spawn(
            "edge",
            &net.edge,
            &binary("proact-edge"),
            &args,
            dir.path().join("edge.log"),
        );
        Ok(Cell {
            net,
            dir,
            router,
            planner,
            spare: Vec::new(),
            edge,
            journal,
        })
    }

    fn router(net: &Net, dir: &Path) -> Proc {
        Proc::spawn(
            "router",
            &net.router,
            &binary("proact"),
            &[
                "router".into(),
                "--listen".into(),
                "tcp/0.0.0.0:7447".into(),
            ],
            dir.join(format!("router-{}.log", now_ms())),
        )
    }

    fn planner(net: &Net, dir: &Path) -> Proc {
        Proc::spawn(
            "planner",
            &net.planner,
            &binary("proact-cloud"),
            &[
                "--config".into(),
                format!("{}/config/cloud.toml", root()),
                "--set".into(),
                format!("zenoh.connect=[\"tcp/{ROUTER_TO_PLANNER}:7447\"]"),
                // Several instances share the planner namespace's loopback.
                "--set".into(),
                "planner.metrics_listen=\"\"".into(),
            ],
            dir.join(format!("planner-{}.log", now_ms())),
        )
    }

    fn add_planner(&mut self) {
        let p = Self::planner(&self.net, self.dir.path());
        self.spare.push(p);
    }

    fn entries(&self) -> Vec<Entry> {
        journal::read(&self.journal).unwrap_or_default()
    }

    fn logs(&self) -> String {
        let journal = std::fs::read_to_string(&self.journal).unwrap_or_default();
        format!(
            "{}\n{}\n{}\n--- journal ---\n{journal}",
            self.edge.output(),
            self.planner.output(),
            self.router.output()
        )
    }

    /// Waits until the journal has an entry at or after index `from` that
    /// `pred` accepts; returns its index.
    fn wait_for(&self, from: usize, what: &str, pred: impl Fn(&EventBody) -> bool) -> usize {
        let deadline = Instant::now() + Duration::from_secs(120);
        loop {
            let entries = self.entries();
            if let Some(i) = (from..entries.len()).find(|&i| pred(&entries[i].event.body)) {
                return i;
            }
            if Instant::now() > deadline {
                panic!("no {what} in the journal within 120 s\n{}", self.logs());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn inject(&mut self, fault: Fault) {
        match fault {
            Fault::Partition => self.net.nft(&self.net.edge, "drop"),
            Fault::PartitionPlanner => self.net.nft(&self.net.planner, "drop"),
            Fault::Loss(p) => self
                .net
                .nft(&self.net.edge, &format!("numgen random mod 100 < {p} drop")),
            Fault::KillPlanner => self.planner.kill(),
            Fault::KillRouter => self.router.kill(),
        }
    }

    fn heal(&mut self, fault: Fault) {
        match fault {
            Fault::Partition | Fault::Loss(_) => self.net.heal_network(&self.net.edge),
            Fault::PartitionPlanner => self.net.heal_network(&self.net.planner),
            Fault::KillPlanner => self.planner = Self::planner(&self.net, self.dir.path()),
            Fault::KillRouter => self.router = Self::router(&self.net, self.dir.path()),
        }
    }

    /// Waits for the edge to finish its episode; its exit status.
    fn finish(&mut self) -> bool {
        let deadline = Instant::now() + Duration::from_secs(180);
        loop {
            if let Ok(Some(status)) = self.edge.child.try_wait() {
                return status.success();
            }
            if Instant::now() > deadline {
                panic!("the episode did not end within 180 s\n{}", self.logs());
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

fn replan_requested(e: &EventBody) -> bool {
    matches!(
        e,
        EventBody::ReplanRequested {
            reason: Reason::Replan,
            ..
        }
    )
}

fn action_started(step: u32) -> impl Fn(&EventBody) -> bool {
    move |e| matches!(e, EventBody::ActionStarted { step: s, .. } if *s == step)
}

/// The journal's safety rules over a whole episode. Returns a description
/// of the first violation.
fn check_safety(entries: &[Entry]) -> Result<(), String> {
    let mut newest_request = 0;
    let mut adopted = 0;
    for (i, e) in entries.iter().enumerate() {
        match &e.event.body {
            EventBody::ReplanRequested { seq, .. } => newest_request = *seq,
            EventBody::PlanAdopted { seq, .. } => {
                if *seq != newest_request {
                    return Err(format!(
                        "entry {i}: adopted the plan of request {seq} while the newest was {newest_request}"
                    ));
                }
                adopted = *seq;
            }
            EventBody::ActionStarted { step, .. } if adopted != newest_request => {
                return Err(format!(
                    "entry {i}: action {step} started on the plan of request {adopted} \
                     while request {newest_request} was waiting for its reply"
                ));
            }
            _ => {}
        }
    }
    Ok(())
}

/// One episode with `fault` in window A (execution) and window B (a
/// replan); returns the heal → resume times of window B in ms (to the next
/// plan adoption, to the next action).
fn episode_with(fault: Fault, tag: &str) -> (u64, u64) {
    let mut cell = match Cell::start(tag, &[]) {
        Ok(c) => c,
        Err(e) => panic!("network set-up: {e}"),
    };
    // Window A: while the robot executes its first action; the plan stays
    // valid, so it goes on (or holds, where the next action needs the
    // network) and the episode continues after the heal.
    let a = cell.wait_for(0, "first action", action_started(1));
    cell.inject(fault);
    std::thread::sleep(Duration::from_secs(3));
    cell.heal(fault);
    // Window B: on when action 3 starts; the scenario's disturbance fires
    // half-way through it, so the replan happens during the fault.
    let b = cell.wait_for(a, "third action", action_started(3));
    cell.inject(fault);
    let asked = cell.wait_for(b, "replan request", replan_requested);
    std::thread::sleep(Duration::from_secs(3));
    let entries = cell.entries();
    if fault.cuts_off() {
        let moved: Vec<_> = entries[asked..]
            .iter()
            .filter(|e| matches!(e.event.body, EventBody::ActionStarted { .. }))
            .collect();
        assert!(
            moved.is_empty(),
            "{fault:?}: the robot moved while it could not reach the planner: {moved:?}\n{}",
            cell.logs()
        );
    }
    cell.heal(fault);
    let healed = now_ms();
    let adopted = cell.wait_for(asked, "plan adoption after the heal", |e| {
        matches!(e, EventBody::PlanAdopted { .. })
    });
    let resumed = cell.wait_for(adopted, "an action after the heal", |e| {
        matches!(e, EventBody::ActionStarted { .. })
    });
    let ok = cell.finish();
    let entries = cell.entries();
    assert!(ok, "{fault:?}: the episode failed\n{}", cell.logs());
    assert!(
        entries.iter().any(|e| matches!(
            e.event.body,
            EventBody::EpisodeFinished { success: true, .. }
        )),
        "{fault:?}: no successful episode_finished\n{}",
        cell.logs()
    );
    if let Err(e) = check_safety(&entries) {
        panic!("{fault:?}: {e}\n{}", cell.logs());
    }
    let t = |i: usize| entries[i].unix_ms.saturating_sub(healed);
    let (to_plan, to_motion) = (t(adopted), t(resumed));
    if entries[adopted].unix_ms < healed {
        // Loss: the replan got through during the fault.
        eprintln!(
            "{fault:?}: replan answered during the fault, {} ms after the request \
             ({} journal entries)",
            entries[adopted].unix_ms - entries[asked].unix_ms,
            entries.len()
        );
    } else {
        eprintln!(
            "{fault:?}: heal -> plan adopted {to_plan} ms, heal -> motion {to_motion} ms \
             ({} journal entries)",
            entries.len()
        );
    }
    (to_plan, to_motion)
}

#[test]
fn a_partition_holds_the_robot_until_it_heals() {
    require_netns!();
    episode_with(Fault::Partition, "pa");
}

#[test]
fn a_planner_host_cut_off_holds_the_robot_until_it_heals() {
    require_netns!();
    episode_with(Fault::PartitionPlanner, "pp");
}

#[test]
fn random_packet_loss_never_leads_to_a_stale_plan() {
    require_netns!();
    episode_with(Fault::Loss(30), "lo");
}

#[test]
fn a_killed_planner_is_waited_for_and_its_restart_resumes_the_robot() {
    require_netns!();
    episode_with(Fault::KillPlanner, "kp");
}

#[test]
fn a_killed_router_is_waited_for_and_its_restart_resumes_the_robot() {
    require_netns!();
    episode_with(Fault::KillRouter, "kr");
}

#[test]
fn with_two_planners_the_robot_fails_over_without_waiting_for_the_dead_one() {
    require_netns!();
    let mut cell = match Cell::start("fo", &[]) {
        Ok(c) => c,
        Err(e) => panic!("network set-up: {e}"),
    };
    cell.add_planner();
    std::thread::sleep(Duration::from_millis(1500));
    // Planner 1 dies as action 3 starts; the replan half-way through it must
    // be answered by planner 2, long before planner 1 is back.
    let b = cell.wait_for(0, "third action", action_started(3));
    cell.inject(Fault::KillPlanner);
    let killed = now_ms();
    let asked = cell.wait_for(b, "replan request", replan_requested);
    let adopted = cell.wait_for(asked, "plan adoption from the other planner", |e| {
        matches!(e, EventBody::PlanAdopted { .. })
    });
    let entries = cell.entries();
    let answered = entries[adopted].unix_ms - entries[asked].unix_ms;
    let restart_after = Duration::from_secs(10);
    assert!(
        entries[adopted].unix_ms < killed + restart_after.as_millis() as u64,
        "the replan waited for the dead planner\n{}",
        cell.logs()
    );
    std::thread::sleep(restart_after.saturating_sub(Duration::from_millis(now_ms() - killed)));
    cell.heal(Fault::KillPlanner);
    let ok = cell.finish();
    let entries = cell.entries();
    assert!(ok, "the episode failed\n{}", cell.logs());
    if let Err(e) = check_safety(&entries) {
        panic!("{e}\n{}", cell.logs());
    }
    eprintln!("failover: replan answered by the other planner {answered} ms after the request");
}

#[test]
fn a_partition_longer_than_the_planner_timeout_reports_unreachable_and_holds() {
    require_netns!();
    // 3 s planner timeout; the partition lasts 14 s, past Zenoh's 10 s
    // lease too, so the edge's session to the router drops and must be
    // re-established after the heal.
    let mut cell = match Cell::start("lp", &["edge.planner_timeout_ms=3000"]) {
        Ok(c) => c,
        Err(e) => panic!("network set-up: {e}"),
    };
    let b = cell.wait_for(0, "third action", action_started(3));
    let cut = now_ms();
    cell.inject(Fault::Partition);
    let asked = cell.wait_for(b, "replan request", replan_requested);
    let unreachable = cell.wait_for(asked, "planner_unreachable", |e| {
        matches!(e, EventBody::PlannerUnreachable { .. })
    });
    let rest = Duration::from_millis(14_000u64.saturating_sub(now_ms() - cut));
    std::thread::sleep(rest);
    let entries = cell.entries();
    assert!(
        !entries[asked..]
            .iter()
            .any(|e| matches!(e.event.body, EventBody::ActionStarted { .. })),
        "moved during the partition\n{}",
        cell.logs()
    );
    let reported = entries[unreachable].unix_ms - entries[asked].unix_ms;
    cell.heal(Fault::Partition);
    let healed = now_ms();
    let resumed = cell.wait_for(unreachable, "an action after the heal", |e| {
        matches!(e, EventBody::ActionStarted { .. })
    });
    let ok = cell.finish();
    let entries = cell.entries();
    assert!(
        ok,
        "the episode failed after the long partition\n{}",
        cell.logs()
    );
    if let Err(e) = check_safety(&entries) {
        panic!("{e}\n{}", cell.logs());
    }
    let unreachable_events = entries
        .iter()
        .filter(|e| matches!(e.event.body, EventBody::PlannerUnreachable { .. }))
        .count();
    eprintln!(
        "long partition: planner_unreachable {reported} ms after the request \
         ({unreachable_events} reported), heal -> motion {} ms",
        entries[resumed].unix_ms.saturating_sub(healed)
    );
}

#[test]
fn the_safety_check_catches_a_stale_action() {
    // The checker itself must be able to fail.
    use proact_protocol::{Action, Event, RobotId, V1};
    let ev = |body: EventBody| Entry {
        unix_ms: 0,
        event: Event {
            v: V1,
            robot: RobotId::new("r1").expect("id"),
            stamp_ms: 0,
            body,
        },
    };
    let req = |seq| {
        ev(EventBody::ReplanRequested {
            request_id: format!("r1-{seq}"),
            seq,
            reason: Reason::Replan,
            disturbances: Vec::new(),
        })
    };
    let adopt = |seq| {
        ev(EventBody::PlanAdopted {
            seq,
            actions: Vec::new(),
            backend: "builtin".into(),
            latency_ms: 1.0,
        })
    };
    let start = || {
        ev(EventBody::ActionStarted {
            step: 1,
            action: Action::Pick { object: 1 },
            motion_ms: None,
        })
    };
    assert!(check_safety(&[req(1), adopt(1), start()]).is_ok());
    assert!(check_safety(&[req(1), adopt(1), req(2), start()]).is_err());
    assert!(check_safety(&[req(1), req(2), adopt(1)]).is_err());
}
