//! The experiment config: one JSON file with every stage's settings. Unknown keys are an
//! error that names the key; `validate` checks values right after loading.

use crate::grid::ViewGrid;
use crate::world::Preset;
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Largest image the renderer makes, in rendered (supersampled) pixels: ~330 MB of buffers.
pub const MAX_RENDERED_PIXELS: u64 = 1 << 24;

/// A config value outside what the code accepts.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("config field `{field}` = {value}: expected {expected}")]
pub struct ConfigError {
    /// Dotted path of the field.
    pub field: String,
    /// The value found, as text.
    pub value: String,
    /// What was expected.
    pub expected: String,
}

impl ConfigError {
    fn new(field: &str, value: impl std::fmt::Display, expected: &str) -> Self {
        Self { field: field.into(), value: value.to_string(), expected: expected.into() }
    }
}

/// The whole experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExperimentConfig {
    /// Experiment name: outputs of the run go to `<runs_dir>/<name>/`.
    pub name: String,
    /// Master seed; every stage derives its own seeds from it.
    pub seed: u64,
    /// Folder that holds the run folders.
    pub runs_dir: PathBuf,
    /// The dataset: where it lives and, for the built-in benchmark, how it is made.
    pub dataset: DatasetConfig,
    /// The detector (its head, `detector.head`) and its training.
    pub detector: DetectorConfig,
    /// The feature cache and mAP matrix (`aod cache`).
    pub cache: CacheConfig,
    /// The held-out detectors the policies' environment comes from on the training scenarios
    /// (`aod train --stage folds`).
    pub heldout: HeldoutConfig,
    /// How the policies' training environment scores an image.
    pub environment: EnvironmentConfig,
    /// The policy network.
    pub policy: PolicyConfig,
    /// Behaviour cloning on the A-star experts (`aod train --stage bc`).
    pub bc: BcConfig,
    /// Double DQN fine-tuning (`aod train --stage dqn`).
    pub dqn: DqnConfig,
    /// DCCL, the paper's baseline (`aod train --stage dccl`).
    pub dccl: DcclConfig,
    /// Budgets of the ablation studies (`aod ablate`).
    pub ablate: AblateConfig,
    /// Which evaluated episodes are logged (`episodes.json`) and recorded for Foxglove.
    pub record: RecordConfig,
    /// The evaluation's timing of the deployed loop (`aod eval`).
    pub eval: EvalConfig,
}

/// What `aod eval` (and `aod run`'s eval stage) times besides the protocol's figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvalConfig {
    /// Episodes of the deployed loop (detector on the live image, then the policy) timed per
    /// trained policy and thread count, for Table III (`aod eval --speed-episodes`; 0: none).
    pub speed_episodes: usize,
}

impl Default for EvalConfig {
    fn default() -> Self {
        Self { speed_episodes: 16 }
    }
}

/// Which evaluated episodes `aod eval` logs and records (`aod run` records its eval's into
/// `runs/<exp>/eval/episodes.mcap`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecordConfig {
    /// Episodes logged per evaluated scenario and policy (`aod eval --record-episodes`).
    pub episodes_per_scenario: usize,
    /// Which of a scenario's episodes (one per start state) are logged.
    pub choose: RecordChoice,
    /// The policy whose episodes go into the MCAP file (`aod eval --record-policy`); null, the
    /// default: dqn if evaluated, else the last policy evaluated.
    pub policy: Option<String>,
}

impl Default for RecordConfig {
    fn default() -> Self {
        Self { episodes_per_scenario: 2, choose: RecordChoice::LargestGain, policy: None }
    }
}

/// Every policy `aod eval` knows, in its table order: what `record.policy` may name (the
/// evaluation's own list, `eval::stage`, is tested to be this one).
pub const POLICY_NAMES: [&str; 9] =
    ["original", "random", "best-fixed-view", "best-fixed-sequence", "greedy", "oracle", "dccl", "bc", "dqn"];

/// How `record.choose` picks a scenario's logged episodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RecordChoice {
    /// Largest mAP@0.5 gain of the final image over the start image first (ties: the lower
    /// start state): the episodes where the policy did most, to look at.
    LargestGain,
    /// Starts spread evenly over the grid: what the policy typically does.
    Spread,
}

/// FPN levels of the detector (P3 to P7): the most a cache or a policy can read.
pub const FPN_LEVELS: usize = 5;

/// The detection head on the shared backbone and FPN (Table II's detectors).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum DetectorHead {
    /// FCOS (Tian et al. 2019): a box per location, centre sampling in regression ranges,
    /// focal + GIoU + centerness losses.
    #[default]
    Fcos,
    /// RetinaNet (Lin et al. 2017): 9 anchors per location, IoU assignment, focal + L1 on offsets.
    Retinanet,
    /// ATSS (Zhang et al. 2020): FCOS's head with adaptive training sample selection.
    Atss,
    /// CenterNet (Zhou et al. 2019): a class heatmap of box centres at stride 4, with sizes and offsets.
    Centernet,
    /// Faster R-CNN (Ren et al. 2015) with FPN: an RPN's proposals, RoIAlign and a box head.
    #[serde(rename = "faster-rcnn")]
    #[value(name = "faster-rcnn")]
    FasterRcnn,
}

impl DetectorHead {
    /// Every head, in Table II's order of ours.
    pub const ALL: [DetectorHead; 5] = [Self::Fcos, Self::Retinanet, Self::Atss, Self::Centernet, Self::FasterRcnn];

    /// The config spelling (`fcos`, `retinanet`, `atss`, `centernet`, `faster-rcnn`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Fcos => "fcos",
            Self::Retinanet => "retinanet",
            Self::Atss => "atss",
            Self::Centernet => "centernet",
            Self::FasterRcnn => "faster-rcnn",
        }
    }

    /// The name as Table II prints it.
    pub fn display_name(self) -> &'static str {
        match self {
            Self::Fcos => "FCOS",
            Self::Retinanet => "RetinaNet",
            Self::Atss => "ATSS",
            Self::Centernet => "CenterNet",
            Self::FasterRcnn => "Faster R-CNN",
        }
    }
}

/// How the GIoU loss weighs the foreground locations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BoxLossWeighting {
    /// Every location counts 1; the sum is divided by the number of foreground locations
    /// (torchvision's FCOS).
    Uniform,
    /// Every location counts its centerness target; the sum is divided by the sum of those
    /// targets (MMDetection's `FCOSHead`): locations near a box's centre count more, those at
    /// its edge, whose distances are the most lopsided, less.
    Centerness,
}

impl ExperimentConfig {
    /// This config with master seed `seed`. A seed other than the config's own names its run
    /// `<name>-seed<seed>` (so `runs/<name>-seed<seed>/`): a run of another seed never reuses or
    /// overwrites the config's run folder. The dataset is not the master seed's: it stays the one
    /// `dataset.seed` makes.
    pub fn with_seed(mut self, seed: u64) -> Self {
        if seed != self.seed {
            self.name = format!("{}-seed{seed}", self.name);
            self.seed = seed;
        }
        self
    }

    /// The run folder's layout (`<runs_dir>/<name>/`).
    pub fn run(&self) -> crate::artifacts::RunDir {
        crate::artifacts::RunDir::new(&self.run_dir())
    }
}

