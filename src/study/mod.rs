//! The paper's ablations (Tables IV to VI) on the run's cache, as `aod ablate` runs them. Every
//! row trains its own policy at the `ablate` section's budget under
//! `runs/<exp>/ablate/<study>/rows/<row>/`, is evaluated by the protocol on the test scenarios,
//! and writes `row.json` last: a study run again keeps the rows whose `row.json` has the same
//! fingerprint (the row's config, its recipe and [`ROW_FORMAT`]), so a killed study continues
//! where it stopped. The table goes to `table.json` and `table.md` beside the rows.

mod plan;
pub mod scenes;
pub mod seeds;
pub mod summary;
mod table;

pub use plan::{Plan, Recipe, Study, plans, row_base};
pub use table::{StudyRow, StudyTable};

use crate::artifacts::{StudyFiles, TrainedPolicy};
use crate::config::ExperimentConfig;
use crate::detector::trained::TrainedDetector;
use crate::eval::speed::{deployed_speed, speed_starts};
use crate::eval::{Chooser, gap_closed, rollout, score};
use crate::policy::input::FeatureTable;
use crate::policy::{Agent, AodAgent, Policy, load_policy};
use crate::seeds::{BC, RL_ONLY_DEVICE, mix_seed};
use crate::train::bc::{expert_samples, train_bc};
use crate::train::checkpoint::LoopOptions;
use crate::train::dqn::{RlSpec, train_dqn};
use crate::train::{RlData, read_experts};
use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Bumped when a row's meaning changes (what it trains or how it is scored): every kept row
/// with another number is made again.
pub const ROW_FORMAT: u32 = 1;

/// `rows/<row>/row.json`: the row and the config it was made with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct RowFile {
    row: StudyRow,
    config: ExperimentConfig,
    what: String,
    /// The row's fingerprint (older files have none: their rows are made again).
    #[serde(default)]
    fingerprint: String,
}

/// What [`run_study`] made.
#[derive(Debug, Clone)]
pub struct StudyOutcome {
    /// The table, as written.
    pub table: StudyTable,
    /// Rows trained in this call.
    pub made: usize,
    /// Rows kept from an earlier call.
    pub kept: usize,
    /// Wall time in seconds.
    pub seconds: f64,
    /// The markdown file.
    pub markdown: PathBuf,
}

/// How [`run_study`] runs a study.
#[derive(Debug, Clone)]
pub struct StudyOptions {
    /// Which study.
    pub study: Study,
    /// The study's folder; default `runs/<exp>/ablate/<study>`.
    pub out: Option<PathBuf>,
    /// Moves an episode may take in each row's evaluation.
    pub max_steps: usize,
    /// Rows made at once, each in a process of its own on one thread (1: one after another in
    /// this process, on every thread).
    pub jobs: usize,
    /// Remake every row (of `rows`).
    pub force: bool,
    /// The keys of the rows to make (empty: all); the others are kept when made already and
    /// left out of the table when not.
    pub rows: Vec<String>,
}

/// A row's `what` (its recipe, the encoder's layout, the environment): part of its fingerprint.
fn row_what(plan: &Plan) -> String {
    let mut what =
        match crate::policy::encoder::layout_tag(plan.cfg.policy.feature_levels, plan.cfg.policy.deeper_levels) {
            Some(tag) => format!("{:?}, {tag}", plan.recipe),
            None => format!("{:?}", plan.recipe),
        };
    // NOTE: rows made before `environment.metric` existed read back with its default; the
    // tag keeps them from passing for rows of this environment.
    what.push_str(&format!(", environment {}", plan.cfg.environment.metric.label()));
    what
}

/// What every row is made from: the run's cache (its id) and experts (their digest).
type RowInputs = (String, String);

/// The [`RowInputs`] of the run of `cfg`.
fn row_inputs(cfg: &ExperimentConfig) -> Result<RowInputs> {
    let run = cfg.run();
    let header = crate::cache::CacheHeader::read(&run.cache().dir)
        .with_context(|| format!("the run's cache at {}", run.cache().dir.display()))?;
    Ok((header.id(), crate::fsutil::digest_file(&run.experts()).unwrap_or_default()))
}

