//! `aod eval`: the evaluation protocol over the cache, every policy side by side, into
//! `runs/<exp>/eval/results.json`; and the speed of the deployed loop.

use super::cache::ensure_cache;
use crate::cache::{DETECTIONS_FILE, FeatureCache, MAP_MATRIX_FILE, MapMatrix, dataset_checksum};
use crate::cli::{EvalArgs, GlobalArgs};
use crate::config::ExperimentConfig;
use crate::dataset::Dataset;
use crate::detector::trained::TrainedDetector;
use crate::eval::episodes::{EpisodeLog, log_episode};
use crate::eval::speed::{SpeedReport, deployed_speed};
use crate::eval::{Chooser, PolicyResult, WorldData, fill_gap_closed, q_values_along, random_chooser, rollout, score};
use crate::policy::input::FeatureTable;
use crate::train::bc::{PolicyFiles, load_policy};
use crate::world::mix_seed;
use anyhow::{Context, Result, bail};
use serde::Serialize;
use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;

/// The baselines, always available.
const BASELINES: [&str; 3] = ["original", "random", "oracle"];
/// The trained policies and their run folders, in table order.
pub const TRAINED: [(&str, &str); 3] = [("dccl", "policy-dccl"), ("bc", "policy-bc"), ("dqn", "policy-dqn")];
/// The file of logged episodes in the eval folder.
pub const EPISODES_FILE: &str = "episodes.json";
/// The results file in the eval folder.
pub const RESULTS_FILE: &str = "results.json";

/// `results.json` (field names are a stable interface).
#[derive(Debug, Serialize)]
struct Results {
    max_steps: usize,
    /// `test` (the dataset's test split) or `all` (every scenario of a `--dataset`).
    split: String,
    dataset: PathBuf,
    episodes: usize,
    policies: BTreeMap<String, PolicyResult>,
    /// Order the table prints the policies in.
    order: Vec<String>,
    /// The deployed loop's speed of every trained policy evaluated, per thread count.
    speed: Vec<Speed>,
}

#[derive(Debug, Serialize)]
struct Speed {
    policy: String,
    /// FPN levels the policy reads.
    levels: usize,
    runs: Vec<SpeedReport>,
}

