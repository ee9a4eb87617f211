//! `aod ablate --study layers|components|hparams`: the paper's ablations (Tables IV to VI) on
//! the run's cache. Every row trains its own policy at the `ablate` section's budget under
//! `runs/<exp>/ablate/<study>/rows/<row>/`, is evaluated by the protocol on the test scenarios,
//! and writes `row.json` when it is done: a study run again skips the rows whose `row.json`
//! holds the same config, so a killed study continues where it stopped. The table goes to
//! `table.json` and `table.md` beside the rows.

use super::train::RlData;
use crate::cli::{AblateArgs, GlobalArgs, Study};
use crate::config::ExperimentConfig;
use crate::detector::trained::TrainedDetector;
use crate::eval::speed::deployed_speed;
use crate::eval::{Chooser, rollout, score};
use crate::planning::ExpertPath;
use crate::policy::Policy;
use crate::policy::input::FeatureTable;
use crate::train::bc::{PolicyFiles, expert_samples, train_bc};
use crate::train::dqn::{RlSpec, train_dqn};
use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// `table.json` (field names are a stable interface; `aod report` reads it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyTable {
    /// `layers`, `components` or `hparams`.
    pub study: String,
    /// Column names, in order.
    pub columns: Vec<String>,
    /// The rows, in order.
    pub rows: Vec<StudyRow>,
    /// What the rows were trained with.
    pub note: String,
}

/// One row: its name and a value per column (numbers or strings).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyRow {
    /// The row's label.
    pub name: String,
    /// Column name to value.
    pub values: BTreeMap<String, Value>,
}

/// `rows/<row>/row.json`: the row and the config it was made with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct RowFile {
    row: StudyRow,
    config: ExperimentConfig,
    what: String,
}

/// How a row's policy is trained.
#[derive(Debug, Clone, PartialEq)]
enum Recipe {
    /// No policy: the detector's own view.
    Original,
    /// DQN only, from a fresh policy.
    RlOnly { prediction_loss: bool },
    /// Behaviour cloning, then DQN with L_P.
    BcThenDqn,
}

/// One row to make.
struct Plan {
    /// Folder name under `rows/`.
    key: String,
    /// The label in the table.
    name: String,
    /// The effective config (policy inputs, BC and DQN settings).
    cfg: ExperimentConfig,
    recipe: Recipe,
    /// Extra columns set by the study.
    fixed: BTreeMap<String, Value>,
}

/// Runs `aod ablate`.
pub fn run(global: &GlobalArgs, args: &AblateArgs) -> Result<()> {
    let cfg = ExperimentConfig::from_args(global)?;
    let study = match args.study {
        Study::Layers => "layers",
        Study::Components => "components",
        Study::Hparams => "hparams",
    };
    let out = args.out.clone().unwrap_or_else(|| cfg.run_dir().join("ablate").join(study));
    let base = row_base(&cfg);
    let (plans, columns, note) = plans(&cfg, &base, args.study);
    let levels = plans.iter().map(|p| p.cfg.policy.feature_levels).max().unwrap_or(1);
    let rl = RlData::load(&cfg, levels, global.quiet)?;
    let experts_path = cfg.run_dir().join("experts.json");
    let det = TrainedDetector::load(&cfg.run_dir().join("detector"))?;
    let started = std::time::Instant::now();
    let mut rows = Vec::new();
    let (mut made, mut kept) = (0, 0);
    for (i, plan) in plans.iter().enumerate() {
        let dir = out.join("rows").join(&plan.key);
        let row_path = dir.join("row.json");
        let mut what = match crate::policy::encoder::layout_tag(plan.cfg.policy.feature_levels) {
            Some(tag) => format!("{:?}, {tag}", plan.recipe),
            None => format!("{:?}", plan.recipe),
        };
        // NOTE: rows made before `environment.metric` existed read back with its default; the
        // tag keeps them from passing for rows of this environment.
        what.push_str(&format!(", environment {}", plan.cfg.environment.metric.label()));
        if !args.force && row_path.exists() {
            let f: RowFile = crate::fsutil::read_json_file(&row_path)?;
            if f.config == plan.cfg && f.what == what {
                rows.push(f.row);
                kept += 1;
                continue;
            }
        }
        if !global.quiet {
            eprintln!("[{}/{}] {study}: {}", i + 1, plans.len(), plan.name);
        }
        let row = make_row(plan, &rl, &experts_path, &det, &dir, args.max_steps, global.quiet)?;
        crate::fsutil::write_json_atomic(&row_path, &RowFile { row: row.clone(), config: plan.cfg.clone(), what })?;
        rows.push(row);
        made += 1;
    }
    let table = StudyTable { study: study.into(), columns, rows, note };
    crate::fsutil::write_json_atomic(&out.join("table.json"), &table)?;
    crate::fsutil::write_atomic(&out.join("table.md"), markdown(&table).as_bytes())?;
    print!("{}", markdown(&table));
    println!(
        "ablate {study}: {} rows ({made} made, {kept} kept), {:.1} s; {}",
        table.rows.len(),
        started.elapsed().as_secs_f64(),
        out.join("table.md").display()
    );
    Ok(())
}

