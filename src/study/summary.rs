//! The seed study's `summary.json` and `table.md`: per policy the per-seed test mAP@0.5, mean,
//! standard deviation, IQM and stratified-bootstrap 95% intervals ([`crate::stats`]); the
//! probability of improvement P(X > Y) of the pairs the verdict rests on, with its interval,
//! and the difference of means with its interval; and the mean gap closed. An ordering is
//! claimed only where the interval of P(X > Y) lies above 1/2.

use super::seeds::SeedFile;
use crate::stats::{Bootstrap, Interval, Summary, aggregate_mean, bootstrap_replicates, poi_ci, single_task};
use crate::table::Table;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Bootstrap resamples of every interval (the floor is 10,000; rliable's default).
pub const RESAMPLES: usize = crate::stats::DEFAULT_REPS;

/// The pairs (X, Y) whose P(X > Y) the summary reports, in order; a pair with a policy no seed
/// evaluated is left out.
pub const PAIRS: [(&str, &str); 9] = [
    ("dqn", "dccl"),
    ("dqn", "bc"),
    ("bc", "dccl"),
    ("bc", "original"),
    ("dccl", "original"),
    // Perception gain: each learned policy against the blind controls (which see nothing).
    ("dqn", "best-fixed-view"),
    ("dqn", "best-fixed-sequence"),
    ("bc", "best-fixed-sequence"),
    ("dccl", "best-fixed-sequence"),
];

/// One pair's comparison.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// X.
    pub x: String,
    /// Y.
    pub y: String,
    /// P(X > Y) over seed pairs (ties 1/2) and its bootstrap interval.
    pub probability_of_improvement: Interval,
    /// mean(X) - mean(Y) and its bootstrap interval (X and Y resampled independently).
    pub mean_difference: Interval,
    /// `x > y`, `y > x` or `not resolved`: an ordering only where P(X > Y)'s interval excludes 1/2.
    pub verdict: String,
}

/// `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeedSummary {
    /// The seeds, in order.
    pub seeds: Vec<u64>,
    /// Resamples of every bootstrap interval, and their coverage.
    pub resamples: usize,
    /// Coverage of every interval.
    pub confidence: f64,
    /// Per policy: its test mAP@0.5 over the seeds.
    pub policies: BTreeMap<String, Summary>,
    /// Per policy: the mean of its gap closed over the seeds (`None` where a seed had none).
    pub mean_gap_closed: BTreeMap<String, Option<f64>>,
    /// The pairs of [`PAIRS`] that were evaluated.
    pub comparisons: Vec<Comparison>,
    /// The order tables list the policies in.
    pub order: Vec<String>,
}

/// The table's policy order: the baselines and controls, then the trained policies.
const ORDER: [&str; 9] =
    ["original", "random", "best-fixed-view", "best-fixed-sequence", "greedy", "oracle", "dccl", "bc", "dqn"];

/// Summarises `seeds`' figures, every bootstrap seeded from `seed`.
pub fn summarise(seeds: &[SeedFile], seed: u64) -> SeedSummary {
    let mut names: Vec<String> = Vec::new();
    for f in seeds {
        for n in f.policies.keys() {
            if !names.contains(n) {
                names.push(n.clone());
            }
        }
    }
    names.sort_by_key(|n| (ORDER.iter().position(|o| o == n).unwrap_or(ORDER.len()), n.clone()));
    // A policy counts where every seed evaluated it (else its figures would mix seed sets).
    names.retain(|n| seeds.iter().all(|f| f.policies.contains_key(n)));
    let per_seed = |n: &str| -> Vec<f64> { seeds.iter().map(|f| f.policies[n].map).collect() };
    let boot = |salt: u64| Bootstrap { reps: RESAMPLES, confidence: 0.95, seed: crate::seeds::mix_seed(&[seed, salt]) };
    let mut policies = BTreeMap::new();
    let mut mean_gap_closed = BTreeMap::new();
    for (i, n) in names.iter().enumerate() {
        if let Ok(s) = Summary::of_seeds(&per_seed(n), &boot(i as u64)) {
            policies.insert(n.clone(), s);
        }
        let gaps: Option<Vec<f64>> = seeds.iter().map(|f| f.policies[n].gap_closed).collect();
        mean_gap_closed.insert(n.clone(), gaps.and_then(|g| crate::stats::mean(&g)));
    }
    let comparisons = PAIRS
        .iter()
        .enumerate()
        .filter(|(_, (x, y))| policies.contains_key(*x) && policies.contains_key(*y))
        .filter_map(|(i, (x, y))| compare(x, y, &per_seed(x), &per_seed(y), &boot(1000 + i as u64)))
        .collect();
    SeedSummary {
        seeds: seeds.iter().map(|f| f.seed).collect(),
        resamples: RESAMPLES,
        confidence: 0.95,
        policies,
        mean_gap_closed,
        comparisons,
        order: names,
    }
}

