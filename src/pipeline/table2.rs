//! `aod study table2`: the paper's Table II (and Table III) over datasets and detection heads.
//! Each cell is one dataset's config (`configs/default.json` for CARLA-AOD, `configs/sa.json`,
//! `configs/vp.json`) with one `detector.head`: its whole pipeline (`aod run`, [`run_all`])
//! and its seed study ([`run_seed_study`]), in the run folder `runs/<name>` for FCOS and
//! `runs/<name>-<head>` for the others (so the FCOS cell of the default benchmark is
//! `runs/default` itself, and `configs/retinanet.json` runs what the RetinaNet cell runs).
//!
//! Resumable cell by cell and seed by seed: a cell whose stages are current and whose seeds are
//! made costs the content checks only; a killed cell continues where its run or its seed study
//! stopped. With `--jobs` above 1 and several cells, the work runs side by side in processes of
//! their own on one thread each: every cell's run (`<out>/cells/<cell>.log`), and once a run is
//! made each of its seeds (`runs/<cell>/seeds/seed-<S>.log`), so a core a short cell leaves is
//! taken by another cell's run or seeds; every dataset is first made (or found current) once, in
//! this process, so that no two cells write one dataset. A single cell runs here, on every
//! thread, its seeds `--jobs` at a time. Then `<out>/table2.json` and
//! `table2.md`: per cell, the test mAP@0.5 of original, DCCL, BC and ours (DQN) over its seeds
//! with 95% bootstrap intervals, whether the seeds resolve ours against DCCL and BC, the
//! detector's own test mAP@0.5 and the paper's row of that head on that dataset; and Table
//! III, the deployed loop's steps per second of ours and DCCL's on one thread, per cell,
//! beside the paper's per head.

use super::{RunStage, run_all};
use crate::config::{DetectorHead, ExperimentConfig};
use crate::eval::EvalResults;
use crate::outputs::Kind;
use crate::report::paper::{PaperDataset, PaperRow, TABLE_II_COLUMNS, table_iii};
use crate::stats::Summary;
use crate::study::seeds::{ChildJob, SeedOptions, begin_seed_study, run_children_then, run_seed_study, seed_job};
use crate::study::summary::SeedSummary;
use crate::table::Table;
use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What `made by` says of the study's folder.
pub const MAKE_TABLE2: &str = "aod study table2";

/// The flags of `aod study table2`.
#[derive(Debug, Clone, PartialEq)]
pub struct Table2Options {
    /// One config per dataset.
    pub configs: Vec<PathBuf>,
    /// The heads, one cell each per dataset.
    pub heads: Vec<DetectorHead>,
    /// Seeds per cell: each config's `seed` and the next ones.
    pub seeds: usize,
    /// Cells made at once, each in a child process on one thread (1: one after another in this
    /// process, on every thread).
    pub jobs: usize,
    /// The study's folder; `None`: `<runs_dir>/table2` of the first config.
    pub out: Option<PathBuf>,
    /// `--set` overrides, applied to every config.
    pub overrides: Vec<String>,
    /// `--seed`: every cell's master seed (as `--seed` sets it for a run).
    pub seed: Option<u64>,
    /// `--table-only`: make nothing, tabulate the cells made.
    pub table_only: bool,
}

/// One cell: a dataset's config with a head.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    /// `<name>` or `<name>-<head>`: the run folder's name.
    pub key: String,
    /// The config file it comes from.
    pub source: PathBuf,
    /// The cell's config.
    pub config: ExperimentConfig,
}

/// The config of `base` with `head`: FCOS keeps the name, another head is `<name>-<head>`.
pub fn cell_config(base: &ExperimentConfig, head: DetectorHead) -> ExperimentConfig {
    let mut c = base.clone();
    c.detector.head = head;
    if head != DetectorHead::Fcos {
        c.name = format!("{}-{}", base.name, head.name());
    }
    c
}

