//! `proact-cloud --config FILE`: the planner service alone.
#![allow(clippy::print_stdout)]

use std::process::ExitCode;

use clap::Parser;
use std::sync::Arc;

use proact_cloud::planner::Planner;
use proact_cloud::record::PlannerRecorder;
use proact_cloud::{PlannerConfig, metrics_http, service};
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

/// Ctrl-C, or SIGTERM (what `docker stop` and systemd send).
async fn shutdown_signal() -> std::io::Result<()> {
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())?;
    tokio::select! {
        r = tokio::signal::ctrl_c() => r,
        _ = term.recv() => Ok(()),
    }
}

/// Zenoh's own thread pools, where `ZENOH_RUNTIME` does not set them:
/// reading from the network (`rx`) and accepting connections (`acc`)
/// handed over to the application pool of `workers` threads. Zenoh's
/// defaults give every pool its own threads (six on any host), so each
/// query crosses from an `rx` thread to the others and back; handed over,
/// the planner's threads switched 20–30 % less often per request below
/// 5k requests/s on the reference 2-core host, and used less CPU at light
/// load (docs/planner.md, "Benchmarks"). A `ZENOH_RUNTIME` of the user's is
/// kept as it is.
#[allow(unsafe_code)]
fn zenoh_threads(workers: usize) {
    if std::env::var_os("ZENOH_RUNTIME").is_some() {
        return;
    }
    let spec = format!(
        "(rx: (handover: app), acc: (handover: app), app: (worker_threads: {}))",
        workers.max(1)
    );
    // SAFETY: called from `main` before the async runtime or Zenoh starts a
    // thread, and before anything reads the environment concurrently.
    unsafe { std::env::set_var("ZENOH_RUNTIME", &spec) };
    tracing::debug!("ZENOH_RUNTIME={spec}");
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
    let backend = match config.backend() {
        Ok(b) => b,
        Err(e) => {
            eprintln!("proact-cloud: {e}");
            return ExitCode::from(2);
        }
    };
    zenoh_threads(config.workers());
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .worker_threads(config.workers())
        .enable_all()
        .build()
    {
        Ok(r) => r,
        Err(e) => {
            eprintln!("proact-cloud: cannot start the async runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    let result: anyhow::Result<()> = runtime.block_on(async {
        let mut service_config = config.service_config();
        if let Some(path) = &config.record {
            service_config.recorder = Some(Arc::new(PlannerRecorder::create(path)?));
            tracing::info!("recording planner traffic to {}", path.display());
        }
        let session = config
            .zenoh
            .open()
            .await
            .map_err(|e| anyhow::anyhow!("cannot open the Zenoh session: {e}"))?;
        let backend_name = backend.name();
        let planner = Planner::new(backend, config.raw.max_attempts, config.raw.strategy);
        let recorder = service_config.recorder.clone();
        let handle = service::serve(&session, service_config, planner)
            .await
            .map_err(|e| anyhow::anyhow!("cannot declare the planner's queryables: {e}"))?;
        let metrics = match config.metrics_listen {
            Some(addr) => Some(
                metrics_http::serve(
                    addr,
                    handle.metrics().clone(),
                    config.instance.clone(),
                    backend_name,
                )
                .await
                .map_err(|e| anyhow::anyhow!("planner.metrics_listen {addr}: {e}"))?
                .1,
            ),
            None => None,
        };
        shutdown_signal().await?;
        tracing::info!("shutting down");
        handle.shutdown().await;
        if let Some(m) = metrics {
            m.abort();
        }
        if let Some(rec) = recorder {
            rec.flush();
        }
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
