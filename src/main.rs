//! `proact`: the command line that joins ProAct's crates.
#![allow(clippy::print_stdout)]

mod acl;
mod config;
mod demo;
mod eval;
mod fleet;
mod goal;
mod perceive;
mod render;
mod router;

use std::process::ExitCode;
use std::time::Duration;

use clap::{Parser, Subcommand};
use proact_protocol::RobotId;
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
    Demo {
        /// An embedded scenario name (S1 to S7) or a scenario file.
        #[arg(long, default_value = "S7", value_name = "NAME_OR_FILE")]
        scenario: String,
        /// Seed of the simulator's random choices (overrides sim.seed).
        #[arg(long, value_name = "N")]
        seed: Option<u64>,
        /// Run at wall-clock speed instead of as fast as possible.
        #[arg(long)]
        realtime: bool,
        /// Record the episode to this MCAP file (opens in Foxglove).
        #[arg(long, value_name = "FILE.mcap")]
        record: Option<std::path::PathBuf>,
        /// Serve the episode live over the Foxglove WebSocket protocol.
        #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
        foxglove: Option<String>,
    },
    /// Run scenarios × strategies × monitor modes × trials and write the
    /// results: JSON (contract §5) and a Markdown table like the paper's.
    Eval {
        /// Scenario files, folders of them, or embedded names (S1 to S7).
        #[arg(long, required = true, num_args = 1.., value_name = "PATH")]
        scenarios: Vec<String>,
        /// episode: the whole closed loop; plan: the paper's Tables II/III
        /// (one plan from the moment the last disturbance is detected).
        #[arg(long, value_enum, default_value = "episode")]
        level: eval::Level,
        /// Planner backend under test (overrides planner.backend).
        #[arg(long, value_name = "B")]
        backend: Option<String>,
        /// Model of the backend (overrides planner.<backend>.model).
        #[arg(long, value_name = "M")]
        model: Option<String>,
        /// Prompting strategies, comma-separated (default: planner.strategy).
        #[arg(long, value_delimiter = ',', value_name = "S")]
        strategy: Vec<String>,
        /// Monitor modes, comma-separated (default: edge.monitor).
        #[arg(long, value_delimiter = ',', value_name = "M")]
        monitor: Vec<String>,
        /// Trials per scenario and combination; trial k uses seed + k.
        #[arg(long, default_value_t = 10, value_name = "N")]
        trials: u32,
        /// First seed (default: sim.seed).
        #[arg(long, value_name = "N")]
        seed: Option<u64>,
        /// Trials run at once (default: the number of cores).
        #[arg(long, value_name = "N")]
        jobs: Option<usize>,
        /// Write the results as JSON here.
        #[arg(long, value_name = "FILE.json")]
        out: Option<std::path::PathBuf>,
        /// Write the Markdown table here.
        #[arg(long, value_name = "FILE.md")]
        markdown: Option<std::path::PathBuf>,
        /// No progress bars.
        #[arg(long)]
        quiet: bool,
    },
    /// N simulated edge agents against one planner (its own Zenoh session
    /// on loopback; every robot has its own); per-robot outcomes and the
    /// planner's stats.
    Fleet {
        /// How many robots (r1 … rN); robot i runs scenario i mod count.
        #[arg(long, default_value_t = 2, value_name = "N")]
        robots: usize,
        /// Scenario files, folders of them, or embedded names (S1 to S7).
        #[arg(long, required = true, num_args = 1.., value_name = "PATH")]
        scenarios: Vec<String>,
        /// Write the report as JSON here.
        #[arg(long, value_name = "FILE.json")]
        out: Option<std::path::PathBuf>,
        /// Soak test: every robot runs episode after episode in real time
        /// for this many seconds; the report adds requests, re-sends,
        /// unanswered requests and the process's memory over time.
        #[arg(long, value_name = "SECONDS")]
        soak: Option<f64>,
        /// camera: render and run the estimator (default); truth: perceive
        /// the simulator's ground truth (for large fleets on small hosts).
        #[arg(long, value_enum, default_value = "camera")]
        observer: fleet::Observer,
        /// Run the robots against a deployed planner: the Zenoh endpoint of
        /// its router (or of the planner itself), e.g. tcp/10.0.0.5:7447.
        /// Default: the planner runs in this process.
        #[arg(long, value_name = "ENDPOINT")]
        planner_at: Option<String>,
    },
    /// Write the secure router's Zenoh config for a fleet: TLS with mutual
    /// authentication and access control, one rule set per robot (the
    /// rules of config/zenoh/router-secure.json5; docs/deployment.md).
    Acl {
        /// The fleet's robot IDs (each robot's certificate has CN = its ID).
        #[arg(long, required = true, num_args = 1.., value_name = "ID")]
        robots: Vec<String>,
        /// Where the router listens.
        #[arg(long, default_value = "tls/0.0.0.0:7447", value_name = "ENDPOINT")]
        listen: String,
        /// Folder of ca.crt, router.crt and router.key on the router host.
        #[arg(long, default_value = "/etc/proact-tls", value_name = "DIR")]
        tls_dir: String,
        /// Write it here (default: standard output).
        #[arg(long, value_name = "FILE.json5")]
        out: Option<std::path::PathBuf>,
    },
    /// A Zenoh router for a site: edge agents, planner instances and tools
    /// connect to it as clients (instead of a separate zenohd). Runs until
    /// SIGINT/SIGTERM. TLS, access control and limits come from the Zenoh
    /// json5 file named by zenoh.config_file (e.g. config/zenoh/router.json5).
    Router {
        /// Endpoints to listen on (repeatable; default: zenoh.listen from
        /// the config, else tcp/127.0.0.1:7447).
        #[arg(long, value_name = "ENDPOINT")]
        listen: Vec<String>,
    },
    /// Send a new instruction to a running robot (a goal change).
    Goal {
        /// The robot to instruct.
        #[arg(long, value_name = "ID")]
        robot: String,
        /// Machine-readable form of the goal for the builtin planner and the
        /// success check: CATEGORY=CONTAINER, repeatable; "*" is every other
        /// category (e.g. --assign '*=white_basket').
        #[arg(long, value_name = "CATEGORY=CONTAINER")]
        assign: Vec<String>,
        /// Seconds to wait for the robot's liveliness token.
        #[arg(long, default_value_t = 5.0, value_name = "S")]
        wait: f64,
        /// The instruction, e.g. "Put everything in the white_basket."
        text: String,
    },
    /// Write what the simulated camera sees: rgb.png, depth.png, ids.png.
    Render {
        /// Scenario file (see docs/scenarios.md).
        #[arg(long, value_name = "FILE")]
        scenario: std::path::PathBuf,
        /// Output folder (created if needed).
        #[arg(long, value_name = "DIR")]
        out: std::path::PathBuf,
        /// Simulated seconds to advance first (time-based disturbances fire).
        #[arg(long, default_value_t = 0.0, value_name = "T")]
        at_time: f64,
    },
    /// Run the environment state estimator on the simulated camera: writes
    /// state.json (perceived), augmented.jpg/.png and truth.json.
    Perceive {
        /// Scenario file (see docs/scenarios.md).
        #[arg(long, value_name = "FILE")]
        scenario: std::path::PathBuf,
        /// Output folder (created if needed).
        #[arg(long, value_name = "DIR")]
        out: std::path::PathBuf,
        /// Simulated seconds to run first (time-based disturbances fire).
        #[arg(long, default_value_t = 0.0, value_name = "T")]
        at_time: f64,
    },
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
    let mut cfg = zenoh::Config::default();
    let mut set = |k: &str, v: &str| {
        cfg.insert_json5(k, v)
            .map_err(|e| anyhow::anyhow!("zenoh config {k}: {e}"))
    };
    set("mode", "\"peer\"")?;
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
const BAD_INPUT: u8 = 2;