/// Runs `aod eval`.
pub fn run(global: &GlobalArgs, args: &EvalArgs) -> Result<()> {
    let cfg = ExperimentConfig::from_args(global)?;
    let run = cfg.run_dir();
    let out = args.out.clone().unwrap_or_else(|| run.join("eval"));
    let det = TrainedDetector::load(&run.join("detector"))?;

    // Which policies: the baselines and every trained one, or the named ones.
    let trained: Vec<(&str, PathBuf)> = TRAINED
        .iter()
        .map(|&(n, d)| (n, run.join(d)))
        .filter(|(_, d)| PolicyFiles::new(d).weights().exists())
        .collect();
    let names: Vec<String> = match &args.policy {
        Some(list) => list.iter().map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect(),
        None => BASELINES.iter().map(|s| s.to_string()).chain(trained.iter().map(|(n, _)| n.to_string())).collect(),
    };
    for n in &names {
        if BASELINES.contains(&n.as_str()) || trained.iter().any(|(t, _)| t == n) {
            continue;
        }
        match TRAINED.iter().find(|(t, _)| t == n) {
            Some((t, d)) => {
                bail!(
                    "policy `{t}` is not trained ({} has no weights; train it with `aod train --stage {t}`)",
                    run.join(d).display()
                )
            }
            None => bail!(
                "unknown policy `{n}`: expected one of {}",
                BASELINES.iter().chain(TRAINED.iter().map(|(t, _)| t)).copied().collect::<Vec<_>>().join(", ")
            ),
        }
    }
    // The inputs the trained policies read.
    let mut policy_inputs: HashMap<String, crate::config::PolicyConfig> = HashMap::new();
    for (n, d) in &trained {
        if names.iter().any(|m| m == n) {
            policy_inputs.insert(n.to_string(), ExperimentConfig::load(&PolicyFiles::new(d).config())?.policy);
        }
    }
    let levels_needed = policy_inputs.values().map(|p| p.feature_levels).max().unwrap_or(1);

    // The dataset and its cache: the run's own, or one built for `--dataset`.
    let (ds_dir, cache_dir, split) = match &args.dataset {
        Some(d) => {
            let name = d.file_name().map_or("dataset".into(), |n| n.to_string_lossy().to_string());
            let cache_dir = out.join(format!("cache-{name}"));
            ensure_cache(
                d,
                &det,
                levels_needed.max(cfg.cache.levels),
                cfg.cache.batch_size,
                &cache_dir,
                false,
                global.quiet,
            )?;
            (d.clone(), cache_dir, "all")
        }
        None => (cfg.dataset.dir.clone(), run.join("cache"), "test"),
    };
    let cache = FeatureCache::open(&cache_dir)?;
    let ds_sum = dataset_checksum(&ds_dir)
        .with_context(|| format!("invalid dataset {} (make it with `aod dataset generate`)", ds_dir.display()))?;
    cache.verify(&det.checksum, &ds_sum, levels_needed)?;
    let matrix = MapMatrix::load(&cache_dir.join(MAP_MATRIX_FILE))?;
    let pb = crate::progress::bar(0, "validate", global.quiet);
    let ds = Dataset::load_with_progress(&ds_dir, &pb)
        .with_context(|| format!("invalid dataset {} (make it with `aod dataset generate`)", ds_dir.display()))?;
    pb.finish_and_clear();
    let header = &cache.header;
    let names_in_ds: Vec<&str> = ds.scenarios.iter().map(|s| s.name.as_str()).collect();
    if names_in_ds != header.scenarios.iter().map(String::as_str).collect::<Vec<_>>() {
        bail!(
            "the cache in {} lists other scenarios than {}; rebuild it with `aod cache --force`",
            cache_dir.display(),
            ds_dir.display()
        );
    }
    let grid = &ds.grid;
    if !policy_inputs.is_empty() {
        let own = FeatureCache::open(&run.join("cache"))?;
        if own.header.grid != *grid || own.header.classes != header.classes {
            bail!(
                "{} has another grid or other classes than the data the policies were trained on ({}); the policies cannot act on it",
                ds_dir.display(),
                cfg.dataset.dir.display()
            );
        }
    }

    let data = WorldData::load(&ds, &cache, &matrix, &cache_dir.join(DETECTIONS_FILE))?;
    let n = grid.len();
    let scenarios: Vec<usize> =
        (0..ds.scenarios.len()).filter(|&k| split == "all" || ds.split.test.contains(&ds.scenarios[k].name)).collect();
    if scenarios.is_empty() {
        bail!("{} has no {split} scenarios to evaluate on", ds_dir.display());
    }
    let world = data.world(grid, ds.categories.len());

    // Roll out every policy.
    let mut tables: HashMap<String, FeatureTable> = HashMap::new();
    let device = crate::backend::device(cfg.detector.backend, cfg.seed);
    let mut loaded = HashMap::new();
    for (name, dir) in &trained {
        if let Some(p) = policy_inputs.get(*name) {
            let table = FeatureTable::for_policy(&cache, p)?;
            loaded.insert(name.to_string(), load_policy(dir, &table, grid, &device)?.0);
            tables.insert(name.to_string(), table);
        }
    }
    let mut rows: Vec<(String, PolicyResult)> = Vec::new();
    let mut logged = Vec::new();
    let pb = crate::progress::bar(names.len() as u64, "eval", global.quiet);
    for name in &names {
        pb.set_message(name.clone());
        let mut chooser = match name.as_str() {
            "original" => Chooser::Original,
            "random" => random_chooser(mix_seed(&[cfg.seed, 0xE7A1])),
            "oracle" => Chooser::Oracle,
            other => {
                Chooser::Network { policy: &loaded[other], table: &tables[other], device: &device, embeddings: None }
            }
        };
        let start = std::time::Instant::now();
        let episodes = rollout(&world, &scenarios, &mut chooser, args.max_steps);
        rows.push((name.clone(), score(&world, &episodes, args.max_steps, start.elapsed().as_secs_f64())));
        // Log a few episodes per scenario, from starts spread over the grid.
        let per = args.record_episodes.min(n);
        for (j, &k) in scenarios.iter().enumerate() {
            for i in 0..per {
                let e = &episodes[j * n + (i * n + n / 2) / per.max(1) % n];
                debug_assert_eq!(e.start_record / n, k);
                let q = loaded.get(name).map(|p| q_values_along(p, &tables[name], grid, e, &device));
                logged.push(log_episode(&ds, &world, name, e, q.as_deref()));
            }
        }
        pb.inc(1);
    }
    pb.finish_and_clear();
    fill_gap_closed(&mut rows);

    // The deployed loop's speed of every trained policy, on the same starts.
    let mut speed = Vec::new();
    if args.speed_episodes > 0 {
        let starts: Vec<_> = (0..args.speed_episodes)
            .map(|i| (scenarios[i % scenarios.len()], grid.state_at((i * 37 + 11) % n).expect("on the grid")))
            .collect();
        for name in names.iter().filter(|n| loaded.contains_key(*n)) {
            let inputs = &policy_inputs[name];
            let mut runs = Vec::new();
            for threads in [1, 2] {
                runs.push(deployed_speed(&ds, &det, &loaded[name], inputs, &starts, args.max_steps, threads)?);
            }
            speed.push(Speed { policy: name.clone(), levels: inputs.feature_levels, runs });
        }
    }

    let n_episodes = rows.first().map_or(0, |(_, r)| r.episodes);
    let order: Vec<String> = rows.iter().map(|(n, _)| n.clone()).collect();
    print!("{}", table(&rows, args.max_steps));
    for s in &speed {
        for r in &s.runs {
            println!(
                "deployed loop ({}, {} level{}, {} thread{}): {:.1} steps/s (detector {:.1} ms + policy {:.1} ms a step, {} steps)",
                s.policy,
                s.levels,
                if s.levels == 1 { "" } else { "s" },
                r.threads,
                if r.threads == 1 { "" } else { "s" },
                r.steps_per_s,
                r.detector_ms_per_step,
                r.policy_ms_per_step,
                r.steps
            );
        }
    }
    let results = Results {
        max_steps: args.max_steps,
        split: split.into(),
        dataset: ds_dir.clone(),
        episodes: n_episodes,
        policies: rows.into_iter().collect(),
        order,
        speed,
    };
    let log = EpisodeLog {
        max_steps: args.max_steps,
        dataset: ds_dir.clone(),
        image_size: [ds.width, ds.height],
        classes: ds.categories.iter().map(|c| c.name.clone()).collect(),
        episodes: logged,
    };
    crate::fsutil::write_json_atomic(&out.join(EPISODES_FILE), &log)?;
    if let Some(path) = &args.record {
        let policy = match &args.record_policy {
            Some(p) if results.policies.contains_key(p) => p.clone(),
            Some(p) => bail!("--record-policy {p}: not among the evaluated policies ({})", results.order.join(", ")),
            None if results.policies.contains_key("dqn") => "dqn".into(),
            None => results.order.last().cloned().unwrap_or_default(),
        };
        let mut chosen = log.clone();
        chosen.episodes.retain(|e| e.policy == policy);
        let summary = crate::record::write_mcap(path, &chosen)?;
        println!(
            "record: {} episodes of {policy}, {} messages on {} channels, {:.1} MB; {}",
            summary.episodes,
            summary.messages,
            summary.channels.len(),
            summary.bytes as f64 / 1e6,
            path.display()
        );
    }
    let path = out.join(RESULTS_FILE);
    crate::fsutil::write_json_atomic(&path, &results)?;
    println!(
        "eval: {} policies, {} episodes each ({} split of {}), max {} steps; {}",
        results.policies.len(),
        n_episodes,
        split,
        ds_dir.display(),
        args.max_steps,
        path.display()
    );
    Ok(())
}

