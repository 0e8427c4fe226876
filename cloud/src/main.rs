//! `proact-cloud --config FILE`: the planner service alone.
#![allow(clippy::print_stdout)]

use std::process::ExitCode;

use clap::Parser;
use proact_cloud::PlannerConfig;
use proact_runtime::ConfigArgs;

/// ProAct planner service: prompts, VLM backends, plan validation and fleet
/// scheduling, served over Zenoh.
#[derive(Debug, Parser)]
#[command(version)]
struct Cli {
    #[command(flatten)]
    config: ConfigArgs,

    /// Validate the configuration, print it with defaults filled in, exit.
    #[arg(long)]
    check_config: bool,
}

fn main() -> ExitCode {
    proact_runtime::logging::init("info");
    let cli = Cli::parse();
    let config = match cli.config.load().and_then(|doc| PlannerConfig::load(&doc)) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("proact-cloud: {e}");
            return ExitCode::from(2);
        }
    };
    if cli.check_config {
        println!("{config:#?}");
        return ExitCode::SUCCESS;
    }
    eprintln!(
        "proact-cloud: this build can only check its configuration (--check-config); \
         the planner service is not built yet"
    );
    ExitCode::from(2)
}