/// Double DQN (Section III-E, Eqs. 4 to 6): L2 = L_RL + L_P, starting from behaviour cloning.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DqnConfig {
    /// Gradient updates (the paper's "training steps": 150,000).
    pub updates: usize,
    /// Train the encoder too (the paper's L2 through the encoder), or only the heads on
    /// embeddings computed once with the BC encoder (far cheaper per update).
    pub finetune_encoder: bool,
    /// Episodes stepped together; one update follows each joint step.
    pub n_envs: usize,
    /// Transitions per update.
    pub batch_size: usize,
    /// Discount factor gamma.
    pub gamma: f64,
    /// Adam learning rate.
    pub learning_rate: f64,
    /// Adam weight decay (L2 added to the gradient).
    pub weight_decay: f64,
    /// Updates between target-network refreshes.
    pub target_every_steps: usize,
    /// Transitions the replay buffer holds.
    pub replay_capacity: usize,
    /// Transitions collected before the first update.
    pub learning_starts: usize,
    /// Exploration rate at the start.
    pub epsilon_start: f64,
    /// Exploration rate at the end of the decay.
    pub epsilon_end: f64,
    /// Share of the updates over which epsilon decays linearly.
    pub epsilon_decay_fraction: f64,
    /// Penalty alpha of Eq. 5 for an action opposite to the previous one.
    pub alpha: f64,
    /// The step cap T of an episode (the evaluation's max steps).
    pub max_steps: usize,
    /// Updates between validation evaluations (the best one is kept).
    pub eval_every_steps: usize,
    /// What Eq. 5's terminal term compares the final image's m_T with.
    pub stop_baseline: StopBaseline,
    /// `running` only: the moving average's start value (DCCL's code: 0.5).
    pub stop_mean_start: f64,
    /// `running` only: the weight of each new m_t in the moving average (DCCL's code: 1e-4, i.e.
    /// `mu <- 0.9999 mu + 0.0001 m_t` at every training step).
    pub stop_mean_rate: f64,
    /// What the step cap T is to the learner: a true terminal, or a time limit that bootstraps.
    pub step_cap: StepCap,
}

/// Eq. 5's terminal reward is +2 when `m_T >= b` and -3 otherwise; `b` is this baseline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopBaseline {
    /// DCCL's code: a moving average of m_t over all training steps (`stop_mean_start`,
    /// `stop_mean_rate`), which the paper takes its reward from.
    Running,
    /// The mean of m_0..m_T over the episode, m_T included: an immediate `stop` always earns +2.
    Episode,
    /// The mean of m_0..m_{T-1}, the images before the final one (an immediate `stop` compares
    /// m_0 with itself: +2).
    EpisodeBeforeStop,
}

impl StopBaseline {
    /// Its name in the config.
    pub fn label(self) -> &'static str {
        match self {
            Self::Running => "running",
            Self::Episode => "episode",
            Self::EpisodeBeforeStop => "episode_before_stop",
        }
    }
}

/// What an episode cut at the step cap is to the Q-learning target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StepCap {
    /// A true terminal: the target is the reward alone, though the state tells the policy
    /// nothing of the steps left.
    Terminal,
    /// A time limit: the episode ends, but the target bootstraps from the state it reached, as
    /// for any non-final step (the terminal reward of Eq. 5 still applies only to `stop`).
    TimeLimit,
}

impl Default for DqnConfig {
    fn default() -> Self {
        Self {
            updates: 150_000,
            finetune_encoder: false,
            n_envs: 16,
            batch_size: 16,
            gamma: 0.98,
            learning_rate: 1e-3,
            weight_decay: 0.01,
            target_every_steps: 1000,
            replay_capacity: 100_000,
            learning_starts: 1000,
            epsilon_start: 0.1,
            epsilon_end: 0.01,
            epsilon_decay_fraction: 0.5,
            alpha: 0.5,
            max_steps: 10,
            eval_every_steps: 5000,
            stop_baseline: StopBaseline::Episode,
            stop_mean_start: 0.5,
            stop_mean_rate: 1e-4,
            step_cap: StepCap::Terminal,
        }
    }
}

/// The policy network (Section III-C).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PolicyConfig {
    /// FPN levels the encoder reads, shallowest first: 1 = P3 (the paper's choice), up to 5,
    /// each through an encoder branch of its own. The cache must hold at least as many.
    pub feature_levels: usize,
    /// How a level deeper than P3 enters its branch ([`DeeperLevels`]): at its own size (the
    /// default) or resized to P3's.
    pub deeper_levels: DeeperLevels,
    /// Feed D_t (the detector's boxes) to the policy; off, the input is zeros.
    pub boxes_input: bool,
    /// Feed C_t (the camera state one-hot) to the policy; off, the input is zeros.
    pub camera_input: bool,
    /// Let C_t say the camera's longitude (on, the paper's). Off, C_t is the one-hot of the
    /// camera's latitude and distance at the first longitude, whatever the camera's is: the
    /// limit of augmenting by every longitude rotation of the scene, each equally likely, so
    /// that where around the target to go must be read from F_t and D_t, not learnt as the
    /// training scenes' best side.
    pub camera_longitude: bool,
}

impl Default for PolicyConfig {
    fn default() -> Self {
        Self {
            feature_levels: 1,
            deeper_levels: DeeperLevels::OwnSize,
            boxes_input: true,
            camera_input: true,
            camera_longitude: true,
        }
    }
}

/// How the policy's encoder reads an FPN level deeper than P3 (`policy.deeper_levels`; one
/// level reads P3 alone either way).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DeeperLevels {
    /// At its own size: its branch skips the max-pools that would take it below the size P3's
    /// branch ends at (P4 pools once, P5 and deeper never), so a deeper level costs less than
    /// P3's branch, not as much.
    OwnSize,
    /// Resized to P3's size by nearest neighbour, every branch pooling twice: each level costs a
    /// whole P3 branch (the layout of the first layers ablations).
    Resized,
}

/// DCCL, the paper's baseline (`aod train --stage dccl`), as its authors' code builds it
/// (`env/drl_env_vs.py`, `tools/train_dqn_vs.py`; see [`crate::train::dccl`]): its benefit,
/// reward, state and network, trained by Double DQN end to end from a fresh network. The
/// defaults are its code's (each field says its value there) except four, set for the default
/// benchmark's budget (README, "DCCL"): `steps` (the wall time of our method's training),
/// `target_every_steps` (scaled with it), `epsilon_*` (from 1.0, uniform over the valid actions, down to the code's 0.1 over the warm-up) and
/// `eval_every_steps`. `configs/dccl-full.json` has the code's values throughout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DcclConfig {
    /// FPN levels it reads, one tower each (DCCL: all five). The cache must hold them.
    pub feature_levels: usize,
    /// Environment steps; one update per step after the warm-up (DCCL: 130,000).
    pub steps: usize,
    /// Steps that only fill the replay buffer before the first update (DCCL: 5,000).
    pub warmup_steps: usize,
    /// Transitions per update (DCCL: 24).
    pub batch_size: usize,
    /// Transitions the replay buffer holds (DCCL: 20,000).
    pub replay_capacity: usize,
    /// Steps between hard target-network updates (DCCL: 5,000).
    pub target_every_steps: usize,
    /// Discount factor (DCCL: 0.99).
    pub gamma: f64,
    /// Adam's learning rate (DCCL: 0.001; no weight decay).
    pub learning_rate: f64,
    /// Epsilon of the epsilon-greedy choice at step 0.
    pub epsilon_start: f64,
    /// Epsilon after the decay (DCCL: 0.1 throughout).
    pub epsilon_end: f64,
    /// Steps over which epsilon falls linearly from `epsilon_start` to `epsilon_end`.
    pub epsilon_decay_steps: usize,
    /// Actions after which a training episode ends (DCCL: 5; at test the evaluation's cap, 10).
    pub episode_steps: usize,
    /// Detections at or above this confidence are the benefit's predictions (DCCL: 0.5).
    pub score_threshold: f64,
    /// The running mean mu of the benefit starts here (DCCL: 0.5).
    pub mu_start: f64,
    /// mu <- (1 - rate) mu + rate F at every reset and move (DCCL: 0.0001).
    pub mu_rate: f64,
    /// Steps between validation evaluations (the best checkpoint is kept, as for DQN; DCCL
    /// saved a checkpoint every 5,000 steps and kept its last).
    pub eval_every_steps: usize,
}

