//! `aod dataset generate`: render the built-in benchmark into the dataset format.

use crate::cli::{GenerateArgs, GlobalArgs};
use crate::dataset::generate::generate_dataset;
use crate::outputs::{Kind, Marker};
use anyhow::Result;

/// Runs `aod dataset generate`.
pub fn run(global: &GlobalArgs, args: &GenerateArgs) -> Result<()> {
    let mut cfg = super::load_config(global)?;
    // The dataset's own seed: `--seed` makes another benchmark here.
    if let Some(seed) = global.seed {
        cfg.dataset.seed = seed;
    }
    if let Some(p) = args.preset {
        cfg.dataset.preset = p;
    }
    let out = args.out.clone().unwrap_or_else(|| cfg.dataset.dir.clone());
    let marker = Marker::new(Kind::Dataset, "aod dataset generate");
    println!("{}", generate_dataset(&cfg, &out, args.force, &marker, global.quiet)?.summary());
    Ok(())
}
