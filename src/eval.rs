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
    ErrorCode, PlanReply, PlanRequest, ReplyError, ReplyStatus, Strategy, V1, Validate as _,
};
use proact_sim::scenario::Scenario;
use serde::Serialize;

use crate::config::ProactConfig;

/// Which of the paper's evaluations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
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

/// What to run.
#[derive(Debug, Clone)]
pub struct Options {
    pub scenarios: Vec<Scenario>,
    pub level: Level,
    pub strategies: Vec<Strategy>,
    pub monitors: Vec<MonitorMode>,
    pub trials: u32,
    pub seed: u64,
    pub jobs: usize,
    /// Draw progress bars on stderr (when it is a terminal).
    pub progress: bool,
}

/// Loads every scenario PATH names: a file, a folder of `*.toml` files (in
/// name order), or the name of an embedded scenario (S1 to S7).
pub fn load_scenarios(paths: &[String]) -> anyhow::Result<Vec<Scenario>> {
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
                out.push(Scenario::load(&f).map_err(|e| anyhow::anyhow!("{e}"))?);
            }
        } else {
            out.push(crate::demo::load_scenario(p)?);
        }
    }
    if out.is_empty() {
        anyhow::bail!("--scenarios: give at least one scenario file or folder");
    }
    Ok(out)
}

/// One scenario's results under one strategy and monitor mode (§5).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ScenarioResult {
    pub name: String,
    pub trials: u32,
    pub success_rate: f64,
    pub efficiency: Option<f64>,
    pub replans: f64,
    pub vlm_calls: f64,
    pub wasted_actions: f64,
    pub detection_latency_ms: Option<Latency>,
    /// Mean actions executed (episode) or planned (plan level).
    pub steps: f64,
    /// Mean minimum steps (the optimal planner's / the perfect observer's).
    pub min_steps: f64,
    /// Trials that could not run (e.g. the scenario ended before its last
    /// disturbance); they count as failures.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub errors: Vec<String>,
}

#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Latency {
    pub p50: f64,
    pub max: f64,
}

#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Average {
    pub success_rate: f64,
    pub efficiency: f64,
}

/// One strategy × monitor mode over every scenario: contract §5.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Report {
    pub level: Level,
    pub backend: String,
    pub model: Option<String>,
    pub strategy: Strategy,
    pub monitor: MonitorMode,
    pub trials: u32,
    pub seed: u64,
    pub scenarios: Vec<ScenarioResult>,
    pub average: Average,
    /// Wall-clock seconds of the whole evaluation (all reports together).
    pub wall_s: f64,
    /// Simulated seconds over every trial of this report.
    pub simulated_s: f64,
}

/// One trial.
#[derive(Debug, Clone, Default)]
struct Trial {
    success: bool,
    steps: u32,
    min_steps: u32,
    replans: u32,
    vlm_calls: u32,
    wasted: u32,
    latencies_ms: Vec<f64>,
    simulated_s: f64,
    error: Option<String>,
}

/// The planner under test, answering in process.
struct Backend {
    planner: Planner,
    rt: tokio::runtime::Handle,
}

/// A `PlanLink` that plans each request at once with `planner` (blocking
/// the trial's thread, not its simulated clock).
struct InProcess<'a> {
    backend: &'a Backend,
    replies: VecDeque<PlanReply>,
    /// Backend calls made (attempts, including re-asks after bad answers).
    calls: u32,
    /// Whether to answer at all (plan level holds the captured request).
    hold: bool,
    /// Whether requests carry images (when the backend under test reads
    /// them).
    images: bool,
}

impl<'a> InProcess<'a> {
    fn new(backend: &'a Backend) -> Self {
        Self {
            backend,
            replies: VecDeque::new(),
            calls: 0,
            hold: false,
            images: backend.planner.backend().reads_prompt(),
        }
    }

    fn answer(&mut self, req: &PlanRequest) -> PlanReply {
        let started = Instant::now();
        let b = self.backend;
        let mut reply = PlanReply {
            v: V1,
            robot: req.robot.clone(),
            request_id: req.request_id.clone(),
            seq: req.seq,
            status: ReplyStatus::Ok,
            plan: Vec::new(),
            backend: b.planner.backend().name().to_owned(),
            model: b.planner.backend().model().map(str::to_owned),
            latency_ms: 0.0,
            attempts: 0,
            error: None,
        };
        let result = match req.validate() {
            Err(e) => Err((ErrorCode::BadRequest, e.to_string())),
            Ok(()) => {
                let outcome = b.rt.block_on(b.planner.plan(req));
                reply.attempts = outcome.attempts();
                self.calls += outcome.attempts();
                outcome.result
            }
        };
        match result {
            Ok(plan) => reply.plan = plan,
            Err((code, message)) => {
                reply.status = ReplyStatus::Error;
                reply.error = Some(ReplyError { code, message });
            }
        }
        reply.latency_ms = started.elapsed().as_secs_f64() * 1e3;
        reply
    }
}

