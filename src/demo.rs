//! `proact demo [--scenario NAME_OR_FILE] [--seed N] [--realtime]`: the
//! embedded default. One process: a Zenoh session (peer on loopback,
//! scouting off), the planner service with the builtin backend on it, and
//! one simulated edge agent whose plan requests go to that planner as
//! Zenoh queries. Prints progress and a summary; exit 0 when the goal is
//! reached, 1 when not.

use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use proact_cloud::backend::builtin::BuiltinBackend;
use proact_cloud::planner::Planner;
use proact_edge::agent::{Agent, AgentConfig, Outbound, PlanLink};
use proact_edge::link::ZenohLink;
use proact_protocol::{Action, EventBody, PlanReply, PlanRequest};
use proact_sim::scenario::Scenario;

use crate::config::ProactConfig;

/// The scenarios shipped in config/scenarios, embedded so `demo` runs from
/// any folder.
pub const EMBEDDED: [(&str, &str); 7] = [
    ("S1", include_str!("../config/scenarios/S1.toml")),
    ("S2", include_str!("../config/scenarios/S2.toml")),
    ("S3", include_str!("../config/scenarios/S3.toml")),
    ("S4", include_str!("../config/scenarios/S4.toml")),
    ("S5", include_str!("../config/scenarios/S5.toml")),
    ("S6", include_str!("../config/scenarios/S6.toml")),
    ("S7", include_str!("../config/scenarios/S7.toml")),
];

/// A scenario by file path, or by the name of an embedded one.
pub fn load_scenario(name_or_file: &str) -> anyhow::Result<Scenario> {
    let path = Path::new(name_or_file);
    if path.exists() {
        return Scenario::load(path).map_err(|e| anyhow::anyhow!("{e}"));
    }
    let upper = name_or_file.to_ascii_uppercase();
    match EMBEDDED.iter().find(|(n, _)| *n == upper) {
        Some((n, text)) => Scenario::parse(text, Path::new(&format!("{n}.toml")))
            .map_err(|e| anyhow::anyhow!("{e}")),
        None => anyhow::bail!(
            "--scenario {name_or_file:?}: no such file, and not one of the embedded scenarios S1 to S7"
        ),
    }
}

/// Prints the agent's events as progress lines, then passes everything on.
struct Progress<L> {
    inner: L,
    plan_len: usize,
}

fn describe(a: &Action) -> String {
    match a {
        Action::Pick { object } => format!("pick({object})"),
        Action::Place { object, target } => format!("place({object}, {target})"),
    }
}

impl<L: PlanLink> PlanLink for Progress<L> {
    fn request(&mut self, req: &PlanRequest) {
        self.inner.request(req);
    }
    fn poll(&mut self) -> Option<PlanReply> {
        self.inner.poll()
    }
    #[allow(clippy::print_stdout)]
    fn publish(&mut self, out: Outbound<'_>) {
        if let Outbound::Event(e) = out {
            let t = e.stamp_ms as f64 / 1e3;
            match &e.body {
                EventBody::EpisodeStarted { scenario, goal } => {
                    println!(
                        "[{t:7.2} s] episode {}: {}",
                        scenario.as_deref().unwrap_or("?"),
                        goal.text
                    );
                }
                EventBody::ReplanRequested {
                    seq,
                    reason,
                    disturbances,
                    ..
                } => {
                    let why: Vec<&str> = disturbances.iter().map(|d| d.kind.as_str()).collect();
                    println!(
                        "[{t:7.2} s] plan request #{seq} ({reason:?}{}{})",
                        if why.is_empty() { "" } else { ": " },
                        why.join(", ")
                    );
                }
                EventBody::PlanAdopted {
                    seq,
                    actions,
                    latency_ms,
                    ..
                } => {
                    self.plan_len = actions.len();
                    let text: Vec<String> = actions.iter().map(describe).collect();
                    println!(
                        "[{t:7.2} s] plan #{seq} adopted ({} actions, {latency_ms:.1} ms): {}",
                        actions.len(),
                        text.join(" ")
                    );
                }
                EventBody::Disturbance {
                    disturbance,
                    object,
                    container,
                } => {
                    let what = match (object, container) {
                        (Some(o), _) => format!(" (object {o})"),
                        (None, Some(c)) => format!(" ({c})"),
                        (None, None) => String::new(),
                    };
                    println!("[{t:7.2} s] Φ: {}{what}", disturbance.as_str());
                }
                EventBody::ActionStarted { step, action } => {
                    println!("[{t:7.2} s] action {step}: {}", describe(action))
                }
                EventBody::ActionAborted { step, reason, .. } => {
                    println!("[{t:7.2} s] action {step} stopped: {reason}")
                }
                EventBody::ActionFailed { step, reason, .. } => {
                    println!("[{t:7.2} s] action {step} failed: {reason}")
                }
                EventBody::PlanFailed { seq, message, .. } => {
                    println!("[{t:7.2} s] plan #{seq} failed: {message}")
                }
                EventBody::PlannerUnreachable { waited_ms, .. } => {
                    println!("[{t:7.2} s] planner unreachable for {waited_ms} ms; holding")
                }
                _ => {}
            }
        }
        self.inner.publish(out);
    }
}

