//! `aod ablate --study layers|components|hparams`: the paper's ablations (Tables IV to VI).

use crate::cli::{AblateArgs, GlobalArgs};
use anyhow::Result;

/// Runs `aod ablate`.
pub fn run(global: &GlobalArgs, args: &AblateArgs) -> Result<()> {
    let cfg = super::load_config(global)?;
    let max_steps = args.max_steps.unwrap_or(cfg.dqn.max_steps);
    let o = crate::study::run_study(&cfg, args.study, args.out.clone(), max_steps, args.force, global.quiet)?;
    print!("{}", o.table.markdown());
    println!(
        "ablate {}: {} rows ({} made, {} kept), {:.1} s; {}",
        o.table.study,
        o.table.rows.len(),
        o.made,
        o.kept,
        o.seconds,
        o.markdown.display()
    );
    Ok(())
}
