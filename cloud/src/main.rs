//! `proact-cloud --config FILE`: the planner service alone.
#![allow(clippy::print_stdout)]

use std::process::ExitCode;

use clap::Parser;
use proact_cloud::planner::Planner;
use proact_cloud::{PlannerConfig, backend, service};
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
    let backend = match backend::from_config(&config) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("proact-cloud: {e}");
            return ExitCode::from(2);
        }
    };
    let runtime = match tokio::runtime::Runtime::new() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("proact-cloud: cannot start the async runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    let result: anyhow::Result<()> = runtime.block_on(async {
        let session = config
            .zenoh
            .open()
            .await
            .map_err(|e| anyhow::anyhow!("cannot open the Zenoh session: {e}"))?;
        let planner = Planner::new(backend, config.raw.max_attempts, config.raw.strategy);
        let handle = service::serve(&session, config.service_config(), planner)
            .await
            .map_err(|e| anyhow::anyhow!("cannot declare the planner's queryables: {e}"))?;
        tokio::signal::ctrl_c().await?;
        tracing::info!("shutting down");
        handle.shutdown().await;
        let _ = session.close().await;
        Ok(())
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("proact-cloud: {e:#}");
            ExitCode::FAILURE
        }
    }
}
