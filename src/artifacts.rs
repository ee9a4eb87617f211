//! The layout of a run folder (`runs/<exp>/`) and of a dataset folder: every path a stage
//! writes or reads, the one "finished" rule, and the one error for an input that is missing or
//! unfinished, which names the path and the command that makes it.
//!
//! **The finished rule.** A stage's output counts as made only when its marker exists, and the
//! marker is written last:
//! - a training folder (detector, policies): `metrics.json`. Training removes it before it
//!   writes anything else, so a killed run (whose checkpoint may be a start point, such as the
//!   behaviour-cloning weights a DQN run begins from) never passes for a finished one;
//! - the cache: its header `cache.json` (the folder is also built under a staging name);
//! - the held-out environment: `folds.json`; an ablation row: `row.json`;
//! - single files (`experts.json`, `eval/results.json`, `report/report.md`): written under a
//!   temporary name and renamed, so they exist only whole.
//!
//! Nothing here reads or writes a file's contents; the stages own their formats.

use std::path::{Path, PathBuf};

/// A dataset's COCO-style annotations.
pub const ANNOTATIONS_FILE: &str = "annotations.json";
/// A dataset's view grid.
pub const GRID_FILE: &str = "grid.json";
/// A dataset's train/test split.
pub const SPLIT_FILE: &str = "split.json";
/// The mAP matrix of a cache folder or of the held-out environment.
pub const MAP_MATRIX_FILE: &str = "map_matrix.json";
/// The detections (COCO results format) of a cache folder or of the held-out environment.
pub const DETECTIONS_FILE: &str = "detections.json";
/// The build statistics of a cache folder.
pub const CACHE_STATS_FILE: &str = "stats.json";
/// The header of a cache folder: written last, it marks the cache complete.
pub const CACHE_HEADER_FILE: &str = "cache.json";
/// The records of a cache folder.
pub const CACHE_FEATURES_FILE: &str = "features.npy";
/// The summary that marks the held-out environment complete.
pub const FOLDS_FILE: &str = "folds.json";
/// The marker of a finished training folder (and its final figures).
pub const METRICS_FILE: &str = "metrics.json";
/// The evaluation's results in the eval folder.
pub const RESULTS_FILE: &str = "results.json";
/// The logged episodes in the eval folder.
pub const EPISODES_FILE: &str = "episodes.json";
/// The MCAP recording `aod run` writes in the eval folder.
pub const EPISODES_MCAP_FILE: &str = "episodes.mcap";
/// The report's markdown file in the report folder.
pub const REPORT_FILE: &str = "report.md";
/// The report's figures folder.
pub const FIGURES_DIR: &str = "figures";
/// The ablation studies, in the paper's table order (IV, V, VI).
pub const STUDIES: [&str; 3] = ["hparams", "layers", "components"];

/// An input a stage needs that is not (completely) there.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ArtifactError {
    /// The file or folder does not exist.
    #[error("{} is missing: make it with `{make_with}`", path.display())]
    Missing {
        /// What was looked for.
        path: PathBuf,
        /// The command that makes it.
        make_with: String,
    },
    /// It exists but its finished marker does not: the stage that makes it was killed or is running.
    #[error(
        "{} is not finished ({} is missing: the stage that makes it was stopped before the end): make it again with `{make_with}`",
        path.display(),
        marker.display()
    )]
    Unfinished {
        /// The folder.
        path: PathBuf,
        /// Its missing marker.
        marker: PathBuf,
        /// The command that makes it.
        make_with: String,
    },
}

/// `Ok` when `path` exists, else [`ArtifactError::Missing`] naming `make_with`.
pub fn require(path: &Path, make_with: &str) -> Result<(), ArtifactError> {
    if path.exists() {
        Ok(())
    } else {
        Err(ArtifactError::Missing { path: path.to_path_buf(), make_with: make_with.into() })
    }
}

/// `Ok` when the folder `dir` holds `marker`; [`ArtifactError::Missing`] when `dir` does not
/// exist or holds nothing of the stage's (`any_of` lists files that show a started stage), else
/// [`ArtifactError::Unfinished`].
fn require_finished(dir: &Path, marker: &Path, started: &[PathBuf], make_with: &str) -> Result<(), ArtifactError> {
    if marker.exists() {
        return Ok(());
    }
    if dir.exists() && started.iter().any(|p| p.exists()) {
        return Err(ArtifactError::Unfinished {
            path: dir.to_path_buf(),
            marker: marker.to_path_buf(),
            make_with: make_with.into(),
        });
    }
    Err(ArtifactError::Missing { path: dir.to_path_buf(), make_with: make_with.into() })
}

