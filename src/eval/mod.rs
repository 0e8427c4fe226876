//! `proact eval`: scenarios × strategies × monitor modes × trials, at the
//! paper's two levels, results as contract §5 JSON and a Markdown table laid
//! out like the paper's Table II.
//!
//! - **episode**: the whole closed loop on the simulator (perception, Φ,
//!   motion, execution) with the backend under test answering in process.
//!   Steps are the actions executed (finished or failed; not those stopped
//!   early because the scene changed); efficiency compares them with a
//!   perfect observer's run of the same scenario and seed (ground-truth
//!   state, no detection delay, continuous monitoring, the optimal planner).
//!   `wasted_actions` counts actions that observer would not have started.
//! - **plan** (Tables II/III): the scenario runs with the builtin planner
//!   until its last disturbance has been detected; the request the edge
//!   sends at that moment (for a scenario without disturbances, the initial
//!   one) is planned by the backend under test, and that plan alone is
//!   executed from there; success = the goal is reached, efficiency =
//!   optimal plan length / plan length × 100.
//!
//! Trials run in parallel on `--jobs` threads (default: every core). The
//! planner runs in process: a backend call blocks the trial's simulated
//! clock, so answers take no simulated time; their wall latency is not part
//! of the results.
//!
//! Layout: this file (options, the run over worker threads, the command),
//! `link.rs` (the planner in process as a `PlanLink`), `trial.rs` (one
//! episode- or plan-level trial on a simulated rig, the perfect observer),
//! `report.rs` (per-scenario summaries, §5 JSON, the Markdown table).

mod link;
mod report;
mod trial;

use std::collections::VecDeque;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context;
use proact_cloud::backend::VlmBackend;
use proact_cloud::planner::Planner;
use proact_edge::agent::{AgentConfig, Outbound, PlanLink};
use proact_edge::monitor::MonitorMode;
use proact_edge::runner::Cell;
use proact_edge::sim::{RigConfig, SimRig};
use proact_protocol::{
    DisturbanceKind, ErrorCode, PlanReply, PlanRequest, ReplyStatus, Strategy, TokenUsage,
    Validate as _,
};
use proact_sim::scenario::Scenario;
use serde::Serialize;

use crate::config::ProactConfig;

use link::{Backend, InProcess, builtin};
pub use report::{Report, to_json, to_markdown};
use report::{average, summarise};
pub use trial::oracle_steps;
use trial::{Ctx, Trial, failed};

/// Which of the paper's evaluations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum Level {
    Episode,
    Plan,
}

impl Level {
    pub fn as_str(self) -> &'static str {
        match self {
            Level::Episode => "episode",
            Level::Plan => "plan",
        }
    }
}

/// A monitor mode and whether the relevance filter runs with it:
/// `continuous`, `continuous+relevance`, `pre-action+relevance`, ...
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Watch {
    pub mode: MonitorMode,
    pub relevance: bool,
}

impl Watch {
    const RELEVANCE: &'static str = "+relevance";

    /// `MODE` (the filter as `edge.relevance_filter` says) or
    /// `MODE+relevance` (the filter on).
    pub fn parse(s: &str, relevance_default: bool) -> Result<Self, String> {
        use std::str::FromStr as _;
        let (mode, relevance) = match s.strip_suffix(Self::RELEVANCE) {
            Some(mode) => (mode, true),
            None => (s, relevance_default),
        };
        let mode = MonitorMode::from_str(mode)
            .map_err(|e| format!("{e} (add {} for the relevance filter)", Self::RELEVANCE))?;
        Ok(Self { mode, relevance })
    }
}

impl std::fmt::Display for Watch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.mode)?;
        if self.relevance {
            f.write_str(Self::RELEVANCE)?;
        }
        Ok(())
    }
}

