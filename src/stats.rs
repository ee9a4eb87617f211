//! Seed-study statistics after Agarwal et al., "Deep RL at the Edge of the Statistical
//! Precipice" (NeurIPS 2021) and their library rliable: the interquartile mean (Section 4.3),
//! stratified-bootstrap percentile intervals (Section 4.1) and the probability of improvement
//! (Section 4.4), plus the plain per-seed figures (mean, sample std, median, Student-t interval).
//!
//! Pure `f64`, no I/O. Scores of one method are a runs x tasks matrix `scores[run][task]` (one
//! task in our study: a runs x 1 column, see [`single_task`]). Checked against rliable 1.2 and
//! scipy on `tests/fixtures/stats/reference.json` (made by `tools/stats_fixtures.py`).

use std::cmp::Ordering;

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, StudentsT};

/// rliable's default number of bootstrap resamples (`get_interval_estimates(reps=50000)`).
pub const DEFAULT_REPS: usize = 50_000;

/// Why a matrix statistic or interval could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StatsError {
    #[error("no scores (a method needs at least one run with at least one task)")]
    Empty,
    #[error("run {run} has {tasks} task scores, run 0 has {expected}")]
    Ragged { run: usize, tasks: usize, expected: usize },
    #[error("score {value} (run {run}, task {task}) is not finite")]
    NonFinite { run: usize, task: usize, value: f64 },
    #[error("x has {x} tasks, y has {y}: the probability of improvement compares task by task")]
    TaskMismatch { x: usize, y: usize },
    #[error("a bootstrap needs at least one resample")]
    NoResamples,
    #[error("confidence {0} is not strictly between 0 and 1")]
    Confidence(f64),
    #[error("the statistic has no value on these scores")]
    Undefined,
}

/// A confidence interval `[lo, hi]` and the point estimate it is for.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    /// Lower bound.
    pub lo: f64,
    /// Upper bound.
    pub hi: f64,
    /// The statistic on the original scores.
    pub point: f64,
}

/// How to run a stratified bootstrap.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bootstrap {
    /// Number of resamples.
    pub reps: usize,
    /// Coverage of the two-sided interval, in (0, 1).
    pub confidence: f64,
    /// Seed of the `StdRng` that draws the resamples: same seed, same interval.
    pub seed: u64,
}

impl Default for Bootstrap {
    /// rliable's defaults: 50,000 resamples, 95% coverage; seed 0.
    fn default() -> Self {
        Self { reps: DEFAULT_REPS, confidence: 0.95, seed: 0 }
    }
}

/// The figures of one method over its seeds, as written to a study's `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// One score per seed, in seed order.
    pub per_seed: Vec<f64>,
    /// Number of seeds.
    pub n: usize,
    /// Mean over seeds.
    pub mean: f64,
    /// Sample standard deviation (n - 1 denominator); `None` for one seed.
    pub std: Option<f64>,
    /// Interquartile mean (25% trimmed mean).
    pub iqm: f64,
    /// Median over seeds.
    pub median: f64,
    /// Bootstrap percentile interval of the mean.
    pub mean_ci: Interval,
    /// Bootstrap percentile interval of the IQM.
    pub iqm_ci: Interval,
    /// Student-t 95% interval of the mean; `None` for one seed.
    pub t_interval95: Option<Interval>,
}

impl Summary {
    /// Summarises one score per seed (one task), the bootstrap intervals drawn with `bootstrap`.
    pub fn of_seeds(per_seed: &[f64], bootstrap: &Bootstrap) -> Result<Self, StatsError> {
        let scores = single_task(per_seed);
        let mean_ci = bootstrap_ci(&scores, aggregate_mean, bootstrap)?;
        let iqm_ci = bootstrap_ci(&scores, aggregate_iqm, bootstrap)?;
        Ok(Self {
            per_seed: per_seed.to_vec(),
            n: per_seed.len(),
            mean: mean_ci.point,
            std: std_dev(per_seed),
            iqm: iqm_ci.point,
            median: median(per_seed).ok_or(StatsError::Empty)?,
            mean_ci,
            iqm_ci,
            t_interval95: t_interval95(per_seed),
        })
    }
}

