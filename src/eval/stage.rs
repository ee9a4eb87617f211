//! The evaluation stage (`aod eval`, and `aod run`'s eval): which policies, which cache, the
//! checks that the policies can act on it, the rollouts of every policy side by side, the
//! logged episodes (and their MCAP recording), the deployed loop's speed, and `results.json`,
//! written last.

use super::episodes::{EpisodeLog, log_episode, log_scene};
use super::results::{Controls, EvalResults, FixedSequence, FixedView, PolicySpeed, Pose};
use super::speed::{deployed_speed, speed_starts};
use super::{
    Chooser, Episode, PolicyResult, SEQUENCE_BEAM, WorldData, best_fixed_sequence, best_fixed_view, fill_gap_closed,
    q_values_along, random_chooser, rollout, score, train_means,
};
use crate::artifacts::{CacheFiles, EvalFiles, MAKE_CACHE, MAKE_DATASET, RunDir, TrainedPolicy};
use crate::cache::{CacheOutcome, FeatureCache, dataset_checksum, ensure_cache};
use crate::config::{ExperimentConfig, PolicyConfig, RecordChoice};
use crate::dataset::Dataset;
use crate::dataset::split::{SplitList, require_scenarios};
use crate::detector::trained::TrainedDetector;
use crate::grid::ViewGrid;
use crate::matrix::MapMatrix;
use crate::policy::dccl::load_dccl;
use crate::policy::input::FeatureTable;
use crate::policy::{Agent, AodAgent, DcclAgent, DcclTable, load_policy};
use crate::record::RecordSummary;
use crate::seeds::{RANDOM_POLICY, mix_seed};
use anyhow::{Context, Result, bail};
use std::collections::HashMap;
use std::path::PathBuf;

/// The baselines, always available: the detector alone, chance, the three controls (a fixed view
/// and a fixed sequence of moves, which see nothing, and a one-step look-ahead that reads the
/// ground truth) and the oracle.
pub const BASELINES: [&str; 6] = ["original", "random", "best-fixed-view", "best-fixed-sequence", "greedy", "oracle"];

/// What to evaluate and where (the flags of `aod eval`).
#[derive(Debug, Clone, PartialEq)]
pub struct EvalOptions {
    /// Moves an episode may take before it is stopped.
    pub max_steps: usize,
    /// The policies by name; `None`: the baselines and every trained policy (each must have
    /// finished training: a missing one is an error, never a dropped row).
    pub policies: Option<Vec<String>>,
    /// The run's split to evaluate on: `Test` (the protocol's) or `Val` (to decide on, as every
    /// default and checkpoint is; never `Train`).
    pub split: SplitList,
    /// Another dataset of the same grid and classes (all its scenarios count as test).
    pub dataset: Option<PathBuf>,
    /// The eval folder; `None`: `runs/<exp>/eval`.
    pub out: Option<PathBuf>,
    /// Episodes of the deployed loop to time per thread count (0 = skip).
    pub speed_episodes: usize,
    /// Write the logged episodes of `record_policy` to this MCAP file.
    pub record: Option<PathBuf>,
    /// Episodes per evaluated scenario and policy to log.
    pub record_episodes: usize,
    /// Which of a scenario's episodes are logged.
    pub record_choice: RecordChoice,
    /// The policy whose episodes go into the MCAP file; `None`: dqn if evaluated, else the last.
    pub record_policy: Option<String>,
    /// Replace what is at the eval folder (or the MCAP file) though aod did not make it.
    pub force: bool,
}

impl EvalOptions {
    /// The protocol's defaults for `cfg`: its step cap (`dqn.max_steps`), every policy, the
    /// run's test split, the timed episodes `cfg.eval` asks for, the episodes `cfg.record`
    /// asks for logged, no recording.
    pub fn new(cfg: &ExperimentConfig) -> Self {
        Self {
            max_steps: cfg.dqn.max_steps,
            policies: None,
            split: SplitList::Test,
            dataset: None,
            out: None,
            speed_episodes: cfg.eval.speed_episodes,
            record: None,
            record_episodes: cfg.record.episodes_per_scenario,
            record_choice: cfg.record.choose,
            record_policy: cfg.record.policy.clone(),
            force: false,
        }
    }
}

