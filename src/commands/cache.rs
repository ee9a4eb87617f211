//! `aod cache`: one pass of the trained detector over the dataset, into `runs/<exp>/cache/`.

use crate::cache::{FeatureCache, MAP_MATRIX_FILE, MapMatrix, build_cache, dataset_checksum};
use crate::cli::{CacheArgs, GlobalArgs};
use crate::config::ExperimentConfig;
use crate::dataset::Dataset;
use crate::detector::trained::TrainedDetector;
use crate::fsutil::StagingDir;
use anyhow::{Context, Result};
use std::path::Path;

/// Runs `aod cache`.
pub fn run(global: &GlobalArgs, args: &CacheArgs) -> Result<()> {
    let cfg = ExperimentConfig::from_args(global)?;
    let levels = args.levels.map_or(cfg.cache.levels, usize::from);
    let ds_dir = args.dataset.clone().unwrap_or_else(|| cfg.dataset.dir.clone());
    let det_dir = args.detector.clone().unwrap_or_else(|| cfg.run_dir().join("detector"));
    let out = args.out.clone().unwrap_or_else(|| cfg.run_dir().join("cache"));
    let det = TrainedDetector::load(&det_dir)?;

    let matrix = ensure_cache(&ds_dir, &det, levels, cfg.cache.batch_size, &out, args.force, global.quiet)?;
    if let Some(name) = &args.show_matrix {
        print!("{}", matrix.table(name)?);
    }
    Ok(())
}

/// Builds the cache of the dataset in `ds_dir` with `det` into `out`, unless a cache made by
/// the same detector from the same dataset with the same levels is there (and not `force`);
/// returns its mAP matrix.
pub fn ensure_cache(
    ds_dir: &Path,
    det: &TrainedDetector,
    levels: usize,
    batch_size: usize,
    out: &Path,
    force: bool,
    quiet: bool,
) -> Result<MapMatrix> {
    let ds_sum = dataset_checksum(ds_dir)
        .with_context(|| format!("invalid dataset {} (make it with `aod dataset generate`)", ds_dir.display()))?;
    let current = !force
        && FeatureCache::open(out)
            .is_ok_and(|c| c.header.levels.len() == levels && c.verify(&det.checksum, &ds_sum, levels).is_ok())
        && out.join(MAP_MATRIX_FILE).exists();
    if current {
        eprintln!("{} is current (same detector, dataset and levels); --force rebuilds it", out.display());
        return MapMatrix::load(&out.join(MAP_MATRIX_FILE));
    }
    let pb = crate::progress::bar(0, "validate", quiet);
    let ds = Dataset::load_with_progress(ds_dir, &pb)
        .with_context(|| format!("invalid dataset {} (make it with `aod dataset generate`)", ds_dir.display()))?;
    pb.finish_and_clear();
    let staging = StagingDir::new(out, true)?;
    let (header, matrix, stats) = build_cache(&ds, det, levels, batch_size, staging.path(), quiet)?;
    staging.commit()?;
    println!(
        "cache: {} images of {} scenarios, {} level(s) ({}), {:.1} MB of features; {:.1} s ({:.1} images/s), peak memory {}; mAP@0.5 train {:.4} test {:.4}, mean per-image {:.4}, best-minus-mean view (test) {:.4}; {}",
        stats.n_images,
        stats.n_scenarios,
        levels,
        header.levels.iter().map(|l| format!("{}x{}x{}", l.channels, l.height, l.width)).collect::<Vec<_>>().join(", "),
        stats.feature_bytes as f64 / 1e6,
        stats.seconds,
        stats.images_per_s,
        stats.peak_memory_mb.map_or("n/a".into(), |m| format!("{m:.0} MB")),
        stats.map50_train,
        stats.map50_test,
        stats.mean_image_map,
        stats.mean_best_minus_mean_view_map,
        out.display()
    );
    Ok(matrix)
}
