#!/usr/bin/env python3
"""Writes tests/fixtures/stats/reference.json, the reference figures for `src/stats.rs`.

Run by hand once (`pip install rliable scipy numpy "pandas<3"`: rliable 1.2 needs arch < 8, and
arch 7.2 fails to import under pandas 3; then `python3 tools/stats_fixtures.py`);
CI never runs it, the Rust tests only read its output. After Agarwal et al., "Deep RL at the
Edge of the Statistical Precipice" (NeurIPS 2021) and their library rliable.

For each score set (a runs x tasks matrix) it records:

- deterministic figures over the flattened scores: mean, median, sample std (ddof=1), the IQM
  (scipy.stats.trim_mean(x, 0.25), rliable's `aggregate_iqm`) and scipy's Student-t 95%
  interval of the mean;
- rliable's aggregates (`aggregate_mean`, `aggregate_median`: of the per-task means, and
  `aggregate_iqm`) and their stratified-bootstrap percentile 95% intervals from
  `library.get_interval_estimates` with `REPS` resamples;

and for pairs of sets, rliable's probability of improvement and its bootstrap interval (x and y
resampled independently, `StratifiedIndependentBootstrap`).

NOTE: rliable's bootstraps draw from numpy's global generator (`np.random.choice`), not from
`random_state`, so the script seeds that generator before each interval.
"""

import json
import os
from importlib.metadata import version

import numpy as np
import scipy.stats
from rliable import library, metrics

OUT = os.path.join(os.path.dirname(__file__), "..", "tests", "fixtures", "stats", "reference.json")
REPS = 50000
SEED = 20211206


def score_sets():
    """Small fixed sets (runs x tasks), some with ties."""
    rs = np.random.RandomState(7)
    return {
        "five_seeds": np.array([[0.62], [0.70], [0.66], [0.71], [0.58]]),
        "ten_seeds_ties": np.array([[0.5], [0.6], [0.6], [0.7], [0.7], [0.7], [0.8], [0.55], [0.65], [0.6]]),
        "ten_seeds_three_tasks": np.round(rs.uniform(0.2, 0.9, size=(10, 3)), 2),
        "seven_seeds_three_tasks": np.round(rs.uniform(0.3, 1.0, size=(7, 3)), 1),
    }


def interval(scores, func):
    """rliable's stratified-bootstrap percentile 95% interval of `func` (a scalar statistic)."""
    np.random.seed(SEED)
    _, ci = library.get_interval_estimates({"k": scores}, lambda s: np.array([func(s)]), reps=REPS)
    return [float(ci["k"][0, 0]), float(ci["k"][1, 0])]


def poi_interval(x, y):
    """rliable's bootstrap 95% interval of the probability of improvement of x over y."""
    np.random.seed(SEED)
    _, ci = library.get_interval_estimates({"k": [x, y]}, metrics.probability_of_improvement, reps=REPS)
    lo, hi = np.ravel(ci["k"])
    return [float(lo), float(hi)]


def describe(name, scores):
    flat = scores.ravel()
    n = flat.size
    t_lo, t_hi = scipy.stats.t.interval(0.95, df=n - 1, loc=np.mean(flat), scale=scipy.stats.sem(flat))
    return {
        "name": name,
        "scores": scores.tolist(),
        "mean": float(np.mean(flat)),
        "median": float(np.median(flat)),
        "std": float(np.std(flat, ddof=1)),
        "iqm": float(scipy.stats.trim_mean(flat, 0.25)),
        "t_interval95": [float(t_lo), float(t_hi)],
        "aggregate_mean": float(metrics.aggregate_mean(scores)),
        "aggregate_median": float(metrics.aggregate_median(scores)),
        "aggregate_iqm": float(metrics.aggregate_iqm(scores)),
        "aggregate_mean_ci": interval(scores, metrics.aggregate_mean),
        "aggregate_median_ci": interval(scores, metrics.aggregate_median),
        "aggregate_iqm_ci": interval(scores, metrics.aggregate_iqm),
    }


def main():
    sets = score_sets()
    pairs = [
        ("five_seeds", "ten_seeds_ties"),
        ("ten_seeds_ties", "five_seeds"),
        ("ten_seeds_three_tasks", "seven_seeds_three_tasks"),
        ("seven_seeds_three_tasks", "ten_seeds_three_tasks"),
    ]
    out = {
        "generated_by": "python3 tools/stats_fixtures.py",
        "versions": {p: version(p) for p in ("rliable", "scipy", "numpy", "arch", "pandas")},
        "reps": REPS,
        "confidence": 0.95,
        "sets": [describe(name, s) for name, s in sets.items()],
        "poi": [
            {
                "x": x,
                "y": y,
                "poi": float(metrics.probability_of_improvement(sets[x], sets[y])),
                "poi_ci": poi_interval(sets[x], sets[y]),
            }
            for x, y in pairs
        ],
    }
    os.makedirs(os.path.dirname(OUT), exist_ok=True)
    with open(OUT, "w") as f:
        json.dump(out, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main()
