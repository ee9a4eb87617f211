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
    /// The FCOS-style detector and its training.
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
    /// The DCCL-style baseline (`aod train --stage dccl`).
    pub dccl: DcclConfig,
    /// Budgets of the ablation studies (`aod ablate`).
    pub ablate: AblateConfig,
}

/// FPN levels of the detector (P3 to P7): the most a cache or a policy can read.
pub const FPN_LEVELS: usize = 5;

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
    /// Share of the training scenarios held out as the validation slice (at least one scenario).
    pub validation_fraction: f64,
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
            validation_fraction: 0.2,
        }
    }
}

/// The policy network (Section III-C).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PolicyConfig {
    /// FPN levels the encoder reads, shallowest first: 1 = P3 (the paper's choice), up to 5;
    /// deeper levels are resized to P3's size and concatenated. The cache must hold at least as many.
    pub feature_levels: usize,
    /// Feed D_t (the detector's boxes) to the policy; off, the input is zeros.
    pub boxes_input: bool,
    /// Feed C_t (the camera state one-hot) to the policy; off, the input is zeros.
    pub camera_input: bool,
}

impl Default for PolicyConfig {
    fn default() -> Self {
        Self { feature_levels: 1, boxes_input: true, camera_input: true }
    }
}

/// The DCCL-style baseline (`aod train --stage dccl`, Sections I and II-A): reinforcement
/// learning only (no behaviour cloning, no action predictor), the features of the detector's
/// FPN levels plus the action history (no boxes, no camera state), rewarded by the change of
/// the frame's detection score and a cost per step. The DQN settings are the `dqn` section's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DcclConfig {
    /// FPN levels the policy reads (DCCL used all the neck's levels: 5). The cache must hold them.
    pub feature_levels: usize,
    /// Gradient updates.
    pub updates: usize,
    /// Train the (randomly initialised) encoder too, or only the heads on its fixed embeddings.
    pub finetune_encoder: bool,
    /// Detections at or above this score count in a frame's detection score (their summed scores).
    pub score_threshold: f64,
    /// Reward subtracted for every move: `r = S(t+1) - S(t) - step_cost`; `stop` earns 0.
    pub step_cost: f64,
}

impl Default for DcclConfig {
    fn default() -> Self {
        Self { feature_levels: 5, updates: 150_000, finetune_encoder: false, score_threshold: 0.5, step_cost: 0.05 }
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
    /// Expert steps per optimizer step.
    pub batch_size: usize,
    /// Adam learning rate.
    pub learning_rate: f64,
    /// Adam weight decay (L2 added to the gradient).
    pub weight_decay: f64,
}

impl Default for BcConfig {
    fn default() -> Self {
        Self { epochs: 6, batch_size: 16, learning_rate: 1e-3, weight_decay: 0.01 }
    }
}

/// What `aod cache` stores.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CacheConfig {
    /// FPN levels kept per image, shallowest first: 1 = P3 only (the paper's policy), up to 5
    /// (P3 to P7, which the DCCL-style baseline and the layers ablation read).
    pub levels: usize,
    /// Images per detector forward pass.
    pub batch_size: usize,
}

/// Where the training scenarios' detections and mAP matrix, which the experts, behaviour
/// cloning, DQN and the DCCL-style baseline learn from, come from.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HeldoutConfig {
    /// k >= 2: the training scenarios are dealt into k folds and k more detectors trained, each
    /// without one fold, which it then detects on, so every training scenario's M comes from a
    /// detector that never saw it. 0 (the default): from the main detector, which trained on
    /// them (its M saturates there). On the default benchmark 2 folds gave every policy a lower
    /// test mAP: the fold detectors, on 5 or 6 scenarios, are much weaker than the main one.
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
}

impl Default for EnvironmentConfig {
    fn default() -> Self {
        Self { metric: crate::metrics::ImageMetric::Map50To95 }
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
    /// Scenarios of each kind (urban, town, rural); the paper's CARLA-AOD has 6 of each.
    pub scenarios_per_kind: usize,
    /// Share of scenarios in the training split (the paper: 3:2, i.e. 0.6), stratified by kind.
    pub train_fraction: f64,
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
            scenarios_per_kind: 6,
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
    /// Backbone channels: [stem (stride 2), stride 4, stride 8, stride 16, stride 32].
    pub backbone_channels: [usize; 5],
    /// Channels of every FPN level (P3 to P7) and of the head.
    pub fpn_channels: usize,
    /// 3x3 conv + GroupNorm + ReLU layers in each head tower.
    pub head_convs: usize,
    /// GroupNorm groups in the head (must divide `fpn_channels`).
    pub group_norm_groups: usize,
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
    /// counts 1, divided by their number) or `centerness` (MMDetection's: each counts its
    /// centerness target, divided by their sum; on the default benchmark 0.600 test mAP@0.5
    /// against 0.590).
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
    /// burn backend.
    pub backend: crate::backend::BackendKind,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        Self {
            backbone_channels: [16, 32, 64, 96, 128],
            fpn_channels: 64,
            head_convs: 2,
            group_norm_groups: 8,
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
            box_loss_weighting: BoxLossWeighting::Centerness,
            ema_decay: 0.0,
            regression_range_scale: 2.0,
            score_threshold: 0.05,
            top_k_per_level: 1000,
            nms_iou: 0.6,
            max_detections: 100,
            backend: crate::backend::BackendKind::Flex,
        }
    }
}