/// X against Y: P(X > Y) and the mean difference, each with its interval, and the verdict.
fn compare(x: &str, y: &str, xs: &[f64], ys: &[f64], bootstrap: &Bootstrap) -> Option<Comparison> {
    let (sx, sy) = (single_task(xs), single_task(ys));
    let poi = poi_ci(&sx, &sy, bootstrap).ok()?;
    // The difference of means: X and Y resampled independently (their own streams).
    let other = Bootstrap { seed: crate::seeds::splitmix(bootstrap.seed), ..*bootstrap };
    let mx = bootstrap_replicates(&sx, aggregate_mean, bootstrap).ok()?;
    let my = bootstrap_replicates(&sy, aggregate_mean, &other).ok()?;
    let diffs: Vec<f64> = mx.iter().zip(&my).map(|(a, b)| a - b).collect();
    let point = crate::stats::mean(xs)? - crate::stats::mean(ys)?;
    let mean_difference = crate::stats::percentile_interval(diffs, point, bootstrap.confidence);
    let verdict = if poi.lo > 0.5 {
        format!("{x} > {y}")
    } else if poi.hi < 0.5 {
        format!("{y} > {x}")
    } else {
        "not resolved".to_string()
    };
    Some(Comparison { x: x.into(), y: y.into(), probability_of_improvement: poi, mean_difference, verdict })
}

impl SeedSummary {
    /// `table.md`: the per-policy table, then the comparisons.
    pub fn markdown(&self) -> String {
        let n = self.seeds.len();
        let mut s = format!(
            "Test mAP@0.5 over {n} seeds ({}); 95% intervals by stratified bootstrap ({} resamples).\n\n",
            self.seeds.iter().map(u64::to_string).collect::<Vec<_>>().join(", "),
            self.resamples
        );
        let ci = |i: &Interval| format!("{:.4} to {:.4}", i.lo, i.hi);
        let mut policies =
            Table::new(["policy", "mean", "95% CI", "std", "IQM", "IQM 95% CI", "gap closed", "per seed"]);
        for name in &self.order {
            let Some(p) = self.policies.get(name) else { continue };
            let gap = self.mean_gap_closed.get(name).copied().flatten().map_or("-".into(), |g| format!("{g:.3}"));
            policies.push([
                name.clone(),
                format!("{:.4}", p.mean),
                ci(&p.mean_ci),
                p.std.map_or("-".into(), |v| format!("{v:.4}")),
                format!("{:.4}", p.iqm),
                ci(&p.iqm_ci),
                gap,
                p.per_seed.iter().map(|v| format!("{v:.4}")).collect::<Vec<_>>().join(" / "),
            ]);
        }
        s.push_str(&policies.markdown());
        let mut pairs = Table::new(["X vs Y", "P(X > Y)", "95% CI", "mean(X) - mean(Y)", "95% CI", "verdict"]);
        for c in &self.comparisons {
            pairs.push([
                format!("{} vs {}", c.x, c.y),
                format!("{:.3}", c.probability_of_improvement.point),
                ci(&c.probability_of_improvement),
                format!("{:+.4}", c.mean_difference.point),
                format!("{:+.4} to {:+.4}", c.mean_difference.lo, c.mean_difference.hi),
                c.verdict.clone(),
            ]);
        }
        s.push('\n');
        s.push_str(&pairs.markdown());
        s.push_str("\nAn ordering is claimed only where the interval of P(X > Y) excludes 1/2.\n");
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::study::seeds::SeedFigures;

    fn seed(seed: u64, figures: &[(&str, f64)]) -> SeedFile {
        SeedFile {
            seed,
            fingerprint: String::new(),
            policies: figures
                .iter()
                .map(|(n, m)| (n.to_string(), SeedFigures { map: *m, gap_closed: Some(*m), mean_steps: 1.0 }))
                .collect(),
            checkpoints: BTreeMap::new(),
            seconds: 0.0,
        }
    }

    #[test]
    fn a_clear_lead_is_claimed_and_an_overlap_is_not() {
        // dqn beats dccl on every seed pair; dqn and bc interleave.
        let seeds: Vec<SeedFile> = [(0.70, 0.60, 0.69), (0.72, 0.61, 0.73), (0.71, 0.62, 0.70)]
            .iter()
            .enumerate()
            .map(|(i, &(d, c, b))| seed(i as u64, &[("dqn", d), ("dccl", c), ("bc", b), ("original", 0.5)]))
            .collect();
        let s = summarise(&seeds, 0);
        assert_eq!(s.order, vec!["original", "dccl", "bc", "dqn"]);
        let get = |x: &str, y: &str| s.comparisons.iter().find(|c| c.x == x && c.y == y).unwrap();
        let dd = get("dqn", "dccl");
        assert_eq!(dd.probability_of_improvement.point, 1.0);
        assert_eq!(dd.verdict, "dqn > dccl");
        assert!((dd.mean_difference.point - 0.1).abs() < 1e-12);
        assert!(dd.mean_difference.lo > 0.0 && dd.mean_difference.hi <= 0.12 + 1e-12);
        let db = get("dqn", "bc");
        // Pairs: 0.70 vs (0.69, 0.73, 0.70): 1 + 0 + 0.5; 0.72: 1 + 0 + 1; 0.71: 1 + 0 + 1 -> 5.5 / 9.
        assert!((db.probability_of_improvement.point - 5.5 / 9.0).abs() < 1e-12);
        assert_eq!(db.verdict, "not resolved");
        // The constant original: its interval has no width; bc beats it on every seed.
        assert_eq!(s.policies["original"].mean_ci.lo, s.policies["original"].mean_ci.hi);
        assert_eq!(get("bc", "original").verdict, "bc > original");
        assert!(s.comparisons.iter().all(|c| c.y != "best-fixed-view"), "a pair with a missing policy is left out");
        let md = crate::table::squeezed(&s.markdown());
        assert!(md.contains("| dqn vs dccl | 1.000 |") && md.contains("| dqn vs bc | 0.611 |"), "{md}");
        assert_eq!(summarise(&seeds, 0), s, "seeded: the same intervals again");
    }
}
