//! `aod report`: `runs/<exp>/report/report.md` with its figures, from the run's results.

use crate::cli::{GlobalArgs, ReportArgs};
use crate::config::ExperimentConfig;
use anyhow::Result;

/// Runs `aod report`.
pub fn run(global: &GlobalArgs, args: &ReportArgs) -> Result<()> {
    let cfg = ExperimentConfig::from_args(global)?;
    let run = cfg.run_dir();
    let out = args.out.clone().unwrap_or_else(|| run.join("report"));
    let summary = crate::report::write_report(&run, &out, global.quiet)?;
    println!("report: {} figures; {}", summary.figures.len(), summary.markdown.display());
    Ok(())
}
