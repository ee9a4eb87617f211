//! `aod dataset generate`: render the built-in benchmark into the dataset format.

use crate::cli::{GenerateArgs, GlobalArgs};
use crate::config::ExperimentConfig;
use crate::dataset::generate::generate_dataset;
use anyhow::Result;

/// Runs `aod dataset generate`.
pub fn run(global: &GlobalArgs, args: &GenerateArgs) -> Result<()> {
    let mut cfg = ExperimentConfig::from_args(global)?;
    if let Some(p) = args.preset {
        cfg.dataset.preset = p;
    }
    let out = args.out.clone().unwrap_or_else(|| cfg.dataset.dir.clone());
    let report = generate_dataset(&cfg, &out, args.force, global.quiet)?;
    let redrawn = report.layout_attempts.iter().filter(|&&a| a > 1).count();
    println!(
        "generated {}: {} scenarios, {} images, {} instances in {:.1} s ({:.1} images/s; {} layouts re-drawn)",
        report.dir.display(),
        report.scenarios,
        report.images,
        report.instances,
        report.seconds,
        report.images as f64 / report.seconds.max(1e-9),
        redrawn,
    );
    Ok(())
}
