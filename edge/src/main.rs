//! `proact-edge --config FILE [--robot ID] [--scenario FILE]`: one edge agent.
#![allow(clippy::print_stdout)]

use std::path::PathBuf;
use std::process::ExitCode;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use clap::Parser;
use proact_edge::EdgeConfig;
use proact_edge::agent::{Agent, AgentConfig};
use proact_edge::journal::Journal;
use proact_edge::link::ZenohLink;
use proact_runtime::ConfigArgs;
use proact_sim::scenario::Scenario;

/// ProAct edge agent: state estimation, plan monitor, motion and execution
/// next to one robot.
#[derive(Debug, Parser)]
#[command(version)]
struct Cli {
    #[command(flatten)]
    config: ConfigArgs,

    /// Robot ID (overrides edge.robot).
    #[arg(long, value_name = "ID")]
    robot: Option<String>,

    /// Run this one scenario episode on the simulator, print its summary and
    /// exit (0 goal reached, 1 not).
    #[arg(long, value_name = "FILE")]
    scenario: Option<PathBuf>,

    /// Append every event to this JSON Lines file as it happens (the
    /// robot's local record, whatever the network does).
    #[arg(long, value_name = "FILE.jsonl")]
    journal: Option<PathBuf>,

    /// Validate the configuration, print it with defaults filled in, exit.
    #[arg(long)]
    check_config: bool,
}

fn main() -> ExitCode {
    proact_runtime::logging::init("info");
    let cli = Cli::parse();
    let mut sets = cli.config.set.clone();
    if let Some(robot) = &cli.robot {
        sets.push(format!("edge.robot={robot:?}"));
    }
    let args = ConfigArgs {
        config: cli.config.config.clone(),
        set: sets,
    };
    let config = match args.load().and_then(|doc| EdgeConfig::load(&doc)) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("proact-edge: {e}");
            return ExitCode::from(2);
        }
    };
    if cli.check_config {
        println!("{config:#?}");
        return ExitCode::SUCCESS;
    }
    let (scenario, once) = match &cli.scenario {
        Some(path) => match Scenario::load(path) {
            Ok(s) => (s, true),
            Err(e) => {
                eprintln!("proact-edge: {e}");
                return ExitCode::from(2);
            }
        },
        None => match Scenario::parse(DEFAULT_SCENARIO, std::path::Path::new("S7.toml")) {
            Ok(s) => (s, false),
            Err(e) => {
                eprintln!("proact-edge: embedded scenario: {e}");
                return ExitCode::from(1);
            }
        },
    };
    match run(&config, &scenario, once, cli.journal.as_deref()) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(e) => {
            eprintln!("proact-edge: {e:#}");
            ExitCode::from(1)
        }
    }
}

/// The work cell simulated when no scenario is given.
const DEFAULT_SCENARIO: &str = include_str!("../../config/scenarios/S7.toml");

/// Runs the agent on the simulator against the planner over Zenoh. With
/// `once`, one episode, then the summary; otherwise until SIGINT/SIGTERM,
/// taking new goals from the goal key.
fn run(
    config: &EdgeConfig,
    scenario: &Scenario,
    once: bool,
    journal: Option<&std::path::Path>,
) -> anyhow::Result<bool> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let session = rt
        .block_on(config.zenoh.open())
        .map_err(|e| anyhow::anyhow!("cannot open the Zenoh session: {e}"))?;
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    rt.spawn(async move {
        let mut term =
            match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
                Ok(t) => t,
                Err(_) => return,
            };
        tokio::select! {
            _ = tokio::signal::ctrl_c() => {}
            _ = term.recv() => {}
        }
        flag.store(true, Ordering::SeqCst);
    });
    let segmenter = config
        .perception
        .segmenter(config.sim.seed)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let link = ZenohLink::spawn(
        rt.handle(),
        session.clone(),
        config.keys.clone(),
        config.robot.clone(),
        config.edge.channel_capacity,
    );
    let mut link = match journal {
        Some(path) => Journal::create(link, path)
            .map_err(|e| anyhow::anyhow!("--journal {}: {e}", path.display()))?,
        None => Journal::none(link),
    };
    let mut agent = Agent::with_segmenter(AgentConfig::from_edge(config), scenario, segmenter);
    let tick = Duration::from_secs_f64(1.0 / config.sim.tick_hz);
    tracing::info!(
        "robot {} on {} ({} mode)",
        config.robot,
        scenario.name,
        config.edge.monitor
    );
    agent.start(&mut link);
    while !stop.load(Ordering::SeqCst) {
        let t0 = Instant::now();
        if once {
            if agent.finished() {
                break;
            }
            agent.step(&mut link);
        } else {
            agent.idle(&mut link);
        }
        if config.sim.realtime || (!once && agent.finished()) {
            if let Some(rest) = tick.checked_sub(t0.elapsed()) {
                std::thread::sleep(rest);
            }
        } else if agent.waiting() {
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    let o = agent.outcome.clone();
    println!(
        "{}: {} — actions {}, replans {}, planner calls {}, wasted {}, {:.1} s simulated; link drops {}",
        scenario.name,
        if o.success {
            "goal reached"
        } else {
            "goal not reached"
        },
        o.steps,
        o.replans,
        o.planner_calls,
        o.wasted_actions,
        o.time_s,
        link.inner().stats.dropped_out.load(Ordering::Relaxed)
    );
    std::thread::sleep(Duration::from_millis(50));
    link.into_inner().stop();
    rt.block_on(async {
        let _ = session.close().await;
    });
    Ok(o.success)
}
