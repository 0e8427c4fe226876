//! The config arguments every ProAct binary takes:
//! `--config FILE` and any number of `--set KEY=VALUE`.

use std::path::PathBuf;

use clap::Args;

use crate::error::ConfigError;
use crate::layers::ConfigDoc;

#[derive(Debug, Clone, Default, Args)]
pub struct ConfigArgs {
    /// TOML config file (see config/*.toml and docs/config.md).
    #[arg(long, short = 'c', value_name = "FILE", global = true)]
    pub config: Option<PathBuf>,

    /// Override one config key, e.g. --set edge.monitor=pre-action. VALUE is
    /// read as a TOML value (3, true, ["a"]) or else as a plain string.
    /// Applied after the file and PROACT__* environment variables.
    #[arg(long = "set", value_name = "KEY=VALUE", global = true)]
    pub set: Vec<String>,
}

impl ConfigArgs {
    /// The merged document: defaults ← file ← environment ← `--set`.
    pub fn load(&self) -> Result<ConfigDoc, ConfigError> {
        ConfigDoc::load(self.config.as_deref(), &self.set)
    }
}
