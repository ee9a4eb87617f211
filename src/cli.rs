//! Command-line definitions (clap derive only, no logic).

use clap::{ArgAction, Args, Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

/// Active object detection (AOD) from a UAV: a camera on a grid of views around a target
/// area learns where to look so that a detector finds every vehicle. `aod run` runs every
/// stage in order (dataset, detector, cache, the held-out folds, A-star experts, behaviour
/// cloning, Double DQN, DCCL (the paper's baseline), the evaluation with MCAP recording, the
/// report); each stage is also a command of its own.
#[derive(Debug, Parser)]
#[command(name = "aod", version)]
pub struct Cli {
    /// The command to run.
    #[command(subcommand)]
    pub command: Command,
    /// Options every command takes.
    #[command(flatten)]
    pub global: GlobalArgs,
}

/// Options every command takes.
#[derive(Debug, Args)]
pub struct GlobalArgs {
    /// Experiment config (JSON); unknown keys are an error.
    #[arg(long, short, global = true, default_value = "configs/default.json")]
    pub config: PathBuf,
    /// Master seed; overrides the config's `seed`. Another seed than the config's runs in
    /// `runs/<name>-seed<S>/` on the same dataset (`aod dataset generate --seed S` renders
    /// another dataset instead: it sets `dataset.seed`).
    #[arg(long, global = true)]
    pub seed: Option<u64>,
    /// Change one setting of the config: a dotted key and a JSON value (a string when it is not
    /// JSON), for example `--set dqn.updates=5000`; repeatable, applied in order after the file
    /// and before `--seed`. `aod config show` prints the result.
    #[arg(long = "set", global = true, value_name = "KEY.PATH=VALUE")]
    pub set: Vec<String>,
    /// No progress bars and no informational output, only errors and the final summary.
    #[arg(long, short, global = true)]
    pub quiet: bool,
    /// More logging (-v, -vv).
    #[arg(short, long, global = true, action = ArgAction::Count)]
    pub verbose: u8,
}

/// The commands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Generate, import, inspect or preview a view-grid dataset.
    #[command(
        after_help = "Examples:\n  aod --config configs/smoke.json dataset generate\n  aod dataset import SA --out datasets/small-airport\n  aod dataset inspect datasets/carla-aod-synth\n  aod dataset preview --scenario urban-01"
    )]
    Dataset(DatasetArgs),
    /// Evaluate COCO-format detections against COCO-style ground truth (mAP@0.5, COCO mAP, per-class AP).
    #[command(
        after_help = "Example:\n  aod map --gt annotations.json --detections detections.json --per-image --out map.json"
    )]
    Map(MapArgs),
    /// Train one stage (the detector; the policy by behaviour cloning, then Double DQN; DCCL) and evaluate it.
    #[command(
        after_help = "Examples:\n  aod train --stage detector\n  aod --set dqn.updates=2000 --set detector.epochs=1 train --stage dqn"
    )]
    Train(TrainArgs),
    /// Detect vehicles in one image with the trained detector: boxes as JSON, and drawn.
    #[command(
        after_help = "Example:\n  aod detect --image datasets/carla-aod-synth/images/urban-01/0_1_0.png --out boxes.png"
    )]
    Detect(DetectArgs),
    /// Run the trained detector once over the dataset: FPN features, detections, D_t and the mAP matrix.
    #[command(after_help = "Example:\n  aod --config configs/smoke.json cache")]
    Cache(CacheArgs),
    /// Plan the A-star expert path (Algorithm 1) from every start state over the mAP matrix.
    #[command(after_help = "Example:\n  aod --config configs/smoke.json astar-experts")]
    AstarExperts(AstarArgs),
    /// Roll out every policy from every test image and report mAP per step, side by side.
    #[command(
        after_help = "Examples:\n  aod eval\n  aod eval --split val --policy original,best-fixed-view,dqn --speed-episodes 0\n  aod eval --record episodes.mcap --record-policy bc --set record.choose=spread"
    )]
    Eval(EvalArgs),
    /// The paper's ablations (Tables IV to VI): train and evaluate one policy per row, resumably.
    #[command(
        after_help = "Examples:\n  aod ablate --study components\n  aod --config configs/sa.json ablate --study layers --jobs 2"
    )]
    Ablate(AblateArgs),
    /// The report: figures (mAP per step, mAP matrices, trajectories) and the tables beside the paper's.
    #[command(after_help = "Example:\n  aod report --out my-report")]
    Report(ReportArgs),
    /// Studies over many trainings: `seeds` (the verdict over seeds, with intervals).
    #[command(
        after_help = "Examples:\n  aod study seeds --seeds 5 --jobs 2\n  aod --config configs/large.json study scenes --sizes 11,33,99 --seeds 3 --jobs 2"
    )]
    Study(StudyArgs),
    /// The effective config: `show` prints it after the file, `--set` and `--seed`.
    #[command(
        after_help = "Example:\n  aod --config configs/smoke.json --set dqn.updates=2000 --seed 3 config show --out my.json"
    )]
    Config(ConfigArgs),
    /// Every stage in order (dataset, detector, cache, folds, experts, bc, dqn, dccl, eval,
    /// report), skipping those that are current (same config, inputs and build, outputs in
    /// place), continuing after a kill.
    #[command(after_help = "Examples:\n  aod run\n  aod run --config configs/smoke.json\n  aod run --from dqn")]
    Run(RunArgs),
    /// Shell completions for bash, zsh, fish, elvish or PowerShell, to stdout (or --out).
    #[command(after_help = "Example:\n  aod completions bash > ~/.local/share/bash-completion/completions/aod")]
    Completions(CompletionsArgs),
}