/// What [`evaluate`] made.
#[derive(Debug)]
pub struct EvalOutput {
    /// The results, as written.
    pub results: EvalResults,
    /// Where they were written.
    pub path: PathBuf,
    /// The cache built or found for `--dataset`, with its folder.
    pub cache: Option<(PathBuf, CacheOutcome)>,
    /// The MCAP recording: the policy recorded, what was written, and where.
    pub recorded: Option<(String, RecordSummary, PathBuf)>,
}

impl EvalOutput {
    /// What `aod eval` prints: the table, the deployed loop's speed, the recording, a summary line.
    pub fn report(&self) -> String {
        let r = &self.results;
        let mut s = r.table();
        for line in r.control_lines().into_iter().chain(r.perception_line()).chain(r.speed_lines()) {
            s.push_str(&line);
            s.push('\n');
        }
        if let Some((policy, rec, path)) = &self.recorded {
            s.push_str(&format!(
                "record: {} episodes of {policy}, {} messages on {} channels, {:.1} MB; {}\n",
                rec.episodes,
                rec.messages,
                rec.channels.len(),
                rec.bytes as f64 / 1e6,
                path.display()
            ));
        }
        s.push_str(&format!(
            "eval: {} policies, {} episodes each ({} split of {}), max {} steps; {}\n",
            r.policies.len(),
            r.episodes,
            r.split,
            r.dataset.display(),
            r.max_steps,
            self.path.display()
        ));
        s
    }
}

/// The eval folder of `split` in `run`: `eval/` for the test split, `eval-val/` for val.
pub fn eval_dir(run: &RunDir, split: SplitList) -> PathBuf {
    match split {
        SplitList::Test => run.eval().dir,
        other => run.dir.join(format!("eval-{}", other.key())),
    }
}