impl Serialize for Watch {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// What to run.
#[derive(Debug, Clone)]
pub struct Options {
    pub scenarios: Vec<Scenario>,
    pub level: Level,
    pub strategies: Vec<Strategy>,
    pub monitors: Vec<Watch>,
    pub trials: u32,
    pub seed: u64,
    pub jobs: usize,
    /// Re-asks after an invalid answer: plan level defaults to none (the
    /// paper's one shot), episode level to `planner.max_attempts` − 1.
    pub reask: Option<u32>,
    /// Draw progress bars on stderr (when it is a terminal).
    pub progress: bool,
}

/// Loads every scenario PATH names: a file, a folder of `*.toml` files (in
/// name order), or the name of an embedded scenario (S1 to S7).
pub fn load_scenarios(paths: &[String]) -> anyhow::Result<Vec<Scenario>> {
    Ok(load_from(paths)?.into_iter().map(|(_, s)| s).collect())
}

/// [`load_scenarios`], refusing any scenario whose success cannot be
/// judged ([`Scenario::judgeable`]): the error names the file and field.
pub fn load_judgeable(paths: &[String]) -> anyhow::Result<Vec<Scenario>> {
    let loaded = load_from(paths)?;
    for (origin, s) in &loaded {
        s.judgeable()
            .map_err(|e| anyhow::anyhow!("{origin}: {e}"))?;
    }
    Ok(loaded.into_iter().map(|(_, s)| s).collect())
}

/// The scenarios with where each came from (a file, or an embedded name).
fn load_from(paths: &[String]) -> anyhow::Result<Vec<(String, Scenario)>> {
    let mut out = Vec::new();
    for p in paths {
        let path = Path::new(p);
        if path.is_dir() {
            let mut files: Vec<PathBuf> = std::fs::read_dir(path)
                .with_context(|| format!("--scenarios {p}: cannot read the folder"))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| f.extension().is_some_and(|x| x == "toml"))
                .collect();
            files.sort();
            if files.is_empty() {
                anyhow::bail!("--scenarios {p}: the folder has no .toml scenario files");
            }
            for f in files {
                let s = Scenario::load(&f).map_err(|e| anyhow::anyhow!("{e}"))?;
                out.push((f.display().to_string(), s));
            }
        } else {
            out.push((p.clone(), crate::demo::load_scenario(p)?));
        }
    }
    if out.is_empty() {
        anyhow::bail!("--scenarios: give at least one scenario file or folder");
    }
    Ok(out)
}

