//! `aod cache`: one pass of the trained detector over the dataset, into `runs/<exp>/cache/`.

use crate::artifacts::MAKE_CACHE;
use crate::cache::ensure_cache;
use crate::cli::{CacheArgs, GlobalArgs};
use crate::detector::trained::TrainedDetector;
use crate::outputs::{Kind, claim_output_dir};
use anyhow::Result;

/// Runs `aod cache`.
pub fn run(global: &GlobalArgs, args: &CacheArgs) -> Result<()> {
    let cfg = super::load_config(global)?;
    let levels = args.levels.map_or(cfg.cache.levels, usize::from);
    let ds_dir = args.dataset.clone().unwrap_or_else(|| cfg.dataset.dir.clone());
    let out = args.out.clone().unwrap_or_else(|| cfg.run().cache().dir);
    // What is at --out is checked before the detector loads (and again under the lock).
    claim_output_dir(&out, Kind::Cache, MAKE_CACHE, args.force)?;
    let det = TrainedDetector::load(&args.detector.clone().unwrap_or_else(|| cfg.run().detector().dir))?;
    let (matrix, outcome) = ensure_cache(&ds_dir, &det, levels, cfg.cache.batch_size, &out, args.force, global.quiet)?;
    outcome.print(&out);
    if let Some(name) = &args.show_matrix {
        print!("{}", crate::planning::matrix_table(&matrix, name)?);
    }
    Ok(())
}