impl Default for DcclConfig {
    fn default() -> Self {
        Self {
            feature_levels: 5,
            steps: 9_000,
            warmup_steps: 5_000,
            batch_size: 24,
            replay_capacity: 20_000,
            target_every_steps: 200,
            gamma: 0.99,
            learning_rate: 1e-3,
            epsilon_start: 1.0,
            epsilon_end: 0.1,
            epsilon_decay_steps: 5_000,
            episode_steps: 5,
            score_threshold: 0.5,
            mu_start: 0.5,
            mu_rate: 1e-4,
            eval_every_steps: 1_000,
        }
    }
}

/// Budgets of `aod ablate`: every row trains its own policy, smaller than the main run's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AblateConfig {
    /// Behaviour-cloning epochs of a row that clones.
    pub bc_epochs: usize,
    /// DQN updates of a row.
    pub dqn_updates: usize,
    /// DQN updates of a row that fine-tunes the encoder (each costs far more).
    pub finetune_updates: usize,
    /// The discount factors of `--study hparams` (the paper's Table IV: 0.97, 0.98, 0.99).
    pub gammas: Vec<f64>,
    /// The learning rates of `--study hparams` (Table IV: 0.01 to 0.0001).
    pub learning_rates: Vec<f64>,
}

impl Default for AblateConfig {
    fn default() -> Self {
        Self {
            bc_epochs: 1,
            dqn_updates: 30_000,
            finetune_updates: 1_000,
            gammas: vec![0.97, 0.98, 0.99],
            learning_rates: vec![0.01, 0.005, 0.001, 0.0005, 0.0001],
        }
    }
}

/// Behaviour cloning (Section III-D, Eqs. 1 to 3): L1 = L_BC + L_P.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BcConfig {
    /// Passes over the training scenarios' expert steps.
    pub epochs: usize,
    /// Expert steps per epoch: the first N of each epoch's shuffle (null, the default: all of
    /// them). `aod study scenes` sets it to the smallest training set's count, so that every
    /// size trains on as many samples.
    pub epoch_samples: Option<usize>,
    /// Expert steps per optimizer step.
    pub batch_size: usize,
    /// Adam learning rate.
    pub learning_rate: f64,
    /// Adam weight decay (L2 added to the gradient).
    pub weight_decay: f64,
    /// Probability that a training sample is mirrored left to right (drawn per sample and
    /// epoch, seeded): F_t and F_{t+1} flipped along their width, D_t's box centres x -> 1 - x,
    /// and `left` and `right` swapped in the expert's action and in HA_t (the mirrored world's
    /// expert goes the other way round). A sample whose swapped action the grid does not allow
    /// there (a longitude edge of a grid that does not wrap) is never mirrored. 0: the paper's.
    pub hflip_probability: f64,
}

impl Default for BcConfig {
    fn default() -> Self {
        Self {
            epochs: 3,
            epoch_samples: None,
            batch_size: 16,
            learning_rate: 1e-3,
            weight_decay: 0.01,
            hflip_probability: 0.0,
        }
    }
}

/// What `aod cache` stores.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CacheConfig {
    /// FPN levels kept per image, shallowest first: 1 = P3 only (the paper's policy), up to 5
    /// (P3 to P7, which DCCL and the layers ablation read).
    pub levels: usize,
    /// Images per detector forward pass.
    pub batch_size: usize,
}

/// Where the training scenarios' detections and mAP matrix, which the experts, behaviour
/// cloning, DQN and DCCL learn from, come from.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HeldoutConfig {
    /// k >= 2: the training scenarios are dealt into k folds and k more detectors trained, each
    /// without one fold, which it then detects on, so every training scenario's M comes from a
    /// detector that never saw it. 0 (the default): from the main detector, which trained on
    /// them (its M saturates there). Chosen on the val scenarios: with 2 folds DQN's best val
    /// mAP@0.5 fell from 0.8125 to 0.726 and DCCL's from 0.728 to 0.696 (the fold detectors,
    /// on 5 or 6 scenarios, are much weaker than the main one).
    pub folds: usize,
}

/// How the environment the policies learn in scores an image: the matrix the A-star experts
/// plan over, Eq. 5's m_t, and the validation mAP that picks the DQN checkpoints. The
/// evaluation, its oracle and the mAP matrix file stay at mAP@0.5.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EnvironmentConfig {
    /// `map50_to95` (the default): mAP averaged over IoU 0.50:0.95, which still ranks the
    /// training scenarios' views where the main detector's mAP@0.5 is saturated at 1.0;
    /// `map50`: the mAP matrix M itself.
    pub metric: crate::metrics::ImageMetric,
    /// Learn on only the first N scenarios of `split.json`'s `train` list, in its order (null,
    /// the default: all of them): the experts behaviour cloning imitates, DQN's and DCCL's
    /// episodes, the held-out folds and the blind controls' choice. What `aod study scenes`
    /// varies; the detector has its own (`detector.train_scenarios`).
    pub train_scenarios: Option<usize>,
}

impl Default for EnvironmentConfig {
    fn default() -> Self {
        Self { metric: crate::metrics::ImageMetric::Map50To95, train_scenarios: None }
    }
}

impl Default for CacheConfig {
    fn default() -> Self {
        Self { levels: 5, batch_size: 8 }
    }
}

impl Default for ExperimentConfig {
    fn default() -> Self {
        Self {
            name: "default".into(),
            seed: 0,
            runs_dir: PathBuf::from("runs"),
            dataset: DatasetConfig::default(),
            detector: DetectorConfig::default(),
            cache: CacheConfig::default(),
            heldout: HeldoutConfig::default(),
            environment: EnvironmentConfig::default(),
            policy: PolicyConfig::default(),
            bc: BcConfig::default(),
            dqn: DqnConfig::default(),
            dccl: DcclConfig::default(),
            ablate: AblateConfig::default(),
            record: RecordConfig::default(),
            eval: EvalConfig::default(),
        }
    }
}

/// Where the dataset lives and how `aod dataset generate` makes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DatasetConfig {
    /// Dataset folder, read by every stage and written by `aod dataset generate`.
    pub dir: PathBuf,
    /// Built-in world preset used by `aod dataset generate`.
    pub preset: Preset,
    /// The generator's seed (worlds, render noise, split): the benchmark's identity. Apart from
    /// the master `seed`, so that `aod --seed S run` trains anew on the same dataset; `aod
    /// dataset generate --seed S` sets this one.
    pub seed: u64,
    /// Scenarios of each kind (urban, town, rural) in the train/test split; the paper's
    /// CARLA-AOD has 6 of each.
    pub scenarios_per_kind: usize,
    /// Validation scenarios of each kind, rendered after the split's (`split.json`'s `val`):
    /// nothing trains on them; checkpoints and defaults are chosen on them. The paper has none.
    pub val_scenarios_per_kind: usize,
    /// Share of scenarios in the training split (the paper: 3:2, i.e. 0.6), stratified by kind.
    pub train_fraction: f64,
    /// More training scenarios of each kind, rendered after the validation ones (numbered on
    /// from them) and listed in `split.json`'s `train` after the split's own, kinds taking
    /// turns: the larger benchmark (`configs/large.json`). The split's and the validation
    /// scenarios stay byte for byte as without them.
    pub extra_train_scenarios_per_kind: usize,
    /// The view grid the camera moves on.
    pub grid: ViewGrid,
    /// The renderer's settings.
    pub render: RenderConfig,
}

impl Default for DatasetConfig {
    fn default() -> Self {
        Self {
            dir: PathBuf::from("datasets/carla-aod-synth"),
            preset: Preset::CarlaAod,
            seed: 0,
            scenarios_per_kind: 6,
            val_scenarios_per_kind: 1,
            extra_train_scenarios_per_kind: 0,
            train_fraction: 0.6,
            grid: ViewGrid::carla_aod(),
            render: RenderConfig::default(),
        }
    }
}

