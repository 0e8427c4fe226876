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
use proact_edge::agent::{AgentConfig, Outbound, PlanLink};
use proact_edge::link::ZenohLink;
use proact_edge::runner::{self, Pacing, Until};
use proact_edge::sim::{RigConfig, SimRig};
use proact_protocol::{Action, EventBody, PlanReply, PlanRequest};
use proact_sim::scenario::Scenario;

use crate::config::ProactConfig;

/// A scenario by file path, or by the name of a shipped one (S1…S7).
pub fn load_scenario(name_or_file: &str) -> anyhow::Result<Scenario> {
    let path = Path::new(name_or_file);
    if path.exists() {
        return Scenario::load(path).map_err(|e| anyhow::anyhow!("{e}"));
    }
    proact_sim::builtin(name_or_file).map_err(|_| {
        anyhow::anyhow!(
            "--scenario {name_or_file:?}: no such file, and not one of the embedded scenarios S1 to S7"
        )
    })
}

/// Prints the agent's events as progress lines (above a progress bar on a
/// terminal), records what passes when recording, and passes everything on.
struct Progress<L> {
    inner: L,
    plan_len: usize,
    bar: indicatif::ProgressBar,
    replans: u32,
    disturbances: u32,
    viz: Option<proact_edge::viz::Viz>,
    /// Simulated seconds, for stamping what has no stamp of its own.
    now_s: f64,
}

impl<L> Progress<L> {
    fn say(&self, line: String) {
        #[allow(clippy::print_stdout)]
        self.bar.suspend(|| println!("{line}"));
    }

    fn status(&self) {
        self.bar.set_message(format!(
            "{} disturbance(s), {} replan(s)",
            self.disturbances, self.replans
        ));
    }
}

fn describe(a: &Action) -> String {
    match a {
        Action::Pick { object } => format!("pick({object})"),
        Action::Place { object, target } => format!("place({object}, {target})"),
    }
}