/// The row's fingerprint: its config, its `what`, [`ROW_FORMAT`] and what it is made from.
fn row_fingerprint(plan: &Plan, inputs: &RowInputs) -> String {
    crate::fsutil::fingerprint(&(&plan.cfg, &row_what(plan), ROW_FORMAT, inputs))
}

/// The row in `row_path` when it was made with `fingerprint`.
fn kept_row(row_path: &Path, fingerprint: &str) -> Result<Option<StudyRow>> {
    if !row_path.exists() {
        return Ok(None);
    }
    let f: RowFile = crate::fsutil::read_json_file(row_path)?;
    Ok((f.fingerprint == fingerprint).then_some(f.row))
}

/// The study's config file, which the rows' child processes read.
fn study_config(files: &StudyFiles) -> PathBuf {
    files.dir.join("config.json")
}

/// Runs the study of `opts` for the run of `cfg`: each row not kept from an earlier call is
/// trained and evaluated (in this process, or with `jobs` above 1 in child processes side by
/// side), then the table is written.
pub fn run_study(cfg: &ExperimentConfig, opts: &StudyOptions, quiet: bool) -> Result<StudyOutcome> {
    let study = opts.study;
    let run = cfg.run();
    let files = opts.out.as_deref().map_or_else(|| run.study(study.name()), StudyFiles::new);
    let made_by = crate::artifacts::make_study(study.name());
    let _lock = crate::outputs::begin_output_dir(&files.dir, crate::outputs::Kind::Study, &made_by, &run, opts.force)?;
    let base = row_base(cfg);
    let (plans, columns, note) = plans(cfg, &base, study);
    let selected = selection(&plans, &opts.rows, study)?;
    let started = std::time::Instant::now();
    let inputs = row_inputs(cfg)?;
    let mut rows: Vec<Option<StudyRow>> = Vec::new();
    for (plan, &chosen) in plans.iter().zip(&selected) {
        let kept = if opts.force && chosen {
            None
        } else {
            kept_row(&files.row_file(&plan.key), &row_fingerprint(plan, &inputs))?
        };
        rows.push(kept);
    }
    let todo: Vec<usize> = (0..plans.len()).filter(|&i| rows[i].is_none() && selected[i]).collect();
    let kept = rows.iter().filter(|r| r.is_some()).count();
    let made = todo.len();
    if !todo.is_empty() {
        // Loaded here even when the rows are made in child processes: what they all need is
        // checked once, before any of them starts.
        let levels = todo.iter().map(|&i| plans[i].cfg.policy.feature_levels).max().unwrap_or(1);
        let maker = RowMaker::new(cfg, levels, inputs, quiet)?;
        if opts.jobs > 1 && todo.len() > 1 {
            let plans_todo: Vec<&Plan> = todo.iter().map(|&i| &plans[i]).collect();
            make_rows_side_by_side(cfg, &maker, &files, &plans_todo, opts, quiet)?;
            // Only the rows the children made: a row left out by `--rows` stays missing.
            for &i in &todo {
                let f: RowFile = crate::fsutil::read_json_file(&files.row_file(&plans[i].key))?;
                rows[i] = Some(f.row);
            }
        } else {
            for (n, &i) in todo.iter().enumerate() {
                if !quiet {
                    eprintln!("[{}/{}] {}: {}", n + 1, todo.len(), study.name(), plans[i].name);
                }
                rows[i] = Some(maker.make(&plans[i], &files, opts.max_steps, quiet)?);
            }
        }
    }
    let missing: Vec<String> =
        plans.iter().zip(&rows).filter(|(_, r)| r.is_none()).map(|(p, _)| p.name.clone()).collect();
    let rows: Vec<StudyRow> = rows.into_iter().flatten().collect();
    let table = StudyTable { study: study.name().into(), columns, rows, note, missing };
    crate::fsutil::write_json_atomic(&files.table(), &table)?;
    crate::fsutil::write_atomic(&files.markdown(), table.markdown().as_bytes())?;
    Ok(StudyOutcome { table, made, kept, seconds: started.elapsed().as_secs_f64(), markdown: files.markdown() })
}