/// Runs the evaluation protocol of `opts` for the run of `cfg`.
pub fn evaluate(cfg: &ExperimentConfig, opts: &EvalOptions, quiet: bool) -> Result<EvalOutput> {
    let run = cfg.run();
    match (opts.split, &opts.dataset) {
        (SplitList::Train, _) => {
            bail!("--split train: the evaluation reads `val` or `test`, never the scenarios the policies learnt on")
        }
        (SplitList::Val, Some(d)) => bail!(
            "--split val with --dataset {}: every scenario of another dataset counts as test; drop one of them",
            d.display()
        ),
        _ => {}
    }
    // Which policies: the named ones, or the baselines and every trained one. A recording of
    // a policy that is not evaluated is refused before any work.
    let names = policy_names(opts.policies.as_deref())?;
    if let Some(p) = &opts.record_policy
        && opts.record.is_some()
        && !names.contains(p)
    {
        bail!("--record-policy (or record.policy) {p}: not among the evaluated policies ({})", names.join(", "));
    }
    let out = EvalFiles::new(&opts.out.clone().unwrap_or_else(|| eval_dir(&run, opts.split)));
    let _lock = crate::outputs::begin_output_dir(&out.dir, crate::outputs::Kind::Eval, "aod eval", &run, opts.force)?;
    if let Some(record) = &opts.record {
        crate::outputs::claim_output_file(record, opts.force)?;
    }
    let det = TrainedDetector::load(&run.detector().dir)?;

    require_trained(&run, &names, opts.policies.is_none())?;
    // The inputs the evaluated trained policies read: the paper's policies their `policy`
    // section, DCCL its `dccl.feature_levels`.
    let mut policy_inputs: HashMap<TrainedPolicy, PolicyConfig> = HashMap::new();
    let mut dccl_levels = None;
    for n in &names {
        match TrainedPolicy::from_name(n) {
            Some(TrainedPolicy::Dccl) => {
                dccl_levels =
                    Some(ExperimentConfig::load(&run.policy(TrainedPolicy::Dccl).config())?.dccl.feature_levels)
            }
            Some(p) => {
                policy_inputs.insert(p, ExperimentConfig::load(&run.policy(p).config())?.policy);
            }
            None => {}
        }
    }
    let levels_needed = policy_inputs.values().map(|p| p.feature_levels).chain(dccl_levels).max().unwrap_or(1);

    // The dataset and its cache: the run's own, or one built for `--dataset`.
    let mut built = None;
    let (ds_dir, cache_files, split) = match &opts.dataset {
        Some(d) => {
            let name = d.file_name().map_or("dataset".into(), |n| n.to_string_lossy().to_string());
            let files = out.dataset_cache(&name);
            let levels = levels_needed.max(cfg.cache.levels);
            let (_, outcome) = ensure_cache(d, &det, levels, cfg.cache.batch_size, &files.dir, false, quiet)?;
            built = Some((files.dir.clone(), outcome));
            (d.clone(), files, "all")
        }
        None => (cfg.dataset.dir.clone(), run.cache(), opts.split.key()),
    };
    let cache = FeatureCache::open(&cache_files.dir)?;
    cache.verify(&det.checksum, &dataset_checksum(&ds_dir)?, levels_needed)?;
    // Its files were checked against the header's digests when it was opened.
    let matrix = MapMatrix::load(&cache_files.matrix())?;
    let pb = crate::progress::bar(0, "validate", quiet);
    let ds = Dataset::load_with_progress(&ds_dir, &pb)
        .with_context(|| format!("invalid dataset {} (make it with `{MAKE_DATASET}`)", ds_dir.display()))?;
    pb.finish_and_clear();
    check_cache_matches(&ds, &cache, &cache_files)?;
    let grid = &ds.grid;
    // The run's own cache, which the policies were trained on: its header is enough (the one
    // evaluated on, checked above, is that cache unless `--dataset`).
    let own = if policy_inputs.is_empty() && dccl_levels.is_none() {
        None
    } else if cache_files.dir == run.cache().dir {
        Some(cache.header.clone())
    } else {
        Some(crate::cache::CacheHeader::read(&run.cache().dir)?)
    };
    if let Some(own) = &own
        && (own.grid != *grid || own.classes != cache.header.classes)
    {
        bail!(
            "{} has another grid or other classes than the data the policies were trained on ({}); the policies cannot act on it",
            ds_dir.display(),
            cfg.dataset.dir.display()
        );
    }

    let data = WorldData::load(&ds, &cache, &matrix, &cache_files.detections())?;
    let n = grid.len();
    if opts.dataset.is_none() {
        require_scenarios(&ds.split, &ds.root, &[opts.split], "`aod eval` rolls out every policy")?;
    }
    let listed = opts.split.scenarios(&ds.split);
    let scenarios: Vec<usize> =
        (0..ds.scenarios.len()).filter(|&k| opts.dataset.is_some() || listed.contains(&ds.scenarios[k].name)).collect();
    if scenarios.is_empty() {
        bail!("{} has no {split} scenarios to evaluate on", ds_dir.display());
    }
    let world = data.world(grid, ds.categories.len());
    // The blind controls' view and moves, learnt on the run's training scenarios.
    let wanted = |c: &str| names.iter().any(|n| n == c);
    let controls = if wanted("best-fixed-view") || wanted("best-fixed-sequence") {
        let own_data = opts.dataset.is_none().then_some((&ds, &cache, &data));
        let want = (wanted("best-fixed-view"), wanted("best-fixed-sequence"));
        pick_controls(cfg, &det, own_data, grid, want, opts.max_steps, quiet)?
    } else {
        Controls::default()
    };
    // The cache records of the evaluated scenarios: every image an episode can visit.
    let records: Vec<usize> = scenarios.iter().flat_map(|&k| k * n..(k + 1) * n).collect();

    // Roll out every policy.
    let device = crate::backend::device(cfg.detector.backend, cfg.seed);
    let own_id = own.as_ref().map(|h| h.id()).unwrap_or_default();
    let mut tables: HashMap<TrainedPolicy, FeatureTable> = HashMap::new();
    for (&p, inputs) in &policy_inputs {
        tables.insert(p, FeatureTable::for_policy(&cache, inputs)?);
    }
    let dccl_table = dccl_levels.map(|l| DcclTable::load(&cache, l)).transpose()?;
    let mut loaded: HashMap<String, Box<dyn Agent + '_>> = HashMap::new();
    for (&p, inputs) in &policy_inputs {
        let table = &tables[&p];
        let (policy, _) = load_policy(&run.policy(p).dir, table, grid, &device, &[("cache", &own_id)], p.make_with())?;
        loaded.insert(p.name().to_string(), Box::new(AodAgent::new(policy, table, inputs, &cache.header.levels)));
    }
    if let Some(table) = &dccl_table {
        let p = TrainedPolicy::Dccl;
        let (net, _) = load_dccl(&run.policy(p).dir, table, grid, &device, &[("cache", &own_id)], p.make_with())?;
        loaded.insert(p.name().to_string(), Box::new(DcclAgent { net, table }));
    }
    let mut rows: Vec<(String, PolicyResult)> = Vec::new();
    let mut logged = Vec::new();
    let pb = crate::progress::bar(names.len() as u64, "eval", quiet);
    for name in &names {
        pb.set_message(name.clone());
        let start = std::time::Instant::now();
        // Each test image is encoded once (timed with the loop); the steps run the heads on it.
        let embeddings = loaded.get(name).map(|agent| agent.embed_records(&records, &device));
        let mut chooser = match (name.as_str(), &embeddings) {
            ("original", _) => Chooser::Original,
            ("random", _) => random_chooser(mix_seed(&[cfg.seed, RANDOM_POLICY])),
            ("best-fixed-view", _) => {
                Chooser::FixedView(controls.best_fixed_view.as_ref().expect("picked above").state)
            }
            ("best-fixed-sequence", _) => Chooser::FixedSequence {
                actions: controls.best_fixed_sequence.as_ref().expect("picked above").actions.clone(),
                next: Vec::new(),
            },
            ("greedy", _) => Chooser::Greedy,
            ("oracle", _) => Chooser::Oracle,
            (other, Some(embeddings)) => {
                Chooser::Network { agent: loaded[other].as_ref(), device: &device, embeddings }
            }
            (other, None) => unreachable!("`{other}` is a trained policy, loaded above"),
        };
        let episodes = rollout(&world, &scenarios, &mut chooser, opts.max_steps);
        rows.push((name.clone(), score(&world, &episodes, opts.max_steps, start.elapsed().as_secs_f64())));
        // Log a few episodes per scenario, as `record_choice` picks them.
        for (j, &k) in scenarios.iter().enumerate() {
            let of_scenario = &episodes[j * n..(j + 1) * n];
            for i in pick_logged(of_scenario, world.matrix, opts.record_episodes, opts.record_choice) {
                let e = &of_scenario[i];
                debug_assert_eq!(e.start_record / n, k);
                let q = loaded
                    .get(name)
                    .zip(embeddings.as_deref())
                    .map(|(agent, emb)| q_values_along(agent.as_ref(), emb, grid, e, &device));
                logged.push(log_episode(&ds, &world, name, e, q.as_deref()));
            }
        }
        pb.inc(1);
    }
    pb.finish_and_clear();
    fill_gap_closed(&mut rows);

    // The deployed loop's speed of every trained policy, on the same starts.
    let mut speed = Vec::new();
    if opts.speed_episodes > 0 {
        let starts = speed_starts(&scenarios, grid, opts.speed_episodes);
        for name in names.iter().filter(|n| loaded.contains_key(*n)) {
            let agent = loaded[name].as_ref();
            let mut runs = Vec::new();
            for threads in [1, 2] {
                runs.push(deployed_speed(&ds, &det, agent, &starts, opts.max_steps, threads)?);
            }
            speed.push(PolicySpeed { policy: name.clone(), levels: Some(agent.levels()), runs });
        }
    }

    let results = EvalResults {
        max_steps: opts.max_steps,
        split: split.into(),
        dataset: ds_dir.clone(),
        episodes: rows.first().map_or(0, |(_, r)| r.episodes),
        order: rows.iter().map(|(n, _)| n.clone()).collect(),
        policies: rows.into_iter().collect(),
        speed,
        controls,
        made_by: Some(super::results::MadeBy::new(cfg)),
    };
    // The 3-D scene of each scenario an episode was logged on.
    let scenes = scenarios
        .iter()
        .filter(|&&k| logged.iter().any(|e| e.scenario == ds.scenarios[k].name))
        .map(|&k| (ds.scenarios[k].name.clone(), log_scene(&ds, &world, k)))
        .collect();
    let log = EpisodeLog {
        max_steps: opts.max_steps,
        dataset: ds_dir.clone(),
        image_size: [ds.width, ds.height],
        classes: ds.categories.iter().map(|c| c.name.clone()).collect(),
        episodes: logged,
        hfov_deg: ds.world.camera.map(|c| c.hfov_deg),
        scenes,
    };
    // `results.json` last: it marks the evaluation done.
    let _ = std::fs::remove_file(out.results());
    crate::fsutil::write_json_atomic(&out.episodes(), &log)?;
    let mut recorded = None;
    if let Some(path) = &opts.record {
        let policy = match &opts.record_policy {
            Some(p) if results.policies.contains_key(p) => p.clone(),
            Some(p) => bail!(
                "--record-policy (or record.policy) {p}: not among the evaluated policies ({})",
                results.order.join(", ")
            ),
            None if results.policies.contains_key("dqn") => "dqn".into(),
            None => results.order.last().cloned().unwrap_or_default(),
        };
        let mut chosen = log.clone();
        chosen.episodes.retain(|e| e.policy == policy);
        let summary = crate::record::write_mcap(path, &chosen)?;
        recorded = Some((policy, summary, path.clone()));
    }
    let path = out.results();
    crate::fsutil::write_json_atomic(&path, &results)?;
    Ok(EvalOutput { results, path, cache: built, recorded })
}