/// The software renderer's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RenderConfig {
    /// Image width in pixels (a multiple of 32, for a 5-level FPN).
    pub width: u32,
    /// Image height in pixels (a multiple of 32).
    pub height: u32,
    /// Horizontal field of view in degrees (48: a car is ~10 px long at 80 m at 160 px width).
    pub hfov_deg: f64,
    /// Supersampling factor per axis (anti-aliasing and finer visibility counts).
    pub supersample: u32,
    /// Standard deviation of the Gaussian sensor noise, in 8-bit grey levels.
    pub noise_sigma: f64,
    /// Side of the square sun shadow map in texels.
    pub shadow_map_size: u32,
}

impl Default for RenderConfig {
    fn default() -> Self {
        Self { width: 160, height: 128, hfov_deg: 48.0, supersample: 2, noise_sigma: 2.0, shadow_map_size: 1024 }
    }
}

/// The detector (Section III-A: the frozen base model) and its training.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DetectorConfig {
    /// The detection head: `fcos` (the default), `retinanet`, `atss`, `centernet` or `faster-rcnn`. The
    /// backbone and FPN are the same for all, so P3 (what the policy reads) and P3 to P7
    /// (what DCCL reads) mean the same whatever the head.
    pub head: DetectorHead,
    /// Backbone channels: [stem (stride 2), stride 4, stride 8, stride 16, stride 32].
    pub backbone_channels: [usize; 5],
    /// Channels of every FPN level (P3 to P7) and of the head.
    pub fpn_channels: usize,
    /// 3x3 conv + GroupNorm + ReLU layers in each head tower.
    pub head_convs: usize,
    /// GroupNorm groups in the head (must divide `fpn_channels`).
    pub group_norm_groups: usize,
    /// Learn on only the first N scenarios of `split.json`'s `train` list, in its order (null,
    /// the default: all of them): `configs/large.json` keeps the detector on the paper-sized
    /// training set while the policies learn on more.
    pub train_scenarios: Option<usize>,
    /// Training epochs over the training scenarios' images.
    pub epochs: usize,
    /// Images per training step.
    pub batch_size: usize,
    /// Adam learning rate at the end of the warm-up.
    pub learning_rate: f64,
    /// Optimizer steps of linear learning-rate warm-up.
    pub warmup_steps: usize,
    /// The learning rate decays along a cosine to this fraction of `learning_rate` at the last step.
    pub final_lr_fraction: f64,
    /// Adam weight decay (L2 added to the gradient, as PyTorch's Adam).
    pub weight_decay: f64,
    /// Gradient clipping by norm, per parameter tensor as burn clips (0 = off).
    pub grad_clip_norm: f64,
    /// Probability of a horizontal flip per training image.
    pub hflip_probability: f64,
    /// Amplitude of the photometric jitter (brightness, contrast, saturation), as a fraction.
    pub photometric_jitter: f64,
    /// Probability of permuting a training image's colour channels (vehicle colour is no class cue).
    pub channel_shuffle_probability: f64,
    /// Random zoom: each training image is scaled by a factor in [1 / (1 + j), 1 + j] and
    /// cropped or padded back to its size (0 = off).
    pub scale_jitter: f64,
    /// Focal loss alpha.
    pub focal_alpha: f64,
    /// Focal loss gamma.
    pub focal_gamma: f64,
    /// Centre-sampling radius in strides.
    pub center_sampling_radius: f64,
    /// How the GIoU loss weighs foreground locations: `uniform` (torchvision's FCOS: each
    /// counts 1, divided by their number; the default, chosen on the val scenarios: val mAP@0.5
    /// 0.602 against 0.584) or `centerness` (MMDetection's: each counts its centerness target,
    /// divided by their sum).
    pub box_loss_weighting: BoxLossWeighting,
    /// Decay of a moving average of the weights, kept during training and deployed instead of
    /// the last weights (as YOLOv5 and timm do); 0 = off. On the default benchmark 0.999 lost
    /// 0.004 to 0.008 test mAP@0.5, so it is off.
    pub ema_decay: f64,
    /// Multiplies the per-level regression ranges (FCOS's, scaled to the image's shorter side):
    /// 2 sends boxes twice as large to each level, so more small objects land on the finer levels.
    pub regression_range_scale: f64,
    /// Score threshold at inference (FCOS and MMDetection's 0.05).
    pub score_threshold: f64,
    /// Candidates kept per level before NMS.
    pub top_k_per_level: usize,
    /// IoU of class-wise NMS.
    pub nms_iou: f64,
    /// Detections kept per image.
    pub max_detections: usize,
    /// Faster R-CNN only: the RPN's proposals kept per image at test, after their NMS
    /// (MMDetection's `test_cfg.rpn.max_per_img` 1000; the default 300 is the original
    /// paper's). Fewer proposals make the box head cheaper and can lose recall. An inference
    /// setting, as the four above: changing it re-evaluates the trained detector, no retraining.
    pub test_proposals: usize,
    /// burn backend.
    pub backend: crate::backend::BackendKind,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        Self {
            head: DetectorHead::Fcos,
            backbone_channels: [16, 32, 64, 96, 128],
            fpn_channels: 64,
            head_convs: 2,
            group_norm_groups: 8,
            train_scenarios: None,
            epochs: 20,
            batch_size: 8,
            learning_rate: 1e-3,
            warmup_steps: 100,
            final_lr_fraction: 0.05,
            weight_decay: 1e-4,
            grad_clip_norm: 10.0,
            hflip_probability: 0.5,
            photometric_jitter: 0.2,
            scale_jitter: 0.25,
            channel_shuffle_probability: 0.5,
            focal_alpha: 0.25,
            focal_gamma: 2.0,
            center_sampling_radius: 1.5,
            box_loss_weighting: BoxLossWeighting::Uniform,
            ema_decay: 0.0,
            regression_range_scale: 2.0,
            score_threshold: 0.05,
            top_k_per_level: 1000,
            nms_iou: 0.6,
            max_detections: 100,
            test_proposals: 300,
            backend: crate::backend::BackendKind::Flex,
        }
    }
}

/// Sets the setting at the dotted `key` of `value` to `new`; an error names the first part of
/// the key that is not a setting, and the settings there are.
fn set_path(value: &mut serde_json::Value, key: &str, new: serde_json::Value) -> Result<()> {
    let mut at = value;
    let mut walked = String::new();
    for part in key.split('.') {
        let here = if walked.is_empty() { "the config".to_string() } else { format!("`{walked}`") };
        let serde_json::Value::Object(map) = at else {
            anyhow::bail!("{here} is a setting, not a section: `{key}` does not exist");
        };
        if !map.contains_key(part) {
            let known: Vec<&str> = map.keys().map(String::as_str).collect();
            anyhow::bail!("unknown key `{part}` in {here} (its keys: {})", known.join(", "));
        }
        walked = if walked.is_empty() { part.to_string() } else { format!("{walked}.{part}") };
        at = map.get_mut(part).expect("checked above");
    }
    *at = new;
    Ok(())
}

