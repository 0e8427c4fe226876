//! What a set of trials comes to: per-scenario results (contract §5 and
//! §10 fields), the averages, JSON and the paper-style Markdown table.

use super::*;

/// One scenario's results under one strategy and monitor mode (§5).
#[derive(Debug, Clone, Serialize, PartialEq, schemars::JsonSchema)]
pub struct ScenarioResult {
    pub name: String,
    pub trials: u32,
    pub success_rate: f64,
    /// Plan level: trials whose first answer was valid and reached the goal
    /// (equal to `success_rate` without `--reask`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub first_attempt_success_rate: Option<f64>,
    /// Over the successful trials whose baseline finished; not capped (a
    /// value above 100 means the run beat its baseline: a finding).
    pub efficiency: Option<f64>,
    /// Trials whose baseline (the perfect observer, or at plan level the
    /// optimal planner) could not finish: they have no efficiency.
    pub observer_failed: u32,
    pub replans: f64,
    /// Mean plan requests the relevance filter saved (0 without it).
    pub filtered_replans: f64,
    pub vlm_calls: f64,
    /// Mean tokens per trial that the backend reported (prompt, answer);
    /// absent when it reports none (the builtin and flawed planners).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tokens: Option<Tokens>,
    pub wasted_actions: f64,
    /// Mean actions stopped mid-motion because the scene changed.
    pub aborted_actions: f64,
    /// Simulated seconds to the episode's end, p50 over the trials.
    pub time_s: f64,
    /// Simulated seconds spent in actions, p50 over the trials.
    pub motion_s: f64,
    /// The longest single action of any trial, simulated seconds.
    pub longest_action_s: f64,
    /// Mean disturbances per trial that Φ never reported.
    pub missed_detections: f64,
    /// Mean Φ reports per trial that concern nothing that happened.
    pub false_detections: f64,
    /// Mean contacts per trial the simulator's judge counted (contract
    /// §12): a trial with any failed.
    pub contacts: f64,
    /// Contacts over all trials by `robot part/world part`.
    pub contact_pairs: std::collections::BTreeMap<String, u32>,
    pub detection_latency_ms: Option<Latency>,
    /// Plan level: why trials failed, counted by kind (`unknown_id`,
    /// `unknown_container`, `malformed`, `prose`, `inconsistent`, an error
    /// code, `wrong_container`, `incomplete`, `execution`); empty when every
    /// trial succeeded.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub plan_failures: std::collections::BTreeMap<String, u32>,
    /// Mean actions executed (episode) or planned (plan level).
    pub steps: f64,
    /// Mean minimum steps (the optimal planner's / the perfect observer's).
    pub min_steps: f64,
    /// Trials that could not run (e.g. the scenario ended before its last
    /// disturbance); they count as failures.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub errors: Vec<String>,
}

/// Detection latency: each fired disturbance to the Φ report of it.
#[derive(Debug, Clone, Serialize, PartialEq, schemars::JsonSchema)]
pub struct Latency {
    pub p50: f64,
    pub max: f64,
    /// The same per kind of disturbance (`object_added`, `object_removed`,
    /// `container_removed`, `goal_changed`), for the kinds that occurred.
    pub by_kind: std::collections::BTreeMap<String, Spread>,
}

#[derive(Debug, Clone, Copy, Serialize, PartialEq, schemars::JsonSchema)]
pub struct Spread {
    pub p50: f64,
    pub max: f64,
}

impl Spread {
    /// p50 (the lower median) and max of `xs`; `None` if empty.
    fn of(mut xs: Vec<f64>) -> Option<Self> {
        xs.sort_by(f64::total_cmp);
        Some(Self {
            p50: round2(*xs.get((xs.len().checked_sub(1)?) / 2)?),
            max: round2(*xs.last()?),
        })
    }
}

/// Mean tokens per trial.
#[derive(Debug, Clone, Copy, Serialize, PartialEq, schemars::JsonSchema)]
pub struct Tokens {
    pub prompt: f64,
    pub answer: f64,
}

#[derive(Debug, Clone, Copy, Serialize, PartialEq, schemars::JsonSchema)]
pub struct Average {
    pub success_rate: f64,
    pub efficiency: f64,
}

