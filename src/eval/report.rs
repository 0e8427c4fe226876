//! What a set of trials comes to: per-scenario results (contract §5 and
//! §10 fields), the averages, JSON and the paper-style Markdown table.

use super::*;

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

pub(crate) fn mean(xs: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = xs.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { 0.0 } else { sum / n as f64 }
}

pub(crate) fn round2(x: f64) -> f64 {
    (x * 100.0).round() / 100.0
}

pub(crate) fn summarise(name: &str, ts: &[&Trial]) -> ScenarioResult {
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

pub(crate) fn average(scenarios: &[ScenarioResult]) -> Average {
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

pub(crate) fn num(x: f64) -> String {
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