/// Which of one scenario's `episodes` (one per start state, in grid order) to log: `count` of
/// them (at most all), by `choice`; `matrix` is the per-record mAP@0.5.
fn pick_logged(episodes: &[Episode], matrix: &[f64], count: usize, choice: RecordChoice) -> Vec<usize> {
    let n = episodes.len();
    let count = count.min(n);
    match choice {
        RecordChoice::Spread => (0..count).map(|i| (i * n + n / 2) / count % n).collect(),
        RecordChoice::LargestGain => {
            let gain = |e: &Episode| matrix[*e.records.last().expect("the start is a record")] - matrix[e.start_record];
            let mut order: Vec<usize> = (0..n).collect();
            // Stable: equal gains keep the lower start state first.
            order.sort_by(|&a, &b| gain(&episodes[b]).total_cmp(&gain(&episodes[a])));
            order.truncate(count);
            order
        }
    }
}

/// The blind controls, each learnt by the mean `cfg.environment.metric` (the figure the
/// policies' environment scores an image by: mAP@0.5 ties at 1.0 on many training views) over
/// the run's training scenarios (the split's `train` list; never `test` or `val`), from the
/// run's own cache (its detections, so `aod eval` still reads only the main cache):
/// `best-fixed-view`'s state (`want.0`), the one with the best mean, and `best-fixed-sequence`'s
/// moves (`want.1`), the sequence of at most `max_steps` moves whose final images have the best
/// mean ([`best_fixed_sequence`], beam [`SEQUENCE_BEAM`]). `own`: the dataset, cache and data
/// evaluated on when they are the run's own; `None` under `--dataset`, when the run's own are
/// loaded here and must have the evaluated `grid`.
fn pick_controls(
    cfg: &ExperimentConfig,
    det: &TrainedDetector,
    own: Option<(&Dataset, &FeatureCache, &WorldData)>,
    grid: &ViewGrid,
    want: (bool, bool),
    max_steps: usize,
    quiet: bool,
) -> Result<Controls> {
    let loaded;
    let (ds, cache, data) = match own {
        Some(own) => own,
        None => {
            let files = cfg.run().cache();
            let cache = FeatureCache::open(&files.dir)?;
            cache.verify(&det.checksum, &dataset_checksum(&cfg.dataset.dir)?, 1)?;
            let matrix = MapMatrix::load(&files.matrix())?;
            let pb = crate::progress::bar(0, "validate", quiet);
            let ds = Dataset::load_with_progress(&cfg.dataset.dir, &pb).with_context(|| {
                format!("invalid dataset {} (make it with `{MAKE_DATASET}`)", cfg.dataset.dir.display())
            })?;
            pb.finish_and_clear();
            check_cache_matches(&ds, &cache, &files)?;
            let data = WorldData::load(&ds, &cache, &matrix, &files.detections())?;
            loaded = (ds, cache, data);
            (&loaded.0, &loaded.1, &loaded.2)
        }
    };
    if ds.grid != *grid {
        bail!(
            "the blind controls are chosen on the training scenarios of {}, whose grid is not the evaluated one",
            ds.root.display()
        );
    }
    require_scenarios(&ds.split, &ds.root, &[SplitList::Train], "the blind controls are chosen")?;
    let mut split = ds.split.clone();
    crate::dataset::split::limit_train(
        &mut split,
        &ds.root,
        cfg.environment.train_scenarios,
        "environment.train_scenarios",
    )?;
    // Cache positions of the training scenarios (the cache's order is the dataset's, checked).
    let train: Vec<usize> =
        (0..cache.header.scenarios.len()).filter(|&k| split.train.contains(&cache.header.scenarios[k])).collect();
    let metric = cfg.environment.metric;
    let figure = data.world(grid, ds.categories.len()).image_metric(metric);
    if train.is_empty() {
        bail!("{}: no scenario of the `train` list is in the cache {}", ds.root.display(), cache.dir.display());
    }
    let train_scenarios: Vec<String> = train.iter().map(|&k| cache.header.scenarios[k].clone()).collect();
    let mut controls = Controls::default();
    if want.0 {
        let (index, train_mean) = best_fixed_view(&figure, grid.len(), &train).expect("train is not empty");
        let state = grid.state_at(index).expect("on the grid");
        let (longitude_deg, latitude_deg, distance_m) = grid.pose(state).expect("on the grid");
        controls.best_fixed_view = Some(FixedView {
            state,
            index,
            pose: Pose { longitude_deg, latitude_deg, distance_m },
            metric: metric.label().into(),
            train_mean,
            tied_states: train_means(&figure, grid.len(), &train).iter().filter(|&&m| m == train_mean).count(),
            dataset: ds.root.clone(),
            train_scenarios: train_scenarios.clone(),
        });
    }
    if want.1 {
        let (actions, train_mean) =
            best_fixed_sequence(grid, &figure, &train, max_steps, SEQUENCE_BEAM).expect("train is not empty");
        controls.best_fixed_sequence = Some(FixedSequence {
            actions,
            metric: metric.label().into(),
            train_mean,
            beam_width: SEQUENCE_BEAM,
            max_steps,
            dataset: ds.root.clone(),
            train_scenarios,
        });
    }
    Ok(controls)
}