/// One strategy × monitor mode over every scenario: contract §5.
#[derive(Debug, Clone, Serialize, PartialEq, schemars::JsonSchema)]
#[schemars(title = "EvalReport")]
pub struct Report {
    pub level: Level,
    pub backend: String,
    pub model: Option<String>,
    pub strategy: Strategy,
    /// `continuous`, `pre-action`, `post-execution` or `on-failure`, with
    /// `+relevance` where the relevance filter ran.
    #[schemars(with = "String")]
    pub monitor: Watch,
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

pub(crate) fn summarise(name: &str, level: Level, ts: &[&Trial]) -> ScenarioResult {
    let n = ts.len().max(1) as f64;
    let ok: Vec<&&Trial> = ts.iter().filter(|t| t.success).collect();
    let measured: Vec<f64> = ok
        .iter()
        .filter_map(|t| {
            let min = f64::from(t.min_steps?);
            Some(if t.steps == 0 {
                if min == 0.0 { 100.0 } else { 0.0 }
            } else {
                100.0 * min / f64::from(t.steps)
            })
        })
        .collect();
    let efficiency = (!measured.is_empty()).then(|| round2(mean(measured.into_iter())));
    let all: Vec<f64> = ts
        .iter()
        .flat_map(|t| t.latencies_ms.iter().map(|l| l.1))
        .collect();
    let detection_latency_ms = Spread::of(all).map(|s| Latency {
        p50: s.p50,
        max: s.max,
        by_kind: [
            DisturbanceKind::ObjectAdded,
            DisturbanceKind::ObjectRemoved,
            DisturbanceKind::ContainerRemoved,
            DisturbanceKind::GoalChanged,
        ]
        .into_iter()
        .filter_map(|k| {
            let xs = ts
                .iter()
                .flat_map(|t| t.latencies_ms.iter().filter(|l| l.0 == k).map(|l| l.1))
                .collect();
            Some((k.as_str().to_owned(), Spread::of(xs)?))
        })
        .collect(),
    });
    let p50 =
        |f: fn(&Trial) -> f64| Spread::of(ts.iter().map(|t| f(t)).collect()).map_or(0.0, |s| s.p50);
    ScenarioResult {
        name: name.to_owned(),
        trials: ts.len() as u32,
        success_rate: round2(100.0 * ok.len() as f64 / n),
        first_attempt_success_rate: (level == Level::Plan)
            .then(|| round2(100.0 * ts.iter().filter(|t| t.first_attempt).count() as f64 / n)),
        efficiency,
        observer_failed: ts
            .iter()
            .filter(|t| t.error.is_none() && t.min_steps.is_none())
            .count() as u32,
        replans: round2(mean(ts.iter().map(|t| f64::from(t.replans)))),
        filtered_replans: round2(mean(ts.iter().map(|t| f64::from(t.filtered)))),
        vlm_calls: round2(mean(ts.iter().map(|t| f64::from(t.vlm_calls)))),
        tokens: ts.iter().any(|t| t.tokens.is_some()).then(|| {
            let of = |f: fn(TokenUsage) -> u64| {
                round2(mean(
                    ts.iter().map(|t| t.tokens.map_or(0.0, |u| f(u) as f64)),
                ))
            };
            Tokens {
                prompt: of(|u| u.prompt),
                answer: of(|u| u.answer),
            }
        }),
        wasted_actions: round2(mean(ts.iter().map(|t| f64::from(t.wasted)))),
        aborted_actions: round2(mean(ts.iter().map(|t| f64::from(t.aborted)))),
        time_s: p50(|t| t.simulated_s),
        motion_s: p50(|t| t.motion_s),
        longest_action_s: round2(ts.iter().map(|t| t.longest_action_s).fold(0.0, f64::max)),
        missed_detections: round2(mean(ts.iter().map(|t| f64::from(t.missed_detections)))),
        false_detections: round2(mean(ts.iter().map(|t| f64::from(t.false_detections)))),
        contacts: round2(mean(ts.iter().map(|t| f64::from(t.contacts)))),
        contact_pairs: ts.iter().flat_map(|t| &t.contact_pairs).fold(
            std::collections::BTreeMap::new(),
            |mut m, (pair, n)| {
                *m.entry(pair.clone()).or_insert(0) += n;
                m
            },
        ),
        detection_latency_ms,
        plan_failures: ts.iter().filter_map(|t| t.plan_failure).fold(
            std::collections::BTreeMap::new(),
            |mut m, k| {
                *m.entry(k.to_owned()).or_insert(0) += 1;
                m
            },
        ),
        steps: round2(mean(ts.iter().map(|t| f64::from(t.steps)))),
        min_steps: round2(mean(ts.iter().filter_map(|t| t.min_steps.map(f64::from)))),
        errors: ts.iter().filter_map(|t| t.error.clone()).collect(),
    }
}

pub(crate) fn average(scenarios: &[ScenarioResult]) -> Average {
    Average {
        success_rate: round2(mean(scenarios.iter().map(|s| s.success_rate))),
        // A scenario with no successful trial counts as 0, as the paper's
        // averages do; one whose successes all lack a baseline is left out.
        efficiency: round2(mean(scenarios.iter().filter_map(|s| {
            if s.success_rate == 0.0 {
                Some(0.0)
            } else {
                s.efficiency
            }
        }))),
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The JSON Schema of one report (`docs/schemas/EvalReport.json`; several
    /// strategies or monitor modes give an array of them).
    fn schema() -> String {
        let schema = schemars::SchemaGenerator::default().into_root_schema_for::<Report>();
        let mut text = serde_json::to_string_pretty(&schema).unwrap_or_default();
        text.push('\n');
        text
    }

    /// After changing the report: `UPDATE_SCHEMAS=1 cargo test --bin proact schema`.
    #[test]
    fn the_committed_schema_is_up_to_date() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/schemas/EvalReport.json");
        let text = schema();
        if std::env::var_os("UPDATE_SCHEMAS").is_some() {
            std::fs::write(&path, &text).expect("write the schema");
        }
        let committed = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            committed == text,
            "{} is stale: UPDATE_SCHEMAS=1 cargo test --bin proact schema",
            path.display()
        );
    }

    fn trial(success: bool, steps: u32, min_steps: Option<u32>) -> Trial {
        Trial {
            success,
            steps,
            min_steps,
            ..Trial::default()
        }
    }

    #[test]
    fn a_trial_without_a_baseline_has_no_efficiency_and_nothing_is_capped() {
        // The observer failed: it is counted, not measured against itself.
        let lone = trial(true, 6, None);
        let s = summarise("x", Level::Episode, &[&lone]);
        assert_eq!(s.efficiency, None);
        assert_eq!(s.observer_failed, 1);
        assert_eq!(s.success_rate, 100.0);
        // Beating the baseline shows (a finding), and averages with the rest.
        let (fast, slow) = (trial(true, 4, Some(5)), trial(true, 10, Some(5)));
        let s = summarise("y", Level::Episode, &[&fast, &slow, &lone]);
        assert_eq!(s.efficiency, Some(87.5), "(125 + 50) / 2");
        assert_eq!(s.observer_failed, 1);
        // A failed trial's missing baseline is not counted as the observer's.
        let broken = Trial {
            error: Some("not run".into()),
            ..Trial::default()
        };
        assert_eq!(
            summarise("z", Level::Episode, &[&broken]).observer_failed,
            0
        );
        // The average leaves out a scenario with successes but no baseline,
        // and counts one without success as 0.
        let none = summarise("n", Level::Episode, &[&trial(false, 3, Some(2))]);
        let avg = average(&[
            summarise("x", Level::Episode, &[&lone]),
            summarise("y", Level::Episode, &[&fast]),
            none,
        ]);
        assert_eq!(avg.efficiency, 62.5, "(125 + 0) / 2");
    }

    #[test]
    fn first_attempt_success_is_reported_at_plan_level_only() {
        let first = Trial {
            first_attempt: true,
            ..trial(true, 4, Some(4))
        };
        let reasked = trial(true, 4, Some(4));
        let s = summarise("p", Level::Plan, &[&first, &reasked]);
        assert_eq!(s.success_rate, 100.0);
        assert_eq!(s.first_attempt_success_rate, Some(50.0));
        let s = summarise("e", Level::Episode, &[&first, &reasked]);
        assert_eq!(s.first_attempt_success_rate, None);
    }

    #[test]
    fn latencies_and_costs_per_kind() {
        let a = Trial {
            latencies_ms: vec![
                (DisturbanceKind::ObjectAdded, 100.0),
                (DisturbanceKind::GoalChanged, 0.0),
            ],
            simulated_s: 30.0,
            motion_s: 20.0,
            longest_action_s: 6.0,
            aborted: 1,
            missed_detections: 1,
            ..trial(true, 4, Some(4))
        };
        let b = Trial {
            latencies_ms: vec![(DisturbanceKind::ObjectAdded, 300.0)],
            simulated_s: 50.0,
            motion_s: 40.0,
            longest_action_s: 9.0,
            false_detections: 2,
            ..trial(true, 4, Some(4))
        };
        let c = Trial {
            simulated_s: 40.0,
            motion_s: 30.0,
            ..trial(true, 4, Some(4))
        };
        let s = summarise("k", Level::Episode, &[&a, &b, &c]);
        let lat = s.detection_latency_ms.clone().expect("latencies");
        assert_eq!((lat.p50, lat.max), (100.0, 300.0));
        let added = lat.by_kind["object_added"];
        assert_eq!((added.p50, added.max), (100.0, 300.0));
        assert_eq!(lat.by_kind["goal_changed"].max, 0.0);
        assert!(!lat.by_kind.contains_key("object_removed"));
        assert_eq!(
            (s.time_s, s.motion_s, s.longest_action_s),
            (40.0, 30.0, 9.0)
        );
        assert_eq!(s.aborted_actions, 0.33);
        assert_eq!((s.missed_detections, s.false_detections), (0.33, 0.67));
        let json = serde_json::to_value(&s).expect("json");
        for key in [
            "aborted_actions",
            "time_s",
            "motion_s",
            "longest_action_s",
            "missed_detections",
            "false_detections",
            "observer_failed",
            "contacts",
            "contact_pairs",
        ] {
            assert!(json.get(key).is_some(), "{key}: {json}");
        }
        assert!(json.get("first_attempt_success_rate").is_none());
        assert!(json["detection_latency_ms"]["by_kind"]["object_added"]["p50"].is_number());
    }
}