/// `aod completions`
#[derive(Debug, Args)]
pub struct CompletionsArgs {
    /// The shell.
    #[arg(value_enum)]
    pub shell: clap_complete::Shell,
    /// Write the script to this file instead of stdout (refused where a file is, unless --force).
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Replace the file at --out.
    #[arg(long)]
    pub force: bool,
}

/// `aod config`
#[derive(Debug, Args)]
pub struct ConfigArgs {
    /// What to do with the config.
    #[command(subcommand)]
    pub command: ConfigCommand,
}

/// The subcommands of `aod config`.
#[derive(Debug, Subcommand)]
pub enum ConfigCommand {
    /// Print the effective config as JSON: the file (`--config`), then every `--set`, then
    /// `--seed`; every setting is spelt, those the file leaves out at their defaults. Saved
    /// with `--out`, it runs as it is.
    Show(ConfigShowArgs),
}

/// `aod config show`
#[derive(Debug, Args)]
pub struct ConfigShowArgs {
    /// Also write it to this file (refused where a file is, unless --force).
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Replace the file at --out.
    #[arg(long)]
    pub force: bool,
}

/// `aod run`
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Rerun this stage and every stage after it, even if up to date.
    #[arg(long, value_enum)]
    pub from: Option<crate::pipeline::RunStage>,
    /// Stop after this stage (run or found up to date); the stages after it are left as they are.
    #[arg(long, value_enum)]
    pub until: Option<crate::pipeline::RunStage>,
    /// The run folder; defaults to `runs/<experiment>` (its last component becomes the experiment name).
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Write into a run folder aod did not mark as its own (one an older aod made), replacing
    /// what is in the places of the stages' outputs; the dataset is never replaced.
    #[arg(long)]
    pub force: bool,
}

/// `aod report`
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// The report folder; defaults to `runs/<experiment>/report`.
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Replace what is at --out though aod did not make it there (never a run folder, a dataset or a file).
    #[arg(long)]
    pub force: bool,
}

/// `aod ablate`
#[derive(Debug, Args)]
pub struct AblateArgs {
    /// Which study.
    #[arg(long, value_enum)]
    pub study: crate::study::Study,
    /// Moves an episode may take in the evaluation (at least 1); default: the config's `dqn.max_steps`.
    #[arg(long, value_parser = at_least_one)]
    pub max_steps: Option<usize>,
    /// The study's folder; defaults to `runs/<experiment>/ablate/<study>`.
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Rows made at once, each in a process of its own on one thread (a behaviour-cloning
    /// policy several rows share is made first, on every thread); default: the thread count
    /// (1: one after another in this process, on every thread).
    #[arg(long, value_parser = at_least_one)]
    pub jobs: Option<usize>,
    /// Remake every row, even those already made with the same config; and replace what is at
    /// --out though aod did not make it there (never a run folder, a dataset or a file).
    #[arg(long)]
    pub force: bool,
    /// Make only these rows, by key (`levels-1` to `levels-5`; `original`, `shallow`,
    /// `prediction`, `bc`, `bc-finetune`; `gamma-<G>-lr-<LR>`), comma-separated; the table then
    /// holds them and the rows made before, and names the others as not made yet.
    #[arg(long, value_delimiter = ',', conflicts_with = "one")]
    pub rows: Vec<String>,
    /// Make this one row into the study folder (what the study runs in each child process).
    #[arg(long, hide = true)]
    pub one: Option<String>,
}

/// The split `aod eval` reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum EvalSplit {
    /// The test split: the protocol's figures.
    Test,
    /// The val split: what to decide on.
    Val,
}