fn main() -> ExitCode {
    proact_runtime::logging::init("warn");
    let mut cli = Cli::parse();
    if let Command::Eval { backend, model, .. } = &cli.command {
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
        Command::Demo {
            scenario,
            seed,
            realtime,
            record,
            foxglove,
        } => {
            let scenario = match demo::load_scenario(&scenario) {
                Ok(s) => s,
                Err(e) => return fail(BAD_INPUT, &e),
            };
            if let Some(path) = &record {
                let made = path
                    .parent()
                    .filter(|d| !d.as_os_str().is_empty())
                    .map_or(Ok(()), std::fs::create_dir_all)
                    .and_then(|()| std::fs::File::create(path).map(|_| ()));
                if let Err(e) = made {
                    return fail(
                        BAD_INPUT,
                        &anyhow::anyhow!("--record {}: {e}", path.display()),
                    );
                }
            }
            let outputs = demo::Outputs {
                record: record.clone(),
                foxglove,
            };
            match demo::run(&config, &scenario, seed, realtime, &outputs) {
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
                        } else {
                            "goal NOT reached"
                        }
                    );
                    let executed = o.steps + o.failed_actions;
                    let efficiency = eval::oracle_steps(&config, &scenario)
                        .filter(|_| o.success)
                        .map(|min| {
                            format!(
                                ", efficiency {:.0} % ({min} needed)",
                                (100.0 * f64::from(min) / f64::from(executed.max(1))).min(100.0)
                            )
                        })
                        .unwrap_or_default();
                    println!(
                        "  actions executed {executed}{efficiency}, replans {}, planner calls {}, wasted actions {}, stopped actions {}",
                        o.replans, o.planner_calls, o.wasted_actions, o.aborted_actions
                    );
                    if !lat.is_empty() {
                        println!(
                            "  disturbance detection latency: max {max:.0} ms over {} disturbances",
                            lat.len()
                        );
                    }
                    println!(
                        "  simulated {:.1} s in {:.1} s wall ({:.1}x real time)",
                        o.time_s,
                        s.wall.as_secs_f64(),
                        o.time_s / s.wall.as_secs_f64().max(1e-9)
                    );
                    if o.success {
                        ExitCode::SUCCESS
                    } else {
                        ExitCode::from(1)
                    }
                }
                Err(e) => fail(1, &e),
            }
        }
        Command::Eval {
            scenarios,
            level,
            strategy,
            monitor,
            trials,
            seed,
            jobs,
            out,
            markdown,
            quiet,
            ..
        } => {
            let opts = match eval_options(
                &config, &scenarios, level, &strategy, &monitor, trials, seed, jobs, quiet,
            ) {
                Ok(o) => o,
                Err(e) => return fail(BAD_INPUT, &e),
            };
            let reports = match eval::run(&config, &opts) {
                Ok(r) => r,
                Err(e) => return fail(BAD_INPUT, &e),
            };
            let md = eval::to_markdown(&reports);
            println!("{md}");
            if let Some(r) = reports.first() {
                let sim: f64 = reports.iter().map(|r| r.simulated_s).sum();
                println!(
                    "{} trials, {sim:.0} s simulated in {:.1} s wall ({:.0}x real time, {} jobs)",
                    reports
                        .iter()
                        .map(|r| r.scenarios.iter().map(|s| s.trials).sum::<u32>())
                        .sum::<u32>(),
                    r.wall_s,
                    sim / r.wall_s.max(1e-9),
                    opts.jobs
                );
            }
            let written = (|| -> anyhow::Result<()> {
                if let Some(path) = &out {
                    std::fs::write(path, eval::to_json(&reports)? + "\n")
                        .map_err(|e| anyhow::anyhow!("--out {}: {e}", path.display()))?;
                }
                if let Some(path) = &markdown {
                    std::fs::write(path, &md)
                        .map_err(|e| anyhow::anyhow!("--markdown {}: {e}", path.display()))?;
                }
                Ok(())
            })();
            if let Err(e) = written {
                return fail(1, &e);
            }
            let all = reports
                .iter()
                .all(|r| r.scenarios.iter().all(|s| s.errors.is_empty()));
            if all {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            }
        }
        Command::Fleet {
            robots,
            scenarios,
            out,
            soak,
            observer,
            planner_at,
        } => {
            if let Some(ep) = &planner_at
                && let Err(e) = ep.parse::<zenoh::config::EndPoint>()
            {
                return fail(
                    BAD_INPUT,
                    &format!(
                        "--planner-at {ep:?}: not a Zenoh endpoint like tcp/10.0.0.5:7447: {e}"
                    ),
                );
            }
            if robots == 0 {
                return fail(BAD_INPUT, &anyhow::anyhow!("--robots must be at least 1"));
            }
            let soak = match soak {
                None => None,
                Some(s) if s.is_finite() && s > 0.0 => Some(Duration::from_secs_f64(s)),
                Some(s) => {
                    return fail(
                        BAD_INPUT,
                        &anyhow::anyhow!("--soak {s}: expected seconds > 0"),
                    );
                }
            };
            let opts = fleet::Options {
                soak,
                ground_truth: observer == fleet::Observer::Truth,
                planner_at,
            };
            let scenarios = match eval::load_scenarios(&scenarios) {
                Ok(s) => s,
                Err(e) => return fail(BAD_INPUT, &e),
            };
            let report = match fleet::run(&config, robots, &scenarios, &opts) {
                Ok(r) => r,
                Err(e) => return fail(1, &e),
            };
            println!("{}", fleet::summary(&report));
            if let Some(path) = &out {
                let written = serde_json::to_string_pretty(&report)
                    .map_err(anyhow::Error::from)
                    .and_then(|j| {
                        std::fs::write(path, j + "\n")
                            .map_err(|e| anyhow::anyhow!("--out {}: {e}", path.display()))
                    });
                if let Err(e) = written {
                    return fail(1, &e);
                }
            }
            if report.robots.iter().all(|r| r.success) {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            }
        }
        Command::Render {
            scenario,
            out,
            at_time,
        } => {
            let scenario = match scenario_at(&scenario, at_time) {
                Ok(s) => s,
                Err(e) => return fail(BAD_INPUT, &e),
            };
            match render::run(&scenario, &out, at_time, &config.edge.sim) {
                Ok(_) => {
                    println!(
                        "wrote {}/rgb.png, depth.png, ids.png ({} at t = {at_time} s)",
                        out.display(),
                        scenario.name
                    );
                    ExitCode::SUCCESS
                }
                Err(e) => fail(1, &e),
            }
        }
        Command::Perceive {
            scenario,
            out,
            at_time,
        } => {
            let scenario = match scenario_at(&scenario, at_time) {
                Ok(s) => s,
                Err(e) => return fail(BAD_INPUT, &e),
            };
            match perceive::run(&scenario, &out, at_time, &config.edge) {
                Ok(p) => {
                    println!(
                        "{} at t = {at_time} s: perceived {} objects (truth {}) in {} frames; wrote {}/state.json, truth.json, {}",
                        scenario.name,
                        p.state.objects.len(),
                        p.truth.objects.len(),
                        p.frames,
                        out.display(),
                        p.image
                            .file_name()
                            .map(|n| n.to_string_lossy())
                            .unwrap_or_default()
                    );
                    for o in &p.state.objects {
                        println!(
                            "  {:>3} {:<15} {:<13} at [{:.3}, {:.3}, {:.3}]  confidence {:.2}",
                            o.id,
                            o.label,
                            o.location.as_str(),
                            o.pose.p[0],
                            o.pose.p[1],
                            o.pose.p[2],
                            o.confidence
                        );
                    }
                    ExitCode::SUCCESS
                }
                Err(e) => fail(1, &e),
            }
        }
        Command::Config => {
            print!("{}", doc.to_toml());
            eprintln!(
                "proact: config valid (prefix {}, robot {}, monitor {}, planner backend {})",
                config.edge.keys,
                config.edge.robot,
                config.edge.edge.monitor,
                config.planner.backend
            );
            ExitCode::SUCCESS
        }
        Command::Acl {
            robots,
            listen,
            tls_dir,
            out,
        } => {
            if let Err(e) =
                std::str::FromStr::from_str(&listen).map(|_: zenoh::config::EndPoint| ())
            {
                return fail(BAD_INPUT, &format!("--listen {listen:?}: {e}"));
            }
            let site = acl::Site { listen, tls_dir };
            let text = match acl::router_config(&config.edge.keys, &robots, &site)
                .and_then(|c| acl::render(&c, &robots))
            {
                Ok(t) => t,
                Err(e) => return fail(BAD_INPUT, &e),
            };
            match out {
                Some(path) => match std::fs::write(&path, text) {
                    Ok(()) => ExitCode::SUCCESS,
                    Err(e) => fail(1, &format!("--out {}: {e}", path.display())),
                },
                None => {
                    print!("{text}");
                    ExitCode::SUCCESS
                }
            }
        }
        Command::Router { listen } => {
            let zenoh = match router::settings(&config.edge.zenoh, &listen) {
                Ok(z) => z,
                Err(e) => return fail(BAD_INPUT, &e),
            };
            let runtime = match runtime() {
                Ok(r) => r,
                Err(e) => return fail(1, &e),
            };
            match runtime.block_on(router::run(&zenoh)) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => fail(1, &e),
            }
        }
        Command::Goal {
            robot,
            assign,
            wait,
            text,
        } => {
            let robot = match RobotId::new(robot.as_str()) {
                Ok(r) => r,
                Err(e) => return fail(BAD_INPUT, &format!("--robot {robot:?}: robot ID {e}")),
            };
            let goal = match goal::build_goal(&text, &assign) {
                Ok(g) => g,
                Err(e) => return fail(BAD_INPUT, &e),
            };
            if !(wait.is_finite() && wait >= 0.0) {
                return fail(BAD_INPUT, &format!("--wait {wait}: expected seconds >= 0"));
            }
            let mut zenoh = config.edge.zenoh.clone();
            if zenoh.connect.is_none() && zenoh.config_file.is_none() {
                zenoh.connect = goal::DEFAULT_CONNECT.parse().ok().map(|ep| vec![ep]);
                zenoh.listen = Some(Vec::new());
            }
            let runtime = match tokio::runtime::Runtime::new() {
                Ok(r) => r,
                Err(e) => return fail(1, &format!("cannot start the async runtime: {e}")),
            };
            let keys = config.edge.keys.clone();
            let sent = runtime.block_on(goal::send(
                &zenoh,
                &keys,
                &robot,
                &goal,
                Duration::from_secs_f64(wait),
            ));
            match sent {
                Ok(()) => {
                    println!("goal sent to {robot} on {}", keys.goal(&robot));
                    ExitCode::SUCCESS
                }
                Err(e) => fail(1, &e),
            }
        }
    }
}