impl ExperimentConfig {
    /// Reads and validates a config file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading config {}", path.display()))?;
        let cfg = Self::from_json(&text).with_context(|| format!("in config {}", path.display()))?;
        Ok(cfg)
    }

    /// Parses and validates a config from JSON text; errors name the offending key. The text
    /// must be one JSON object (an array would otherwise be read field by field, in order).
    pub fn from_json(text: &str) -> Result<Self> {
        let value: serde_json::Value = serde_json::from_str(text).map_err(|e| {
            let hint = if e.is_syntax() { crate::fsutil::non_finite_hint(text.as_bytes()) } else { String::new() };
            anyhow::anyhow!("invalid JSON: {e}{hint}")
        })?;
        if !value.is_object() {
            let found = match value {
                serde_json::Value::Array(_) => "an array",
                serde_json::Value::String(_) => "a string",
                serde_json::Value::Number(_) => "a number",
                serde_json::Value::Bool(_) => "a boolean",
                _ => "null",
            };
            anyhow::bail!("expected a JSON object of settings (`{{\"name\": ..., \"dqn\": {{...}}}}`), found {found}");
        }
        let de = &mut serde_json::Deserializer::from_str(text);
        let cfg: Self = serde_path_to_error::deserialize(de).map_err(|e| {
            let path = e.path().to_string();
            let inner = e.into_inner();
            let hint = if inner.is_syntax() { crate::fsutil::non_finite_hint(text.as_bytes()) } else { String::new() };
            anyhow::anyhow!("at `{path}`: {inner}{hint}")
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// This config with `--set KEY.PATH=VALUE` overrides applied in order, as MMDetection's
    /// `--cfg-options` does: each key is a dotted path to a setting that exists (every setting
    /// does, spelt in the file or not), each value JSON (`5000`, `true`, `null`, `[1, 2]`,
    /// `"x"`) or, when it does not parse as JSON, a string. The result is checked as a file
    /// is: a wrong type or a bad value names its key.
    pub fn with_overrides(&self, sets: &[String]) -> Result<Self> {
        if sets.is_empty() {
            return Ok(self.clone());
        }
        let mut value = serde_json::to_value(self).context("the config as JSON")?;
        for set in sets {
            let (key, raw) = set
                .split_once('=')
                .with_context(|| format!("--set {set}: expected KEY.PATH=VALUE, for example --set dqn.updates=5000"))?;
            let new = serde_json::from_str(raw).unwrap_or_else(|_| serde_json::Value::String(raw.to_string()));
            set_path(&mut value, key.trim(), new).with_context(|| format!("--set {set}"))?;
        }
        let text = serde_json::to_string(&value).context("the config as JSON")?;
        Self::from_json(&text).with_context(|| format!("after --set {}", sets.join(" --set ")))
    }

    /// The run folder `<runs_dir>/<name>`.
    pub fn run_dir(&self) -> PathBuf {
        self.runs_dir.join(&self.name)
    }

    /// Checks every value the code relies on, section by section; the first bad value is
    /// reported.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_name("name", &self.name)?;
        self.dataset.validate()?;
        self.cache.validate()?;
        self.policy.validate()?;
        self.dccl.validate()?;
        self.ablate.validate()?;
        self.bc.validate()?;
        self.dqn.validate()?;
        // The ablation rows train with the `dqn` section's replay settings.
        self.dqn.check_learns("ablate.dqn_updates", self.ablate.dqn_updates)?;
        self.dqn.check_learns("ablate.finetune_updates", self.ablate.finetune_updates)?;
        self.heldout.validate()?;
        if let Some(n) = self.environment.train_scenarios {
            at_least_one("environment.train_scenarios", n)?;
        }
        // Checked here, so that `aod run` does not find out at its eval stage, hours in.
        if let Some(p) = &self.record.policy
            && !POLICY_NAMES.contains(&p.as_str())
        {
            return Err(ConfigError::new("record.policy", p, &format!("null or one of {}", POLICY_NAMES.join(", "))));
        }
        self.detector.validate()
    }
}

/// `name` must be usable as one folder name: `<runs_dir>/<name>` stays inside `runs_dir`.
pub fn check_name(field: &str, name: &str) -> Result<(), ConfigError> {
    if name.is_empty() || name == "." || name == ".." || name.contains(['/', '\\', '\0']) {
        return Err(ConfigError::new(
            field,
            format!("{name:?}"),
            "a non-empty folder name without path separators, not `.` or `..`",
        ));
    }
    Ok(())
}

/// `v` must be at least 1.
fn at_least_one(field: &str, v: usize) -> Result<(), ConfigError> {
    if v == 0 {
        return Err(ConfigError::new(field, v, "at least 1"));
    }
    Ok(())
}

/// `v` must be a finite number above 0.
fn positive(field: &str, v: f64) -> Result<(), ConfigError> {
    if !(v.is_finite() && v > 0.0) {
        return Err(ConfigError::new(field, v, "a positive number"));
    }
    Ok(())
}

/// `v` must be a finite number at or above 0.
fn non_negative(field: &str, v: f64) -> Result<(), ConfigError> {
    if !(v.is_finite() && v >= 0.0) {
        return Err(ConfigError::new(field, v, "a non-negative number"));
    }
    Ok(())
}

/// `v` must be a share in [0, 1] (NaN is not).
fn share(field: &str, v: f64) -> Result<(), ConfigError> {
    in_range(field, v, 0.0..=1.0, "a share in [0, 1]")
}

/// `v` must lie in `range` (NaN lies in none); `expected` describes the range in the error.
fn in_range<T: PartialOrd + std::fmt::Display>(
    field: &str,
    v: T,
    range: impl std::ops::RangeBounds<T>,
    expected: &str,
) -> Result<(), ConfigError> {
    if !range.contains(&v) {
        return Err(ConfigError::new(field, v, expected));
    }
    Ok(())
}

/// `v` must be a count of FPN levels, 1 to 5.
fn fpn_levels(field: &str, v: usize) -> Result<(), ConfigError> {
    in_range(field, v, 1..=FPN_LEVELS, "1 to 5 FPN levels")
}

impl DatasetConfig {
    /// Checks the `dataset` section, its grid and its render settings.
    pub fn validate(&self) -> Result<(), ConfigError> {
        use std::ops::Bound::Excluded;
        in_range("dataset.scenarios_per_kind", self.scenarios_per_kind, 1..=99, "1 to 99")?;
        in_range(
            "dataset.val_scenarios_per_kind",
            self.val_scenarios_per_kind,
            0..=99 - self.scenarios_per_kind,
            "0 to 99 less `scenarios_per_kind`",
        )?;
        in_range(
            "dataset.extra_train_scenarios_per_kind",
            self.extra_train_scenarios_per_kind,
            0..=99 - self.scenarios_per_kind - self.val_scenarios_per_kind,
            "0 to 99 less `scenarios_per_kind` and `val_scenarios_per_kind` (scenarios are numbered 01 to 99)",
        )?;
        in_range(
            "dataset.train_fraction",
            self.train_fraction,
            (Excluded(0.0), Excluded(1.0)),
            "a share strictly between 0 and 1",
        )?;
        self.grid.validate().map_err(|e| ConfigError::new("dataset.grid", e, "a valid view grid"))?;
        self.render.validate()
    }
}

impl RenderConfig {
    /// Checks the `dataset.render` section.
    pub fn validate(&self) -> Result<(), ConfigError> {
        use std::ops::Bound::Excluded;
        for (field, v) in [("dataset.render.width", self.width), ("dataset.render.height", self.height)] {
            if v == 0 || v % 32 != 0 || v > 4096 {
                return Err(ConfigError::new(field, v, "a positive multiple of 32 up to 4096 pixels"));
            }
        }
        let rendered = self.width as u64 * self.height as u64 * (self.supersample as u64).pow(2);
        if rendered > MAX_RENDERED_PIXELS {
            return Err(ConfigError::new(
                "dataset.render",
                format!("{} x {} at supersample {}", self.width, self.height, self.supersample),
                "at most 16,777,216 rendered pixels per image (width x height x supersample^2)",
            ));
        }
        in_range("dataset.render.hfov_deg", self.hfov_deg, (Excluded(1.0), Excluded(170.0)), "degrees in (1, 170)")?;
        in_range("dataset.render.supersample", self.supersample, 1..=4, "1 to 4")?;
        in_range("dataset.render.noise_sigma", self.noise_sigma, 0.0..=64.0, "grey levels in [0, 64]")?;
        in_range("dataset.render.shadow_map_size", self.shadow_map_size, 64..=8192, "64 to 8192 texels")
    }
}

impl CacheConfig {
    /// Checks the `cache` section.
    pub fn validate(&self) -> Result<(), ConfigError> {
        fpn_levels("cache.levels", self.levels)?;
        at_least_one("cache.batch_size", self.batch_size)
    }
}

impl PolicyConfig {
    /// Checks the `policy` section.
    pub fn validate(&self) -> Result<(), ConfigError> {
        fpn_levels("policy.feature_levels", self.feature_levels)
    }
}

impl DcclConfig {
    /// Checks the `dccl` section.
    pub fn validate(&self) -> Result<(), ConfigError> {
        fpn_levels("dccl.feature_levels", self.feature_levels)?;
        at_least_one("dccl.batch_size", self.batch_size)?;
        at_least_one("dccl.replay_capacity", self.replay_capacity)?;
        at_least_one("dccl.target_every_steps", self.target_every_steps)?;
        at_least_one("dccl.episode_steps", self.episode_steps)?;
        at_least_one("dccl.eval_every_steps", self.eval_every_steps)?;
        share("dccl.gamma", self.gamma)?;
        positive("dccl.learning_rate", self.learning_rate)?;
        share("dccl.epsilon_start", self.epsilon_start)?;
        share("dccl.epsilon_end", self.epsilon_end)?;
        in_range("dccl.score_threshold", self.score_threshold, 0.0..=1.0, "a score in [0, 1]")?;
        share("dccl.mu_start", self.mu_start)?;
        share("dccl.mu_rate", self.mu_rate)?;
        // At least one update after the warm-up (which must fill a batch).
        let first = self.warmup_steps.max(self.batch_size) + 1;
        if self.steps < first {
            return Err(ConfigError::new(
                "dccl.steps",
                self.steps,
                &format!(
                    "at least {first} steps: updates start after max(dccl.warmup_steps, dccl.batch_size) = {} steps",
                    first - 1
                ),
            ));
        }
        Ok(())
    }
}

impl AblateConfig {
    /// Checks the `ablate` section: non-empty lists of discounts in [0, 1] and positive rates.
    pub fn validate(&self) -> Result<(), ConfigError> {
        at_least_one("ablate.bc_epochs", self.bc_epochs)?;
        at_least_one("ablate.dqn_updates", self.dqn_updates)?;
        at_least_one("ablate.finetune_updates", self.finetune_updates)?;
        if self.gammas.is_empty() || self.gammas.iter().any(|g| !(0.0..=1.0).contains(g)) {
            return Err(ConfigError::new("ablate.gammas", format!("{:?}", self.gammas), "discounts in [0, 1]"));
        }
        if self.learning_rates.is_empty() || self.learning_rates.iter().any(|l| !(l.is_finite() && *l > 0.0)) {
            return Err(ConfigError::new(
                "ablate.learning_rates",
                format!("{:?}", self.learning_rates),
                "positive learning rates",
            ));
        }
        Ok(())
    }
}

impl BcConfig {
    /// Checks the `bc` section.
    pub fn validate(&self) -> Result<(), ConfigError> {
        at_least_one("bc.epochs", self.epochs)?;
        if let Some(n) = self.epoch_samples {
            at_least_one("bc.epoch_samples", n)?;
        }
        at_least_one("bc.batch_size", self.batch_size)?;
        positive("bc.learning_rate", self.learning_rate)?;
        non_negative("bc.weight_decay", self.weight_decay)?;
        share("bc.hflip_probability", self.hflip_probability)
    }
}

impl DqnConfig {
    /// Checks the `dqn` section.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (field, v) in [
            ("dqn.updates", self.updates),
            ("dqn.n_envs", self.n_envs),
            ("dqn.batch_size", self.batch_size),
            ("dqn.target_every_steps", self.target_every_steps),
            ("dqn.replay_capacity", self.replay_capacity),
            ("dqn.max_steps", self.max_steps),
            ("dqn.eval_every_steps", self.eval_every_steps),
        ] {
            at_least_one(field, v)?;
        }
        in_range("dqn.gamma", self.gamma, 0.0..=1.0, "a discount in [0, 1]")?;
        positive("dqn.learning_rate", self.learning_rate)?;
        for (field, v) in [
            ("dqn.epsilon_start", self.epsilon_start),
            ("dqn.epsilon_end", self.epsilon_end),
            ("dqn.epsilon_decay_fraction", self.epsilon_decay_fraction),
            ("dqn.stop_mean_start", self.stop_mean_start),
            ("dqn.stop_mean_rate", self.stop_mean_rate),
        ] {
            share(field, v)?;
        }
        non_negative("dqn.alpha", self.alpha)?;
        non_negative("dqn.weight_decay", self.weight_decay)?;
        // Nothing is learned before the buffer holds `max(learning_starts, batch_size)`
        // transitions: it must be able to.
        for (field, v) in [("dqn.learning_starts", self.learning_starts), ("dqn.batch_size", self.batch_size)] {
            if v > self.replay_capacity {
                return Err(ConfigError::new(
                    field,
                    v,
                    &format!(
                        "at most dqn.replay_capacity ({}): nothing is learned before the buffer holds that many transitions",
                        self.replay_capacity
                    ),
                ));
            }
        }
        self.check_learns("dqn.updates", self.updates)
    }

    /// The first update that learns: the buffer gains `n_envs` transitions per update and the
    /// first gradient step waits for `max(learning_starts, batch_size)` of them.
    pub fn first_learning_update(&self) -> usize {
        self.learning_starts.max(self.batch_size).div_ceil(self.n_envs.max(1)).max(1)
    }

    /// `updates` (of the field `field`) must reach [`Self::first_learning_update`].
    pub fn check_learns(&self, field: &str, updates: usize) -> Result<(), ConfigError> {
        let first = self.first_learning_update();
        if updates < first {
            return Err(ConfigError::new(
                field,
                updates,
                &format!(
                    "at least {first} updates: learning starts once the buffer holds max(dqn.learning_starts, dqn.batch_size) = {} transitions, dqn.n_envs = {} per update",
                    self.learning_starts.max(self.batch_size),
                    self.n_envs
                ),
            ));
        }
        Ok(())
    }
}