/// `aod eval`
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Moves an episode may take before it is stopped (at least 1); default: the config's
    /// `dqn.max_steps` (the step cap T the policies trained with).
    #[arg(long, value_parser = at_least_one)]
    pub max_steps: Option<usize>,
    /// Policies to evaluate, comma-separated (original, random, best-fixed-view,
    /// best-fixed-sequence, greedy, oracle, dccl, bc, dqn); default: all of them, and every
    /// trained one must have finished training.
    #[arg(long, value_delimiter = ',')]
    pub policy: Option<Vec<String>>,
    /// The run's split to evaluate on: `test` (the protocol's) or `val` (what defaults and
    /// checkpoints are chosen on; its results go to `runs/<experiment>/eval-val`).
    #[arg(long, value_enum, default_value_t = EvalSplit::Test)]
    pub split: EvalSplit,
    /// Evaluate on another dataset of the same grid and classes (all its scenarios count as
    /// test); its cache and mAP matrix are built on the way, under the eval folder.
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    /// The eval folder; defaults to `runs/<experiment>/eval` (`eval-val` with `--split val`).
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Episodes of the deployed loop (detector on the live image + policy) to time, per thread
    /// count (0 = skip); default: the config's `eval.speed_episodes`.
    #[arg(long)]
    pub speed_episodes: Option<usize>,
    /// Also write the logged episodes of `--record-policy` to this MCAP file, for Foxglove.
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
    /// Episodes per evaluated scenario and policy to log (in `episodes.json`, and in the MCAP
    /// file), chosen as the config's `record.choose` says; default: the config's
    /// `record.episodes_per_scenario`.
    #[arg(long)]
    pub record_episodes: Option<usize>,
    /// The policy whose episodes go into the MCAP file; default: the config's `record.policy`,
    /// else dqn if evaluated, else the last policy.
    #[arg(long)]
    pub record_policy: Option<String>,
    /// Replace what is at --out (or --record) though aod did not make it there (never a run
    /// folder, a dataset or a file where a folder goes).
    #[arg(long)]
    pub force: bool,
}

/// `aod cache`
#[derive(Debug, Args)]
pub struct CacheArgs {
    /// FPN levels to keep per image, shallowest first (1 = P3 only; up to 5); overrides `cache.levels`.
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=5))]
    pub levels: Option<u8>,
    /// The dataset folder; defaults to the config's `dataset.dir`.
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    /// The detector folder; defaults to `runs/<experiment>/detector`.
    #[arg(long)]
    pub detector: Option<PathBuf>,
    /// The cache folder; defaults to `runs/<experiment>/cache`.
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Rebuild even if the cache is current (same detector, dataset and levels); and replace
    /// what is at --out though it is not a cache aod made (never a run folder, a dataset or a file).
    #[arg(long)]
    pub force: bool,
    /// Print this scenario's mAP matrix as a table (longitude x latitude, one block per distance).
    #[arg(long, value_name = "SCENARIO")]
    pub show_matrix: Option<String>,
}

/// `aod astar-experts`
#[derive(Debug, Args)]
pub struct AstarArgs {
    /// A matrix file to plan over instead of the environment's: by default every image of the
    /// cache (or, with `heldout.folds` on, of the held-out environment) scored by
    /// `environment.metric`; `map50` plans over its `map_matrix.json` itself.
    #[arg(long)]
    pub matrix: Option<PathBuf>,
    /// Output file; defaults to `runs/<experiment>/experts.json`.
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Replace an existing --out file that is not inside a folder aod made.
    #[arg(long)]
    pub force: bool,
}