/// What the demo prints at the end.
#[derive(Debug)]
pub struct Summary {
    pub outcome: proact_edge::agent::Outcome,
    pub wall: Duration,
}

pub fn run(
    config: &ProactConfig,
    scenario: &Scenario,
    seed: Option<u64>,
    realtime: bool,
) -> anyhow::Result<Summary> {
    let mut edge = config.edge.clone();
    if let Some(s) = seed {
        edge.sim.seed = s;
    }
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    let (session, service) = rt.block_on(async {
        let mut cfg = zenoh::Config::default();
        let set = |cfg: &mut zenoh::Config, k: &str, v: &str| {
            cfg.insert_json5(k, v)
                .map_err(|e| anyhow::anyhow!("zenoh config {k}: {e}"))
        };
        set(&mut cfg, "mode", "\"peer\"")?;
        set(&mut cfg, "listen/endpoints", "[\"tcp/127.0.0.1:0\"]")?;
        set(&mut cfg, "connect/endpoints", "[]")?;
        set(&mut cfg, "scouting/multicast/enabled", "false")?;
        let session = zenoh::open(cfg)
            .await
            .map_err(|e| anyhow::anyhow!("cannot open the Zenoh session: {e}"))?;
        let planner = Planner::new(
            Arc::new(BuiltinBackend),
            config.planner.raw.max_attempts,
            config.planner.raw.strategy,
        );
        let service =
            proact_cloud::service::serve(&session, config.planner.service_config(), planner)
                .await
                .map_err(|e| anyhow::anyhow!("cannot start the planner service: {e}"))?;
        anyhow::Ok((session, service))
    })?;
    let link = ZenohLink::spawn(
        rt.handle(),
        session.clone(),
        edge.keys.clone(),
        edge.robot.clone(),
        edge.edge.channel_capacity,
    );
    let mut link = Progress {
        inner: link,
        plan_len: 0,
    };
    let segmenter = edge
        .perception
        .segmenter(edge.sim.seed)
        .context("cannot start the segmenter")?;
    let mut agent = Agent::with_segmenter(AgentConfig::from_edge(&edge), scenario, segmenter);
    let started = Instant::now();
    let tick = Duration::from_secs_f64(1.0 / edge.sim.tick_hz);
    agent.start(&mut link);
    while !agent.finished() {
        let t0 = Instant::now();
        agent.step(&mut link);
        if realtime {
            if let Some(rest) = tick.checked_sub(t0.elapsed()) {
                std::thread::sleep(rest);
            }
        } else if agent.waiting() {
            // The planner answers in wall-clock time; do not race the
            // simulated clock ahead while holding for it.
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    let outcome = agent.outcome.clone();
    // Let the last publications go out.
    std::thread::sleep(Duration::from_millis(50));
    link.inner.stop();
    rt.block_on(async {
        service.shutdown().await;
        let _ = session.close().await;
    });
    Ok(Summary {
        outcome,
        wall: started.elapsed(),
    })
}
