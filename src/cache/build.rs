//! `aod cache`'s work: run the frozen detector once over every image of every scenario (in
//! record order), stream F_t and D_t to the store, and compute the detections and the mAP
//! matrix on the way. Only one scenario's images are in memory at a time.

use super::store::{
    BOX_VALUES, CacheHeader, CacheRecord, CacheWriter, DTYPE, FORMAT, FeatureCache, LevelShape, TOP_BOXES, VERSION,
};
use crate::artifacts::{CacheFiles, MAKE_CACHE, MAKE_DATASET};
use crate::config::ExperimentConfig;
use crate::dataset::{Dataset, ImageEntry, Scenario};
use crate::detector::levels::level_specs;
use crate::detector::train::gt_boxes;
use crate::detector::trained::TrainedDetector;
use crate::detector::{decode_config, detect};
use crate::matrix::MapMatrix;
use crate::metrics::coco::CocoResult;
use crate::metrics::{Detection, GtBox, IOU_50, ImageBoxes, best_minus_mean, image_map50, voc_map};
use crate::outputs::{Claim, Kind, Marker, claim_output_dir};
use anyhow::{Context, Result, bail};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

pub use crate::provenance::dataset_digest as dataset_checksum;

/// D_t: the top [`TOP_BOXES`] detections (highest score first) as (centre x, centre y, width,
/// height, score), positions and sizes over the image size, clamped to [0, 1], zero-padded to
/// [`BOX_VALUES`].
pub fn boxes_vector(dets: &[Detection], width: f32, height: f32) -> Vec<f32> {
    let mut sorted: Vec<&Detection> = dets.iter().collect();
    sorted.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut v = vec![0.0f32; BOX_VALUES];
    for (i, d) in sorted.iter().take(TOP_BOXES).enumerate() {
        let [x, y, w, h] = d.bbox.map(|c| c as f32);
        let vals = [(x + w / 2.0) / width, (y + h / 2.0) / height, w / width, h / height, d.score as f32];
        for (k, val) in vals.into_iter().enumerate() {
            v[i * 5 + k] = val.clamp(0.0, 1.0);
        }
    }
    v
}

/// A scenario's image entries and decoded images in flat state order ([`ViewGrid::index_of`]),
/// decoded in parallel.
///
/// [`ViewGrid::index_of`]: crate::grid::ViewGrid::index_of
pub fn scenario_images<'a>(ds: &Dataset, sc: &'a Scenario) -> Result<(Vec<&'a ImageEntry>, Vec<image::RgbImage>)> {
    let grid = &ds.grid;
    let entries: Vec<&ImageEntry> = grid
        .states()
        .map(|s| sc.image_at(grid, s).with_context(|| format!("scenario {} has no image at state {s}", sc.name)))
        .collect::<Result<_>>()?;
    let images: Vec<image::RgbImage> = entries
        .par_iter()
        .map(|e| {
            ds.read_image(sc, e.camera)
                .expect("the state lies on the grid")
                .with_context(|| format!("reading {}", ds.root.join(&e.file_name).display()))
        })
        .collect::<Result<_>>()?;
    Ok((entries, images))
}

/// What a cache build measured (`stats.json`).
#[derive(Debug, Clone, Serialize)]
pub struct CacheStats {
    /// Images cached.
    pub n_images: usize,
    /// Scenarios cached.
    pub n_scenarios: usize,
    /// FPN levels per image.
    pub levels: usize,
    /// Size of `features.npy` in bytes.
    pub feature_bytes: u64,
    /// Wall time of the build in seconds.
    pub seconds: f64,
    /// Images per second over the build (decode, detector, decode of boxes, writing).
    pub images_per_s: f64,
    /// Peak resident memory of the process in MB (Linux only).
    pub peak_memory_mb: Option<f64>,
    /// mAP@0.5 of the training scenarios' images as one set.
    pub map50_train: f64,
    /// mAP@0.5 of the validation scenarios' images as one set (0 without any): the detector's
    /// own val figure, which its settings are chosen on.
    pub map50_val: f64,
    /// mAP@0.5 of the test scenarios' images as one set.
    pub map50_test: f64,
    /// Mean of the mAP matrix over all images.
    pub mean_image_map: f64,
    /// Over test scenarios, the mean of (best view's mAP - mean view's mAP).
    pub mean_best_minus_mean_view_map: f64,
}

