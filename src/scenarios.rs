//! `proact scenarios --generate N --seed S --out DIR`: random valid
//! scenario files (contract §4) for sweeps (docs/scenarios.md).

use std::path::PathBuf;
use std::process::ExitCode;

use crate::config::ProactConfig;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// How many scenarios to write.
    #[arg(long, value_name = "N")]
    generate: u32,
    /// Seed: scenario k of seed S is the same file on every run.
    #[arg(long, default_value_t = 1, value_name = "S")]
    seed: u64,
    /// Folder to write G{S}-{k}.toml into (created if needed).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
}

pub fn command(_config: &ProactConfig, args: Args) -> ExitCode {
    if args.generate == 0 {
        return crate::fail(crate::BAD_INPUT, &"--generate 0: nothing to write (N ≥ 1)");
    }
    match proact_sim::generate::write_all(&args.out, args.seed, args.generate) {
        Ok(written) => {
            let objects: usize = written.iter().map(|g| g.scenario.objects.len()).sum();
            let disturbances: usize = written.iter().map(|g| g.scenario.disturbances.len()).sum();
            println!(
                "proact scenarios: {} files in {} (seed {}; {objects} objects, {disturbances} disturbances in all)",
                written.len(),
                args.out.display(),
                args.seed
            );
            ExitCode::SUCCESS
        }
        Err(e) => crate::fail(1, &e),
    }
}