/// Per row of `plans`, whether `keys` (empty: every row) selects it; an unknown key is an
/// error naming the study's rows.
fn selection(plans: &[Plan], keys: &[String], study: Study) -> Result<Vec<bool>> {
    if let Some(bad) = keys.iter().find(|k| !plans.iter().any(|p| &p.key == *k)) {
        let all: Vec<&str> = plans.iter().map(|p| p.key.as_str()).collect();
        bail!("--rows {bad}: the {} study has no such row (its rows: {})", study.name(), all.join(", "));
    }
    Ok(plans.iter().map(|p| keys.is_empty() || keys.contains(&p.key)).collect())
}

/// Makes row `key` of `study` into the study folder `out` (default `runs/<exp>/ablate/<study>`),
/// as a child process of [`run_study`] does: the parent holds the folder's lock and has made
/// the behaviour-cloning policies that several rows share.
pub fn make_one_row(cfg: &ExperimentConfig, opts: &StudyOptions, key: &str, quiet: bool) -> Result<StudyRow> {
    let files = opts.out.as_deref().map_or_else(|| cfg.run().study(opts.study.name()), StudyFiles::new);
    if !files.dir.is_dir() {
        bail!("{} is not a study folder: `--one` makes a row of a study `aod ablate` started", files.dir.display());
    }
    // Held already when `aod ablate` started this process (it hands its lock over).
    let _lock = crate::outputs::lock_for(&files.dir, &cfg.run())?;
    let base = row_base(cfg);
    let (plans, _, _) = plans(cfg, &base, opts.study);
    let Some(plan) = plans.iter().find(|p| p.key == key) else {
        let keys: Vec<&str> = plans.iter().map(|p| p.key.as_str()).collect();
        bail!("--one {key}: the {} study has no such row (its rows: {})", opts.study.name(), keys.join(", "));
    };
    let maker = RowMaker::new(cfg, plan.cfg.policy.feature_levels, row_inputs(cfg)?, quiet)?;
    let row = maker.make(plan, &files, opts.max_steps, quiet)?;
    println!("{}: {}", plan.name, row.summary());
    Ok(row)
}

/// Makes the rows `todo` in child processes (`aod --config <folder>/config.json ablate --study S
/// --one <row> --out <folder>`), `opts.jobs` at a time on one thread each, logs at
/// `<folder>/rows/<row>.log`. A behaviour-cloning policy that several of them share is made here
/// first, so that no two processes train it.
fn make_rows_side_by_side(
    cfg: &ExperimentConfig,
    maker: &RowMaker,
    files: &StudyFiles,
    todo: &[&Plan],
    opts: &StudyOptions,
    quiet: bool,
) -> Result<()> {
    let experts_sum = crate::fsutil::checksum_files(std::slice::from_ref(&maker.experts))?;
    let mut by_bc: std::collections::BTreeMap<String, Vec<&Plan>> = Default::default();
    for plan in todo.iter().filter(|p| p.recipe == Recipe::BcThenDqn) {
        by_bc.entry(bc_fingerprint(&plan.cfg, &experts_sum)).or_default().push(plan);
    }
    for plan in by_bc.values().filter(|v| v.len() > 1).map(|v| v[0]) {
        let table = FeatureTable::for_policy(&maker.rl.cache, &plan.cfg.policy)?;
        if !quiet {
            eprintln!("{}: the behaviour-cloning policy its rows share", opts.study.name());
        }
        shared_bc(&plan.cfg, &maker.rl, &table, &maker.experts, files, quiet)?;
    }
    // The children write under the lock this process holds, and end when it does.
    let handoff = crate::outputs::handoff_env(&crate::outputs::lock_target(&files.dir, &cfg.run()))?;
    crate::fsutil::write_json_atomic(&study_config(files), cfg)?;
    std::fs::create_dir_all(files.dir.join("rows")).with_context(|| format!("writing {}", files.dir.display()))?;
    // The longest rows first (more levels cost more), so the last to start is a short one.
    let mut order: Vec<&&Plan> = todo.iter().collect();
    order.sort_by_key(|p| std::cmp::Reverse(p.cfg.policy.feature_levels));
    let children: Vec<crate::study::seeds::ChildJob> = order
        .into_iter()
        .map(|plan| {
            let mut args: Vec<std::ffi::OsString> = vec!["--config".into(), study_config(files).into()];
            args.extend(["ablate", "--study", opts.study.name(), "--one", &plan.key].map(Into::into));
            args.extend(["--max-steps".into(), opts.max_steps.to_string().into()]);
            args.extend(["--out".into(), files.dir.clone().into_os_string()]);
            let log = files.dir.join("rows").join(format!("{}.log", plan.key));
            crate::study::seeds::ChildJob { label: format!("row {}", plan.key), args, log, env: handoff.to_vec() }
        })
        .collect();
    crate::study::seeds::run_children(&children, opts.jobs, "rows", quiet)
}