/// Builds the cache of `ds` with `det` into the (empty) folder `dir`: `features.npy`,
/// `cache.json`, `detections.json`, `map_matrix.json` and `stats.json`.
pub fn build_cache(
    ds: &Dataset,
    det: &TrainedDetector,
    levels: usize,
    batch_size: usize,
    dir: &Path,
    quiet: bool,
) -> Result<(CacheHeader, MapMatrix, CacheStats)> {
    let start = std::time::Instant::now();
    let ds_classes: Vec<&str> = ds.categories.iter().map(|c| c.name.as_str()).collect();
    if ds_classes != det.classes.iter().map(String::as_str).collect::<Vec<_>>() {
        bail!(
            "the dataset {} has classes {ds_classes:?} but the detector was trained on {:?}",
            ds.root.display(),
            det.classes
        );
    }
    if (ds.width, ds.height) != det.image_size() {
        let (w, h) = det.image_size();
        bail!(
            "the dataset {} has {}x{} images; the detector was trained on {w}x{h}",
            ds.root.display(),
            ds.width,
            ds.height
        );
    }
    let specs = level_specs(ds.width as usize, ds.height as usize);
    let grid = &ds.grid;
    let header = CacheHeader {
        format: FORMAT.into(),
        version: VERSION,
        dtype: DTYPE.into(),
        detector_checksum: det.checksum.clone(),
        dataset_checksum: dataset_checksum(&ds.root)?,
        dataset_dir: ds.root.clone(),
        grid: grid.clone(),
        classes: det.classes.clone(),
        image_width: ds.width,
        image_height: ds.height,
        scenarios: ds.scenarios.iter().map(|s| s.name.clone()).collect(),
        levels: LevelShape::of_levels(&specs, levels, det.config.detector.fpn_channels),
        box_values: BOX_VALUES,
        fields: BTreeMap::new(),
        files: BTreeMap::new(),
    };
    let mut writer = CacheWriter::create(dir, header.clone())?;
    let dc = decode_config(&det.config.detector);
    let n_classes = det.classes.len();
    let plan = det.plan();
    let pb = crate::progress::bar(header.n_records() as u64, "cache", quiet);

    let mut all_dets: Vec<Vec<Detection>> = Vec::with_capacity(header.n_records());
    let mut all_gts: Vec<Vec<GtBox>> = Vec::with_capacity(header.n_records());
    let mut flat: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for sc in &ds.scenarios {
        let (entries, images) = scenario_images(ds, sc)?;
        let mut m = Vec::with_capacity(entries.len());
        for (chunk, chunk_entries) in images.chunks(batch_size).zip(entries.chunks(batch_size)) {
            let refs: Vec<&image::RgbImage> = chunk.iter().collect();
            let found = detect(&det.model, &refs, &plan, &dc, &det.device);
            let maps: Vec<Vec<f32>> = found.features[..levels]
                .iter()
                .map(|t| t.clone().into_data().try_to_vec::<f32>().expect("float features"))
                .collect();
            for (b, (boxes, entry)) in found.boxes.into_iter().zip(chunk_entries).enumerate() {
                let record = CacheRecord {
                    boxes: boxes_vector(&boxes, ds.width as f32, ds.height as f32),
                    levels: maps
                        .iter()
                        .zip(&header.levels)
                        .map(|(map, shape)| map[b * shape.len()..(b + 1) * shape.len()].to_vec())
                        .collect(),
                };
                writer.push(&record)?;
                let gt = gt_boxes(entry);
                m.push(image_map50(ImageBoxes { gt: &gt, dets: &boxes }, n_classes));
                all_gts.push(gt);
                all_dets.push(boxes);
            }
            pb.inc(chunk.len() as u64);
        }
        flat.insert(sc.name.clone(), m);
    }
    pb.finish_and_clear();

    // Detections in the COCO results format, for `aod map` and other tools.
    let ids: Vec<u64> = ds.scenarios.iter().flat_map(|s| s.images.iter().map(|e| e.id)).collect();
    let results: Vec<CocoResult> = ids
        .iter()
        .zip(&all_dets)
        .flat_map(|(&image_id, dets)| {
            dets.iter().map(move |d| CocoResult {
                image_id,
                category_id: ds.categories[d.class].id,
                bbox: d.bbox,
                score: d.score,
            })
        })
        .collect();
    let files = CacheFiles::new(dir);
    let path = files.detections();
    let mut f =
        std::io::BufWriter::new(std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?);
    serde_json::to_writer(&mut f, &results).with_context(|| format!("writing {}", path.display()))?;
    f.flush().with_context(|| format!("writing {}", path.display()))?;

    let mut matrix = MapMatrix::from_flat(grid.clone(), flat);
    matrix.split = Some(ds.split.clone());
    matrix.detector_checksum = Some(header.detector_checksum.clone());
    matrix.dataset_checksum = Some(header.dataset_checksum.clone());
    crate::fsutil::write_json_atomic(&files.matrix(), &matrix)?;

    let set_map = |names: &[String]| {
        let views: Vec<ImageBoxes> = ds
            .scenarios
            .iter()
            .enumerate()
            .filter(|(_, s)| names.contains(&s.name))
            .flat_map(|(k, _)| {
                (k * grid.len()..(k + 1) * grid.len()).map(|r| ImageBoxes { gt: &all_gts[r], dets: &all_dets[r] })
            })
            .collect();
        voc_map(&views, n_classes, IOU_50).map
    };
    let all_m: Vec<f64> = matrix.scenarios.keys().flat_map(|n| matrix.flat(n).expect("built above")).collect();
    let gains: Vec<f64> =
        ds.split.test.iter().filter_map(|n| matrix.flat(n).ok()).map(|m| best_minus_mean(&m)).collect();
    let seconds = start.elapsed().as_secs_f64();
    let stats = CacheStats {
        n_images: header.n_records(),
        n_scenarios: header.scenarios.len(),
        levels,
        feature_bytes: std::fs::metadata(dir.join(crate::artifacts::CACHE_FEATURES_FILE))
            .map_err(|e| anyhow::anyhow!("reading {}: {e}", dir.display()))?
            .len(),
        seconds,
        images_per_s: header.n_records() as f64 / seconds.max(1e-9),
        peak_memory_mb: crate::progress::peak_memory_mb(),
        map50_train: set_map(&ds.split.train),
        map50_val: set_map(&ds.split.val),
        map50_test: set_map(&ds.split.test),
        mean_image_map: all_m.iter().sum::<f64>() / all_m.len().max(1) as f64,
        mean_best_minus_mean_view_map: gains.iter().sum::<f64>() / gains.len().max(1) as f64,
    };
    crate::fsutil::write_json_atomic(&files.stats(), &stats)?;
    // The header last, with the digest of every file but the statistics (timings, which differ
    // between identical builds): the marker of a finished cache.
    let names = [files.matrix(), files.detections()]
        .map(|p| p.file_name().expect("cache files have names").to_string_lossy().into_owned());
    let header = writer.finish(&names.iter().map(String::as_str).collect::<Vec<_>>())?;
    Ok((header, matrix, stats))
}