/// Every policy name: the baselines, then the trained policies in table order.
fn all_policy_names() -> Vec<&'static str> {
    BASELINES.iter().copied().chain(TrainedPolicy::ALL.map(TrainedPolicy::name)).collect()
}

/// The policies to evaluate: `list` (trimmed, each known), or every policy.
fn policy_names(list: Option<&[String]>) -> Result<Vec<String>> {
    let Some(list) = list else {
        return Ok(all_policy_names().into_iter().map(String::from).collect());
    };
    let names: Vec<String> = list.iter().map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect();
    if names.is_empty() {
        bail!("--policy names no policy: expected some of {}", all_policy_names().join(", "));
    }
    for n in &names {
        if !all_policy_names().contains(&n.as_str()) {
            bail!("unknown policy `{n}`: expected one of {}", all_policy_names().join(", "));
        }
    }
    Ok(names)
}

/// `Ok` when every trained policy among `names` finished training in `run`; else one error
/// that lists each missing one with the command that makes it. `by_default`: the names are
/// the default set (no `--policy`), and the error says how to evaluate the others.
fn require_trained(run: &crate::artifacts::RunDir, names: &[String], by_default: bool) -> Result<()> {
    let mut missing = Vec::new();
    let mut ready = Vec::new();
    for n in names {
        match TrainedPolicy::from_name(n) {
            Some(p) => match run.policy(p).require_finished(p.make_with()) {
                Ok(()) => ready.push(n.as_str()),
                Err(e) => missing.push(format!("policy `{n}` has no finished checkpoint: {e}")),
            },
            None => ready.push(n.as_str()),
        }
    }
    if missing.is_empty() {
        return Ok(());
    }
    let asked = if by_default { "every policy is evaluated unless --policy names some" } else { "named by --policy" };
    let others = if ready.is_empty() {
        String::new()
    } else {
        format!("; or evaluate the others alone with `--policy {}`", ready.join(","))
    };
    bail!("{} ({asked}){others}", missing.join("; "))
}