impl PlanLink for InProcess<'_> {
    fn request(&mut self, req: &PlanRequest) {
        if self.hold {
            return;
        }
        let reply = self.answer(req);
        self.replies.push_back(reply);
    }
    fn poll(&mut self) -> Option<PlanReply> {
        self.replies.pop_front()
    }
    fn publish(&mut self, _out: Outbound<'_>) {}
    fn wants_images(&self) -> bool {
        self.images
    }
}

struct Ctx<'a> {
    config: &'a ProactConfig,
    agent: AgentConfig,
    rig: RigConfig,
    under_test: Backend,
    builtin: Backend,
    /// The perfect observer's steps per scenario (index into the options'
    /// scenarios). It sees the ground truth, so seeds do not change it.
    oracle: Vec<std::sync::OnceLock<Option<u32>>>,
}

impl Ctx<'_> {
    /// A rig on `scenario` for one trial: these settings, this seed.
    fn rig(
        &self,
        scenario: &Scenario,
        strategy: Strategy,
        monitor: MonitorMode,
        seed: u64,
    ) -> anyhow::Result<SimRig> {
        let mut cfg = self.agent.clone();
        cfg.strategy = strategy;
        cfg.monitor = monitor;
        let rig = RigConfig { seed, ..self.rig };
        let segmenter = self
            .config
            .edge
            .perception
            .segmenter(seed)
            .context("cannot start the segmenter")?;
        Ok(SimRig::new(cfg, rig, scenario, segmenter))
    }

    /// The perfect observer's steps on scenario `index`.
    fn oracle_steps(&self, index: usize, scenario: &Scenario) -> Option<u32> {
        *self.oracle[index]
            .get_or_init(|| observe(self.agent.clone(), self.rig, scenario, &self.builtin))
    }

    fn episode(
        &self,
        index: usize,
        scenario: &Scenario,
        strategy: Strategy,
        monitor: MonitorMode,
        seed: u64,
    ) -> Trial {
        let mut rig = match self.rig(scenario, strategy, monitor, seed) {
            Ok(r) => r,
            Err(e) => return failed(format!("{e:#}")),
        };
        let mut link = InProcess::new(&self.under_test);
        let o = rig.run(&mut link);
        // Executed = run to the end or run until it failed; an action
        // stopped early because the scene changed is not counted.
        Trial {
            success: o.success,
            steps: o.steps + o.failed_actions,
            min_steps: self.oracle_steps(index, scenario).unwrap_or(o.steps),
            replans: o.replans,
            vlm_calls: link.calls,
            wasted: o.wasted_actions,
            latencies_ms: o.detection_latency_s.iter().map(|s| s * 1e3).collect(),
            simulated_s: o.time_s,
            error: None,
        }
    }

    fn plan(&self, scenario: &Scenario, strategy: Strategy, seed: u64) -> Trial {
        // The paper's detection (continuous) brings the scene to the moment
        // its last disturbance has been seen; the builtin planner drives.
        let mut rig = match self.rig(scenario, strategy, MonitorMode::Continuous, seed) {
            Ok(r) => r,
            Err(e) => return failed(format!("{e:#}")),
        };
        let mut link = InProcess::new(&self.builtin);
        // The captured request goes to the backend under test: with the
        // image it would send.
        link.images = self.under_test.planner.backend().reads_prompt();
        let mut threshold = None;
        let mut before = rig.agent().seq();
        let check = |rig: &SimRig, before: u64, threshold: &mut Option<u64>| {
            if threshold.is_none() && rig.world().all_fired() && rig.undetected() == 0 {
                *threshold = Some(before);
            }
            threshold.is_some_and(|t| rig.agent().waiting() && rig.agent().seq() > t)
        };
        link.hold = true;
        rig.start(&mut link);
        let mut captured = check(&rig, before, &mut threshold);
        link.hold = false;
        if captured {
            // The initial request is the one under test; hold its builtin
            // answer back.
            link.replies.clear();
        } else if let Some(req) = rig.agent().pending().cloned() {
            link.request(&req);
        }
        while !captured && !rig.agent().finished() {
            before = rig.agent().seq();
            rig.step(&mut link);
            captured = check(&rig, before, &mut threshold);
            if captured {
                link.replies.clear();
            }
        }
        let Some(req) = rig.agent().pending().cloned().filter(|_| captured) else {
            return failed(format!(
                "{}: the episode ended before its last disturbance was detected",
                scenario.name
            ));
        };
        let min_steps = proact_cloud::builtin::min_steps(&req.state, &req.goal).unwrap_or(0) as u32;
        let mut test = InProcess::new(&self.under_test);
        let reply = test.answer(&req);
        let planned = reply.plan.len() as u32;
        let ok = reply.status == ReplyStatus::Ok;
        link.replies.push_back(reply);
        rig.agent_mut().freeze();
        while !rig.agent().finished() {
            rig.step(&mut link);
        }
        let o = rig.outcome();
        Trial {
            success: ok && o.success,
            steps: planned,
            min_steps,
            replans: 0,
            vlm_calls: test.calls,
            wasted: o.wasted_actions,
            latencies_ms: o.detection_latency_s.iter().map(|s| s * 1e3).collect(),
            simulated_s: o.time_s,
            error: None,
        }
    }
}