/// The cells of `opts`, dataset by dataset in the order of `configs`, heads in the order given.
pub fn cells(opts: &Table2Options) -> Result<Vec<Cell>> {
    if opts.configs.is_empty() || opts.heads.is_empty() {
        bail!("--configs and --heads need at least one entry each");
    }
    if opts.seeds == 0 {
        bail!("--seeds 0: each cell needs at least one seed");
    }
    let mut out: Vec<Cell> = Vec::new();
    for path in &opts.configs {
        let mut base = ExperimentConfig::load(path)?
            .with_overrides(&opts.overrides)
            .with_context(|| format!("in config {}", path.display()))?;
        if let Some(seed) = opts.seed {
            base = base.with_seed(seed);
        }
        for &head in &opts.heads {
            let config = cell_config(&base, head);
            if let Some(other) = out.iter().find(|c| c.key == config.name && c.config.runs_dir == config.runs_dir) {
                bail!(
                    "{} and {} both make the run `{}`: give each dataset's config its own `name`",
                    other.source.display(),
                    path.display(),
                    config.name
                );
            }
            out.push(Cell { key: config.name.clone(), source: path.clone(), config });
        }
    }
    Ok(out)
}

/// A cell's figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CellFigures {
    /// The cell (its run folder's name).
    pub key: String,
    /// The config file of its dataset.
    pub source: PathBuf,
    /// The paper's name of the dataset (by the view space: SA, VP or CARLA-AOD).
    pub dataset: String,
    /// The head.
    pub head: DetectorHead,
    /// The detector's own test mAP@0.5 (`detector/metrics.json`).
    pub detector_map50: f64,
    /// The seeds.
    pub seeds: Vec<u64>,
    /// Test mAP@0.5 over the seeds of original, dccl, bc and dqn.
    pub policies: BTreeMap<String, Summary>,
    /// `dqn vs dccl`, `dqn vs bc`, `bc vs dccl`: the seed study's verdict (`x > y`, `y > x` or
    /// `not resolved`).
    pub verdicts: BTreeMap<String, String>,
    /// The paper's Original, DCCL, Behavior Clone and Ours for this head and dataset.
    pub paper: [f64; 4],
    /// Steps per second of the deployed loop on one thread (`eval/results.json`'s speed of the
    /// cell's own run): ours (dqn) and DCCL.
    pub steps_per_s: BTreeMap<String, f64>,
    /// The paper's Table III for this head: DCCL and Ours.
    pub paper_steps_per_s: BTreeMap<String, f64>,
}

/// `table2.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Table2 {
    /// Seeds per cell.
    pub seeds: usize,
    /// The cells made, dataset by dataset.
    pub cells: Vec<CellFigures>,
    /// The cells not made (their run or a seed failed, or `--table-only` found them not made),
    /// by key.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub missing: Vec<String>,
    /// Of the cells not made, those with seeds made or an evaluated run: their figures so far.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub in_progress: Vec<CellProgress>,
}

/// A cell not made yet: its seeds made so far (no interval until its study ends) and, once its
/// run is evaluated, its Table III figures (which need no seeds).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CellProgress {
    /// The cell's key.
    pub key: String,
    /// The head.
    pub head: DetectorHead,
    /// Per seed made, the test mAP@0.5 of each of Table II's policies it has, by policy name.
    pub seeds: BTreeMap<u64, BTreeMap<String, f64>>,
    /// Once its run is evaluated: the paper's name of its dataset and the steps per second as
    /// [`CellFigures::steps_per_s`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed: Option<(String, BTreeMap<String, f64>)>,
}

/// What [`run_table2`] made.
#[derive(Debug, Clone)]
pub struct Table2Outcome {
    /// The table, as written.
    pub table: Table2,
    /// The study's folder.
    pub dir: PathBuf,
    /// Wall time in seconds.
    pub seconds: f64,
}

/// The study's folder: `out`, or `<runs_dir>/table2` of the first cell.
pub fn table2_dir(cells: &[Cell], out: Option<&Path>) -> PathBuf {
    out.map_or_else(|| cells[0].config.runs_dir.join("table2"), Path::to_path_buf)
}

/// `cells/<key>.json` under the study's folder: the cell's config, which its child process reads.
fn cell_file(dir: &Path, key: &str) -> PathBuf {
    dir.join("cells").join(format!("{key}.json"))
}

