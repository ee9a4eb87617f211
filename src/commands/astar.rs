//! `aod astar-experts`: Algorithm 1 from every start state of every scenario, into
//! `runs/<exp>/experts.json`.

use crate::cache::{MAP_MATRIX_FILE, MapMatrix};
use crate::cli::{AstarArgs, GlobalArgs};
use crate::config::ExperimentConfig;
use crate::planning::{plan_all, summarise};
use anyhow::{Result, bail};

/// Runs `aod astar-experts`.
pub fn run(global: &GlobalArgs, args: &AstarArgs) -> Result<()> {
    let cfg = ExperimentConfig::from_args(global)?;
    // The environment the policies learn from: the held-out one with `heldout.folds` on.
    let path = match &args.matrix {
        Some(p) => p.clone(),
        None if cfg.heldout.folds > 0 => {
            let run = cfg.run_dir();
            let cache = crate::cache::FeatureCache::open(&run.join("cache"))?;
            crate::detector::folds::checked_heldout(&run, &cache, cfg.heldout.folds)?.join(MAP_MATRIX_FILE)
        }
        None => cfg.run_dir().join("cache").join(MAP_MATRIX_FILE),
    };
    if !path.exists() {
        bail!("no mAP matrix at {} (build it with `aod cache`)", path.display());
    }
    let matrix = MapMatrix::load(&path)?;
    let start = std::time::Instant::now();
    let paths = plan_all(&matrix)?;
    let seconds = start.elapsed().as_secs_f64();
    let out = args.out.clone().unwrap_or_else(|| cfg.run_dir().join("experts.json"));
    crate::fsutil::write_json_atomic(&out, &paths)?;
    let s = summarise(&paths);
    println!(
        "experts: {} paths over {} scenarios in {:.3} s; mean {:.2} moves, mean mAP gain {:.4}, {:.1}% of starts already at an endpoint; {}",
        s.n_paths,
        matrix.scenarios.len(),
        seconds,
        s.mean_moves,
        s.mean_map_gain,
        100.0 * s.share_at_endpoint,
        out.display()
    );
    Ok(())
}