/// One score per seed as a runs x 1 matrix, the shape the matrix functions take.
pub fn single_task(per_seed: &[f64]) -> Vec<Vec<f64>> {
    per_seed.iter().map(|&s| vec![s]).collect()
}

/// Arithmetic mean; `None` for an empty slice.
pub fn mean(xs: &[f64]) -> Option<f64> {
    (!xs.is_empty()).then(|| xs.iter().sum::<f64>() / xs.len() as f64)
}

/// Sample standard deviation (n - 1 denominator, numpy's `ddof=1`); `None` below two values.
pub fn std_dev(xs: &[f64]) -> Option<f64> {
    if xs.len() < 2 {
        return None;
    }
    let m = mean(xs)?;
    let ss: f64 = xs.iter().map(|x| (x - m).powi(2)).sum();
    Some((ss / (xs.len() - 1) as f64).sqrt())
}

/// Median (the mean of the two middle values for an even count, as numpy); `None` if empty.
pub fn median(xs: &[f64]) -> Option<f64> {
    let s = sorted(xs);
    let n = s.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(s[n / 2]),
        _ => Some(0.5 * (s[n / 2 - 1] + s[n / 2])),
    }
}

/// Interquartile mean, exactly `scipy.stats.trim_mean(xs, 0.25)` (rliable's IQM): sorts, cuts
/// `int(0.25 * n)` values from each end and averages the rest; `None` if empty.
pub fn iqm(xs: &[f64]) -> Option<f64> {
    let s = sorted(xs);
    let cut = s.len() / 4; // = int(0.25 * n): 0.25 * n is exact in f64
    mean(&s[cut..s.len() - cut])
}

/// Student-t 95% interval of the mean, `mean ± t(0.975, n - 1) · s / √n` (scipy's
/// `t.interval(0.95, n - 1, loc=mean, scale=sem)`); `None` below two values.
pub fn t_interval95(xs: &[f64]) -> Option<Interval> {
    let m = mean(xs)?;
    let sem = std_dev(xs)? / (xs.len() as f64).sqrt();
    let t = StudentsT::new(0.0, 1.0, (xs.len() - 1) as f64).ok()?.inverse_cdf(0.975);
    Some(Interval { lo: m - t * sem, hi: m + t * sem, point: m })
}

/// rliable's `aggregate_mean`: the mean over tasks of each task's mean over runs; `None` for an
/// empty or ragged matrix.
pub fn aggregate_mean(scores: &[Vec<f64>]) -> Option<f64> {
    mean(&task_means(scores)?)
}

/// rliable's `aggregate_median`: the median over tasks of each task's mean over runs; `None`
/// for an empty or ragged matrix.
pub fn aggregate_median(scores: &[Vec<f64>]) -> Option<f64> {
    median(&task_means(scores)?)
}

/// rliable's `aggregate_iqm`: the IQM of all runs x tasks scores pooled; `None` if empty.
pub fn aggregate_iqm(scores: &[Vec<f64>]) -> Option<f64> {
    iqm(&scores.concat())
}

/// Probability of improvement of X over Y (rliable's `probability_of_improvement`): per task,
/// the share of run pairs (m, n) with `x[m] > y[n]`, ties counting 1/2 (the Mann-Whitney U of
/// x over `n_x · n_y`), averaged over tasks. X and Y may have different numbers of runs.
pub fn probability_of_improvement(x: &[Vec<f64>], y: &[Vec<f64>]) -> Result<f64, StatsError> {
    let (_, tx) = shape(x)?;
    let (_, ty) = shape(y)?;
    if tx != ty {
        return Err(StatsError::TaskMismatch { x: tx, y: ty });
    }
    Ok(poi_of(x, y, tx))
}

