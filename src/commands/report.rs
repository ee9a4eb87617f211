//! `aod report`: `runs/<exp>/report/report.md` with its figures, from the run's results.

use crate::cli::{GlobalArgs, ReportArgs};
use anyhow::Result;

/// Runs `aod report`.
pub fn run(global: &GlobalArgs, args: &ReportArgs) -> Result<()> {
    let run = super::load_config(global)?.run();
    let out = args.out.clone().unwrap_or_else(|| run.report().dir);
    println!("{}", crate::report::write_report(&run.dir, &out, args.force, global.quiet)?.line());
    Ok(())
}
