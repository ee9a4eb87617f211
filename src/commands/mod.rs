//! One file per subcommand: parse what the command line leaves to it, load the config, call one
//! library stage, print its summary. No stage logic lives here.

pub mod ablate;
pub mod astar;
pub mod cache;
pub mod detect;
pub mod eval;
pub mod generate;
pub mod inspect;
pub mod map;
pub mod preview;
pub mod report;
pub mod run;
pub mod study;
pub mod train;

use crate::cli::GlobalArgs;
use crate::config::ExperimentConfig;
use anyhow::Result;

/// Loads the config named by the global options and applies `--seed` (see
/// [`ExperimentConfig::with_seed`]: another seed than the config's gets its own run folder).
pub fn load_config(global: &GlobalArgs) -> Result<ExperimentConfig> {
    let cfg = ExperimentConfig::load(&global.config)?;
    Ok(match global.seed {
        Some(seed) => cfg.with_seed(seed),
        None => cfg,
    })
}