/// A folder type: a struct holding the folder and one accessor per file in it.
macro_rules! folder {
    ($(#[$doc:meta])* $name:ident { $($(#[$fdoc:meta])* $file:ident => $path:expr,)* }) => {
        $(#[$doc])*
        #[derive(Debug, Clone, PartialEq)]
        pub struct $name {
            /// The folder.
            pub dir: PathBuf,
        }

        impl $name {
            /// The files under `dir`.
            pub fn new(dir: &Path) -> Self {
                Self { dir: dir.to_path_buf() }
            }
            $($(#[$fdoc])* pub fn $file(&self) -> PathBuf {
                self.dir.join($path)
            })*
        }
    };
}

folder! {
    /// A dataset folder: `images/`, `annotations.json`, `grid.json`, `split.json`.
    DatasetDir {
        /// `annotations.json`.
        annotations => ANNOTATIONS_FILE,
        /// `grid.json`.
        grid => GRID_FILE,
        /// `split.json`.
        split => SPLIT_FILE,
    }
}

impl DatasetDir {
    /// The three JSON files, in checksum order.
    pub fn json_files(&self) -> [PathBuf; 3] {
        [self.annotations(), self.grid(), self.split()]
    }
}

/// The command that makes a dataset.
pub const MAKE_DATASET: &str = "aod dataset generate";

folder! {
    /// A detector's training folder (`runs/<exp>/detector/`, or a held-out fold's).
    DetectorFiles {
        /// The deployed weights (burnpack): the moving average when `ema_decay` is on.
        weights => "model.bpk",
        /// The optimizer's own weights when `ema_decay` is on (what `--resume` continues from).
        live_weights => "live.bpk",
        /// Adam's state, for `--resume`.
        optimizer => "optimizer.bpk",
        /// Progress of the run, for `--resume`.
        state => "state.json",
        /// The per-step loss log.
        log => "train_log.csv",
        /// The resolved config the weights were trained with.
        config => "config.json",
        /// The class names, in class-index order.
        classes => "classes.json",
        /// What the weights were trained from ([`crate::provenance`]), written before `metrics.json`.
        made_from => "made_from.json",
        /// The training report and the test figures: written last, the finished marker.
        metrics => METRICS_FILE,
    }
}

impl DetectorFiles {
    /// `Ok` when the detector finished training and evaluation.
    pub fn require_finished(&self) -> Result<(), ArtifactError> {
        require_finished(&self.dir, &self.metrics(), &[self.weights(), self.state()], MAKE_DETECTOR)
    }
}

/// The command that trains the detector.
pub const MAKE_DETECTOR: &str = "aod train --stage detector";

folder! {
    /// A policy's training folder (`runs/<exp>/policy-<name>/`, or an ablation row's).
    PolicyFiles {
        /// The weights (burnpack).
        weights => "policy.bpk",
        /// Adam's state, for `--resume`.
        optimizer => "optimizer.bpk",
        /// Progress, for `--resume`: written last, the checkpoint's marker.
        state => "state.json",
        /// DQN and DCCL: the network being trained at the last checkpoint (`policy.bpk` is the best one).
        online => "online.bpk",
        /// DQN and DCCL: the target network at the last checkpoint.
        target => "target.bpk",
        /// DQN and DCCL: the replay buffer at the last checkpoint.
        replay => "replay.json",
        /// The per-step log.
        log => "train_log.csv",
        /// The resolved config.
        config => "config.json",
        /// What the weights were trained from ([`crate::provenance`]), written before `metrics.json`.
        made_from => "made_from.json",
        /// DCCL only: the benefit F of every image of its environment, as `map_matrix.json` holds M.
        benefit_matrix => "benefit_matrix.json",
        /// Per-epoch figures and the final report: written last, the finished marker.
        metrics => METRICS_FILE,
    }
}

impl PolicyFiles {
    /// Whether the policy finished training (its weights are the stage's result).
    pub fn is_finished(&self) -> bool {
        self.metrics().exists() && self.weights().exists()
    }
    /// `Ok` when the policy finished training; the error names `make_with`.
    pub fn require_finished(&self, make_with: &str) -> Result<(), ArtifactError> {
        if self.metrics().exists() {
            return require(&self.weights(), make_with);
        }
        require_finished(&self.dir, &self.metrics(), &[self.weights(), self.config()], make_with)
    }
}

/// The policies a run trains, in the order the tables list them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TrainedPolicy {
    /// The DCCL baseline (`--stage dccl`).
    Dccl,
    /// Behaviour cloning (`--stage bc`).
    Bc,
    /// Behaviour cloning + Double DQN (`--stage dqn`).
    Dqn,
}

impl TrainedPolicy {
    /// Every trained policy, in table order.
    pub const ALL: [TrainedPolicy; 3] = [TrainedPolicy::Dccl, TrainedPolicy::Bc, TrainedPolicy::Dqn];

    /// The name the evaluation and the tables use.
    pub fn name(self) -> &'static str {
        match self {
            TrainedPolicy::Dccl => "dccl",
            TrainedPolicy::Bc => "bc",
            TrainedPolicy::Dqn => "dqn",
        }
    }

    /// The policy of `name`, if it names one.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }

    /// The command that trains it.
    pub fn make_with(self) -> &'static str {
        match self {
            TrainedPolicy::Dccl => "aod train --stage dccl",
            TrainedPolicy::Bc => "aod train --stage bc",
            TrainedPolicy::Dqn => "aod train --stage dqn",
        }
    }
}