/// The run's cache, checked against its detector and dataset for `levels` levels.
pub fn checked_cache(cfg: &ExperimentConfig, levels: usize) -> Result<FeatureCache> {
    let run = cfg.run();
    let det = run.detector();
    det.require_finished()?;
    let cache = FeatureCache::open(&run.cache().dir)?;
    let det_sum = crate::provenance::check(&det.dir, &[], crate::artifacts::MAKE_DETECTOR)?.weights;
    let ds_sum = dataset_checksum(&cfg.dataset.dir)?;
    cache.verify(&det_sum, &ds_sum, levels)?;
    Ok(cache)
}

/// What [`ensure_cache`] did.
#[derive(Debug, Clone)]
pub enum CacheOutcome {
    /// A cache made by the same detector from the same dataset with the same levels was there.
    Current,
    /// The cache was built.
    Built {
        /// Its header.
        header: Box<CacheHeader>,
        /// What the build measured.
        stats: CacheStats,
    },
}

impl CacheOutcome {
    /// The one-line summary of the outcome for the cache in `out` (`aod cache` prints it).
    pub fn summary(&self, out: &Path) -> String {
        let Self::Built { header, stats } = self else {
            return format!("{} is current (same detector, dataset and levels); --force rebuilds it", out.display());
        };
        format!(
            "cache: {} images of {} scenarios, {} level(s) ({}), {:.1} MB of features; {:.1} s ({:.1} images/s), peak memory {}; mAP@0.5 train {:.4} val {:.4} test {:.4}, mean per-image {:.4}, best-minus-mean view (test) {:.4}; {}",
            stats.n_images,
            stats.n_scenarios,
            stats.levels,
            header
                .levels
                .iter()
                .map(|l| format!("{}x{}x{}", l.channels, l.height, l.width))
                .collect::<Vec<_>>()
                .join(", "),
            stats.feature_bytes as f64 / 1e6,
            stats.seconds,
            stats.images_per_s,
            stats.peak_memory_mb.map_or("n/a".into(), |m| format!("{m:.0} MB")),
            stats.map50_train,
            stats.map50_val,
            stats.map50_test,
            stats.mean_image_map,
            stats.mean_best_minus_mean_view_map,
            out.display()
        )
    }
}