impl<L: PlanLink> PlanLink for Progress<L> {
    fn request(&mut self, req: &PlanRequest) {
        self.now_s = req.state.stamp_ms as f64 / 1e3;
        if let Some(v) = &self.viz {
            v.request(req, self.now_s);
        }
        self.inner.request(req);
    }
    fn poll(&mut self) -> Option<PlanReply> {
        let reply = self.inner.poll();
        if let (Some(v), Some(r)) = (&self.viz, &reply) {
            v.reply(r, self.now_s);
        }
        reply
    }
    fn planners_alive(&self) -> Option<usize> {
        self.inner.planners_alive()
    }
    fn goal(&mut self) -> Option<proact_protocol::Goal> {
        self.inner.goal()
    }
    fn publish(&mut self, out: Outbound<'_>) {
        if let (Some(v), Outbound::Plan(p)) = (&self.viz, &out) {
            v.plan(p, self.now_s);
        }
        if let Outbound::State(st) = out {
            self.now_s = st.stamp_ms as f64 / 1e3;
        }
        if let Outbound::Event(e) = out {
            if let Some(v) = &self.viz {
                v.event(e);
            }
            let t = e.stamp_ms as f64 / 1e3;
            self.now_s = t;
            match &e.body {
                EventBody::EpisodeStarted { scenario, goal } => {
                    self.say(format!(
                        "[{t:7.2} s] episode {}: {}",
                        scenario.as_deref().unwrap_or("?"),
                        goal.text
                    ));
                }
                EventBody::ReplanRequested {
                    seq,
                    reason,
                    disturbances,
                    ..
                } => {
                    let why: Vec<&str> = disturbances.iter().map(|d| d.kind.as_str()).collect();
                    if *reason == proact_protocol::Reason::Replan {
                        self.replans += 1;
                        self.status();
                    }
                    self.say(format!(
                        "[{t:7.2} s] plan request #{seq} ({reason:?}{}{})",
                        if why.is_empty() { "" } else { ": " },
                        why.join(", ")
                    ));
                }
                EventBody::PlanAdopted {
                    seq,
                    actions,
                    latency_ms,
                    ..
                } => {
                    self.plan_len = actions.len();
                    self.bar.set_length(actions.len() as u64);
                    self.bar.set_position(0);
                    let text: Vec<String> = actions.iter().map(describe).collect();
                    self.say(format!(
                        "[{t:7.2} s] plan #{seq} adopted ({} actions, {latency_ms:.1} ms): {}",
                        actions.len(),
                        text.join(" ")
                    ));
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
                    self.disturbances += 1;
                    self.status();
                    self.say(format!("[{t:7.2} s] Φ: {}{what}", disturbance.as_str()));
                }
                EventBody::ActionStarted { step, action, .. } => {
                    self.say(format!("[{t:7.2} s] action {step}: {}", describe(action)));
                }
                EventBody::ActionFinished { .. } => self.bar.inc(1),
                EventBody::ActionAborted { step, reason, .. } => {
                    self.say(format!("[{t:7.2} s] action {step} stopped: {reason}"));
                }
                EventBody::ActionFailed { step, reason, .. } => {
                    self.say(format!("[{t:7.2} s] action {step} failed: {reason}"));
                }
                EventBody::PlanFailed { seq, message, .. } => {
                    self.say(format!("[{t:7.2} s] plan #{seq} failed: {message}"));
                }
                EventBody::PlannerUnreachable { waited_ms, .. } => {
                    self.say(format!(
                        "[{t:7.2} s] planner unreachable for {waited_ms} ms; holding"
                    ));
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

/// Where the demo's episode goes besides the terminal.
#[derive(Debug, Clone, Default)]
pub struct Outputs {
    /// An MCAP recording (contract §6).
    pub record: Option<std::path::PathBuf>,
    /// The Foxglove WebSocket server's `HOST:PORT`.
    pub foxglove: Option<String>,
}

pub fn run(
    config: &ProactConfig,
    scenario: &Scenario,
    seed: Option<u64>,
    realtime: bool,
    outputs: &Outputs,
) -> anyhow::Result<Summary> {
    let mut edge = config.edge.clone();
    if let Some(s) = seed {
        edge.sim.seed = s;
    }
    let rt = crate::runtime()?;
    let (session, service) = rt.block_on(async {
        let session = crate::loopback_session("[\"tcp/127.0.0.1:0\"]", "[]").await?;
        let service = crate::serve_planner(&session, config, Arc::new(BuiltinBackend)).await?;
        anyhow::Ok((session, service))
    })?;
    let link = ZenohLink::spawn(
        rt.handle(),
        session.clone(),
        edge.keys.clone(),
        edge.robot.clone(),
        edge.edge.channel_capacity,
    );
    // Recording and live view share one Foxglove context.
    let ctx = foxglove::Context::new();
    let mcap = match &outputs.record {
        Some(path) => {
            let options = foxglove::McapWriteOptions::new()
                .chunk_size(Some(proact_runtime::record::CHUNK_SIZE))
                .compression(Some(foxglove::McapCompression::Zstd))
                .profile("proact");
            let file = std::fs::File::create(path)
                .map_err(|e| anyhow::anyhow!("--record {}: {e}", path.display()))?;
            Some(
                ctx.mcap_writer_with_options(options)
                    .create(std::io::BufWriter::new(file))
                    .map_err(|e| anyhow::anyhow!("--record {}: {e}", path.display()))?,
            )
        }
        None => None,
    };
    let server = match &outputs.foxglove {
        Some(addr) => {
            let (host, port) = parse_addr(addr)?;
            let server = rt
                .block_on(
                    ctx.websocket_server()
                        .name("proact demo")
                        .bind(host, port)
                        .start(),
                )
                .map_err(|e| anyhow::anyhow!("--foxglove {addr}: {e}"))?;
            tracing::warn!(
                "Foxglove: open a connection to ws://{addr} (Foxglove WebSocket); add --realtime to watch at robot speed"
            );
            Some(server)
        }
        None => None,
    };
    let viz = if mcap.is_some() || server.is_some() {
        Some(
            proact_edge::viz::Viz::new(
                &ctx,
                &edge.robot,
                proact_runtime::record::now_ns(),
                proact_edge::viz::VizRates::default(),
            )
            .map_err(|e| anyhow::anyhow!("cannot declare the recording's channels: {e}"))?,
        )
    } else {
        None
    };
    let bar = indicatif::ProgressBar::new(0);
    if let Ok(style) =
        indicatif::ProgressStyle::with_template("  action {pos}/{len} {wide_bar} {msg}")
    {
        bar.set_style(style);
    }
    let mut link = Progress {
        inner: link,
        plan_len: 0,
        bar,
        replans: 0,
        disturbances: 0,
        viz,
        now_s: 0.0,
    };
    let segmenter = edge
        .perception
        .segmenter(edge.sim.seed)
        .context("cannot start the segmenter")?;
    let agent_cfg = AgentConfig::from_edge(&edge);
    proact_edge::sim::warn_hidden(scenario, &agent_cfg.camera);
    let mut rig = SimRig::new(agent_cfg, RigConfig::from_edge(&edge), scenario, segmenter);
    let started = Instant::now();
    let pacing = if realtime {
        Pacing::Realtime
    } else {
        Pacing::Simulated
    };
    runner::run(
        &mut rig,
        &mut link,
        pacing,
        &Until::EpisodeEnd,
        |rig, link| {
            if let Some(v) = &mut link.viz {
                v.tick(rig.agent());
            }
        },
    );
    let outcome = rig.outcome();
    link.bar.finish_and_clear();
    link.viz = None;
    if let Some(m) = mcap {
        m.close()
            .map_err(|e| anyhow::anyhow!("--record: cannot finish the file: {e}"))?;
    }
    if let Some(s) = server {
        let _ = s.stop();
    }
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

/// `HOST:PORT` (or just `PORT`, on 127.0.0.1).
fn parse_addr(addr: &str) -> anyhow::Result<(String, u16)> {
    let (host, port) = match addr.rsplit_once(':') {
        Some((h, p)) => (h.to_owned(), p),
        None => ("127.0.0.1".to_owned(), addr),
    };
    let port = port.parse::<u16>().map_err(|_| {
        anyhow::anyhow!("--foxglove {addr:?}: expected HOST:PORT, e.g. 127.0.0.1:8765")
    })?;
    Ok((host, port))
}

/// The embedded default: planner (builtin) + one simulated edge agent
/// over Zenoh in one process; one closed-loop episode with its
/// disturbances. Exit 0 when the goal is reached.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// An embedded scenario name (S1 to S7) or a scenario file.
    #[arg(long, default_value = "S7", value_name = "NAME_OR_FILE")]
    pub scenario: String,
    /// Seed of the simulator's random choices (overrides sim.seed).
    #[arg(long, value_name = "N")]
    pub seed: Option<u64>,
    /// Run at wall-clock speed instead of as fast as possible.
    #[arg(long)]
    pub realtime: bool,
    /// Record the episode to this MCAP file (opens in Foxglove).
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<std::path::PathBuf>,
    /// Serve the episode live over the Foxglove WebSocket protocol.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
    pub foxglove: Option<String>,
}

/// Runs the command; its exit code.
pub fn command(config: &ProactConfig, args: Args) -> std::process::ExitCode {
    let Args {
        scenario,
        seed,
        realtime,
        record,
        foxglove,
    } = args;
    let scenario = match load_scenario(&scenario) {
        Ok(s) => s,
        Err(e) => return crate::fail(crate::BAD_INPUT, &e),
    };
    if let Some(path) = &record {
        let made = path
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .map_or(Ok(()), std::fs::create_dir_all)
            .and_then(|()| std::fs::File::create(path).map(|_| ()));
        if let Err(e) = made {
            return crate::fail(
                crate::BAD_INPUT,
                &anyhow::anyhow!("--record {}: {e}", path.display()),
            );
        }
    }
    let outputs = Outputs {
        record: record.clone(),
        foxglove,
    };
    match run(config, &scenario, seed, realtime, &outputs) {
        Ok(s) => {
            let o = &s.outcome;
            let lat: Vec<f64> = o.detection_latency_s.iter().map(|x| x * 1e3).collect();
            let max = lat.iter().copied().fold(0.0, f64::max);
            println!();
            println!(
                "{}: {}",
                scenario.name,
                if o.success {
                    "goal reached"
                } else if o.contacts > 0 {
                    "FAILED: the robot touched the world where it must not (contacts below)"
                } else if o.plan_completed {
                    "plan completed; the goal assigns no containers, so whether it is met \
                     cannot be checked"
                } else {
                    "goal NOT reached"
                }
            );
            let executed = o.steps + o.failed_actions;
            let efficiency = crate::eval::oracle_steps(config, &scenario)
                .filter(|_| o.success)
                .map(|min| {
                    format!(
                        ", efficiency {:.0} % ({min} needed)",
                        100.0 * f64::from(min) / f64::from(executed.max(1))
                    )
                })
                .unwrap_or_default();
            println!(
                "  actions executed {executed}{efficiency}, replans {}, planner calls {}, wasted actions {}, stopped actions {}",
                o.replans, o.planner_calls, o.wasted_actions, o.aborted_actions
            );
            if !lat.is_empty() || o.missed_detections > 0 || o.false_detections > 0 {
                println!(
                    "  disturbance detection latency: max {max:.0} ms over {} disturbances \
                     ({} missed, {} false reports)",
                    lat.len(),
                    o.missed_detections,
                    o.false_detections
                );
            }
            println!(
                "  motion {:.1} s, longest action {:.1} s",
                o.action_s, o.longest_action_s
            );
            if o.contacts == 0 {
                println!("  contacts 0 (the robot touched nothing it should not)");
            } else {
                let pairs: Vec<String> = o
                    .contact_pairs
                    .iter()
                    .map(|(p, n)| format!("{p} ×{n}"))
                    .collect();
                println!("  contacts {}: {}", o.contacts, pairs.join(", "));
                if o.success {
                    println!(
                        "  (not counted as a failure: sim.contacts_fail = false; docs/cell.md)"
                    );
                }
            }
            println!(
                "  simulated {:.1} s in {:.1} s wall ({:.1}x real time)",
                o.time_s,
                s.wall.as_secs_f64(),
                o.time_s / s.wall.as_secs_f64().max(1e-9)
            );
            if o.success {
                std::process::ExitCode::SUCCESS
            } else {
                std::process::ExitCode::from(1)
            }
        }
        Err(e) => crate::fail(1, &e),
    }
}
