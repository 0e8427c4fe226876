//! `proact-edge --config FILE [--robot ID] [--scenario FILE | --workcell FILE] [--once]`:
//! one edge agent against the planner over Zenoh.
#![allow(clippy::print_stdout)]

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use clap::Parser;
use proact_edge::EdgeConfig;
use proact_edge::journal::Journal;
use proact_edge::link::ZenohLink;
use proact_model::Workcell;
use proact_runtime::ConfigArgs;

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
    #[arg(long, value_name = "FILE", conflicts_with = "workcell")]
    scenario: Option<PathBuf>,

    /// The site's fixtures (containers, camera, table): a workcell file or
    /// a scenario file used as one. With the sim driver, that cell is
    /// simulated with an empty table, waiting for goals on the goal key.
    #[arg(long, value_name = "FILE")]
    workcell: Option<PathBuf>,

    /// Exit after the first episode (0 goal reached, 1 not).
    #[arg(long)]
    once: bool,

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
    let workcell = match cli.workcell.as_deref().map(Workcell::load).transpose() {
        Ok(w) => w,
        Err(e) => {
            eprintln!("proact-edge: --workcell {e}");
            return ExitCode::from(2);
        }
    };
    if cli.check_config {
        println!("{config:#?}");
        if let Some(w) = &workcell {
            println!("{w:#?}");
        }
        return ExitCode::SUCCESS;
    }
    match run(&config, &cli, workcell) {
        Ok(Some(true)) => ExitCode::SUCCESS,
        Ok(Some(false)) => ExitCode::from(1),
        Ok(None) => ExitCode::SUCCESS,
        Err(Failure::Input(e)) => {
            eprintln!("proact-edge: {e:#}");
            ExitCode::from(2)
        }
        Err(Failure::Run(e)) => {
            eprintln!("proact-edge: {e:#}");
            ExitCode::from(1)
        }
    }
}

/// Why a run did not happen or broke off.
enum Failure {
    /// Bad input: exit 2.
    Input(anyhow::Error),
    /// The run itself failed: exit 1.
    Run(anyhow::Error),
}

/// Opens the Zenoh session and the link, runs the agent on the configured
/// driver and camera, closes everything in order. `Some(success)` after one
/// episode, `None` when stopped by a signal.
fn run(
    config: &EdgeConfig,
    cli: &Cli,
    workcell: Option<Workcell>,
) -> Result<Option<bool>, Failure> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| Failure::Run(e.into()))?;
    let mut cell = cell(config, cli, workcell)?;
    let session = rt
        .block_on(config.zenoh.open())
        .map_err(|e| Failure::Run(anyhow::anyhow!("cannot open the Zenoh session: {e}")))?;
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
    let link = ZenohLink::spawn(
        rt.handle(),
        session.clone(),
        config.keys.clone(),
        config.robot.clone(),
        config.edge.channel_capacity,
    );
    let mut link = match &cli.journal {
        Some(path) => Journal::create(link, path)
            .map_err(|e| Failure::Input(anyhow::anyhow!("--journal {}: {e}", path.display())))?,
        None => Journal::none(link),
    };
    let once = cli.once || cli.scenario.is_some();
    let pacing = if config.sim.realtime {
        proact_edge::runner::Pacing::Realtime
    } else {
        proact_edge::runner::Pacing::Simulated
    };
    let until = if once {
        proact_edge::runner::Until::EpisodeEndOr(stop.clone())
    } else {
        proact_edge::runner::Until::Stopped(stop.clone())
    };
    tracing::info!(
        "robot {} on {} ({} mode)",
        config.robot,
        cell.agent().workcell().name,
        config.edge.monitor
    );
    proact_edge::runner::run(cell.as_mut(), &mut link, pacing, &until, |_, _| {});
    let o = cell.outcome();
    println!(
        "{}: {} — actions {}, replans {}, planner calls {}, wasted {}, {:.1} s; link drops {}",
        cell.agent().workcell().name,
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
    // Let the last publications go out, then stop the link before the
    // session closes.
    std::thread::sleep(Duration::from_millis(50));
    link.into_inner().stop();
    rt.block_on(async {
        let _ = session.close().await;
    });
    // Stopped by a signal while running until stopped: a clean exit.
    Ok(once.then_some(o.success))
}

/// What the configured driver and camera run on.
type EdgeCell = Box<dyn proact_edge::Cell>;

/// The cell `edge.driver` names.
#[cfg(feature = "sim")]
fn cell(config: &EdgeConfig, cli: &Cli, workcell: Option<Workcell>) -> Result<EdgeCell, Failure> {
    use proact_edge::config::DriverKind;
    use proact_sim::scenario::Scenario;
    let scenario = match (&cli.scenario, workcell) {
        (Some(path), _) => Scenario::load(path).map_err(|e| Failure::Input(e.into()))?,
        (None, Some(w)) => empty_cell(&w),
        (None, None) => proact_sim::builtin("S7").map_err(|e| Failure::Run(e.into()))?,
    };
    match config.edge.driver {
        DriverKind::Sim => {
            let segmenter = config
                .perception
                .segmenter(config.sim.seed)
                .map_err(|e| Failure::Input(anyhow::anyhow!("{e}")))?;
            Ok(Box::new(proact_edge::sim::SimRig::new(
                proact_edge::AgentConfig::from_edge(config),
                proact_edge::sim::RigConfig::from_edge(config),
                &scenario,
                segmenter,
            )))
        }
    }
}

/// The cell `edge.driver` names: this build has no simulator, and no
/// hardware driver is built in yet.
#[cfg(not(feature = "sim"))]
fn cell(config: &EdgeConfig, _cli: &Cli, _workcell: Option<Workcell>) -> Result<EdgeCell, Failure> {
    Err(Failure::Input(anyhow::anyhow!(
        "edge.driver = {:?}: this proact-edge was built without the simulator (feature `sim`), \
         and no hardware driver is built in",
        config.edge.driver
    )))
}

/// A simulated cell of the workcell's fixtures with nothing on the table.
#[cfg(feature = "sim")]
fn empty_cell(w: &Workcell) -> proact_sim::scenario::Scenario {
    proact_sim::scenario::Scenario {
        name: w.name.clone(),
        description: format!("the work cell {w}"),
        // Nothing to sort yet: the first episode is done at once; goals
        // then come on the goal key.
        goal: proact_protocol::Goal {
            v: proact_protocol::V1,
            text: "Nothing to do until an instruction arrives.".into(),
            assign: Some(Default::default()),
        },
        containers: w.containers.clone(),
        objects: Vec::new(),
        disturbances: Vec::new(),
    }
}
