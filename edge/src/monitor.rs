//! The plan monitor Φ (paper eq. 2). This file holds its modes; the monitor
//! itself is built on the state estimator.

use std::fmt;
use std::str::FromStr;

use serde::Deserialize;

/// When Φ compares s(t) with s(t−Δt). `continuous` is the paper's method; the
/// others are the reactive baselines it is compared with, run on the same code.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MonitorMode {
    /// Every tick, including during an action: pre-failure replanning.
    #[default]
    Continuous,
    /// Only before an action starts (discrete pre-action checks).
    PreAction,
    /// Only after the whole plan ran; then verify the goal and replan.
    PostExecution,
    /// Only when an action fails.
    OnFailure,
}

impl MonitorMode {
    pub const ALL: [MonitorMode; 4] = [
        MonitorMode::Continuous,
        MonitorMode::PreAction,
        MonitorMode::PostExecution,
        MonitorMode::OnFailure,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            MonitorMode::Continuous => "continuous",
            MonitorMode::PreAction => "pre-action",
            MonitorMode::PostExecution => "post-execution",
            MonitorMode::OnFailure => "on-failure",
        }
    }
}

impl fmt::Display for MonitorMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for MonitorMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL.into_iter().find(|m| m.as_str() == s).ok_or_else(|| {
            format!(
                "unknown monitor mode {s:?} (expected one of: continuous, pre-action, post-execution, on-failure)"
            )
        })
    }
}
