//! The `proact` CLI's configuration: every section, since its commands run
//! the planner and edge agents together (`demo`, `eval`, `fleet`) or talk to
//! them (`goal`).

use proact_cloud::PlannerConfig;
use proact_cloud::config::PlannerRaw;
use proact_edge::EdgeConfig;
use proact_edge::config::{
    EdgeFile, EdgeRaw, McapRaw, ModelRaw, MotionRaw, PerceptionRaw, Ros2Raw, SimRaw,
};
use proact_runtime::{ConfigDoc, ConfigError, ZenohRaw};
use serde::Deserialize;

/// A whole `proact` config file, stage one.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct ProactFile {
    prefix: Option<String>,
    zenoh: ZenohRaw,
    edge: EdgeRaw,
    perception: PerceptionRaw,
    motion: MotionRaw,
    model: ModelRaw,
    sim: SimRaw,
    ros2: Ros2Raw,
    mcap: McapRaw,
    planner: PlannerRaw,
}

/// Validated configuration of both sides.
#[derive(Debug, Clone)]
pub struct ProactConfig {
    pub edge: EdgeConfig,
    pub planner: PlannerConfig,
}

impl ProactConfig {
    pub fn load(doc: &ConfigDoc) -> Result<Self, ConfigError> {
        let f: ProactFile = doc.deserialize()?;
        Ok(Self {
            edge: EdgeConfig::from_parts(
                doc,
                EdgeFile {
                    prefix: f.prefix.clone(),
                    zenoh: f.zenoh.clone(),
                    edge: f.edge,
                    perception: f.perception,
                    motion: f.motion,
                    model: f.model,
                    sim: f.sim,
                    ros2: f.ros2,
                    mcap: f.mcap,
                },
            )?,
            planner: PlannerConfig::from_parts(doc, f.prefix, f.zenoh, f.planner)?,
        })
    }
}

/// Validate the configuration and print the merged config document.
pub fn command(config: &ProactConfig, doc: &ConfigDoc) -> std::process::ExitCode {
    print!("{}", doc.to_toml());
    eprintln!(
        "proact: config valid (prefix {}, robot {}, monitor {}, planner backend {})",
        config.edge.keys, config.edge.robot, config.edge.edge.monitor, config.planner.backend
    );
    std::process::ExitCode::SUCCESS
}