/// The seed study of a cell of `cfg`: `seeds` seeds from its own, `jobs` at a time.
fn cell_seeds(cfg: &ExperimentConfig, seeds: usize, jobs: usize) -> SeedOptions {
    SeedOptions {
        seeds: (0..seeds as u64).map(|i| cfg.seed + i).collect(),
        jobs,
        reseed_detector: false,
        out: None,
        force: false,
    }
}

/// Makes one cell in this process: its whole run, then its seed study (`jobs` seeds side by
/// side, each in a process of its own on one thread; 1: one after another, on every thread).
pub fn make_cell(cfg: &ExperimentConfig, seeds: usize, jobs: usize, quiet: bool) -> Result<()> {
    run_all(cfg, None, None, false, quiet).with_context(|| format!("cell {}: its run", cfg.name))?;
    run_seed_study(cfg, &cell_seeds(cfg, seeds, jobs), quiet)
        .with_context(|| format!("cell {}: its seed study", cfg.name))?;
    Ok(())
}

/// Runs the study of `opts`.
pub fn run_table2(opts: &Table2Options, quiet: bool) -> Result<Table2Outcome> {
    let cells = cells(opts)?;
    let dir = table2_dir(&cells, opts.out.as_deref());
    let started = std::time::Instant::now();
    let _lock =
        crate::outputs::begin_output_dir(&dir, Kind::Study, MAKE_TABLE2, &crate::artifacts::RunDir::new(&dir), false)?;
    if !opts.table_only {
        std::fs::create_dir_all(dir.join("cells"))
            .with_context(|| format!("creating {}", dir.join("cells").display()))?;
        for c in &cells {
            crate::fsutil::write_json_atomic(&cell_file(&dir, &c.key), &c.config)?;
        }
    }
    let made = if opts.table_only {
        (cells.iter().map(|c| cell_is_made(c, opts.seeds)).collect(), None)
    } else if opts.jobs > 1 && cells.len() > 1 {
        cells_side_by_side(&cells, &dir, opts, quiet)
    } else {
        // One cell (its run on every thread, then its seeds `--jobs` at a time), or every cell
        // one after another in this process.
        let mut done = Vec::new();
        let mut first_error = None;
        for (i, c) in cells.iter().enumerate() {
            if !quiet {
                eprintln!("[{}/{}] cell {}", i + 1, cells.len(), c.key);
            }
            match make_cell(&c.config, opts.seeds, opts.jobs, quiet) {
                Ok(()) => done.push(true),
                Err(e) => {
                    first_error = Some(e);
                    break;
                }
            }
        }
        done.resize(cells.len(), false);
        (done, first_error)
    };
    let (done, error) = made;
    let mut figures = Vec::new();
    for (c, _) in cells.iter().zip(&done).filter(|(_, d)| **d) {
        figures.push(cell_figures(c, opts.seeds)?);
    }
    let not_made: Vec<&Cell> = cells.iter().zip(&done).filter(|(_, d)| !**d).map(|(c, _)| c).collect();
    let missing = not_made.iter().map(|c| c.key.clone()).collect();
    let in_progress = not_made.iter().filter_map(|c| cell_progress(c, opts.seeds)).collect();
    let table = Table2 { seeds: opts.seeds, cells: figures, missing, in_progress };
    crate::fsutil::write_json_atomic(&dir.join("table2.json"), &table)?;
    crate::fsutil::write_atomic(&dir.join("table2.md"), table.markdown().as_bytes())?;
    if let Some(e) = error {
        return Err(e.context(format!(
            "the table in {} holds the cells made; the others are named there as not made",
            dir.join("table2.md").display()
        )));
    }
    Ok(Table2Outcome { table, dir, seconds: started.elapsed().as_secs_f64() })
}

/// Whether `cell`'s seed study is done with its config and `seeds` seeds (what
/// `--table-only` tabulates; the build that made it is not checked). The configs are compared
/// as settings, so a study an older build made, whose file lacks a setting added since with
/// its default, still counts.
fn cell_is_made(cell: &Cell, seeds: usize) -> bool {
    let dir = crate::study::seeds::study_dir(&cell.config, None);
    let summary = crate::fsutil::read_json_file::<SeedSummary>(&dir.join("summary.json"));
    study_has_cell_config(cell) && summary.is_ok_and(|s| s.seeds == cell_seeds(&cell.config, seeds, 1).seeds)
}