impl ExperimentConfig {
    /// Reads and validates a config file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading config {}", path.display()))?;
        let cfg = Self::from_json(&text).with_context(|| format!("in config {}", path.display()))?;
        Ok(cfg)
    }

    /// Parses and validates a config from JSON text; errors name the offending key.
    pub fn from_json(text: &str) -> Result<Self> {
        let de = &mut serde_json::Deserializer::from_str(text);
        let cfg: Self = serde_path_to_error::deserialize(de).map_err(|e| {
            let path = e.path().to_string();
            anyhow::anyhow!("at `{path}`: {}", e.into_inner())
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// The run folder `<runs_dir>/<name>`.
    pub fn run_dir(&self) -> PathBuf {
        self.runs_dir.join(&self.name)
    }

    /// Checks every value the code relies on.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.name.is_empty() || self.name.contains(['/', '\\']) {
            return Err(ConfigError::new("name", format!("{:?}", self.name), "a non-empty name without slashes"));
        }
        let d = &self.dataset;
        if !(1..=99).contains(&d.scenarios_per_kind) {
            return Err(ConfigError::new("dataset.scenarios_per_kind", d.scenarios_per_kind, "1 to 99"));
        }
        if !(d.train_fraction > 0.0 && d.train_fraction < 1.0) {
            return Err(ConfigError::new(
                "dataset.train_fraction",
                d.train_fraction,
                "a share strictly between 0 and 1",
            ));
        }
        d.grid.validate().map_err(|e| ConfigError::new("dataset.grid", e, "a valid view grid"))?;
        let r = &d.render;
        for (field, v) in [("dataset.render.width", r.width), ("dataset.render.height", r.height)] {
            if v == 0 || v % 32 != 0 || v > 4096 {
                return Err(ConfigError::new(field, v, "a positive multiple of 32 up to 4096 pixels"));
            }
        }
        let rendered = r.width as u64 * r.height as u64 * (r.supersample as u64).pow(2);
        if rendered > MAX_RENDERED_PIXELS {
            return Err(ConfigError::new(
                "dataset.render",
                format!("{} x {} at supersample {}", r.width, r.height, r.supersample),
                "at most 16,777,216 rendered pixels per image (width x height x supersample^2)",
            ));
        }
        if !(r.hfov_deg > 1.0 && r.hfov_deg < 170.0) {
            return Err(ConfigError::new("dataset.render.hfov_deg", r.hfov_deg, "degrees in (1, 170)"));
        }
        if !(1..=4).contains(&r.supersample) {
            return Err(ConfigError::new("dataset.render.supersample", r.supersample, "1 to 4"));
        }
        if !(r.noise_sigma >= 0.0 && r.noise_sigma <= 64.0) {
            return Err(ConfigError::new("dataset.render.noise_sigma", r.noise_sigma, "grey levels in [0, 64]"));
        }
        if !(1..=crate::detector::levels::N_LEVELS).contains(&self.cache.levels) {
            return Err(ConfigError::new("cache.levels", self.cache.levels, "1 to 5 FPN levels"));
        }
        if self.cache.batch_size == 0 {
            return Err(ConfigError::new("cache.batch_size", self.cache.batch_size, "at least 1"));
        }
        if !(1..=crate::detector::levels::N_LEVELS).contains(&self.policy.feature_levels) {
            return Err(ConfigError::new("policy.feature_levels", self.policy.feature_levels, "1 to 5 FPN levels"));
        }
        let c = &self.dccl;
        if !(1..=crate::detector::levels::N_LEVELS).contains(&c.feature_levels) {
            return Err(ConfigError::new("dccl.feature_levels", c.feature_levels, "1 to 5 FPN levels"));
        }
        if !(c.score_threshold.is_finite() && (0.0..=1.0).contains(&c.score_threshold)) {
            return Err(ConfigError::new("dccl.score_threshold", c.score_threshold, "a score in [0, 1]"));
        }
        if !(c.step_cost.is_finite() && c.step_cost >= 0.0) {
            return Err(ConfigError::new("dccl.step_cost", c.step_cost, "a non-negative number"));
        }
        let a = &self.ablate;
        if a.gammas.is_empty() || a.gammas.iter().any(|g| !(0.0..=1.0).contains(g)) {
            return Err(ConfigError::new("ablate.gammas", format!("{:?}", a.gammas), "discounts in [0, 1]"));
        }
        if a.learning_rates.is_empty() || a.learning_rates.iter().any(|l| !(l.is_finite() && *l > 0.0)) {
            return Err(ConfigError::new(
                "ablate.learning_rates",
                format!("{:?}", a.learning_rates),
                "positive learning rates",
            ));
        }
        if self.bc.batch_size == 0 {
            return Err(ConfigError::new("bc.batch_size", self.bc.batch_size, "at least 1"));
        }
        if !(self.bc.learning_rate.is_finite() && self.bc.learning_rate > 0.0) {
            return Err(ConfigError::new("bc.learning_rate", self.bc.learning_rate, "a positive number"));
        }
        if !(self.bc.weight_decay.is_finite() && self.bc.weight_decay >= 0.0) {
            return Err(ConfigError::new("bc.weight_decay", self.bc.weight_decay, "a non-negative number"));
        }
        let q = &self.dqn;
        for (field, v) in [
            ("dqn.n_envs", q.n_envs),
            ("dqn.batch_size", q.batch_size),
            ("dqn.target_every_steps", q.target_every_steps),
            ("dqn.replay_capacity", q.replay_capacity),
            ("dqn.max_steps", q.max_steps),
            ("dqn.eval_every_steps", q.eval_every_steps),
        ] {
            if v == 0 {
                return Err(ConfigError::new(field, v, "at least 1"));
            }
        }
        if !(q.gamma >= 0.0 && q.gamma <= 1.0) {
            return Err(ConfigError::new("dqn.gamma", q.gamma, "a discount in [0, 1]"));
        }
        if !(q.learning_rate.is_finite() && q.learning_rate > 0.0) {
            return Err(ConfigError::new("dqn.learning_rate", q.learning_rate, "a positive number"));
        }
        for (field, v) in [
            ("dqn.epsilon_start", q.epsilon_start),
            ("dqn.epsilon_end", q.epsilon_end),
            ("dqn.epsilon_decay_fraction", q.epsilon_decay_fraction),
            ("dqn.validation_fraction", q.validation_fraction),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(ConfigError::new(field, v, "a share in [0, 1]"));
            }
        }
        if !(q.alpha.is_finite() && q.alpha >= 0.0 && q.weight_decay.is_finite() && q.weight_decay >= 0.0) {
            return Err(ConfigError::new("dqn.alpha / dqn.weight_decay", q.alpha, "non-negative numbers"));
        }
        if self.heldout.folds == 1 {
            return Err(ConfigError::new("heldout.folds", 1, "0 (off) or at least 2 folds"));
        }
        let det = &self.detector;
        if det.backbone_channels.contains(&0) || det.fpn_channels == 0 || det.group_norm_groups == 0 {
            return Err(ConfigError::new("detector", "a zero width", "positive channel and group counts"));
        }
        if !det.fpn_channels.is_multiple_of(det.group_norm_groups) {
            return Err(ConfigError::new(
                "detector.group_norm_groups",
                det.group_norm_groups,
                "a divisor of detector.fpn_channels",
            ));
        }
        if det.batch_size == 0 {
            return Err(ConfigError::new("detector.batch_size", det.batch_size, "at least 1"));
        }
        if !(0.0..1.0).contains(&det.ema_decay) {
            return Err(ConfigError::new(
                "detector.ema_decay",
                det.ema_decay,
                "a decay in [0, 1) (0 = no moving average)",
            ));
        }
        for (field, v) in [
            ("detector.learning_rate", det.learning_rate),
            ("detector.score_threshold", det.score_threshold),
            ("detector.nms_iou", det.nms_iou),
            ("detector.center_sampling_radius", det.center_sampling_radius),
            ("detector.regression_range_scale", det.regression_range_scale),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ConfigError::new(field, v, "a positive number"));
            }
        }
        for (field, v) in [
            ("detector.hflip_probability", det.hflip_probability),
            ("detector.focal_alpha", det.focal_alpha),
            ("detector.final_lr_fraction", det.final_lr_fraction),
            ("detector.scale_jitter", det.scale_jitter),
            ("detector.channel_shuffle_probability", det.channel_shuffle_probability),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(ConfigError::new(field, v, "a share in [0, 1]"));
            }
        }
        if !(64..=8192).contains(&r.shadow_map_size) {
            return Err(ConfigError::new("dataset.render.shadow_map_size", r.shadow_map_size, "64 to 8192 texels"));
        }
        Ok(())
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
    fn shipped_configs_load() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let full = ExperimentConfig::load(&root.join("configs/default.json")).unwrap();
        assert_eq!(full, ExperimentConfig { ..full.clone() });
        assert_eq!(full.dataset.scenarios_per_kind, 6);
        let smoke = ExperimentConfig::load(&root.join("configs/smoke.json")).unwrap();
        assert_eq!(smoke.dataset.grid.len(), 120);
        assert!(smoke.dataset.scenarios_per_kind < full.dataset.scenarios_per_kind);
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