/// Runs the evaluation; one report per strategy × monitor mode.
pub fn run(config: &ProactConfig, opts: &Options) -> anyhow::Result<Vec<Report>> {
    proact_cloud::backend::http::install_crypto();
    let rt = crate::runtime()?;
    let backend: Arc<dyn VlmBackend> = config
        .planner
        .backend()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    // Plan level is the paper's one shot unless re-asks are asked for.
    let attempts = match (opts.reask, opts.level) {
        (Some(k), _) => k.saturating_add(1),
        (None, Level::Plan) => 1,
        (None, Level::Episode) => config.planner.raw.max_attempts,
    };
    let recorder = match &config.planner.record {
        Some(path) => Some(Arc::new(
            proact_cloud::record::PlannerRecorder::create(path)
                .map_err(|e| anyhow::anyhow!("planner.record: {e}"))?,
        )),
        None => None,
    };
    let agent = AgentConfig::from_edge(&config.edge);
    for scenario in &opts.scenarios {
        proact_edge::sim::warn_hidden(scenario, &agent.camera);
    }
    let ctx = Ctx {
        config,
        agent,
        rig: RigConfig::from_edge(&config.edge),
        under_test: Backend {
            planner: Planner::new(backend.clone(), attempts, config.planner.raw.strategy),
            rt: rt.handle().clone(),
            recorder: recorder.clone(),
        },
        builtin: builtin(&rt),
        oracle: opts
            .scenarios
            .iter()
            .map(|_| std::sync::OnceLock::new())
            .collect(),
    };
    // The perception models are shared; build them before the clock starts.
    let _ = proact_edge::perception::pose::library();

    let combos: Vec<(Strategy, Watch)> = opts
        .strategies
        .iter()
        .flat_map(|s| opts.monitors.iter().map(move |m| (*s, *m)))
        .collect();
    let units: Vec<(usize, usize, u32)> = (0..combos.len())
        .flat_map(|c| {
            (0..opts.scenarios.len()).flat_map(move |s| (0..opts.trials).map(move |t| (c, s, t)))
        })
        .collect();
    let bar = progress_bar(opts.progress, units.len() as u64);
    let started = Instant::now();
    let next = AtomicUsize::new(0);
    let results: Vec<std::sync::Mutex<Option<Trial>>> =
        units.iter().map(|_| std::sync::Mutex::new(None)).collect();
    std::thread::scope(|scope| {
        for _ in 0..opts.jobs.max(1).min(units.len().max(1)) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&(c, s, t)) = units.get(i) else {
                        return;
                    };
                    let (strategy, monitor) = combos[c];
                    let scenario = &opts.scenarios[s];
                    let seed = opts.seed.wrapping_add(u64::from(t));
                    let trial = match opts.level {
                        Level::Episode => ctx.episode(s, scenario, strategy, monitor, seed),
                        Level::Plan => ctx.plan(scenario, strategy, seed),
                    };
                    if let Some(b) = &bar {
                        b.set_message(format!("{} {strategy}/{monitor}", scenario.name));
                        b.inc(1);
                    }
                    if let Ok(mut slot) = results[i].lock() {
                        *slot = Some(trial);
                    }
                }
            });
        }
    });
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let wall = started.elapsed();
    if let Some(rec) = &recorder {
        rec.finish()
            .map_err(|e| anyhow::anyhow!("planner.record: {e}"))?;
    }
    let trials: Vec<Trial> = results
        .into_iter()
        .map(|m| {
            m.into_inner()
                .ok()
                .flatten()
                .unwrap_or_else(|| failed("not run".into()))
        })
        .collect();
    let backend_name = backend.name().to_owned();
    let model = backend.model().map(str::to_owned);
    let mut reports = Vec::new();
    for (c, &(strategy, monitor)) in combos.iter().enumerate() {
        let mut scenarios = Vec::new();
        let mut simulated = 0.0;
        for (s, sc) in opts.scenarios.iter().enumerate() {
            let ts: Vec<&Trial> = units
                .iter()
                .zip(&trials)
                .filter(|((uc, us, _), _)| *uc == c && *us == s)
                .map(|(_, t)| t)
                .collect();
            simulated += ts.iter().map(|t| t.simulated_s).sum::<f64>();
            scenarios.push(summarise(&sc.name, opts.level, &ts));
        }
        let average = average(&scenarios);
        reports.push(Report {
            level: opts.level,
            backend: backend_name.clone(),
            model: model.clone(),
            strategy,
            monitor,
            trials: opts.trials,
            seed: opts.seed,
            scenarios,
            average,
            wall_s: wall.as_secs_f64(),
            simulated_s: simulated,
        });
    }
    Ok(reports)
}

fn progress_bar(on: bool, len: u64) -> Option<indicatif::ProgressBar> {
    if !on {
        return None;
    }
    let bar = indicatif::ProgressBar::new(len);
    let style = indicatif::ProgressStyle::with_template(
        "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} trials  {msg}",
    )
    .map(|s| s.progress_chars("=> "));
    if let Ok(style) = style {
        bar.set_style(style);
    }
    bar.enable_steady_tick(Duration::from_millis(200));
    Some(bar)
}

/// Run scenarios × strategies × monitor modes × trials and write the
/// results: JSON (contract §5) and a Markdown table like the paper's.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenario files, folders of them, or embedded names (S1 to S7).
    #[arg(long, required = true, num_args = 1.., value_name = "PATH")]
    pub scenarios: Vec<String>,
    /// episode: the whole closed loop; plan: the paper's Tables II/III
    /// (one plan from the moment the last disturbance is detected).
    #[arg(long, value_enum, default_value = "episode")]
    pub level: Level,
    /// Planner backend under test (overrides planner.backend).
    #[arg(long, value_name = "B")]
    pub backend: Option<String>,
    /// Model of the backend (overrides `planner.<backend>.model`).
    #[arg(long, value_name = "M")]
    pub model: Option<String>,
    /// Prompting strategies, comma-separated (default: planner.strategy).
    #[arg(long, value_delimiter = ',', value_name = "S")]
    pub strategy: Vec<String>,
    /// Monitor modes, comma-separated (default: edge.monitor); MODE+relevance
    /// runs MODE with the relevance filter (edge.relevance_filter).
    #[arg(long, value_delimiter = ',', value_name = "M")]
    pub monitor: Vec<String>,
    /// Trials per scenario and combination; trial k uses seed + k.
    #[arg(long, default_value_t = 10, value_name = "N")]
    pub trials: u32,
    /// First seed (default: sim.seed).
    #[arg(long, value_name = "N")]
    pub seed: Option<u64>,
    /// Trials run at once (default: the number of cores).
    #[arg(long, value_name = "N")]
    pub jobs: Option<usize>,
    /// Re-ask the backend up to K times after an invalid answer (default:
    /// plan level none, the paper's one shot; episode level
    /// planner.max_attempts − 1).
    #[arg(long, value_name = "K")]
    pub reask: Option<u32>,
    /// Write the results as JSON here.
    #[arg(long, value_name = "FILE.json")]
    pub out: Option<PathBuf>,
    /// Write the Markdown table here.
    #[arg(long, value_name = "FILE.md")]
    pub markdown: Option<PathBuf>,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
}

