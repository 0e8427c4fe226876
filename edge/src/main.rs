//! `proact-edge --config FILE [--robot ID] [--scenario FILE]`: one edge agent.
#![allow(clippy::print_stdout)]

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use proact_edge::EdgeConfig;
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
    #[arg(long, value_name = "FILE")]
    scenario: Option<PathBuf>,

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
    let _ = cli.scenario;
    eprintln!(
        "proact-edge: this build can only check its configuration (--check-config); \
         the agent loop (simulator, perception, monitor, motion, Zenoh link) is not built yet"
    );
    ExitCode::from(2)
}
