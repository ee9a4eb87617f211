//! `aod train --stage detector|folds|bc|dqn|dccl`: train a stage on the training scenarios,
//! evaluate it on the test ones.

use crate::cli::{GlobalArgs, Stage, TrainArgs};
use crate::train::TrainOptions;
use anyhow::{Result, bail};

/// Runs `aod train`.
pub fn run(global: &GlobalArgs, args: &TrainArgs) -> Result<()> {
    let mut cfg = super::load_config(global)?;
    if let Some(b) = args.backend {
        cfg.detector.backend = b;
    }
    let opts =
        TrainOptions { out: args.out.clone(), resume: args.resume, max_steps: args.max_steps, force: args.force };
    let quiet = global.quiet;
    match args.stage {
        Stage::Detector => {
            println!(
                "{}",
                crate::detector::detector_stage(&cfg, opts.out, opts.resume, opts.max_steps, opts.force, quiet)?
                    .summary()
            )
        }
        Stage::Folds => {
            if cfg.heldout.folds > 0 && (args.out.is_some() || args.max_steps.is_some()) {
                bail!("--out and --max-steps do not apply to --stage folds (it writes runs/<experiment>/heldout/)");
            }
            println!("{}", crate::cache::heldout::heldout_stage(&cfg, args.resume, args.force, quiet)?.line());
        }
        Stage::Bc => {
            let (report, metrics) = crate::train::bc_stage(&cfg, &opts, quiet)?;
            println!("{}", report.summary(&metrics));
        }
        Stage::Dqn => {
            let (report, metrics) = crate::train::dqn_stage(&cfg, &opts, quiet)?;
            println!("{}", report.summary("dqn", &metrics));
        }
        Stage::Dccl => {
            let (report, metrics) = crate::train::dccl_stage(&cfg, &opts, quiet)?;
            println!("{}", report.summary(&metrics));
        }
    }
    Ok(())
}