/// Stratified-bootstrap percentile interval of `statistic` over a runs x tasks matrix, as
/// rliable's `get_interval_estimates(method='percentile')`: each resample redraws the runs with
/// replacement within every task column on its own (tasks are never resampled).
pub fn bootstrap_ci<F>(scores: &[Vec<f64>], statistic: F, bootstrap: &Bootstrap) -> Result<Interval, StatsError>
where
    F: Fn(&[Vec<f64>]) -> Option<f64>,
{
    let values = bootstrap_replicates(scores, &statistic, bootstrap)?; // checks the inputs first
    let point = statistic(scores).ok_or(StatsError::Undefined)?;
    Ok(percentile_interval(values, point, bootstrap.confidence))
}

/// The `bootstrap.reps` values of `statistic` on stratified resamples of `scores` (see
/// [`bootstrap_ci`]), in draw order: the bootstrap distribution itself.
pub fn bootstrap_replicates<F>(scores: &[Vec<f64>], statistic: F, bootstrap: &Bootstrap) -> Result<Vec<f64>, StatsError>
where
    F: Fn(&[Vec<f64>]) -> Option<f64>,
{
    check(bootstrap)?;
    shape(scores)?;
    let mut rng = StdRng::seed_from_u64(bootstrap.seed);
    let mut resample = scores.to_vec();
    (0..bootstrap.reps)
        .map(|_| {
            redraw_runs(scores, &mut rng, &mut resample);
            statistic(&resample).ok_or(StatsError::Undefined)
        })
        .collect()
}

/// Bootstrap percentile interval of [`probability_of_improvement`], X and Y resampled
/// independently, each stratified by task (rliable's `StratifiedIndependentBootstrap`).
pub fn poi_ci(x: &[Vec<f64>], y: &[Vec<f64>], bootstrap: &Bootstrap) -> Result<Interval, StatsError> {
    let point = probability_of_improvement(x, y)?;
    let values = poi_replicates(x, y, bootstrap)?;
    Ok(percentile_interval(values, point, bootstrap.confidence))
}

/// The `bootstrap.reps` values of the probability of improvement on resamples of X and Y (see
/// [`poi_ci`]), in draw order.
pub fn poi_replicates(x: &[Vec<f64>], y: &[Vec<f64>], bootstrap: &Bootstrap) -> Result<Vec<f64>, StatsError> {
    check(bootstrap)?;
    probability_of_improvement(x, y)?; // checks both shapes
    let tasks = x[0].len();
    let mut rng = StdRng::seed_from_u64(bootstrap.seed);
    let (mut bx, mut by) = (x.to_vec(), y.to_vec());
    Ok((0..bootstrap.reps)
        .map(|_| {
            redraw_runs(x, &mut rng, &mut bx);
            redraw_runs(y, &mut rng, &mut by);
            poi_of(&bx, &by, tasks)
        })
        .collect())
}

/// (runs, tasks) of a non-empty, rectangular, finite matrix.
fn shape(scores: &[Vec<f64>]) -> Result<(usize, usize), StatsError> {
    let expected = scores.first().map_or(0, Vec::len);
    if expected == 0 {
        return Err(StatsError::Empty);
    }
    for (run, r) in scores.iter().enumerate() {
        if r.len() != expected {
            return Err(StatsError::Ragged { run, tasks: r.len(), expected });
        }
        if let Some((task, &value)) = r.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(StatsError::NonFinite { run, task, value });
        }
    }
    Ok((scores.len(), expected))
}

fn check(bootstrap: &Bootstrap) -> Result<(), StatsError> {
    if bootstrap.reps == 0 {
        return Err(StatsError::NoResamples);
    }
    if !(bootstrap.confidence > 0.0 && bootstrap.confidence < 1.0) {
        return Err(StatsError::Confidence(bootstrap.confidence));
    }
    Ok(())
}