/// The table of a `results.json`, as `aod eval` prints it.
pub fn table_from_file(path: &std::path::Path) -> Result<String> {
    #[derive(serde::Deserialize)]
    struct Saved {
        max_steps: usize,
        policies: BTreeMap<String, PolicyResult>,
        order: Vec<String>,
    }
    let saved: Saved = crate::fsutil::read_json_file(path)?;
    let rows: Vec<(String, PolicyResult)> =
        saved.order.iter().filter_map(|n| saved.policies.get(n).map(|r| (n.clone(), r.clone()))).collect();
    Ok(table(&rows, saved.max_steps))
}

/// The results as a text table, in `rows` order.
fn table(rows: &[(String, PolicyResult)], max_steps: usize) -> String {
    let mut s = format!(
        "{:<10} {:>8} {:>7} {:>6} {:>10} {:>20} {:>10}",
        "policy", "mAP@0.5", "t=0", "steps", "gap closed", "better/same/worse", "steps/s"
    );
    let shown: Vec<usize> = (1..=max_steps).filter(|t| *t <= 3 || *t == max_steps).collect();
    for t in &shown {
        s.push_str(&format!(" {:>7}", format!("t={t}")));
    }
    s.push('\n');
    for (name, r) in rows {
        s.push_str(&format!(
            "{:<10} {:>8.4} {:>7.4} {:>6.2} {:>10} {:>20} {:>10.0}",
            name,
            r.map,
            r.map_per_step[0],
            r.mean_steps,
            r.gap_closed.map_or("-".into(), |g| format!("{g:.3}")),
            format!("{:.2}/{:.2}/{:.2}", r.improved, r.same, r.worse),
            r.steps_per_s
        ));
        for &t in &shown {
            s.push_str(&format!(" {:>7.4}", r.map_per_step[t]));
        }
        s.push('\n');
    }
    s
}