/// The builtin planner, answering in process on `rt`.
fn builtin(rt: &tokio::runtime::Runtime) -> Backend {
    Backend {
        planner: Planner::new(
            Arc::new(proact_cloud::backend::builtin::BuiltinBackend),
            1,
            Strategy::Proact,
        ),
        rt: rt.handle().clone(),
    }
}

/// A perfect observer's steps on `scenario` (ground-truth state without
/// delay, continuous monitoring, the optimal planner): the minimum that
/// efficiency is measured against. `None` if even it cannot finish. Seeds
/// change nothing for it (it does not perceive).
fn observe(
    mut cfg: AgentConfig,
    rig: RigConfig,
    scenario: &Scenario,
    builtin: &Backend,
) -> Option<u32> {
    cfg.monitor = MonitorMode::Continuous;
    let mut rig = SimRig::new(cfg, rig, scenario, SimRig::perfect_detector(0)).with_ground_truth();
    let o = rig.run(&mut InProcess::new(builtin));
    o.success.then_some(o.steps)
}

/// [`observe`] with the config's agent settings, for one-off summaries.
pub fn oracle_steps(config: &ProactConfig, scenario: &Scenario) -> Option<u32> {
    let rt = tokio::runtime::Builder::new_current_thread().build().ok()?;
    observe(
        AgentConfig::from_edge(&config.edge),
        RigConfig::from_edge(&config.edge),
        scenario,
        &builtin(&rt),
    )
}

fn failed(e: String) -> Trial {
    Trial {
        error: Some(e),
        ..Trial::default()
    }
}