/// Each task's mean over runs.
fn task_means(scores: &[Vec<f64>]) -> Option<Vec<f64>> {
    let (runs, tasks) = shape(scores).ok()?;
    Some((0..tasks).map(|t| scores.iter().map(|r| r[t]).sum::<f64>() / runs as f64).collect())
}

/// Fills `out` (same shape as `scores`) with a stratified resample: within each task column,
/// runs drawn uniformly with replacement.
fn redraw_runs(scores: &[Vec<f64>], rng: &mut StdRng, out: &mut [Vec<f64>]) {
    let (runs, tasks) = (scores.len(), scores[0].len());
    for t in 0..tasks {
        for row in out.iter_mut() {
            row[t] = scores[rng.random_range(0..runs)][t];
        }
    }
}

/// Probability of improvement of two checked matrices with `tasks` tasks each.
fn poi_of(x: &[Vec<f64>], y: &[Vec<f64>], tasks: usize) -> f64 {
    let per_task = |t: usize| {
        let wins: f64 = x
            .iter()
            .flat_map(|a| y.iter().map(move |b| (a[t], b[t])))
            .map(|(a, b)| match a.partial_cmp(&b) {
                Some(Ordering::Greater) => 1.0,
                Some(Ordering::Equal) => 0.5,
                _ => 0.0,
            })
            .sum();
        wins / (x.len() * y.len()) as f64
    };
    (0..tasks).map(per_task).sum::<f64>() / tasks as f64
}

/// The two-sided percentile interval of bootstrap values (arch's `conf_int(method='percentile')`).
pub fn percentile_interval(mut values: Vec<f64>, point: f64, confidence: f64) -> Interval {
    values.sort_by(f64::total_cmp);
    let alpha = 0.5 * (1.0 - confidence);
    Interval { lo: percentile(&values, alpha), hi: percentile(&values, 1.0 - alpha), point }
}

/// The `p` quantile of sorted, non-empty `s` with numpy's default (linear) interpolation
/// between order statistics.
fn percentile(s: &[f64], p: f64) -> f64 {
    let h = (s.len() - 1) as f64 * p;
    let i = h.floor() as usize;
    match s.get(i + 1) {
        Some(&next) => s[i] + (h - i as f64) * (next - s[i]),
        None => s[i],
    }
}