/// Whether `cell`'s seed-study folder was begun with the cell's config.
fn study_has_cell_config(cell: &Cell) -> bool {
    let dir = crate::study::seeds::study_dir(&cell.config, None);
    crate::fsutil::read_json_file::<ExperimentConfig>(&dir.join("config.json")).is_ok_and(|c| c == cell.config)
}

/// Of a cell not made, the seeds whose `seed.json` is written (by whichever build, in a study
/// begun with the cell's config) with their Table II figures, and its run's speed once it is
/// evaluated; none when it has neither.
fn cell_progress(cell: &Cell, seeds: usize) -> Option<CellProgress> {
    let run = cell.config.run();
    let speed = EvalResults::load(&run.eval().results())
        .ok()
        .and_then(|results| Some((paper_dataset(&run).ok()?.name().to_string(), one_thread_speed(&results))));
    let dir = crate::study::seeds::study_dir(&cell.config, None);
    let seeds: Vec<u64> =
        if study_has_cell_config(cell) { cell_seeds(&cell.config, seeds, 1).seeds } else { Vec::new() };
    let seeds: BTreeMap<u64, BTreeMap<String, f64>> = seeds
        .into_iter()
        .filter_map(|s| {
            let file: crate::study::seeds::SeedFile =
                crate::fsutil::read_json_file(&crate::study::seeds::seed_file(&dir, s)).ok()?;
            let figures = TABLE_II_COLUMNS
                .iter()
                .filter_map(|&(_, name)| file.policies.get(name).map(|p| (name.to_string(), p.map)))
                .collect();
            Some((s, figures))
        })
        .collect();
    (!seeds.is_empty() || speed.is_some()).then(|| CellProgress {
        key: cell.key.clone(),
        head: cell.config.detector.head,
        seeds,
        speed,
    })
}

/// The paper's dataset `run`'s cache is of (by its view space).
fn paper_dataset(run: &crate::artifacts::RunDir) -> Result<PaperDataset> {
    Ok(PaperDataset::of_grid(&crate::cache::CacheHeader::read(&run.cache().dir)?.grid))
}

/// The paper's Table III for `head`: DCCL and Ours.
fn paper_steps_per_s(head: DetectorHead) -> BTreeMap<String, f64> {
    table_iii(head).iter().map(|&(n, v)| (n.to_string(), v)).collect()
}

/// Steps per second of the deployed loop on one thread in `results`: ours (dqn) and DCCL.
fn one_thread_speed(results: &EvalResults) -> BTreeMap<String, f64> {
    results
        .speed
        .iter()
        .filter(|s| s.policy == "dqn" || s.policy == "dccl")
        .filter_map(|s| s.runs.iter().find(|r| r.threads == 1).map(|r| (s.policy.clone(), r.steps_per_s)))
        .collect()
}

