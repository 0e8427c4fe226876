//! `proact`: the command line that joins ProAct's crates.
#![allow(clippy::print_stdout)]

mod acl;
mod config;
mod dataset;
mod demo;
mod eval;
mod fleet;
mod goal;
mod perceive;
mod render;
mod router;
mod scenarios;
mod sim_robot;

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use proact_runtime::ConfigArgs;

use crate::config::ProactConfig;

/// ProAct: pre-failure robot task replanning with vision-language models.
#[derive(Debug, Parser)]
#[command(version, propagate_version = true)]
struct Cli {
    #[command(flatten)]
    config: ConfigArgs,

    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The embedded default: planner (builtin) + one simulated edge agent
    /// over Zenoh in one process; one closed-loop episode with its
    /// disturbances. Exit 0 when the goal is reached.
    Demo(demo::Args),
    /// Run scenarios × strategies × monitor modes × trials and write the
    /// results: JSON (contract §5) and a Markdown table like the paper's.
    Eval(eval::Args),
    /// N simulated edge agents against one planner (its own Zenoh session
    /// on loopback; every robot has its own); per-robot outcomes and the
    /// planner's stats.
    Fleet(fleet::Args),
    /// Write the secure router's Zenoh config for a fleet: TLS with mutual
    /// authentication and access control, one rule set per robot (the
    /// rules of config/zenoh/router-secure.json5; docs/deployment.md).
    Acl(acl::Args),
    /// A Zenoh router for a site: edge agents, planner instances and tools
    /// connect to it as clients (instead of a separate zenohd). Runs until
    /// SIGINT/SIGTERM. TLS, access control and limits come from the Zenoh
    /// json5 file named by zenoh.config_file (e.g. config/zenoh/router.json5).
    Router(router::Args),
    /// Send a new instruction to a running robot (a goal change).
    Goal(goal::Args),
    /// Write what the simulated camera sees: rgb.png, depth.png, ids.png.
    Render(render::Args),
    /// Run the environment state estimator on the simulated camera: writes
    /// state.json (perceived), augmented.jpg/.png and truth.json.
    Perceive(perceive::Args),
    /// The simulator as a separate ROS 2 robot (franka_ros2 + realsense2_camera
    /// interfaces over rmw_zenoh): joint states, camera topics, trajectory and
    /// gripper actions, the scenario's goal and disturbances. Exit 0 when the
    /// edge finishes and the goal holds in the simulator's truth.
    SimRobot(sim_robot::Args),
    /// Write random valid scenario files for sweeps: layouts anywhere on
    /// the table, 2–10 objects of every kind, 0–4 disturbances of every
    /// kind (`--generate N --seed S --out DIR`).
    Scenarios(scenarios::Args),
    /// Render labelled tabletop frames for training a segmenter: a YOLO-seg
    /// dataset (images, polygon labels, data.yaml) with exact instance
    /// masks and depth (`--out DIR --frames N --seed S`).
    Dataset(dataset::Args),
    /// Validate the configuration and print the merged config document.
    Config,
}

/// The async runtime the commands run Zenoh, the planner service and HTTP
/// backends on (the simulation loops run on their own threads).
fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    use anyhow::Context as _;
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("cannot start the async runtime")
}

/// A Zenoh peer session on loopback (multicast scouting off) listening on
/// and connecting to the given JSON endpoint lists.
async fn loopback_session(listen: &str, connect: &str) -> anyhow::Result<zenoh::Session> {
    session_as("peer", listen, connect).await
}

/// [`loopback_session`] in Zenoh mode `mode` ("peer" or "client").
async fn session_as(mode: &str, listen: &str, connect: &str) -> anyhow::Result<zenoh::Session> {
    let mut cfg = zenoh::Config::default();
    let mut set = |k: &str, v: &str| {
        cfg.insert_json5(k, v)
            .map_err(|e| anyhow::anyhow!("zenoh config {k}: {e}"))
    };
    set("mode", &format!("\"{mode}\""))?;
    if mode == "client" {
        // Simulated robots on the router's host would each map a shared
        // memory segment into the router, which refuses new transports
        // past ~350 of them (zenoh 1.10: "close GENERIC in response to an
        // OpenSyn"); a site's robots are on other hosts, where no memory is
        // shared anyway.
        set("transport/shared_memory/enabled", "false")?;
    }
    set("listen/endpoints", listen)?;
    set("connect/endpoints", connect)?;
    set("scouting/multicast/enabled", "false")?;
    // The endpoint is known: do not wait for scouting to find more peers.
    set("open/return_conditions/connect_scouted", "false")?;
    zenoh::open(cfg)
        .await
        .map_err(|e| anyhow::anyhow!("cannot open a Zenoh session: {e}"))
}