/// Checks that `cache` was built from `ds`'s scenarios, in order.
fn check_cache_matches(ds: &Dataset, cache: &FeatureCache, files: &CacheFiles) -> Result<()> {
    let names_in_ds: Vec<&str> = ds.scenarios.iter().map(|s| s.name.as_str()).collect();
    if names_in_ds != cache.header.scenarios.iter().map(String::as_str).collect::<Vec<_>>() {
        bail!(
            "the cache in {} lists other scenarios than {}; rebuild it with `{MAKE_CACHE} --force`",
            files.dir.display(),
            ds.root.display()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_configs_policy_names_are_the_evaluations() {
        assert_eq!(all_policy_names(), crate::config::POLICY_NAMES.to_vec());
    }

    fn episode(start: usize, records: &[usize]) -> Episode {
        Episode { start_record: start, records: records.to_vec(), actions: vec![] }
    }

    #[test]
    fn logged_episodes_are_the_largest_gains_or_spread_starts() {
        // Four starts: gains 0.0, +0.5, -0.2, +0.5 (ties keep the lower start).
        let matrix = [0.2, 0.1, 0.6, 0.3, 0.4, 0.8];
        let eps = [episode(0, &[0]), episode(1, &[1, 2]), episode(2, &[2, 4]), episode(3, &[3, 5])];
        assert_eq!(pick_logged(&eps, &matrix, 2, RecordChoice::LargestGain), vec![1, 3]);
        assert_eq!(pick_logged(&eps, &matrix, 9, RecordChoice::LargestGain), vec![1, 3, 0, 2]);
        assert_eq!(pick_logged(&eps, &matrix, 2, RecordChoice::Spread), vec![1, 3]);
        assert_eq!(pick_logged(&eps, &matrix, 0, RecordChoice::Spread), Vec::<usize>::new());
    }
}