/// Makes `cells` in child processes on one thread each, `opts.jobs` at a time, every dataset
/// made (or found current) first, here, so that no two of them write one dataset folder. A
/// cell's run (`aod --config <dir>/cells/<cell>.json run`, log `cells/<cell>.log`) comes first;
/// once it is made its seeds are queued, each a process of its own (`aod study seeds --one`,
/// log `runs/<cell>/seeds/seed-<S>.log`), so a core a short cell leaves is taken by another's
/// seeds. Per cell whether it was made; the first failure, once every child has ended.
fn cells_side_by_side(
    cells: &[Cell],
    dir: &Path,
    opts: &Table2Options,
    quiet: bool,
) -> (Vec<bool>, Option<anyhow::Error>) {
    let mut done = vec![false; cells.len()];
    let mut made: Vec<&Path> = Vec::new();
    for c in cells {
        if !made.contains(&c.config.dataset.dir.as_path()) {
            if let Err(e) = run_all(&c.config, None, Some(RunStage::Dataset), false, quiet) {
                return (done, Some(e.context(format!("cell {}: its dataset", c.key))));
            }
            made.push(&c.config.dataset.dir);
        }
    }
    let runs: Vec<ChildJob> = cells
        .iter()
        .map(|c| ChildJob {
            label: format!("cell {}", c.key),
            args: vec!["--config".into(), cell_file(dir, &c.key).into_os_string(), "run".into()],
            log: dir.join("cells").join(format!("{}.log", c.key)),
            env: Vec::new(),
        })
        .collect();
    let run_logs: BTreeMap<PathBuf, usize> = runs.iter().enumerate().map(|(i, j)| (j.log.clone(), i)).collect();
    // Per cell its seed study, begun (its folder held) when its run is made, and the seeds of it
    // still running.
    let mut studies: BTreeMap<usize, (crate::study::seeds::BegunSeedStudy, usize)> = BTreeMap::new();
    let mut seed_logs: BTreeMap<PathBuf, usize> = BTreeMap::new();
    let mut end = |i: usize, study| -> Result<()> {
        crate::study::seeds::end_seed_study(&cells[i].config, study)
            .with_context(|| format!("cell {}: its seed study", cells[i].key))?;
        done[i] = true;
        Ok(())
    };
    let outcome = run_children_then(runs, opts.jobs, "cells", quiet, |job| {
        if let Some(&i) = run_logs.get(&job.log) {
            let c = &cells[i];
            let study = begin_seed_study(&c.config, &cell_seeds(&c.config, opts.seeds, opts.jobs))
                .with_context(|| format!("cell {}: its seed study", c.key))?;
            let jobs: Vec<ChildJob> = study
                .todo
                .iter()
                .map(|&s| ChildJob {
                    label: format!("cell {} seed {s}", c.key),
                    ..seed_job(&study.dir, s, false, false)
                })
                .collect();
            if jobs.is_empty() {
                end(i, study)?;
            } else {
                seed_logs.extend(jobs.iter().map(|j| (j.log.clone(), i)));
                studies.insert(i, (study, jobs.len()));
            }
            Ok(jobs)
        } else if let Some(&i) = seed_logs.get(&job.log) {
            let left = studies.get_mut(&i).map(|(_, n)| {
                *n -= 1;
                *n
            });
            if left == Some(0)
                && let Some((study, _)) = studies.remove(&i)
            {
                end(i, study)?;
            }
            Ok(Vec::new())
        } else {
            Ok(Vec::new())
        }
    });
    drop(studies); // a cell whose seed failed: its folder let go, its summary not written
    (done, outcome.err())
}

/// Reads a finished cell's figures from its run folder.
fn cell_figures(cell: &Cell, seeds: usize) -> Result<CellFigures> {
    let cfg = &cell.config;
    let run = cfg.run();
    let summary_path = crate::study::seeds::study_dir(cfg, None).join("summary.json");
    let summary: SeedSummary = crate::fsutil::read_json_file(&summary_path)
        .with_context(|| format!("cell {}: its seed study's summary", cell.key))?;
    if summary.seeds.len() != seeds {
        bail!("cell {}: {} holds {} seeds, not {seeds}", cell.key, summary_path.display(), summary.seeds.len());
    }
    let metrics: serde_json::Value = crate::fsutil::read_json_file(&run.detector().metrics())?;
    let detector_map50 = metrics["test"]["map50"]
        .as_f64()
        .with_context(|| format!("{}: no `test.map50`", run.detector().metrics().display()))?;
    let row = PaperRow { dataset: paper_dataset(&run)?, head: cfg.detector.head };
    let policies = TABLE_II_COLUMNS
        .iter()
        .filter_map(|&(_, name)| summary.policies.get(name).map(|s| (name.to_string(), s.clone())))
        .collect();
    let verdicts = summary
        .comparisons
        .iter()
        .filter(|c| matches!((c.x.as_str(), c.y.as_str()), ("dqn", "dccl") | ("dqn", "bc") | ("bc", "dccl")))
        .map(|c| (format!("{} vs {}", c.x, c.y), c.verdict.clone()))
        .collect();
    let steps_per_s = one_thread_speed(&EvalResults::load(&run.eval().results())?);
    let paper_steps_per_s = paper_steps_per_s(cfg.detector.head);
    Ok(CellFigures {
        key: cell.key.clone(),
        source: cell.source.clone(),
        dataset: row.dataset.name().to_string(),
        head: cfg.detector.head,
        detector_map50,
        seeds: summary.seeds.clone(),
        policies,
        verdicts,
        paper: row.values(),
        steps_per_s,
        paper_steps_per_s,
    })
}