/// Runs the evaluation; one report per strategy × monitor mode.
pub fn run(config: &ProactConfig, opts: &Options) -> anyhow::Result<Vec<Report>> {
    proact_cloud::backend::http::install_crypto();
    let rt = crate::runtime()?;
    let backend: Arc<dyn VlmBackend> = config
        .planner
        .backend()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let attempts = config.planner.raw.max_attempts;
    let ctx = Ctx {
        config,
        agent: AgentConfig::from_edge(&config.edge),
        rig: RigConfig::from_edge(&config.edge),
        under_test: Backend {
            planner: Planner::new(backend.clone(), attempts, config.planner.raw.strategy),
            rt: rt.handle().clone(),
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

    let combos: Vec<(Strategy, MonitorMode)> = opts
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
            scenarios.push(summarise(&sc.name, &ts));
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

fn mean(xs: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = xs.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { 0.0 } else { sum / n as f64 }
}

fn round2(x: f64) -> f64 {
    (x * 100.0).round() / 100.0
}

fn summarise(name: &str, ts: &[&Trial]) -> ScenarioResult {
    let n = ts.len().max(1) as f64;
    let ok: Vec<&&Trial> = ts.iter().filter(|t| t.success).collect();
    let efficiency = (!ok.is_empty()).then(|| {
        round2(mean(ok.iter().map(|t| {
            if t.steps == 0 {
                if t.min_steps == 0 { 100.0 } else { 0.0 }
            } else {
                (100.0 * f64::from(t.min_steps) / f64::from(t.steps)).min(100.0)
            }
        })))
    });
    let mut lat: Vec<f64> = ts
        .iter()
        .flat_map(|t| t.latencies_ms.iter().copied())
        .collect();
    lat.sort_by(f64::total_cmp);
    let detection_latency_ms = (!lat.is_empty()).then(|| Latency {
        p50: round2(lat[(lat.len() - 1) / 2]),
        max: round2(lat[lat.len() - 1]),
    });
    ScenarioResult {
        name: name.to_owned(),
        trials: ts.len() as u32,
        success_rate: round2(100.0 * ok.len() as f64 / n),
        efficiency,
        replans: round2(mean(ts.iter().map(|t| f64::from(t.replans)))),
        vlm_calls: round2(mean(ts.iter().map(|t| f64::from(t.vlm_calls)))),
        wasted_actions: round2(mean(ts.iter().map(|t| f64::from(t.wasted)))),
        detection_latency_ms,
        steps: round2(mean(ts.iter().map(|t| f64::from(t.steps)))),
        min_steps: round2(mean(ts.iter().map(|t| f64::from(t.min_steps)))),
        errors: ts.iter().filter_map(|t| t.error.clone()).collect(),
    }
}

fn average(scenarios: &[ScenarioResult]) -> Average {
    Average {
        success_rate: round2(mean(scenarios.iter().map(|s| s.success_rate))),
        // A scenario with no successful trial counts as 0, as the paper's
        // averages do.
        efficiency: round2(mean(scenarios.iter().map(|s| s.efficiency.unwrap_or(0.0)))),
    }
}

/// The JSON document: the §5 object for one strategy × monitor mode, an
/// array of them for several.
pub fn to_json(reports: &[Report]) -> anyhow::Result<String> {
    Ok(match reports {
        [one] => serde_json::to_string_pretty(one)?,
        many => serde_json::to_string_pretty(many)?,
    })
}

fn num(x: f64) -> String {
    if (x - x.round()).abs() < 1e-9 {
        format!("{x:.0}")
    } else {
        format!("{x:.1}")
    }
}

/// Markdown laid out like the paper's Table II: a row per scenario and an
/// average row; per strategy × monitor mode, success and efficiency (and,
/// at episode level, wasted actions and replans).
pub fn to_markdown(reports: &[Report]) -> String {
    let mut md = String::new();
    let Some(first) = reports.first() else {
        return md;
    };
    let _ = writeln!(
        md,
        "`proact eval --level {}` · backend {}{} · {} trial(s) per scenario · seed {}\n",
        first.level.as_str(),
        first.backend,
        first
            .model
            .as_deref()
            .map(|m| format!(" ({m})"))
            .unwrap_or_default(),
        first.trials,
        first.seed
    );
    let episode = first.level == Level::Episode;
    let cols: &[&str] = if episode {
        &["Succ", "Eff", "Wasted", "Replans"]
    } else {
        &["Succ", "Eff"]
    };
    let mut header = String::from("| Scenario |");
    let mut rule = String::from("|---|");
    for r in reports {
        for c in cols {
            let _ = write!(header, " {} {} {c} |", r.strategy, r.monitor);
            rule.push_str("---:|");
        }
    }
    let _ = writeln!(md, "{header}\n{rule}");
    for (i, s) in first.scenarios.iter().enumerate() {
        let _ = write!(md, "| {} |", s.name);
        for r in reports {
            let s = &r.scenarios[i];
            let _ = write!(
                md,
                " {} | {} |",
                num(s.success_rate),
                s.efficiency.map_or("–".to_owned(), num)
            );
            if episode {
                let _ = write!(md, " {} | {} |", num(s.wasted_actions), num(s.replans));
            }
        }
        md.push('\n');
    }
    let _ = write!(md, "| **Avg.** |");
    for r in reports {
        let _ = write!(
            md,
            " {} | {} |",
            num(r.average.success_rate),
            num(r.average.efficiency)
        );
        if episode {
            let w = mean(r.scenarios.iter().map(|s| s.wasted_actions));
            let p = mean(r.scenarios.iter().map(|s| s.replans));
            let _ = write!(md, " {} | {} |", num(w), num(p));
        }
    }
    md.push('\n');
    md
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
    /// Model of the backend (overrides planner.<backend>.model).
    #[arg(long, value_name = "M")]
    pub model: Option<String>,
    /// Prompting strategies, comma-separated (default: planner.strategy).
    #[arg(long, value_delimiter = ',', value_name = "S")]
    pub strategy: Vec<String>,
    /// Monitor modes, comma-separated (default: edge.monitor).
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
        out,
        markdown,
        quiet,
        ..
    } = args;
    let opts = match options(
        config, &scenarios, level, &strategy, &monitor, trials, seed, jobs, quiet,
    ) {
        Ok(o) => o,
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
    let monitors = if monitor.is_empty() {
        vec![config.edge.edge.monitor]
    } else {
        monitor
            .iter()
            .map(|m| MonitorMode::from_str(m).map_err(|e| anyhow::anyhow!("--monitor: {e}")))
            .collect::<anyhow::Result<_>>()?
    };
    if trials == 0 {
        anyhow::bail!("--trials must be at least 1");
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    Ok(Options {
        scenarios: load_scenarios(scenarios)?,
        level,
        strategies,
        monitors,
        trials,
        seed: seed.unwrap_or(config.edge.sim.seed),
        jobs: jobs.unwrap_or(cores).max(1),
        progress: !quiet,
    })
}