fn sorted(xs: &[f64]) -> Vec<f64> {
    let mut s = xs.to_vec();
    s.sort_by(f64::total_cmp);
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iqm_trims_a_quarter_from_each_end_as_scipy_trim_mean() {
        let one_to_eight: Vec<f64> = (1..=8).map(f64::from).collect();
        assert_eq!(iqm(&one_to_eight), Some(4.5)); // mean of 3, 4, 5, 6
        assert_eq!(iqm(&[9.0, 1.0, 5.0, 3.0, 7.0, 2.0, 8.0, 4.0, 6.0]), Some(5.0)); // int(2.25) = 2 cut
        assert_eq!(iqm(&[100.0, 1.0, 2.0, 3.0, 4.0]), Some(3.0)); // int(1.25) = 1 cut
        assert_eq!(iqm(&[1.0, 5.0, 9.0]), Some(5.0)); // int(0.75) = 0: the plain mean
        assert_eq!(iqm(&[]), None);
    }

    #[test]
    fn mean_std_median_by_hand() {
        let xs = [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0];
        assert_eq!(mean(&xs), Some(5.0));
        assert!((std_dev(&xs).unwrap() - (32.0f64 / 7.0).sqrt()).abs() < 1e-15);
        assert_eq!(median(&xs), Some(4.5));
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!((mean(&[]), median(&[]), std_dev(&[]), std_dev(&[1.0])), (None, None, None, None));
    }

    #[test]
    fn t_interval_of_one_two_three_matches_scipy() {
        // scipy.stats.t.interval(0.95, 2, loc=2, scale=sem([1, 2, 3])); t(0.975, 2) = 4.302652729749462
        let t = t_interval95(&[1.0, 2.0, 3.0]).unwrap();
        assert!((t.lo - -0.48413771175033027).abs() < 1e-9 && (t.hi - 4.48413771175033).abs() < 1e-9, "{t:?}");
        assert_eq!(t.point, 2.0);
        assert_eq!((t_interval95(&[1.0]), t_interval95(&[])), (None, None));
    }

    #[test]
    fn probability_of_improvement_counts_ties_as_half() {
        // pairs: 1 < 2 twice, 2 = 2 twice, 3 > 2 twice: (0 + 0 + 0.5 + 0.5 + 1 + 1) / 6
        let x = single_task(&[1.0, 2.0, 3.0]);
        assert_eq!(probability_of_improvement(&x, &single_task(&[2.0, 2.0])), Ok(0.5));
        // two tasks: 0.75 ((1 + 0.5 + 1 + 0.5) / 4) and 0 (x always below): mean 0.375
        let x = vec![vec![3.0, 0.0], vec![3.0, 0.0]];
        let y = vec![vec![1.0, 1.0], vec![3.0, 2.0]];
        assert_eq!(probability_of_improvement(&x, &y), Ok(0.375));
        assert_eq!(probability_of_improvement(&y, &x), Ok(0.625));
        assert_eq!(probability_of_improvement(&x, &x), Ok(0.5));
    }

    #[test]
    fn bad_matrices_are_errors_not_panics() {
        let good = single_task(&[1.0, 2.0]);
        let b = Bootstrap { reps: 10, ..Bootstrap::default() };
        assert_eq!(bootstrap_ci(&[], aggregate_mean, &b), Err(StatsError::Empty));
        assert_eq!(bootstrap_ci(&[vec![]], aggregate_mean, &b), Err(StatsError::Empty));
        let ragged = vec![vec![1.0, 2.0], vec![3.0]];
        assert_eq!(
            bootstrap_ci(&ragged, aggregate_mean, &b),
            Err(StatsError::Ragged { run: 1, tasks: 1, expected: 2 })
        );
        assert!(matches!(
            probability_of_improvement(&good, &single_task(&[f64::NAN])),
            Err(StatsError::NonFinite { .. })
        ));
        assert_eq!(probability_of_improvement(&good, &[vec![1.0, 2.0]]), Err(StatsError::TaskMismatch { x: 1, y: 2 }));
        assert_eq!(poi_ci(&good, &[], &b), Err(StatsError::Empty));
        assert_eq!(bootstrap_ci(&good, aggregate_mean, &Bootstrap { reps: 0, ..b }), Err(StatsError::NoResamples));
        assert_eq!(
            bootstrap_ci(&good, aggregate_mean, &Bootstrap { confidence: 1.0, ..b }),
            Err(StatsError::Confidence(1.0))
        );
        assert_eq!(bootstrap_ci(&good, |_| None, &b), Err(StatsError::Undefined));
        assert_eq!(Summary::of_seeds(&[], &b), Err(StatsError::Empty));
    }

    #[test]
    fn bootstrap_of_constant_scores_has_zero_width() {
        let b = Bootstrap { reps: 2_000, ..Bootstrap::default() };
        let ci = bootstrap_ci(&single_task(&[0.7; 5]), aggregate_iqm, &b).unwrap();
        assert!(ci.lo == ci.point && ci.hi == ci.point && (ci.point - 0.7).abs() < 1e-15, "{ci:?}");
        // Stratified: runs are redrawn within each task, so constant columns keep every task
        // mean; pooling the runs across tasks would give a wide interval here.
        let ci = bootstrap_ci(&[vec![1.0, 3.0], vec![1.0, 3.0], vec![1.0, 3.0]], aggregate_mean, &b).unwrap();
        assert_eq!((ci.lo, ci.hi), (2.0, 2.0));
    }

    #[test]
    fn bootstrap_repeats_under_a_seed_and_brackets_its_estimate() {
        let scores = single_task(&[0.62, 0.70, 0.66, 0.71, 0.58, 0.64, 0.69]);
        let b = Bootstrap { reps: 5_000, seed: 3, ..Bootstrap::default() };
        let ci = bootstrap_ci(&scores, aggregate_mean, &b).unwrap();
        assert_eq!(ci, bootstrap_ci(&scores, aggregate_mean, &b).unwrap());
        assert_ne!(ci, bootstrap_ci(&scores, aggregate_mean, &Bootstrap { seed: 4, ..b }).unwrap());
        assert!(ci.lo < ci.point && ci.point < ci.hi, "{ci:?}");
        let other = single_task(&[0.60, 0.65, 0.61]);
        let poi = poi_ci(&scores, &other, &b).unwrap();
        assert_eq!(poi, poi_ci(&scores, &other, &b).unwrap());
        assert!(poi.lo <= poi.point && poi.point <= poi.hi, "{poi:?}");
    }

    #[test]
    fn summary_of_seeds_round_trips_through_json() {
        let b = Bootstrap { reps: 1_000, ..Bootstrap::default() };
        let s = Summary::of_seeds(&[0.70, 0.66, 0.73], &b).unwrap();
        assert_eq!((s.n, s.median, s.mean_ci.point, s.iqm), (3, 0.70, s.mean, s.mean));
        let back: Summary = serde_json::from_str(&serde_json::to_string(&s).unwrap()).unwrap();
        assert_eq!(back, s);
        let one = Summary::of_seeds(&[0.5], &b).unwrap();
        assert_eq!((one.std, one.t_interval95, one.mean_ci.lo, one.mean_ci.hi), (None, None, 0.5, 0.5));
    }

    /// `tests/fixtures/stats/reference.json`, written by `python3 tools/stats_fixtures.py`
    /// (rliable 1.2.0, scipy 1.17.1, numpy 2.4.6, arch 7.2.0).
    #[derive(serde::Deserialize)]
    struct Reference {
        reps: usize,
        confidence: f64,
        sets: Vec<SetRef>,
        poi: Vec<PoiRef>,
    }

    #[derive(serde::Deserialize)]
    struct SetRef {
        name: String,
        scores: Vec<Vec<f64>>,
        mean: f64,
        median: f64,
        std: f64,
        iqm: f64,
        t_interval95: [f64; 2],
        aggregate_mean: f64,
        aggregate_median: f64,
        aggregate_iqm: f64,
        aggregate_mean_ci: [f64; 2],
        aggregate_median_ci: [f64; 2],
        aggregate_iqm_ci: [f64; 2],
    }

    #[derive(serde::Deserialize)]
    struct PoiRef {
        x: String,
        y: String,
        poi: f64,
        poi_ci: [f64; 2],
    }

    fn reference() -> Reference {
        serde_json::from_str(include_str!("../tests/fixtures/stats/reference.json")).unwrap()
    }

    fn close(ours: Option<f64>, theirs: f64, what: &str) {
        let ours = ours.unwrap_or(f64::NAN);
        assert!((ours - theirs).abs() < 1e-9, "{what}: ours {ours}, reference {theirs}");
    }

    /// Monte-Carlo tolerance for a bootstrap bound: instead of comparing values (the bootstrap
    /// distribution of a few seeds is a lattice, so a value tolerance would have to guess the
    /// density), we check the reference bound's rank in our own sorted replicates. The share of
    /// B iid replicates below a fixed value has standard error √(p(1-p)/B); both sides are
    /// independent Monte-Carlo runs, so the reference `p` quantile must lie between our
    /// `p - δ` and `p + δ` quantiles with δ = 5·√(p(1-p)·(1/B_ref + 1/B_ours)) (5 standard
    /// errors; about 0.005 for p = 0.025 and B = 50,000 each). For a smooth, near-normal
    /// bootstrap this is about ±0.1 bootstrap standard errors in value.
    fn assert_within_mc_error(mut ours: Vec<f64>, theirs: [f64; 2], reps_ref: usize, confidence: f64, what: &str) {
        ours.sort_by(f64::total_cmp);
        let alpha = 0.5 * (1.0 - confidence);
        for (p, bound) in [(alpha, theirs[0]), (1.0 - alpha, theirs[1])] {
            let delta = 5.0 * (p * (1.0 - p) * (1.0 / reps_ref as f64 + 1.0 / ours.len() as f64)).sqrt();
            let (lo, hi) = (percentile(&ours, p - delta), percentile(&ours, p + delta));
            assert!(
                lo - 1e-12 <= bound && bound <= hi + 1e-12,
                "{what}: reference {p} quantile {bound} outside our [{lo}, {hi}] (quantiles {:.4}, {:.4})",
                p - delta,
                p + delta
            );
        }
    }

    #[test]
    fn deterministic_figures_match_scipy_and_rliable() {
        for s in reference().sets {
            let flat = s.scores.concat();
            let name = &s.name;
            close(mean(&flat), s.mean, &format!("{name} mean"));
            close(median(&flat), s.median, &format!("{name} median"));
            close(std_dev(&flat), s.std, &format!("{name} std"));
            close(iqm(&flat), s.iqm, &format!("{name} iqm"));
            let t = t_interval95(&flat);
            close(t.map(|t| t.lo), s.t_interval95[0], &format!("{name} t lo"));
            close(t.map(|t| t.hi), s.t_interval95[1], &format!("{name} t hi"));
            close(aggregate_mean(&s.scores), s.aggregate_mean, &format!("{name} aggregate_mean"));
            close(aggregate_median(&s.scores), s.aggregate_median, &format!("{name} aggregate_median"));
            close(aggregate_iqm(&s.scores), s.aggregate_iqm, &format!("{name} aggregate_iqm"));
        }
    }

    #[test]
    fn probability_of_improvement_matches_rliable() {
        let r = reference();
        let set = |name: &str| r.sets.iter().find(|s| s.name == name).unwrap().scores.clone();
        for p in &r.poi {
            let ours = probability_of_improvement(&set(&p.x), &set(&p.y)).ok();
            close(ours, p.poi, &format!("P({} > {})", p.x, p.y));
        }
    }

    #[test]
    fn bootstrap_intervals_match_rliable_within_monte_carlo_error() {
        let r = reference();
        let b = Bootstrap { reps: r.reps, confidence: r.confidence, seed: 11 };
        type Statistic = fn(&[Vec<f64>]) -> Option<f64>;
        for s in &r.sets {
            let stats: [(&str, Statistic, [f64; 2]); 3] = [
                ("mean", aggregate_mean, s.aggregate_mean_ci),
                ("median", aggregate_median, s.aggregate_median_ci),
                ("iqm", aggregate_iqm, s.aggregate_iqm_ci),
            ];
            for (what, statistic, theirs) in stats {
                let ours = bootstrap_replicates(&s.scores, statistic, &b).unwrap();
                assert_within_mc_error(ours, theirs, r.reps, r.confidence, &format!("{} {what}", s.name));
            }
        }
        let set = |name: &str| r.sets.iter().find(|s| s.name == name).unwrap().scores.clone();
        for p in &r.poi {
            let (x, y) = (set(&p.x), set(&p.y));
            let ours = poi_replicates(&x, &y, &b).unwrap();
            assert_within_mc_error(ours, p.poi_ci, r.reps, r.confidence, &format!("P({} > {})", p.x, p.y));
            let ci = poi_ci(&x, &y, &b).unwrap();
            assert!(ci.lo <= p.poi && p.poi <= ci.hi, "{ci:?}");
        }
    }
}