impl HeldoutConfig {
    /// Checks the `heldout` section: 0 folds (off) or at least 2.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.folds == 1 {
            return Err(ConfigError::new("heldout.folds", self.folds, "0 (off) or at least 2 folds"));
        }
        Ok(())
    }
}

impl DetectorConfig {
    /// Checks the `detector` section.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.backbone_channels.contains(&0) || self.fpn_channels == 0 || self.group_norm_groups == 0 {
            return Err(ConfigError::new("detector", "a zero width", "positive channel and group counts"));
        }
        if !self.fpn_channels.is_multiple_of(self.group_norm_groups) {
            return Err(ConfigError::new(
                "detector.group_norm_groups",
                self.group_norm_groups,
                "a divisor of detector.fpn_channels",
            ));
        }
        if let Some(n) = self.train_scenarios {
            at_least_one("detector.train_scenarios", n)?;
        }
        at_least_one("detector.epochs", self.epochs)?;
        at_least_one("detector.batch_size", self.batch_size)?;
        at_least_one("detector.top_k_per_level", self.top_k_per_level)?;
        at_least_one("detector.max_detections", self.max_detections)?;
        at_least_one("detector.test_proposals", self.test_proposals)?;
        for (field, v) in [
            ("detector.focal_gamma", self.focal_gamma),
            ("detector.weight_decay", self.weight_decay),
            ("detector.grad_clip_norm", self.grad_clip_norm),
        ] {
            non_negative(field, v)?;
        }
        in_range("detector.score_threshold", self.score_threshold, 0.0..=1.0, "a score in [0, 1]")?;
        in_range("detector.nms_iou", self.nms_iou, 0.0..=1.0, "an IoU in [0, 1]")?;
        in_range("detector.ema_decay", self.ema_decay, 0.0..1.0, "a decay in [0, 1) (0 = no moving average)")?;
        for (field, v) in [
            ("detector.learning_rate", self.learning_rate),
            ("detector.score_threshold", self.score_threshold),
            ("detector.nms_iou", self.nms_iou),
            ("detector.center_sampling_radius", self.center_sampling_radius),
            ("detector.regression_range_scale", self.regression_range_scale),
        ] {
            positive(field, v)?;
        }
        for (field, v) in [
            ("detector.hflip_probability", self.hflip_probability),
            ("detector.photometric_jitter", self.photometric_jitter),
            ("detector.focal_alpha", self.focal_alpha),
            ("detector.final_lr_fraction", self.final_lr_fraction),
            ("detector.scale_jitter", self.scale_jitter),
            ("detector.channel_shuffle_probability", self.channel_shuffle_probability),
        ] {
            share(field, v)?;
        }
        Ok(())
    }
}

