//! `aod eval`: the evaluation protocol over the cache, every policy side by side, into
//! `runs/<exp>/eval/results.json`; and the speed of the deployed loop.

use crate::cli::{EvalArgs, EvalSplit, GlobalArgs};
use crate::config::ExperimentConfig;
use crate::dataset::split::SplitList;
use crate::eval::{EvalOptions, evaluate};
use anyhow::Result;

/// The stage's options from the command line (the step cap defaults to `cfg`'s `dqn.max_steps`, the
/// timed and logged episodes to its `eval` and `record` sections).
pub fn options(args: &EvalArgs, cfg: &ExperimentConfig) -> EvalOptions {
    EvalOptions {
        max_steps: args.max_steps.unwrap_or(cfg.dqn.max_steps),
        record_episodes: args.record_episodes.unwrap_or(cfg.record.episodes_per_scenario),
        record_choice: cfg.record.choose,
        record_policy: args.record_policy.clone().or_else(|| cfg.record.policy.clone()),
        policies: args.policy.clone(),
        split: match args.split {
            EvalSplit::Test => SplitList::Test,
            EvalSplit::Val => SplitList::Val,
        },
        dataset: args.dataset.clone(),
        out: args.out.clone(),
        speed_episodes: args.speed_episodes.unwrap_or(cfg.eval.speed_episodes),
        record: args.record.clone(),
        force: args.force,
    }
}

/// Runs `aod eval`.
pub fn run(global: &GlobalArgs, args: &EvalArgs) -> Result<()> {
    let cfg = super::load_config(global)?;
    let out = evaluate(&cfg, &options(args, &cfg), global.quiet)?;
    if let Some((dir, outcome)) = &out.cache {
        outcome.print(dir);
    }
    print!("{}", out.report());
    Ok(())
}