impl CacheOutcome {
    /// Prints [`CacheOutcome::summary`]: a built cache's on stdout, a current one's on stderr.
    pub fn print(&self, out: &Path) {
        match self {
            CacheOutcome::Current => eprintln!("{}", self.summary(out)),
            CacheOutcome::Built { .. } => println!("{}", self.summary(out)),
        }
    }
}

/// Builds the cache of the dataset in `ds_dir` with `det` into `out` (under a staging name,
/// renamed at the end), unless a cache made by the same detector from the same dataset with
/// the same levels is there (and not `force`); returns its mAP matrix and what was done. What
/// is at `out` is checked first (`crate::outputs`): `force` also replaces a folder that is not
/// a cache (never a run folder, a dataset or a file). Holds the writer's lock.
pub fn ensure_cache(
    ds_dir: &Path,
    det: &TrainedDetector,
    levels: usize,
    batch_size: usize,
    out: &Path,
    force: bool,
    quiet: bool,
) -> Result<(MapMatrix, CacheOutcome)> {
    let _lock = crate::outputs::lock_enclosing(out)?;
    let claim = claim_output_dir(out, Kind::Cache, MAKE_CACHE, force)?;
    let ds_sum = dataset_checksum(ds_dir)?;
    let files = CacheFiles::new(out);
    let current = !force
        && matches!(claim, Claim::Ours(_))
        && FeatureCache::open(out)
            .is_ok_and(|c| c.header.levels.len() == levels && c.verify(&det.checksum, &ds_sum, levels).is_ok())
        && files.matrix().exists();
    if current {
        return Ok((MapMatrix::load(&files.matrix())?, CacheOutcome::Current));
    }
    let pb = crate::progress::bar(0, "validate", quiet);
    let ds = Dataset::load_with_progress(ds_dir, &pb)
        .with_context(|| format!("invalid dataset {} (make it with `{MAKE_DATASET}`)", ds_dir.display()))?;
    pb.finish_and_clear();
    let staging = crate::fsutil::StagingDir::new(out, true)?;
    Marker::new(Kind::Cache, MAKE_CACHE).write(staging.path())?;
    let (header, matrix, stats) = build_cache(&ds, det, levels, batch_size, staging.path(), quiet)?;
    staging.commit()?;
    Ok((matrix, CacheOutcome::Built { header: Box::new(header), stats }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn d_t_holds_the_top_boxes_normalised_and_zero_padded() {
        let d = |score: f64, x: f64| Detection { class: 0, bbox: [x, 10.0, 20.0, 40.0], score };
        let mut dets: Vec<Detection> = (0..25).map(|i| d(i as f64 / 100.0, i as f64)).collect();
        dets.push(d(0.9, 190.0)); // runs off the right edge: the centre is clamped to 1
        let v = boxes_vector(&dets, 200.0, 100.0);
        assert_eq!(v.len(), 100);
        assert_eq!(&v[..5], &[1.0, 0.3, 0.1, 0.4, 0.9]);
        // The next is the highest of the rest (score 0.24, x = 24).
        assert_eq!(&v[5..10], &[(24.0 + 10.0) / 200.0, 0.3, 0.1, 0.4, 0.24]);
        assert!(v.iter().all(|x| (0.0..=1.0).contains(x)));
        let few = boxes_vector(&dets[..2], 200.0, 100.0);
        assert!(few[10..].iter().all(|&x| x == 0.0));
        assert_ne!(few[5..10], [0.0; 5]);
    }
}
