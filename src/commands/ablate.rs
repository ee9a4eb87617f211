//! `aod ablate --study layers|components|hparams`: the paper's ablations (Tables IV to VI).

use crate::cli::{AblateArgs, GlobalArgs};
use crate::study::{StudyOptions, make_one_row, run_study};
use anyhow::Result;

/// Runs `aod ablate`.
pub fn run(global: &GlobalArgs, args: &AblateArgs) -> Result<()> {
    let cfg = super::load_config(global)?;
    let opts = StudyOptions {
        study: args.study,
        out: args.out.clone(),
        max_steps: args.max_steps.unwrap_or(cfg.dqn.max_steps),
        jobs: args.jobs.unwrap_or_else(rayon::current_num_threads).max(1),
        force: args.force,
        rows: args.rows.clone(),
    };
    if let Some(key) = &args.one {
        // One row, as the study's child process makes it (its config is the study's).
        make_one_row(&cfg, &opts, key, global.quiet)?;
        return Ok(());
    }
    let o = run_study(&cfg, &opts, global.quiet)?;
    print!("{}", o.table.markdown());
    println!(
        "ablate {}: {} rows ({} made, {} kept{}), {:.1} s; {}",
        o.table.study,
        o.table.rows.len(),
        o.made,
        o.kept,
        if o.table.missing.is_empty() { String::new() } else { format!(", {} not made yet", o.table.missing.len()) },
        o.seconds,
        o.markdown.display()
    );
    Ok(())
}