/// The trainable stages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Stage {
    /// The detector (`detector.head`: FCOS by default), on the training scenarios.
    Detector,
    /// The `heldout.folds` detectors, each without one fold of the training scenarios, and the
    /// held-out environment they give the policies (needs `aod cache`)
    Folds,
    /// Behaviour cloning of the A-star experts (needs `aod cache` and `aod astar-experts`).
    Bc,
    /// Double DQN fine-tuning of the behaviour-cloning policy over the cache.
    Dqn,
    /// DCCL, the paper's baseline, as its authors' code builds it: its benefit, reward, state
    /// and five-tower network, Double DQN end to end from scratch (needs a cache with
    /// `dccl.feature_levels` levels).
    Dccl,
}

/// `aod train`
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Which stage to train.
    #[arg(long, value_enum)]
    pub stage: Stage,
    /// Continue from the last checkpoint in the stage's folder.
    #[arg(long)]
    pub resume: bool,
    /// The stage's folder; defaults to `runs/<experiment>/<stage>`.
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// burn backend; overrides the config's `detector.backend`.
    #[arg(long, value_enum)]
    pub backend: Option<crate::backend::BackendKind>,
    /// Stop after this many optimizer steps, at least 1 (for quick checks; the detector's and bc's
    /// epoch in progress is not saved, so they refuse a budget shorter than one epoch; DQN's
    /// must reach its first learning update, and epsilon still decays over `dqn.updates`, so
    /// `--resume` continues the stopped run; DCCL's counts environment steps and must pass its
    /// warm-up).
    #[arg(long, value_parser = at_least_one)]
    pub max_steps: Option<usize>,
    /// Replace what is at the stage's folder though aod did not make it there (never a run folder, a dataset or a file).
    #[arg(long)]
    pub force: bool,
}

/// `aod detect`
#[derive(Debug, Args)]
pub struct DetectArgs {
    /// The image (PNG or any format the image crate reads), of the size the detector was trained on.
    #[arg(long)]
    pub image: PathBuf,
    /// Also draw the boxes on the image into this PNG.
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// The detector folder; defaults to `runs/<experiment>/detector`.
    #[arg(long)]
    pub detector: Option<PathBuf>,
    /// Replace an existing --out file that is not inside a folder aod made.
    #[arg(long)]
    pub force: bool,
}

/// `aod map`
#[derive(Debug, Args)]
pub struct MapArgs {
    /// Ground truth: a COCO-style annotations file (a dataset's `annotations.json` works).
    #[arg(long)]
    pub gt: PathBuf,
    /// Detections in the COCO results format: a list of {image_id, category_id, bbox, score}.
    #[arg(long)]
    pub detections: PathBuf,
    /// Also report mAP@0.5 of every image alone (an entry of the mAP matrix).
    #[arg(long)]
    pub per_image: bool,
    /// Print the figures as JSON instead of tables.
    #[arg(long)]
    pub json: bool,
    /// Also write the figures as JSON to this file.
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Replace an existing --out file that is not inside a folder aod made.
    #[arg(long)]
    pub force: bool,
}

/// `aod study ...`
#[derive(Debug, Args)]
pub struct StudyArgs {
    /// Which study.
    #[command(subcommand)]
    pub command: StudyCommand,
}

/// The studies.
#[derive(Debug, Subcommand)]
pub enum StudyCommand {
    /// BC, DQN and DCCL trained anew per master seed on the run's detector and cache, each
    /// evaluated on the test split; per policy the mean, IQM and bootstrap 95% intervals, and
    /// P(X > Y) of the pairs the verdict rests on (`runs/<exp>/seeds/summary.json`, `table.md`).
    Seeds(SeedsArgs),
    /// BC, DQN and DCCL trained on the first n training scenarios for each size n, over seeds,
    /// on the run's frozen detector, cache and experts, each evaluated on the same test split:
    /// test mAP, perception gain over the strongest blind control and BC's expert accuracy per
    /// size (`runs/<exp>/scenes/summary.json`, `table.md`). Made for `configs/large.json`.
    Scenes(ScenesArgs),
    /// The paper's Table II over datasets and detection heads: per cell (a dataset's config
    /// with a `detector.head`) its whole run and its seed study, resumable cell by cell and
    /// seed by seed; Table II (original, DCCL, BC, ours with 95% intervals beside the paper's)
    /// and Table III (steps per second) as `runs/table2/table2.json` and `table2.md`.
    Table2(Table2Args),
}

