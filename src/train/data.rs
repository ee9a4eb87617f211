//! What the reinforcement-learning stages, the experts and the ablations read: the dataset,
//! the run's cache (checked against its detector and dataset), the environment (the cache's,
//! or the held-out one with `heldout.folds` on), and the scenario slices: training, validation
//! (the split's `val`, which nothing trains on; checkpoints are chosen on it) and test.

use crate::artifacts::{CacheFiles, MAKE_DATASET};
use crate::cache::{FeatureCache, checked_cache};
use crate::config::ExperimentConfig;
use crate::dataset::Dataset;
use crate::eval::WorldData;
use crate::matrix::MapMatrix;
use crate::metrics::ImageMetric;
use crate::policy::input::FeatureTable;
use crate::train::dqn::DqnInputs;
use anyhow::{Context, Result};

/// Loads the run's dataset, validating it, with a progress bar.
pub fn load_dataset(cfg: &ExperimentConfig, quiet: bool) -> Result<Dataset> {
    let pb = crate::progress::bar(0, "validate", quiet);
    let ds = Dataset::load_with_progress(&cfg.dataset.dir, &pb)
        .with_context(|| format!("invalid dataset {} (make it with `{MAKE_DATASET}`)", cfg.dataset.dir.display()))?;
    pb.finish_and_clear();
    Ok(ds)
}

/// What the reinforcement-learning stages read: the dataset, its cache (checked), the world
/// data for the protocol, and the scenario slices.
pub struct RlData {
    /// The dataset.
    pub ds: Dataset,
    /// The run's cache.
    pub cache: FeatureCache,
    /// Ground truth, detections and M per record: the held-out environment's with
    /// `heldout.folds` on (the training scenarios' from detectors that did not see them).
    pub data: WorldData,
    /// Training scenarios (cache positions) the agent learns on.
    pub train: Vec<usize>,
    /// Validation scenarios (the split's `val`): checkpoints are chosen on them.
    pub validation: Vec<usize>,
    /// Test scenarios, logged only.
    pub test: Vec<usize>,
    /// The environment's mAP matrix file: the cache's, or the held-out environment's with
    /// `heldout.folds` on.
    pub matrix: MapMatrix,
}

impl RlData {
    /// Loads the run's data for a policy reading `levels` FPN levels.
    pub fn load(cfg: &ExperimentConfig, levels: usize, quiet: bool) -> Result<Self> {
        let run = cfg.run();
        let cache = checked_cache(cfg, levels)?;
        let (matrix_path, detections_path) = if cfg.heldout.folds > 0 {
            let env = crate::cache::heldout::checked_heldout(&run, &cache, cfg.heldout.folds)?;
            (env.matrix(), env.detections())
        } else {
            let files = CacheFiles::new(&cache.dir);
            (files.matrix(), files.detections())
        };
        let matrix = MapMatrix::load(&matrix_path)?;
        let mut ds = load_dataset(cfg, quiet)?;
        use crate::dataset::split::{SplitList, limit_train, require_scenarios};
        limit_train(&mut ds.split, &ds.root, cfg.environment.train_scenarios, "environment.train_scenarios")?;
        // NOTE: an empty `train` would leave no scenario to learn on.
        let learn = "`aod astar-experts`, `aod train --stage dqn` and `--stage dccl`, and `aod ablate` learn";
        require_scenarios(&ds.split, &ds.root, &[SplitList::Train], learn)?;
        let data = WorldData::load(&ds, &cache, &matrix, &detections_path)?;
        let pos = |names: &[String]| -> Vec<usize> {
            cache.header.scenarios.iter().enumerate().filter(|(_, n)| names.contains(n)).map(|(k, _)| k).collect()
        };
        let (train, validation, test) = (pos(&ds.split.train), pos(&ds.split.val), pos(&ds.split.test));
        Ok(Self { ds, cache, data, train, validation, test, matrix })
    }

    /// The names of the scenarios at cache positions `positions`.
    pub fn names(&self, positions: &[usize]) -> Vec<String> {
        positions.iter().map(|&k| self.cache.header.scenarios[k].clone()).collect()
    }

    /// The matrix the experts plan over: every scenario's `cfg.environment.metric` per state
    /// (the environment's mAP matrix file itself for mAP@0.5).
    pub fn environment_matrix(&self, cfg: &ExperimentConfig) -> MapMatrix {
        if cfg.environment.metric == ImageMetric::Map50 {
            return self.matrix.clone();
        }
        let grid = &self.cache.header.grid;
        self.matrix_of(&self.data.world(grid, self.ds.categories.len()).image_metric(cfg.environment.metric))
    }

    /// A matrix file of `values`, one per cache record, with the environment matrix's split and
    /// checksums.
    pub fn matrix_of(&self, values: &[f64]) -> MapMatrix {
        let grid = &self.cache.header.grid;
        let n = grid.len();
        let flat = self
            .cache
            .header
            .scenarios
            .iter()
            .enumerate()
            .map(|(k, name)| (name.clone(), values[k * n..(k + 1) * n].to_vec()));
        MapMatrix {
            split: self.matrix.split.clone(),
            detector_checksum: self.matrix.detector_checksum.clone(),
            dataset_checksum: self.matrix.dataset_checksum.clone(),
            ..MapMatrix::from_flat(grid.clone(), flat.collect())
        }
    }

    /// The DQN stage's inputs over `table`, for a policy reading `policy`'s inputs.
    pub fn inputs<'a>(&'a self, table: &'a FeatureTable, policy: &crate::config::PolicyConfig) -> DqnInputs<'a> {
        let grid = &self.cache.header.grid;
        DqnInputs {
            table,
            grid,
            world: self.data.world(grid, self.ds.categories.len()),
            train: self.train.clone(),
            validation: self.validation.clone(),
            test: self.test.clone(),
            policy: policy.clone(),
            levels: &self.cache.header.levels,
        }
    }
}