/// The run's config at the ablation budget: BC epochs and DQN updates from `ablate`.
fn row_base(cfg: &ExperimentConfig) -> ExperimentConfig {
    let mut c = cfg.clone();
    c.bc.epochs = cfg.ablate.bc_epochs;
    c.dqn.updates = cfg.ablate.dqn_updates;
    c.dqn.eval_every_steps = c.dqn.eval_every_steps.min(c.dqn.updates.div_ceil(4).max(1));
    c.dqn.finetune_encoder = false;
    c
}

/// The rows of `study`, its columns and its note.
fn plans(cfg: &ExperimentConfig, base: &ExperimentConfig, study: Study) -> (Vec<Plan>, Vec<String>, String) {
    let cols = |c: &[&str]| c.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let budget = format!(
        "each row: {} BC epoch(s) where it clones, {} DQN updates (encoder frozen unless the row says fine-tuned: {} updates), evaluated on the test scenarios, max {} steps",
        cfg.ablate.bc_epochs, cfg.ablate.dqn_updates, cfg.ablate.finetune_updates, base.dqn.max_steps
    );
    let plan = |key: String, name: String, cfg: ExperimentConfig, recipe: Recipe, fixed: &[(&str, Value)]| Plan {
        key,
        name,
        cfg,
        recipe,
        fixed: fixed.iter().map(|(k, v)| (k.to_string(), v.clone())).collect(),
    };
    match study {
        Study::Layers => {
            let rows = (1..=5)
                .map(|l| {
                    let mut c = base.clone();
                    c.policy.feature_levels = l;
                    let name = if l == 1 { "1 level (P3)".to_string() } else { format!("{l} levels (P3-P{})", l + 2) };
                    plan(format!("levels-{l}"), name, c, Recipe::BcThenDqn, &[("levels", Value::from(l))])
                })
                .collect();
            (
                rows,
                cols(&["levels", "mAP", "gap closed", "mean steps", "steps/s"]),
                format!(
                    "Table V. {budget}; steps/s: the deployed loop (detector on the live image + policy), 1 thread"
                ),
            )
        }
        Study::Components => {
            let mut fine = base.clone();
            fine.dqn.finetune_encoder = true;
            fine.dqn.updates = cfg.ablate.finetune_updates;
            fine.dqn.eval_every_steps = fine.dqn.updates.div_ceil(4).max(1);
            let rows = vec![
                plan("original".into(), "original".into(), base.clone(), Recipe::Original, &[]),
                plan(
                    "shallow".into(),
                    "+ shallow features (RL only)".into(),
                    base.clone(),
                    Recipe::RlOnly { prediction_loss: false },
                    &[],
                ),
                plan(
                    "prediction".into(),
                    "+ action prediction".into(),
                    base.clone(),
                    Recipe::RlOnly { prediction_loss: true },
                    &[],
                ),
                plan("bc".into(), "+ behaviour cloning".into(), base.clone(), Recipe::BcThenDqn, &[]),
                plan(
                    "bc-finetune".into(),
                    "+ behaviour cloning, encoder fine-tuned".into(),
                    fine,
                    Recipe::BcThenDqn,
                    &[],
                ),
            ];
            (
                rows,
                cols(&["mAP", "gap closed", "mean steps"]),
                format!(
                    "Table VI. {budget}; RL-only rows start from a fresh policy whose encoder stays at its random initialisation"
                ),
            )
        }
        Study::Hparams => {
            let mut rows = Vec::new();
            for &g in &cfg.ablate.gammas {
                for &lr in &cfg.ablate.learning_rates {
                    let mut c = base.clone();
                    c.dqn.gamma = g;
                    c.dqn.learning_rate = lr;
                    rows.push(plan(
                        format!("gamma-{g}-lr-{lr}"),
                        format!("gamma {g}, lr {lr}"),
                        c,
                        Recipe::BcThenDqn,
                        &[("gamma", Value::from(g)), ("learning rate", Value::from(lr))],
                    ));
                }
            }
            (
                rows,
                cols(&["gamma", "learning rate", "mAP", "gap closed"]),
                format!("Table IV. {budget}; every row starts from the same behaviour-cloning policy"),
            )
        }
    }
}