folder! {
    /// A cache folder (`runs/<exp>/cache/`, or one `aod eval --dataset` builds).
    CacheFiles {
        /// The header, written last.
        header => CACHE_HEADER_FILE,
        /// The records.
        features => CACHE_FEATURES_FILE,
        /// The detections.
        detections => DETECTIONS_FILE,
        /// The mAP matrix.
        matrix => MAP_MATRIX_FILE,
        /// The build statistics.
        stats => CACHE_STATS_FILE,
    }
}

/// The command that builds the cache.
pub const MAKE_CACHE: &str = "aod cache";

folder! {
    /// The held-out environment (`runs/<exp>/heldout/`).
    HeldoutFiles {
        /// The environment's mAP matrix.
        matrix => MAP_MATRIX_FILE,
        /// The environment's detections.
        detections => DETECTIONS_FILE,
        /// `folds.json`, written last.
        summary => FOLDS_FILE,
    }
}

impl HeldoutFiles {
    /// Fold `i`'s detector folder.
    pub fn fold(&self, i: usize) -> DetectorFiles {
        DetectorFiles::new(&self.dir.join(format!("fold-{i}")))
    }
}

/// The command that makes the held-out environment.
pub const MAKE_HELDOUT: &str = "aod train --stage folds";
/// The command that plans the experts.
pub const MAKE_EXPERTS: &str = "aod astar-experts";
/// The command that evaluates.
pub const MAKE_EVAL: &str = "aod eval";

folder! {
    /// An evaluation folder (`runs/<exp>/eval/`).
    EvalFiles {
        /// `results.json`, written last.
        results => RESULTS_FILE,
        /// `episodes.json`.
        episodes => EPISODES_FILE,
        /// The MCAP recording `aod run` asks for.
        mcap => EPISODES_MCAP_FILE,
    }
}

impl EvalFiles {
    /// The cache built for `aod eval --dataset` of the dataset named `name`.
    pub fn dataset_cache(&self, name: &str) -> CacheFiles {
        CacheFiles::new(&self.dir.join(format!("cache-{name}")))
    }
}

folder! {
    /// A report folder (`runs/<exp>/report/`).
    ReportFiles {
        /// `report.md`, written last.
        markdown => REPORT_FILE,
        /// The figures' folder.
        figures => FIGURES_DIR,
    }
}

folder! {
    /// An ablation study's folder (`runs/<exp>/ablate/<study>/`).
    StudyFiles {
        /// `table.json`, the table's data.
        table => "table.json",
        /// `table.md`, the table as markdown.
        markdown => "table.md",
    }
}

impl StudyFiles {
    /// Row `key`'s folder.
    pub fn row(&self, key: &str) -> PathBuf {
        self.dir.join("rows").join(key)
    }
    /// The policy row `key` trains (its DQN run).
    pub fn row_policy(&self, key: &str) -> PolicyFiles {
        PolicyFiles::new(&self.row(key).join("dqn"))
    }
    /// Row `key`'s `row.json`, written last.
    pub fn row_file(&self, key: &str) -> PathBuf {
        self.row(key).join("row.json")
    }
    /// The behaviour-cloning policy the rows of one setting share, by its fingerprint.
    pub fn shared_bc(&self, fingerprint: &str) -> PolicyFiles {
        PolicyFiles::new(&self.dir.join("rows").join(format!("bc-{fingerprint}")))
    }
}

/// The command that makes an ablation table.
pub fn make_study(study: &str) -> String {
    format!("aod ablate --study {study}")
}