/// The most re-asks `--reask` takes: one call plus these is the service's
/// `planner.max_attempts` limit.
const MAX_REASK: u32 = 19;

/// Runs the command; its exit code.
pub fn command(config: &ProactConfig, args: Args) -> std::process::ExitCode {
    let Args {
        scenarios,
        level,
        strategy,
        monitor,
        trials,
        seed,
        jobs,
        reask,
        out,
        markdown,
        quiet,
        ..
    } = args;
    if let Some(k) = reask.filter(|k| *k > MAX_REASK) {
        return crate::fail(
            crate::BAD_INPUT,
            &anyhow::anyhow!(
                "--reask {k}: at most {MAX_REASK} (planner.max_attempts allows 20 calls a request)"
            ),
        );
    }
    let opts = match options(
        config, &scenarios, level, &strategy, &monitor, trials, seed, jobs, quiet,
    ) {
        Ok(o) => Options { reask, ..o },
        Err(e) => return crate::fail(crate::BAD_INPUT, &e),
    };
    let reports = match run(config, &opts) {
        Ok(r) => r,
        Err(e) => return crate::fail(crate::BAD_INPUT, &e),
    };
    let md = to_markdown(&reports);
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
            std::fs::write(path, to_json(&reports)? + "\n")
                .map_err(|e| anyhow::anyhow!("--out {}: {e}", path.display()))?;
        }
        if let Some(path) = &markdown {
            std::fs::write(path, &md)
                .map_err(|e| anyhow::anyhow!("--markdown {}: {e}", path.display()))?;
        }
        Ok(())
    })();
    if let Err(e) = written {
        return crate::fail(1, &e);
    }
    let all = reports
        .iter()
        .all(|r| r.scenarios.iter().all(|s| s.errors.is_empty()));
    if all {
        std::process::ExitCode::SUCCESS
    } else {
        std::process::ExitCode::from(1)
    }
}

/// `proact eval`'s options from its arguments and the config.
#[allow(clippy::too_many_arguments)]
pub fn options(
    config: &ProactConfig,
    scenarios: &[String],
    level: Level,
    strategy: &[String],
    monitor: &[String],
    trials: u32,
    seed: Option<u64>,
    jobs: Option<usize>,
    quiet: bool,
) -> anyhow::Result<Options> {
    use std::str::FromStr as _;
    let strategies = if strategy.is_empty() {
        vec![config.edge.edge.strategy]
    } else {
        strategy
            .iter()
            .map(|s| Strategy::from_str(s).map_err(|e| anyhow::anyhow!("--strategy: {e}")))
            .collect::<anyhow::Result<_>>()?
    };
    let relevance = config.edge.edge.relevance_filter;
    let monitors = if monitor.is_empty() {
        vec![Watch {
            mode: config.edge.edge.monitor,
            relevance,
        }]
    } else {
        monitor
            .iter()
            .map(|m| Watch::parse(m, relevance).map_err(|e| anyhow::anyhow!("--monitor: {e}")))
            .collect::<anyhow::Result<_>>()?
    };
    if trials == 0 {
        anyhow::bail!("--trials must be at least 1");
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    Ok(Options {
        scenarios: load_judgeable(scenarios)?,
        level,
        strategies,
        monitors,
        trials,
        seed: seed.unwrap_or(config.edge.sim.seed),
        jobs: jobs.unwrap_or(cores).max(1),
        reask: None,
        progress: !quiet,
    })
}