impl Table2 {
    /// Table II and Table III as markdown.
    pub fn markdown(&self) -> String {
        let mut header: Vec<String> = ["dataset", "head", "detector"].map(String::from).to_vec();
        for &(column, _) in &TABLE_II_COLUMNS {
            header.push(format!("{column} (95% CI)"));
            header.push(format!("paper {column}"));
        }
        header.push("ours vs DCCL / BC".into());
        let rows: Vec<Vec<String>> = self
            .cells
            .iter()
            .map(|c| {
                let mut row =
                    vec![c.dataset.clone(), c.head.display_name().to_string(), format!("{:.3}", c.detector_map50)];
                for (i, &(_, name)) in TABLE_II_COLUMNS.iter().enumerate() {
                    row.push(c.policies.get(name).map_or("–".into(), |s| {
                        format!("{:.3} ({:.3} to {:.3})", s.mean, s.mean_ci.lo, s.mean_ci.hi)
                    }));
                    row.push(format!("{:.3}", c.paper[i]));
                }
                let verdict = |k: &str| c.verdicts.get(k).map_or("–", String::as_str).to_string();
                row.push(format!("{} / {}", verdict("dqn vs dccl"), verdict("dqn vs bc")));
                row
            })
            .collect();
        let mut out = format!(
            "Table II: test mAP@0.5 over {} seeds per cell (mean and 95% stratified-bootstrap interval of the \
             mean); _detector_ is the frozen detector's own test mAP@0.5; the paper's figures beside ours. An order \
             between two policies is claimed only where the interval of P(X > Y) excludes 1/2.\n\n",
            self.seeds
        );
        out.push_str(&Table::new(&header).with_rows(&rows).markdown());
        let header: Vec<String> = [
            "dataset",
            "head",
            "ours steps/s",
            "DCCL steps/s",
            "ours / DCCL",
            "paper ours",
            "paper DCCL",
            "paper ratio",
        ]
        .map(String::from)
        .to_vec();
        let fmt = |v: Option<&f64>| v.map_or("–".into(), |v| format!("{v:.1}"));
        let ratio = |a: Option<&f64>, b: Option<&f64>| match (a, b) {
            (Some(a), Some(b)) if *b > 0.0 => format!("{:.2}x", a / b),
            _ => "–".into(),
        };
        let row = |dataset: &str, head: String, ours: &BTreeMap<String, f64>, paper: &BTreeMap<String, f64>| {
            let (o, d) = (ours.get("dqn"), ours.get("dccl"));
            let (po, pd) = (paper.get("Ours"), paper.get("DCCL"));
            vec![dataset.to_string(), head, fmt(o), fmt(d), ratio(o, d), fmt(po), fmt(pd), ratio(po, pd)]
        };
        let mut rows: Vec<Vec<String>> = self
            .cells
            .iter()
            .map(|c| row(&c.dataset, c.head.display_name().to_string(), &c.steps_per_s, &c.paper_steps_per_s))
            .collect();
        rows.extend(self.in_progress.iter().filter_map(|c| {
            let (dataset, speed) = c.speed.as_ref()?;
            Some(row(
                dataset,
                format!("{} (seeds under way)", c.head.display_name()),
                speed,
                &paper_steps_per_s(c.head),
            ))
        }));
        out.push_str(
            "\nTable III: decisions per second of the deployed loop (the detector on the live image and the \
             policy) on one thread, from each cell's own run (`eval/results.json`; a cell whose seeds are under \
             way has its run's), beside the paper's.\n\n",
        );
        out.push_str(&Table::new(&header).with_rows(&rows).markdown());
        if !self.missing.is_empty() {
            out.push_str(&format!(
                "\nNot made yet: {} (`aod study table2` makes them, continuing where they stopped; one that \
                 failed: see its log).\n",
                self.missing.join(", ")
            ));
        }
        if self.in_progress.iter().any(|c| !c.seeds.is_empty()) {
            let mut header = vec!["cell".to_string(), "seed".to_string()];
            header.extend(TABLE_II_COLUMNS.iter().map(|&(column, _)| column.to_string()));
            let rows: Vec<Vec<String>> = self
                .in_progress
                .iter()
                .flat_map(|c| {
                    c.seeds.iter().map(|(seed, figures)| {
                        let mut row = vec![c.key.clone(), seed.to_string()];
                        row.extend(
                            TABLE_II_COLUMNS
                                .iter()
                                .map(|&(_, name)| figures.get(name).map_or("–".into(), |m| format!("{m:.3}"))),
                        );
                        row
                    })
                })
                .collect();
            out.push_str(
                "\nSeeds made so far of the cells not made (test mAP@0.5 of each seed; no interval and no order \
                 until a cell's study ends):\n\n",
            );
            out.push_str(&Table::new(&header).with_rows(&rows).markdown());
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cell_under_way_shows_its_runs_speed_and_its_seeds_only_when_it_has_some() {
        let speed = BTreeMap::from([("dqn".to_string(), 10.0), ("dccl".to_string(), 20.0)]);
        let progress = CellProgress {
            key: "default-retinanet".into(),
            head: DetectorHead::Retinanet,
            seeds: BTreeMap::new(),
            speed: Some(("CARLA-AOD".into(), speed)),
        };
        let mut table =
            Table2 { seeds: 3, cells: Vec::new(), missing: vec![progress.key.clone()], in_progress: vec![progress] };
        let cells = |md: &str, first: &str| -> Vec<Vec<String>> {
            md.lines()
                .map(|l| l.split('|').map(|c| c.trim().to_string()).collect::<Vec<_>>())
                .filter(|c| c.get(1).is_some_and(|c| c == first))
                .collect()
        };
        let md = table.markdown();
        // Table III: ours 10, DCCL 20, 0.50x; the paper's RetinaNet row beside it.
        let row = &cells(&md, "CARLA-AOD")[0];
        assert_eq!(row[2..6], ["RetinaNet (seeds under way)", "10.0", "20.0", "0.50x"]);
        assert_eq!(row[6..9], ["20.4", "10.8", "1.89x"]);
        assert!(!md.contains("Seeds made so far"), "{md}");
        // A seed made: its figures, a policy it lacks as a dash.
        let figures = BTreeMap::from([("original".to_string(), 0.5), ("dqn".to_string(), 0.6)]);
        table.in_progress[0].seeds.insert(1, figures);
        let md = table.markdown();
        assert!(md.contains("Seeds made so far"), "{md}");
        assert_eq!(cells(&md, "default-retinanet")[0][2..7], ["1", "0.500", "–", "–", "0.600"]);
    }

    #[test]
    fn a_cell_is_the_config_with_its_head_in_a_run_folder_of_its_own() {
        let base = ExperimentConfig::default();
        let fcos = cell_config(&base, DetectorHead::Fcos);
        assert_eq!((fcos.name.as_str(), fcos.detector.head), ("default", DetectorHead::Fcos));
        let retina = cell_config(&base, DetectorHead::Retinanet);
        assert_eq!((retina.name.as_str(), retina.detector.head), ("default-retinanet", DetectorHead::Retinanet));
        // Everything else is the dataset's config.
        let mut back = retina.clone();
        (back.name, back.detector.head) = (base.name.clone(), DetectorHead::Fcos);
        assert_eq!(back, base);
    }

    #[test]
    fn the_head_configs_are_the_cells_of_the_default_benchmark() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let base = ExperimentConfig::load(&root.join("configs/default.json")).unwrap();
        for head in DetectorHead::ALL.into_iter().filter(|&h| h != DetectorHead::Fcos) {
            let file = ExperimentConfig::load(&root.join(format!("configs/{}.json", head.name()))).unwrap();
            assert_eq!(file, cell_config(&base, head), "configs/{}.json", head.name());
        }
    }
}