/// Trains and evaluates one row in `dir`.
fn make_row(
    plan: &Plan,
    rl: &RlData,
    experts_path: &Path,
    det: &TrainedDetector,
    dir: &Path,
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
            let device =
                crate::backend::training_device(cfg.detector.backend, crate::world::mix_seed(&[cfg.seed, 0xAB]));
            let start = Policy::new(&table.level_channels, table.box_values, grid.n_views() + grid.n_scale(), &device);
            let inputs = rl.inputs(&table);
            let spec = RlSpec { prediction_loss, ..RlSpec::paper(cfg, &inputs.world) };
            Some(train_dqn(cfg, start, &spec, &inputs, &PolicyFiles::new(&dir.join("dqn")), None, quiet)?.0)
        }
        Recipe::BcThenDqn => {
            let bc = shared_bc(cfg, rl, &table, experts_path, dir, quiet)?;
            let inputs = rl.inputs(&table);
            let spec = RlSpec::paper(cfg, &inputs.world);
            Some(train_dqn(cfg, bc, &spec, &inputs, &PolicyFiles::new(&dir.join("dqn")), None, quiet)?.0)
        }
    };
    let mut chooser = match &policy {
        None => Chooser::Original,
        Some(p) => Chooser::Network { policy: p, table: &table, device: &plain, embeddings: None },
    };
    let episodes = rollout(&world, &rl.test, &mut chooser, max_steps);
    let mut r = score(&world, &episodes, max_steps, 1.0);
    let original = score(&world, &rollout(&world, &rl.test, &mut Chooser::Original, max_steps), max_steps, 1.0);
    let oracle = score(&world, &rollout(&world, &rl.test, &mut Chooser::Oracle, max_steps), max_steps, 1.0);
    r.gap_closed =
        ((oracle.map - original.map).abs() > 1e-12).then(|| (r.map - original.map) / (oracle.map - original.map));
    let mut values = plan.fixed.clone();
    values.insert("mAP".into(), Value::from(r.map));
    values.insert("gap closed".into(), r.gap_closed.map_or(Value::Null, Value::from));
    values.insert("mean steps".into(), Value::from(r.mean_steps));
    if plan.fixed.contains_key("levels")
        && let Some(p) = &policy
    {
        let n = grid.len();
        let starts: Vec<_> = (0..16)
            .map(|i| (rl.test[i % rl.test.len()], grid.state_at((i * 37 + 11) % n).expect("on the grid")))
            .collect();
        let s = deployed_speed(&rl.ds, det, p, &cfg.policy, &starts, max_steps, 1)?;
        values.insert("steps/s".into(), Value::from(s.steps_per_s));
    }
    Ok(StudyRow { name: plan.name.clone(), values })
}

/// The behaviour-cloning policy of `cfg` (training device): the run's own `policy-bc` when it
/// was trained with the same BC settings, policy inputs and seed; else trained once per distinct
/// setting and expert file under the study's `bc-<fingerprint>` folder and reused by the rows
/// that share it.
fn shared_bc(
    cfg: &ExperimentConfig,
    rl: &RlData,
    table: &FeatureTable,
    experts_path: &Path,
    row_dir: &Path,
    quiet: bool,
) -> Result<Policy> {
    let grid = &rl.cache.header.grid;
    let device = crate::backend::training_device(cfg.detector.backend, crate::world::mix_seed(&[cfg.seed, 0xBC]));
    // The run's own BC policy serves when it was trained with the same settings.
    let own = PolicyFiles::new(&cfg.run_dir().join("policy-bc"));
    if own.metrics().exists()
        && let Ok(c) = ExperimentConfig::load(&own.config())
        && (c.bc == cfg.bc && c.policy == cfg.policy && c.seed == cfg.seed)
    {
        return Ok(crate::train::bc::load_policy(&own.dir, table, grid, &device)?.0);
    }
    // The experts it imitates count too: another environment (`heldout`) plans other paths.
    let experts_sum = crate::fsutil::checksum_files(&[experts_path.to_path_buf()])?;
    let mut key = serde_json::to_string(&(&cfg.bc, &cfg.policy, cfg.seed, experts_sum))?;
    if let Some(tag) = crate::policy::encoder::layout_tag(cfg.policy.feature_levels) {
        key.push_str(tag); // not a BC policy of the earlier layout
    }
    let sum = crate::fsutil::checksum_bytes(key.as_bytes());
    let dir: PathBuf = row_dir.parent().context("rows live in a folder")?.join(format!("bc-{sum}"));
    let files = PolicyFiles::new(&dir);
    if files.metrics().exists() {
        return Ok(crate::train::bc::load_policy(&dir, table, grid, &device)?.0);
    }
    if !experts_path.exists() {
        bail!("no expert paths at {} (plan them with `aod astar-experts`)", experts_path.display());
    }
    let experts: Vec<ExpertPath> = crate::fsutil::read_json_file(experts_path)?;
    let pos = |name: &str| rl.cache.header.scenarios.iter().position(|s| s == name);
    let train = expert_samples(&experts, "train", grid, &pos)?;
    let test = expert_samples(&experts, "test", grid, &pos)?;
    let (_, report) = train_bc(cfg, table, grid, &train, &test, &files, false, None, quiet)?;
    crate::fsutil::write_json_atomic(&files.metrics(), &report)?;
    Ok(crate::train::bc::load_policy(&dir, table, grid, &device)?.0)
}