/// Resuming a training run.
impl ExperimentConfig {
    /// Refuses to resume the training folder `dir` when this config differs from its
    /// `config.json` (the one its checkpoint was made with) in a setting `rules` does not
    /// free; the error names each such setting with both values.
    pub fn check_resume(&self, dir: &Path, rules: &crate::training::ResumeRules) -> Result<()> {
        let path = dir.join("config.json");
        if !path.exists() {
            anyhow::bail!(
                "cannot resume {}: {} is missing, so the settings of its checkpoint are unknown; start over without --resume",
                dir.display(),
                path.display()
            );
        }
        let saved = Self::load(&path).with_context(|| format!("cannot resume {}", dir.display()))?;
        let json = |c: &Self| serde_json::to_value(c).context("the config as JSON");
        crate::training::check_resume_config(dir, &json(&saved)?, &json(self)?, rules)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_config_holds_the_papers_grid_and_validates() {
        let c = ExperimentConfig::default();
        c.validate().unwrap();
        assert_eq!(c.dataset.grid.len(), 120);
        assert_eq!(c.dataset.scenarios_per_kind * 3, 18);
    }

    #[test]
    fn overrides_set_one_setting_each_and_name_a_bad_key() {
        let c = ExperimentConfig::default();
        let sets = |v: &[&str]| c.with_overrides(&v.iter().map(|s| s.to_string()).collect::<Vec<_>>());
        let o = sets(&["dqn.updates=5000", "name=other", "environment.train_scenarios=4", "bc.epoch_samples=null"])
            .unwrap();
        assert_eq!((o.dqn.updates, o.name.as_str(), o.environment.train_scenarios), (5000, "other", Some(4)));
        assert_eq!(o.bc.epoch_samples, None);
        // Later wins; a JSON list reaches a nested setting; nothing else moves.
        let o = sets(&["dqn.updates=100", "dqn.updates=200", "dataset.grid.distances_m=[40, 80]"]).unwrap();
        assert_eq!((o.dqn.updates, o.dataset.grid.distances_m.clone()), (200, vec![40.0, 80.0]));
        assert_eq!(ExperimentConfig { dqn: c.dqn.clone(), dataset: c.dataset.clone(), ..o }, c);
        let err = |v: &[&str]| format!("{:#}", sets(v).unwrap_err());
        let e = err(&["dqn.updatez=5"]);
        assert!(e.contains("--set dqn.updatez=5") && e.contains("unknown key `updatez` in `dqn`"), "{e}");
        assert!(e.contains("updates"), "the keys there are listed: {e}");
        assert!(err(&["nope=1"]).contains("unknown key `nope` in the config"));
        assert!(err(&["dqn.updates.x=1"]).contains("`dqn.updates` is a setting, not a section"));
        assert!(err(&["dqn.updates"]).contains("expected KEY.PATH=VALUE"));
        let e = err(&["dqn.updates=many"]);
        assert!(e.contains("at `dqn.updates`") && e.contains("invalid type"), "{e}");
        let e = err(&["bc.hflip_probability=2"]);
        assert!(e.contains("bc.hflip_probability"), "validated as a file is: {e}");
    }

    #[test]
    fn shipped_configs_load() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let full = ExperimentConfig::load(&root.join("configs/default.json")).unwrap();
        assert_eq!(full.dataset.scenarios_per_kind, 6);
        let smoke = ExperimentConfig::load(&root.join("configs/smoke.json")).unwrap();
        assert_eq!(smoke.dataset.grid.len(), 120);
        assert!(smoke.dataset.scenarios_per_kind < full.dataset.scenarios_per_kind);
        assert_eq!((full.dataset.val_scenarios_per_kind, smoke.dataset.val_scenarios_per_kind), (1, 1));
        let dccl = ExperimentConfig::load(&root.join("configs/dccl-full.json")).unwrap();
        assert_eq!(dccl.dccl.steps, 130_000);
        // The larger benchmark: the default's 18 + 3 and 90 more training scenes, its detector
        // on the paper-sized 11; otherwise the default's settings.
        let large = ExperimentConfig::load(&root.join("configs/large.json")).unwrap();
        assert_eq!((large.dataset.extra_train_scenarios_per_kind, large.detector.train_scenarios), (30, Some(11)));
        let same = |mut c: ExperimentConfig| {
            (c.name, c.dataset.dir, c.dataset.extra_train_scenarios_per_kind) = (String::new(), PathBuf::new(), 0);
            (c.detector.train_scenarios, c.bc.epoch_samples) = (None, None);
            c
        };
        assert_eq!(same(large), same(full));
    }

