//! `aod astar-experts`: Algorithm 1 from every start state of every scenario, into
//! `runs/<exp>/experts.json`.

use crate::cache::MapMatrix;
use crate::cli::{AstarArgs, GlobalArgs};
use crate::commands::train::RlData;
use crate::config::ExperimentConfig;
use crate::planning::{plan_all, summarise};
use anyhow::{Result, bail};

/// Runs `aod astar-experts`.
pub fn run(global: &GlobalArgs, args: &AstarArgs) -> Result<()> {
    let cfg = ExperimentConfig::from_args(global)?;
    let (matrix, metric) = match &args.matrix {
        Some(path) => {
            if !path.exists() {
                bail!(
                    "no mAP matrix at {} (build the cache's with `aod cache`, or leave out --matrix)",
                    path.display()
                );
            }
            (MapMatrix::load(path)?, "m")
        }
        // The environment the policies learn in: the held-out one with `heldout.folds` on,
        // scored by `environment.metric`.
        None => (RlData::load(&cfg, 1, global.quiet)?.environment_matrix(&cfg), cfg.environment.metric.label()),
    };
    let start = std::time::Instant::now();
    let paths = plan_all(&matrix)?;
    let seconds = start.elapsed().as_secs_f64();
    let out = args.out.clone().unwrap_or_else(|| cfg.run_dir().join("experts.json"));
    crate::fsutil::write_json_atomic(&out, &paths)?;
    let s = summarise(&paths);
    println!(
        "experts: {} paths over {} scenarios in {:.3} s; mean {:.2} moves, mean {metric} gain {:.4}, {:.1}% of starts already at an endpoint; {}",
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