/// `aod study table2`
#[derive(Debug, Args)]
pub struct Table2Args {
    /// One config per dataset, comma-separated (each cell is one of them with a head); default:
    /// `--config`'s.
    #[arg(long, value_delimiter = ',')]
    pub configs: Vec<PathBuf>,
    /// The heads, comma-separated: `fcos`, `retinanet`, `atss`, `centernet`, `faster-rcnn`.
    #[arg(long, value_delimiter = ',', value_enum, default_values_t = crate::config::DetectorHead::ALL)]
    pub heads: Vec<crate::config::DetectorHead>,
    /// Seeds per cell: each config's `seed` and the next ones.
    #[arg(long, default_value_t = 5)]
    pub seeds: usize,
    /// Processes at once, each on one thread: a cell's run, then each of its seeds, a process of
    /// its own (one cell: its run on every thread, then its seeds side by side); default: the
    /// thread count (1: every cell one after another in this process, on every thread)
    #[arg(long)]
    pub jobs: Option<usize>,
    /// The study's folder; defaults to `<runs_dir>/table2` of the first config.
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Make nothing: write the table of the cells already made (their seed study done with the
    /// cell's config and `--seeds` seeds, by whichever build), naming the others as not made.
    /// To look at a grid while another `aod study table2` makes it: give it another `--out`.
    #[arg(long, conflicts_with = "cell")]
    pub table_only: bool,
    /// Make the one cell whose config `--config` is, in this process: its run, then its seeds
    /// (`--jobs` at a time).
    #[arg(long, hide = true)]
    pub cell: bool,
}

/// `aod study scenes`
#[derive(Debug, Args)]
pub struct ScenesArgs {
    /// Training-set sizes in scenarios, comma-separated: the first n of `split.json`'s `train`.
    #[arg(long, value_delimiter = ',', default_values_t = [11, 33, 99])]
    pub sizes: Vec<usize>,
    /// Number of seeds per size: the config's `seed` and the next ones (`--seed` moves the first).
    #[arg(long, default_value_t = 3)]
    pub seeds: usize,
    /// Runs (a size and a seed) made at once, each in a process of its own on one thread;
    /// default: the thread count (1: one after another in this process, on every thread).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// The study's folder; defaults to `runs/<experiment>/scenes`.
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Remake every run, and replace what is at --out though aod did not make it.
    #[arg(long)]
    pub force: bool,
}

/// `aod study seeds`
#[derive(Debug, Args)]
pub struct SeedsArgs {
    /// Number of seeds: the config's `seed` and the next ones (`--seed` moves the first).
    #[arg(long, default_value_t = 5)]
    pub seeds: usize,
    /// Seeds made at once, each in a process of its own on one thread; default: the thread
    /// count (1: one after another in this process, on every thread).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Retrain the detector (and remake the cache, folds and experts) per seed too.
    #[arg(long)]
    pub reseed_detector: bool,
    /// The study's folder; defaults to `runs/<experiment>/seeds`.
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Remake every seed, and replace what is at --out though aod did not make it.
    #[arg(long)]
    pub force: bool,
    /// Make this one seed only (what the study runs in each child process).
    #[arg(long, hide = true)]
    pub one: Option<u64>,
}

/// `aod dataset ...`
#[derive(Debug, Args)]
pub struct DatasetArgs {
    /// What to do with the dataset.
    #[command(subcommand)]
    pub command: DatasetCommand,
}

/// The dataset commands.
#[derive(Debug, Subcommand)]
pub enum DatasetCommand {
    /// Render the built-in synthetic benchmark (images, COCO-style annotations, grid, split).
    Generate(GenerateArgs),
    /// Import DCCL's Small Airport or Virtual Park data (Pascal VOC XML labels, the view in
    /// the file name) into the dataset format.
    #[command(
        after_help = "File names: 3 scene digits, then DCCL's longitude (1-3), latitude (1-4, 1 the nadir) and scale\n(1-5) digits and, for Virtual Park, a brightness digit (1-5): 0072314.xml is scene 7, longitude 2,\nlatitude 3, scale 1, brightness 4. Our state: lon_idx = longitude - 1, lat_idx = 4 - latitude,\nscale_idx = scale - 1 (5 - scale with --scale-order far-first), bright_idx = brightness - 1.\n\nExamples:\n  aod dataset import SA --out datasets/small-airport\n  aod dataset import VP --brightness 3 --out datasets/virtual-park-b3\n  aod dataset import VP --layout vp --split split.json --out datasets/virtual-park"
    )]
    Import(ImportArgs),
    /// Validate a dataset and print its statistics (instances per class, box size per scale, occlusion per view).
    Inspect(InspectArgs),
    /// Draw one scenario's views with their ground-truth boxes on one PNG contact sheet.
    Preview(PreviewArgs),
}