/// The scenario file and `--at-time` of `render` and `perceive`, checked.
fn scenario_at(
    path: &std::path::Path,
    at_time: f64,
) -> Result<proact_sim::scenario::Scenario, String> {
    if !(at_time.is_finite() && at_time >= 0.0) {
        return Err(format!("--at-time {at_time}: expected seconds >= 0"));
    }
    proact_sim::scenario::Scenario::load(path).map_err(|e| e.to_string())
}

fn fail(code: u8, e: &dyn std::fmt::Display) -> ExitCode {
    eprintln!("proact: {e:#}");
    ExitCode::from(code)
}

/// `proact eval`'s options from its arguments and the config.
#[allow(clippy::too_many_arguments)]
fn eval_options(
    config: &ProactConfig,
    scenarios: &[String],
    level: eval::Level,
    strategy: &[String],
    monitor: &[String],
    trials: u32,
    seed: Option<u64>,
    jobs: Option<usize>,
    quiet: bool,
) -> anyhow::Result<eval::Options> {
    use std::str::FromStr as _;
    let strategies = if strategy.is_empty() {
        vec![config.edge.edge.strategy]
    } else {
        strategy
            .iter()
            .map(|s| {
                proact_protocol::Strategy::from_str(s)
                    .map_err(|e| anyhow::anyhow!("--strategy: {e}"))
            })
            .collect::<anyhow::Result<_>>()?
    };
    let monitors = if monitor.is_empty() {
        vec![config.edge.edge.monitor]
    } else {
        monitor
            .iter()
            .map(|m| {
                proact_edge::monitor::MonitorMode::from_str(m)
                    .map_err(|e| anyhow::anyhow!("--monitor: {e}"))
            })
            .collect::<anyhow::Result<_>>()?
    };
    if trials == 0 {
        anyhow::bail!("--trials must be at least 1");
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    Ok(eval::Options {
        scenarios: eval::load_scenarios(scenarios)?,
        level,
        strategies,
        monitors,
        trials,
        seed: seed.unwrap_or(config.edge.sim.seed),
        jobs: jobs.unwrap_or(cores).max(1),
        progress: !quiet,
    })
}
