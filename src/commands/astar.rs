//! `aod astar-experts`: Algorithm 1 from every start state of every scenario, into
//! `runs/<exp>/experts.json`.

use crate::cli::{AstarArgs, GlobalArgs};
use anyhow::Result;

/// Runs `aod astar-experts`.
pub fn run(global: &GlobalArgs, args: &AstarArgs) -> Result<()> {
    let cfg = super::load_config(global)?;
    let outcome =
        crate::train::experts_stage(&cfg, args.matrix.as_deref(), args.out.clone(), args.force, global.quiet)?;
    println!("{}", outcome.line());
    Ok(())
}