/// What every row of a study reads: the run's data, its detector and its experts.
struct RowMaker {
    rl: RlData,
    det: TrainedDetector,
    experts: PathBuf,
    inputs: RowInputs,
}

impl RowMaker {
    /// Loads the run of `cfg` (whose [`RowInputs`] are `inputs`) with `levels` feature levels;
    /// refused when it has no test scenario.
    fn new(cfg: &ExperimentConfig, levels: usize, inputs: RowInputs, quiet: bool) -> Result<Self> {
        let run = cfg.run();
        let rl = RlData::load(cfg, levels, quiet)?;
        crate::dataset::split::require_scenarios(
            &rl.ds.split,
            &rl.ds.root,
            &[crate::dataset::split::SplitList::Test],
            "`aod ablate` evaluates every row",
        )?;
        let det = TrainedDetector::load(&run.detector().dir)?;
        Ok(Self { rl, det, experts: run.experts(), inputs })
    }

    /// Trains and evaluates `plan`'s row and writes its `row.json` last.
    fn make(&self, plan: &Plan, files: &StudyFiles, max_steps: usize, quiet: bool) -> Result<StudyRow> {
        let fingerprint = row_fingerprint(plan, &self.inputs);
        let row_path = files.row_file(&plan.key);
        let _ = std::fs::remove_file(&row_path); // a killed row must not look finished
        let row = make_row(plan, &self.rl, &self.experts, &self.det, files, max_steps, quiet)?;
        let file = RowFile { row: row.clone(), config: plan.cfg.clone(), what: row_what(plan), fingerprint };
        crate::fsutil::write_json_atomic(&row_path, &file)?;
        Ok(row)
    }
}

/// Trains and evaluates one row into its folder of `files`.
fn make_row(
    plan: &Plan,
    rl: &RlData,
    experts_path: &Path,
    det: &TrainedDetector,
    files: &StudyFiles,
    max_steps: usize,
    quiet: bool,
) -> Result<StudyRow> {
    let cfg = &plan.cfg;
    let grid = &rl.cache.header.grid;
    let world = rl.data.world(grid, rl.ds.categories.len());
    let plain = crate::backend::device(cfg.detector.backend, cfg.seed);
    let table = FeatureTable::for_policy(&rl.cache, &cfg.policy)?;
    let policy: Option<Policy> = match plan.recipe {
        Recipe::Original => None,
        Recipe::RlOnly { prediction_loss } => {
            let device = crate::backend::training_device(cfg.detector.backend, mix_seed(&[cfg.seed, RL_ONLY_DEVICE]));
            let start = Policy::for_grid(&table.level_channels(), table.box_values, grid, &device);
            let inputs = rl.inputs(&table, &cfg.policy);
            let spec = RlSpec { prediction_loss, ..RlSpec::paper(cfg, &inputs.world) };
            Some(train_dqn(cfg, start, &spec, &inputs, &files.row_policy(&plan.key), &LoopOptions::default(), quiet)?.0)
        }
        Recipe::BcThenDqn => {
            let bc = shared_bc(cfg, rl, &table, experts_path, files, quiet)?;
            let inputs = rl.inputs(&table, &cfg.policy);
            let spec = RlSpec::paper(cfg, &inputs.world);
            Some(train_dqn(cfg, bc, &spec, &inputs, &files.row_policy(&plan.key), &LoopOptions::default(), quiet)?.0)
        }
    };
    let agent = policy.map(|p| AodAgent::new(p, &table, &cfg.policy, &rl.cache.header.levels));
    let test_records: Vec<usize> = rl.test.iter().flat_map(|&k| k * grid.len()..(k + 1) * grid.len()).collect();
    let embeddings = agent.as_ref().map(|a| a.embed_records(&test_records, &plain));
    let mut chooser = match (&agent, &embeddings) {
        (Some(agent), Some(embeddings)) => Chooser::Network { agent, device: &plain, embeddings },
        _ => Chooser::Original,
    };
    let episodes = rollout(&world, &rl.test, &mut chooser, max_steps);
    let mut r = score(&world, &episodes, max_steps, 1.0);
    let original = score(&world, &rollout(&world, &rl.test, &mut Chooser::Original, max_steps), max_steps, 1.0);
    let oracle = score(&world, &rollout(&world, &rl.test, &mut Chooser::Oracle, max_steps), max_steps, 1.0);
    r.gap_closed = gap_closed(r.map, original.map, oracle.map);
    let mut values = plan.fixed.clone();
    values.insert("mAP".into(), Value::from(r.map));
    values.insert("gap closed".into(), r.gap_closed.map_or(Value::Null, Value::from));
    values.insert("mean steps".into(), Value::from(r.mean_steps));
    if plan.fixed.contains_key("levels")
        && let Some(agent) = &agent
    {
        let starts = speed_starts(&rl.test, grid, 16);
        let s = deployed_speed(&rl.ds, det, agent, &starts, max_steps, 1)?;
        values.insert("steps/s".into(), Value::from(s.steps_per_s));
    }
    Ok(StudyRow { name: plan.name.clone(), values })
}