/// `aod dataset generate`
#[derive(Debug, Args)]
pub struct GenerateArgs {
    /// World preset; overrides the config's `dataset.preset`.
    #[arg(long, value_enum)]
    pub preset: Option<crate::world::Preset>,
    /// Output folder; overrides the config's `dataset.dir`.
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Replace the output folder if it exists (never a run folder or a file; a folder that is not
    /// a dataset only if it holds no run folder or dataset).
    #[arg(long)]
    pub force: bool,
}

/// `aod dataset import`
#[derive(Debug, Args)]
pub struct ImportArgs {
    /// The unpacked data: a folder holding the `.xml` labels and their images (`.jpg`, `.jpeg`,
    /// `.png` or `.bmp` of the same name), searched recursively.
    pub source: PathBuf,
    /// Which of DCCL's datasets: sa (Small Airport, 50 states per scene) or vp (Virtual Park);
    /// default: the one most boxes' classes belong to (vp with --brightness).
    #[arg(long, value_enum)]
    pub layout: Option<crate::dataset::import::Layout>,
    /// Virtual Park: import brightness level K (1-5) alone, into the 50-state space (the paper's
    /// Table II uses one level); default: all five, 250 states per scene.
    #[arg(long, value_name = "K", value_parser = clap::value_parser!(u8).range(1..=5))]
    pub brightness: Option<u8>,
    /// The classes in category-id order, comma-separated or a file with one per line; default:
    /// DCCL's 12 aircraft (sa) or 5 vehicles (vp). A label of another class is an error.
    #[arg(long, value_name = "LIST|FILE")]
    pub classes: Option<String>,
    /// The split by scene: `folders` (train / val / test folders on the labels' paths), `seeded`
    /// (3:2 by scene, drawn with --seed, default 0), `auto` (folders when there are any, else
    /// seeded), or a JSON file {"train": [...], "val": [...], "test": [...]} naming scenes as
    /// `sa-007` or `007`. Without val, a fifth of train is held out as val.
    #[arg(long, default_value = "auto", value_name = "auto|folders|seeded|FILE")]
    pub split: crate::dataset::import::SplitChoice,
    /// Which end of DCCL's scale digit is the nearest view (scale_idx 0, the grid's first
    /// distance). A warning says when the boxes suggest the other.
    #[arg(long, value_enum, default_value = "near-first")]
    pub scale_order: crate::dataset::import::ScaleOrder,
    /// Clip boxes that leave their image to it instead of refusing the data.
    #[arg(long)]
    pub clip_boxes: bool,
    /// Output folder; overrides the config's `dataset.dir`.
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Replace the output folder if it exists (never a run folder or a file; a folder that is not
    /// a dataset only if it holds no run folder or dataset).
    #[arg(long)]
    pub force: bool,
}

/// `aod dataset inspect`
#[derive(Debug, Args)]
pub struct InspectArgs {
    /// Dataset folder; defaults to the config's `dataset.dir`.
    pub dir: Option<PathBuf>,
    /// Also write the statistics as JSON to this file.
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Print the statistics as JSON instead of tables.
    #[arg(long)]
    pub json: bool,
    /// Replace an existing --out file that is not inside a folder aod made.
    #[arg(long)]
    pub force: bool,
}

/// `aod dataset preview`
#[derive(Debug, Args)]
pub struct PreviewArgs {
    /// Dataset folder; defaults to the config's `dataset.dir`.
    pub dir: Option<PathBuf>,
    /// The scenario to draw.
    #[arg(long, short)]
    pub scenario: String,
    /// Output PNG; defaults to `runs/<experiment>/preview/<scenario>.png`.
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Replace an existing --out file that is not inside a folder aod made.
    #[arg(long)]
    pub force: bool,
}

/// Parses a count that must be at least 1 (a budget of 0 would do nothing).
fn at_least_one(text: &str) -> Result<usize, String> {
    match text.parse::<usize>() {
        Ok(0) => Err("0 would do nothing: expected at least 1".into()),
        Ok(n) => Ok(n),
        Err(e) => Err(e.to_string()),
    }
}