/// The planner service on `session` with `backend` and the config's
/// attempts, strategy and service settings.
async fn serve_planner(
    session: &zenoh::Session,
    config: &ProactConfig,
    backend: std::sync::Arc<dyn proact_cloud::backend::VlmBackend>,
) -> anyhow::Result<proact_cloud::service::ServiceHandle> {
    let planner = proact_cloud::planner::Planner::new(
        backend,
        config.planner.raw.max_attempts,
        config.planner.raw.strategy,
    );
    proact_cloud::service::serve(session, config.planner.service_config(), planner)
        .await
        .map_err(|e| anyhow::anyhow!("cannot start the planner service: {e}"))
}

/// Exit code 2: bad usage or bad input.
pub(crate) const BAD_INPUT: u8 = 2;

fn main() -> ExitCode {
    proact_runtime::logging::init("warn");
    let mut cli = Cli::parse();
    if let Command::Eval(eval::Args { backend, model, .. }) = &cli.command {
        if let Some(b) = backend {
            cli.config.set.push(format!("planner.backend={b:?}"));
        }
        if let Some(m) = model {
            let b = backend.clone().unwrap_or_else(|| "openai".into());
            let section = match b.as_str() {
                "gemini" | "anthropic" | "openai" => b,
                _ => "openai".into(),
            };
            cli.config
                .set
                .push(format!("planner.{section}.model={m:?}"));
        }
    }
    let doc = match cli.config.load() {
        Ok(d) => d,
        Err(e) => return fail(BAD_INPUT, &e),
    };
    let config = match ProactConfig::load(&doc) {
        Ok(c) => c,
        Err(e) => return fail(BAD_INPUT, &e),
    };
    match cli.command {
        Command::Demo(args) => demo::command(&config, args),
        Command::Eval(args) => eval::command(&config, args),
        Command::Fleet(args) => fleet::command(&config, args),
        Command::Acl(args) => acl::command(&config, args),
        Command::Router(args) => router::command(&config, args),
        Command::Goal(args) => goal::command(&config, args),
        Command::Render(args) => render::command(&config, args),
        Command::Perceive(args) => perceive::command(&config, args),
        Command::SimRobot(args) => sim_robot::command(&config, &args),
        Command::Scenarios(args) => scenarios::command(&config, args),
        Command::Dataset(args) => dataset::command(&config, args),
        Command::Config => config::command(&config, &doc),
    }
}

/// `--scenario FILE --out DIR [--at-time T]` of `render` and `perceive`.
#[derive(Debug, clap::Args)]
pub struct SceneAt {
    /// Scenario file (see docs/scenarios.md).
    #[arg(long, value_name = "FILE")]
    pub scenario: std::path::PathBuf,
    /// Output folder (created if needed).
    #[arg(long, value_name = "DIR")]
    pub out: std::path::PathBuf,
    /// Simulated seconds to run first (time-based disturbances fire).
    #[arg(long, default_value_t = 0.0, value_name = "T")]
    pub at_time: f64,
}

impl SceneAt {
    /// The scenario file, with `--at-time` checked.
    pub(crate) fn load(&self) -> Result<proact_sim::scenario::Scenario, String> {
        let t = self.at_time;
        if !(t.is_finite() && t >= 0.0) {
            return Err(format!("--at-time {t}: expected seconds >= 0"));
        }
        proact_sim::scenario::Scenario::load(&self.scenario).map_err(|e| e.to_string())
    }

    /// A scenario file by path.
    pub(crate) fn load_path(
        path: &std::path::Path,
    ) -> Result<proact_sim::scenario::Scenario, String> {
        proact_sim::scenario::Scenario::load(path).map_err(|e| e.to_string())
    }
}

pub(crate) fn fail(code: u8, e: &dyn std::fmt::Display) -> ExitCode {
    eprintln!("proact: {e:#}");
    ExitCode::from(code)
}