/// A run folder, `<runs_dir>/<name>/`.
#[derive(Debug, Clone, PartialEq)]
pub struct RunDir {
    /// The folder.
    pub dir: PathBuf,
}

impl RunDir {
    /// The run folder `dir`.
    pub fn new(dir: &Path) -> Self {
        Self { dir: dir.to_path_buf() }
    }
    /// The effective config `aod run` hands its stages (seed and `--out` applied).
    pub fn config(&self) -> PathBuf {
        self.dir.join("config.json")
    }
    /// `aod run`'s stamps folder.
    pub fn stages(&self) -> PathBuf {
        self.dir.join("stages")
    }
    /// The stamp of a finished stage of `aod run`.
    pub fn stamp(&self, stage: &str) -> PathBuf {
        self.stages().join(format!("{stage}.json"))
    }
    /// The stamp of a started stage of `aod run`.
    pub fn started_stamp(&self, stage: &str) -> PathBuf {
        self.stages().join(format!("{stage}.started.json"))
    }
    /// The detector.
    pub fn detector(&self) -> DetectorFiles {
        DetectorFiles::new(&self.dir.join("detector"))
    }
    /// The cache.
    pub fn cache(&self) -> CacheFiles {
        CacheFiles::new(&self.dir.join("cache"))
    }
    /// The held-out environment.
    pub fn heldout(&self) -> HeldoutFiles {
        HeldoutFiles::new(&self.dir.join("heldout"))
    }
    /// The expert paths.
    pub fn experts(&self) -> PathBuf {
        self.dir.join("experts.json")
    }
    /// A trained policy's folder.
    pub fn policy(&self, p: TrainedPolicy) -> PolicyFiles {
        PolicyFiles::new(&self.dir.join(format!("policy-{}", p.name())))
    }
    /// The evaluation.
    pub fn eval(&self) -> EvalFiles {
        EvalFiles::new(&self.dir.join("eval"))
    }
    /// The report.
    pub fn report(&self) -> ReportFiles {
        ReportFiles::new(&self.dir.join("report"))
    }
    /// An ablation study.
    pub fn study(&self, study: &str) -> StudyFiles {
        StudyFiles::new(&self.dir.join("ablate").join(study))
    }
    /// `aod dataset preview`'s default output for `scenario`.
    pub fn preview(&self, scenario: &str) -> PathBuf {
        self.dir.join("preview").join(format!("{scenario}.png"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_run_layout_is_the_documented_one() {
        let run = RunDir::new(Path::new("runs/x"));
        assert_eq!(run.detector().weights(), Path::new("runs/x/detector/model.bpk"));
        assert_eq!(run.cache().matrix(), Path::new("runs/x/cache/map_matrix.json"));
        assert_eq!(run.heldout().fold(1).dir, Path::new("runs/x/heldout/fold-1"));
        assert_eq!(run.policy(TrainedPolicy::Dqn).weights(), Path::new("runs/x/policy-dqn/policy.bpk"));
        assert_eq!(run.eval().results(), Path::new("runs/x/eval/results.json"));
        assert_eq!(run.study("layers").row_file("levels-2"), Path::new("runs/x/ablate/layers/rows/levels-2/row.json"));
        assert_eq!(run.report().markdown(), Path::new("runs/x/report/report.md"));
        assert_eq!(TrainedPolicy::from_name("bc"), Some(TrainedPolicy::Bc));
        assert_eq!(TrainedPolicy::from_name("oracle"), None);
    }

    #[test]
    fn a_training_folder_without_its_marker_is_unfinished_and_names_the_command() {
        let root = tempfile::tempdir().unwrap();
        let files = PolicyFiles::new(&root.path().join("policy-dqn"));
        let err = files.require_finished("aod train --stage dqn").unwrap_err();
        assert!(matches!(err, ArtifactError::Missing { .. }), "{err}");
        assert!(err.to_string().contains("`aod train --stage dqn`"), "{err}");
        // A killed DQN run leaves its start weights: still not a finished policy.
        std::fs::create_dir_all(&files.dir).unwrap();
        std::fs::write(files.weights(), b"start").unwrap();
        assert!(!files.is_finished());
        let err = files.require_finished("aod train --stage dqn").unwrap_err();
        assert!(matches!(err, ArtifactError::Unfinished { .. }), "{err}");
        assert!(err.to_string().contains("metrics.json"), "{err}");
        std::fs::write(files.metrics(), b"{}").unwrap();
        assert!(files.is_finished());
        files.require_finished("aod train --stage dqn").unwrap();
    }
}