    #[test]
    fn default_json_spells_out_the_code_defaults() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let file = ExperimentConfig::load(&root.join("configs/default.json")).unwrap();
        let code = ExperimentConfig::default();
        // Every field agrees, none is an exception: the file's name (`default`), dataset dir
        // and runs dir are the code's defaults too. Destructured, so a new field does not
        // compile here until it is compared as well.
        let ExperimentConfig {
            name,
            seed,
            runs_dir,
            dataset,
            detector,
            cache,
            heldout,
            environment,
            policy,
            bc,
            dqn,
            dccl,
            ablate,
            record,
            eval,
        } = file;
        assert_eq!(name, code.name);
        assert_eq!(seed, code.seed);
        assert_eq!(runs_dir, code.runs_dir);
        assert_eq!(dataset, code.dataset);
        assert_eq!(detector, code.detector);
        assert_eq!(cache, code.cache);
        assert_eq!(heldout, code.heldout);
        assert_eq!(environment, code.environment);
        assert_eq!(policy, code.policy);
        assert_eq!(bc, code.bc);
        assert_eq!(dqn, code.dqn);
        assert_eq!(dccl, code.dccl);
        assert_eq!(ablate, code.ablate);
        assert_eq!(record, code.record);
        assert_eq!(eval, code.eval);
        // README's number.
        assert_eq!(bc.epochs, 3);
    }

    #[test]
    fn dqn_alpha_and_weight_decay_are_checked_separately() {
        let mut c = ExperimentConfig::default();
        c.dqn.weight_decay = -0.5;
        let err = c.validate().unwrap_err();
        assert_eq!(err, ConfigError::new("dqn.weight_decay", -0.5, "a non-negative number"));
        assert_eq!(err.to_string(), "config field `dqn.weight_decay` = -0.5: expected a non-negative number");
        c.dqn.weight_decay = 0.01;
        c.dqn.alpha = f64::NAN;
        assert_eq!(c.validate().unwrap_err(), ConfigError::new("dqn.alpha", "NaN", "a non-negative number"));
    }

    #[test]
    fn section_checks_keep_their_messages() {
        // A change that spoils one field, and the message (after `config field `) it must give.
        type Spoil = fn(&mut ExperimentConfig);
        let cases: [(Spoil, &str); 12] = [
            (|c| c.dataset.scenarios_per_kind = 0, "`dataset.scenarios_per_kind` = 0: expected 1 to 99"),
            (
                |c| c.dataset.train_fraction = 1.0,
                "`dataset.train_fraction` = 1: expected a share strictly between 0 and 1",
            ),
            (|c| c.dataset.render.hfov_deg = 170.0, "`dataset.render.hfov_deg` = 170: expected degrees in (1, 170)"),
            (
                |c| c.dataset.render.shadow_map_size = 32,
                "`dataset.render.shadow_map_size` = 32: expected 64 to 8192 texels",
            ),
            (|c| c.cache.levels = 6, "`cache.levels` = 6: expected 1 to 5 FPN levels"),
            (|c| c.dccl.score_threshold = f64::INFINITY, "`dccl.score_threshold` = inf: expected a score in [0, 1]"),
            (|c| c.dccl.gamma = 1.5, "`dccl.gamma` = 1.5: expected a share in [0, 1]"),
            (|c| c.dccl.batch_size = 0, "`dccl.batch_size` = 0: expected at least 1"),
            (|c| c.bc.batch_size = 0, "`bc.batch_size` = 0: expected at least 1"),
            (|c| c.dqn.gamma = 1.5, "`dqn.gamma` = 1.5: expected a discount in [0, 1]"),
            (
                |c| c.detector.ema_decay = 1.0,
                "`detector.ema_decay` = 1: expected a decay in [0, 1) (0 = no moving average)",
            ),
            (|c| c.detector.nms_iou = 0.0, "`detector.nms_iou` = 0: expected a positive number"),
        ];
        for (spoil, message) in cases {
            let mut c = ExperimentConfig::default();
            spoil(&mut c);
            assert_eq!(c.validate().unwrap_err().to_string(), format!("config field {message}"));
        }
    }

    #[test]
    fn degenerate_settings_are_refused_naming_the_field() {
        // A change that makes a run do nothing (or nothing sensible), and the field it must name.
        type Spoil = fn(&mut ExperimentConfig);
        let cases: Vec<(Spoil, &str)> = vec![
            (|c| c.bc.epochs = 0, "bc.epochs"),
            (|c| c.detector.epochs = 0, "detector.epochs"),
            (|c| c.ablate.bc_epochs = 0, "ablate.bc_epochs"),
            (|c| c.record.policy = Some("dqnn".into()), "record.policy"),
            (|c| c.dqn.updates = 0, "dqn.updates"),
            (|c| c.dccl.steps = 0, "dccl.steps"),
            (|c| c.ablate.dqn_updates = 0, "ablate.dqn_updates"),
            (|c| c.ablate.finetune_updates = 0, "ablate.finetune_updates"),
            (|c| c.dqn.max_steps = 0, "dqn.max_steps"),
            (|c| c.dqn.learning_starts = c.dqn.replay_capacity + 1, "dqn.learning_starts"),
            (|c| c.dqn.batch_size = c.dqn.replay_capacity + 1, "dqn.batch_size"),
            // 62 updates of 16 transitions never reach learning_starts = 1000.
            (|c| c.dqn.updates = 62, "dqn.updates"),
            (|c| c.dccl.steps = 5_000, "dccl.steps"),
            (|c| c.ablate.finetune_updates = 62, "ablate.finetune_updates"),
            (|c| c.detector.focal_gamma = -3.0, "detector.focal_gamma"),
            (|c| c.detector.focal_gamma = f64::INFINITY, "detector.focal_gamma"),
            (|c| c.detector.top_k_per_level = 0, "detector.top_k_per_level"),
            (|c| c.detector.max_detections = 0, "detector.max_detections"),
            (|c| c.detector.test_proposals = 0, "detector.test_proposals"),
            (|c| c.detector.score_threshold = 1.5, "detector.score_threshold"),
            (|c| c.detector.nms_iou = 2.0, "detector.nms_iou"),
            (|c| c.detector.weight_decay = -1.0, "detector.weight_decay"),
            (|c| c.detector.grad_clip_norm = f64::NAN, "detector.grad_clip_norm"),
            (|c| c.detector.photometric_jitter = 3.0, "detector.photometric_jitter"),
            (|c| c.detector.learning_rate = 0.0, "detector.learning_rate"),
            (|c| c.detector.batch_size = 0, "detector.batch_size"),
            (|c| c.bc.learning_rate = -1e-3, "bc.learning_rate"),
            (|c| c.dqn.learning_rate = f64::NAN, "dqn.learning_rate"),
            (|c| c.cache.batch_size = 0, "cache.batch_size"),
            (|c| c.name = "..".into(), "name"),
            (|c| c.name = ".".into(), "name"),
            (|c| c.name = "".into(), "name"),
            (|c| c.name = "a/b".into(), "name"),
            (|c| c.name = "a\\b".into(), "name"),
        ];
        for (spoil, field) in cases {
            let mut c = ExperimentConfig::default();
            spoil(&mut c);
            let err = c.validate().unwrap_err();
            assert_eq!(err.field, field, "{err}");
            assert!(err.to_string().starts_with(&format!("config field `{field}` = ")), "{err}");
        }
        // The boundaries themselves are fine: 63 updates of 16 reach 1000 transitions.
        let mut c = ExperimentConfig::default();
        c.dqn.updates = 63;
        c.dqn.learning_starts = c.dqn.replay_capacity.min(1000);
        c.detector.focal_gamma = 0.0;
        c.name = "a.b".into();
        c.validate().unwrap();
        let msg = {
            let mut c = ExperimentConfig::default();
            c.dqn.updates = 62;
            c.validate().unwrap_err().to_string()
        };
        assert!(msg.contains("at least 63 updates"), "{msg}");
    }

    #[test]
    fn a_config_must_be_a_json_object() {
        for (text, found) in [("[]", "an array"), ("[\"smoke\", 0]", "an array"), ("3", "a number"), ("null", "null")] {
            let msg = format!("{:#}", ExperimentConfig::from_json(text).unwrap_err());
            assert!(msg.contains("expected a JSON object") && msg.contains(found), "{text}: {msg}");
        }
        let root = tempfile::tempdir().unwrap();
        let path = root.path().join("exp.json");
        std::fs::write(&path, "[\"x\"]").unwrap();
        let msg = format!("{:#}", ExperimentConfig::load(&path).unwrap_err());
        assert!(msg.contains("exp.json") && msg.contains("expected a JSON object"), "{msg}");
        std::fs::write(&path, r#"{"dqn": {"gamma": NaN}}"#).unwrap();
        let msg = format!("{:#}", ExperimentConfig::load(&path).unwrap_err());
        assert!(msg.contains("exp.json") && msg.contains(crate::fsutil::NON_FINITE_HINT), "{msg}");
        ExperimentConfig::from_json("{}").unwrap();
    }

    #[test]
    fn unknown_key_is_named_with_its_path() {
        let err = ExperimentConfig::from_json(r#"{"dataset": {"render": {"widht": 160}}}"#).unwrap_err();
        let msg = format!("{err:#}");
        assert!(msg.contains("widht"), "{msg}");
        assert!(msg.contains("dataset.render"), "{msg}");
    }

    #[test]
    fn bad_values_name_the_field() {
        let err = ExperimentConfig::from_json(r#"{"dataset": {"render": {"width": 150}}}"#).unwrap_err();
        assert!(format!("{err:#}").contains("dataset.render.width"), "{err:#}");
        let err =
            ExperimentConfig::from_json(r#"{"dataset": {"render": {"width": 4096, "height": 4096}}}"#).unwrap_err();
        assert!(format!("{err:#}").contains("rendered pixels"), "{err:#}");
        let err = ExperimentConfig::from_json(r#"{"dataset": {"train_fraction": 1.5}}"#).unwrap_err();
        assert!(format!("{err:#}").contains("dataset.train_fraction"), "{err:#}");
        let err = ExperimentConfig::from_json(
            r#"{"dataset": {"grid": {"longitudes_deg": [], "wrap_longitude": true, "latitudes_deg": [30], "distances_m": [40]}}}"#,
        )
        .unwrap_err();
        assert!(format!("{err:#}").contains("longitudes_deg"), "{err:#}");
    }
}