/// The table as markdown.
pub fn markdown(t: &StudyTable) -> String {
    let mut s = format!("| row | {} |\n|---|{}\n", t.columns.join(" | "), "---|".repeat(t.columns.len()));
    for r in &t.rows {
        let cells: Vec<String> = t
            .columns
            .iter()
            .map(|c| match r.values.get(c) {
                Some(Value::Number(n)) => {
                    let x = n.as_f64().unwrap_or(f64::NAN);
                    if n.is_f64() && c != "learning rate" && c != "gamma" { format!("{x:.4}") } else { n.to_string() }
                }
                Some(Value::String(v)) => v.clone(),
                _ => "-".into(),
            })
            .collect();
        s.push_str(&format!("| {} | {} |\n", r.name, cells.join(" | ")));
    }
    s.push_str(&format!("\n{}\n", t.note));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_study_plans_the_paper_rows_at_the_ablation_budget() {
        let mut cfg = ExperimentConfig::default();
        cfg.ablate.gammas = vec![0.97, 0.99];
        cfg.ablate.learning_rates = vec![0.01, 0.001, 0.0001];
        let base = row_base(&cfg);
        assert_eq!((base.bc.epochs, base.dqn.updates, base.dqn.finetune_encoder), (1, 30_000, false));
        let (layers, cols, _) = plans(&cfg, &base, Study::Layers);
        let levels: Vec<usize> = layers.iter().map(|p| p.cfg.policy.feature_levels).collect();
        assert_eq!(levels, [1, 2, 3, 4, 5]);
        assert!(layers.iter().all(|p| p.recipe == Recipe::BcThenDqn) && cols.contains(&"steps/s".to_string()));
        let (comp, _, _) = plans(&cfg, &base, Study::Components);
        let recipes: Vec<&Recipe> = comp.iter().map(|p| &p.recipe).collect();
        assert_eq!(
            recipes,
            [
                &Recipe::Original,
                &Recipe::RlOnly { prediction_loss: false },
                &Recipe::RlOnly { prediction_loss: true },
                &Recipe::BcThenDqn,
                &Recipe::BcThenDqn
            ]
        );
        assert!(comp[4].cfg.dqn.finetune_encoder && comp[4].cfg.dqn.updates == cfg.ablate.finetune_updates);
        let (grid, _, _) = plans(&cfg, &base, Study::Hparams);
        let pairs: Vec<(f64, f64)> = grid.iter().map(|p| (p.cfg.dqn.gamma, p.cfg.dqn.learning_rate)).collect();
        assert_eq!(pairs.len(), 6);
        assert_eq!((pairs[0], pairs[5]), ((0.97, 0.01), (0.99, 0.0001)));
        // Every row has its own folder, and the shared BC setting is the same across the grid.
        let keys: std::collections::HashSet<&str> = grid.iter().map(|p| p.key.as_str()).collect();
        assert_eq!(keys.len(), 6);
        assert!(grid.iter().all(|p| p.cfg.bc == grid[0].cfg.bc && p.cfg.policy == grid[0].cfg.policy));
    }

    #[test]
    fn the_markdown_table_has_a_line_per_row_and_dashes_for_missing_values() {
        let row = |name: &str, map: Value| StudyRow {
            name: name.into(),
            values: [("mAP".to_string(), map), ("levels".to_string(), Value::from(2))].into_iter().collect(),
        };
        let t = StudyTable {
            study: "layers".into(),
            columns: vec!["levels".into(), "mAP".into()],
            rows: vec![row("a", Value::from(0.65432)), row("b", Value::Null)],
            note: "budget".into(),
        };
        let md = markdown(&t);
        assert!(md.contains("| row | levels | mAP |"), "{md}");
        assert!(md.contains("| a | 2 | 0.6543 |"), "{md}");
        assert!(md.contains("| b | 2 | - |"), "{md}");
        assert!(md.trim_end().ends_with("budget"));
    }
}