/// The shared behaviour-cloning policy's fingerprint: BC's settings, the policy's inputs, the
/// seed, the experts (`experts_sum`) and a multi-level policy's encoder layout.
fn bc_fingerprint(cfg: &ExperimentConfig, experts_sum: &str) -> String {
    let layout = crate::policy::encoder::layout_tag(cfg.policy.feature_levels, cfg.policy.deeper_levels);
    crate::fsutil::fingerprint(&(&cfg.bc, &cfg.policy, cfg.seed, experts_sum, layout))
}

/// The behaviour-cloning policy of `cfg` (training device): the run's own `policy-bc` when it
/// was trained with the same BC settings, policy inputs and seed; else trained once per distinct
/// setting and expert file under the study's `rows/bc-<fingerprint>` folder and reused by the
/// rows that share it.
fn shared_bc(
    cfg: &ExperimentConfig,
    rl: &RlData,
    table: &FeatureTable,
    experts_path: &Path,
    files: &StudyFiles,
    quiet: bool,
) -> Result<Policy> {
    let grid = &rl.cache.header.grid;
    let cache_id = rl.cache.header.id();
    let device = crate::backend::training_device(cfg.detector.backend, mix_seed(&[cfg.seed, BC]));
    // The run's own BC policy serves when it was trained with the same settings.
    let own = cfg.run().policy(TrainedPolicy::Bc);
    if own.is_finished()
        && let Ok(c) = ExperimentConfig::load(&own.config())
        && (c.bc == cfg.bc && c.policy == cfg.policy && c.seed == cfg.seed)
    {
        return Ok(load_policy(
            &own.dir,
            table,
            grid,
            &device,
            &[("cache", &cache_id)],
            TrainedPolicy::Bc.make_with(),
        )?
        .0);
    }
    // The experts it imitates count too: another environment (`heldout`) plans other paths; and
    // a multi-level policy's encoder layout (not a BC policy of the earlier layout).
    let experts = read_experts(experts_path, cfg, &rl.cache)?;
    let experts_sum = crate::fsutil::checksum_files(&[experts_path.to_path_buf()])?;
    let shared = files.shared_bc(&bc_fingerprint(cfg, &experts_sum));
    let remake = "aod ablate (with --force)";
    if shared.is_finished() {
        return Ok(load_policy(&shared.dir, table, grid, &device, &[("cache", &cache_id)], remake)?.0);
    }
    let pos = |name: &str| rl.cache.header.scenarios.iter().position(|s| s == name);
    let train = expert_samples(&experts, "train", grid, &pos)?;
    let test = expert_samples(&experts, "test", grid, &pos)?;
    let (_, report) = train_bc(cfg, table, grid, &train, &test, &shared, false, None, quiet)?;
    crate::provenance::record(
        &shared.dir,
        &shared.weights(),
        &[("cache", cache_id.clone()), ("experts", experts_sum)],
    )?;
    crate::fsutil::write_json_atomic(&shared.metrics(), &report)?;
    Ok(load_policy(&shared.dir, table, grid, &device, &[("cache", &cache_id)], remake)?.0)
}
