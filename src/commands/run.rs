//! `aod run`: every stage in order into `runs/<exp>/` (see [`crate::pipeline`]).

use crate::cli::{GlobalArgs, RunArgs};
use crate::eval::EvalResults;
use crate::pipeline::{STAGES, run_all};
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

/// Runs `aod run`.
pub fn run(global: &GlobalArgs, args: &RunArgs) -> Result<()> {
    let mut cfg = super::load_config(global)?;
    if let Some(out) = &args.out {
        let name = out.file_name().and_then(|n| n.to_str()).with_context(|| {
            format!("--out {}: expected a run folder, whose last component names the experiment", out.display())
        })?;
        cfg.name = name.to_string();
        cfg.runs_dir = out.parent().map_or_else(|| PathBuf::from("."), Path::to_path_buf);
        cfg.validate().with_context(|| format!("--out {}", out.display()))?;
    }
    let s = run_all(&cfg, args.from, args.until, args.force, global.quiet)?;
    let run = cfg.run();
    let results = run.eval().results();
    if let Some(until) = args.until {
        println!(
            "run: {} of {} stages, up to {} ({} run, {} up to date) in {:.1} s (content checks {:.1} s); {}",
            s.ran.len() + s.skipped.len(),
            STAGES.len(),
            until.name(),
            s.ran.len(),
            s.skipped.len(),
            s.seconds,
            s.check_seconds,
            run.dir.display()
        );
        return Ok(());
    }
    if !s.ran.contains(&crate::pipeline::RunStage::Eval) {
        // The eval stage printed its table if it ran; if it was current, this prints the one it made.
        print!("{}", EvalResults::load(&results)?.table());
    }
    println!(
        "run: {} stages ({} run, {} up to date) in {:.1} s (content checks {:.1} s); results {}, report {}",
        STAGES.len(),
        s.ran.len(),
        s.skipped.len(),
        s.seconds,
        s.check_seconds,
        results.display(),
        run.report().markdown().display()
    );
    Ok(())
}
