//! The train/test split by scenario (the paper: 3:2), stratified by scenario kind so both
//! halves see urban, town and rural scenes, and the validation scenarios beside them, which no
//! stage trains on: the built-in benchmark renders its own (`dataset.val_scenarios_per_kind`);
//! a dataset whose `split.json` has none has some training scenarios held out when it loads
//! ([`hold_out_validation`]).

use super::coco::{SPLIT_FILE, SplitFile};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use std::path::Path;

/// One list of `split.json`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SplitList {
    /// `train`: the scenarios the detector and the policies learn on.
    Train,
    /// `val`: the scenarios checkpoints and defaults are chosen on; nothing trains on them.
    Val,
    /// `test`: the scenarios every figure is measured on.
    Test,
}

impl SplitList {
    /// The list's key in `split.json`.
    pub fn key(self) -> &'static str {
        match self {
            SplitList::Train => "train",
            SplitList::Val => "val",
            SplitList::Test => "test",
        }
    }

    /// Its scenarios in `split`.
    pub fn scenarios(self, split: &SplitFile) -> &[String] {
        match self {
            SplitList::Train => &split.train,
            SplitList::Val => &split.val,
            SplitList::Test => &split.test,
        }
    }
}

/// `Ok` when each of `lists` of `split` (the dataset `root`'s `split.json`) names a scenario;
/// else an error naming the file, the empty list and `needed_by` (who needs it, e.g. "`aod
/// astar-experts` plans"). A split that loads may be empty (`aod dataset inspect` accepts it):
/// the stages that need one check it before any work.
pub fn require_scenarios(split: &SplitFile, root: &Path, lists: &[SplitList], needed_by: &str) -> anyhow::Result<()> {
    for &list in lists {
        if list.scenarios(split).is_empty() {
            anyhow::bail!(
                "{}: `{}` is empty, but {needed_by} on the {} scenarios: list at least one scenario in `{}`",
                root.join(SPLIT_FILE).display(),
                list.key(),
                list.key(),
                list.key()
            );
        }
    }
    Ok(())
}

/// Keeps only the first `limit` scenarios of `split`'s `train` list (the dataset `root`'s
/// `split.json`, in its order; `None` keeps all), as the config `field` asks; an error naming
/// the file, the field and the list's length when it is shorter.
pub fn limit_train(split: &mut SplitFile, root: &Path, limit: Option<usize>, field: &str) -> anyhow::Result<()> {
    let Some(n) = limit else { return Ok(()) };
    if n > split.train.len() {
        anyhow::bail!(
            "{field} is {n}, but {} lists {} training scenarios: set it to at most {} (or null for all)",
            root.join(SPLIT_FILE).display(),
            split.train.len(),
            split.train.len()
        );
    }
    split.train.truncate(n);
    Ok(())
}

/// Share of the training scenarios [`hold_out_validation`] holds out.
pub const HELD_OUT_FRACTION: f64 = 0.2;

/// For a split without `val`: moves `round(0.2 n)` of the `n` training scenarios (at least one,
/// and never the last one left) to `val`, evenly spread over the sorted training list (the
/// `j`-th held out is at position `(2j + 1) n / (2 n_val)`), and returns their names; nothing
/// when `val` is already set or fewer than two scenarios train. Deterministic: the same list
/// gives the same hold-out on every load, so the detector, the experts and every policy leave
/// the same scenarios out.
pub fn hold_out_validation(split: &mut SplitFile) -> Vec<String> {
    let n = split.train.len();
    if !split.val.is_empty() || n < 2 {
        return Vec::new();
    }
    let mut sorted = split.train.clone();
    sorted.sort();
    let n_val = ((n as f64 * HELD_OUT_FRACTION).round() as usize).clamp(1, n - 1);
    let held: Vec<String> = (0..n_val).map(|j| sorted[(2 * j + 1) * n / (2 * n_val)].clone()).collect();
    split.train.retain(|s| !held.contains(s));
    split.val = held.clone();
    held
}

/// Splits `scenarios` (name, kind) so that `round(n * train_fraction)` of them train (but at
/// least one on each side when there are two or more).
/// Within each kind the order is shuffled by `seed`; kinds take turns giving a scenario
/// to the test split, so no kind ends up only on one side when it has two or more.
pub fn split_scenarios(scenarios: &[(String, String)], train_fraction: f64, seed: u64) -> SplitFile {
    let n = scenarios.len();
    // Both splits keep at least one scenario whenever there are two or more.
    let n_train = ((n as f64 * train_fraction).round() as usize).clamp(1.min(n), n.saturating_sub(1).max(1));
    let n_test = n - n_train;
    let mut kinds: Vec<&str> = Vec::new();
    for (_, k) in scenarios {
        if !kinds.contains(&k.as_str()) {
            kinds.push(k);
        }
    }
    let mut rng = StdRng::seed_from_u64(seed);
    let mut pools: Vec<Vec<&str>> = kinds
        .iter()
        .map(|k| {
            let mut names: Vec<&str> = scenarios.iter().filter(|(_, kk)| kk == k).map(|(n, _)| n.as_str()).collect();
            names.shuffle(&mut rng);
            names
        })
        .collect();
    let mut test = Vec::with_capacity(n_test);
    'outer: while test.len() < n_test {
        for pool in pools.iter_mut() {
            if test.len() == n_test {
                break 'outer;
            }
            if let Some(name) = pool.pop() {
                test.push(name.to_string());
            }
        }
    }
    let mut train: Vec<String> = scenarios.iter().map(|(n, _)| n.clone()).filter(|n| !test.contains(n)).collect();
    train.sort();
    test.sort();
    SplitFile { train, val: vec![], test }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scenes(per_kind: usize) -> Vec<(String, String)> {
        ["urban", "town", "rural"]
            .iter()
            .flat_map(|k| (1..=per_kind).map(move |i| (format!("{k}-{i:02}"), k.to_string())))
            .collect()
    }

    #[test]
    fn paper_split_is_three_to_two_and_covers_every_kind() {
        let s = split_scenarios(&scenes(6), 0.6, 7);
        assert_eq!((s.train.len(), s.test.len()), (11, 7));
        for k in ["urban", "town", "rural"] {
            assert!(s.train.iter().any(|n| n.starts_with(k)), "{k} in train");
            assert!(s.test.iter().any(|n| n.starts_with(k)), "{k} in test");
        }
        let mut all: Vec<_> = s.train.iter().chain(&s.test).cloned().collect();
        all.sort();
        all.dedup();
        assert_eq!(all.len(), 18);
    }

    #[test]
    fn split_is_deterministic_and_seed_dependent() {
        let a = split_scenarios(&scenes(6), 0.6, 1);
        assert_eq!(a, split_scenarios(&scenes(6), 0.6, 1));
        let differs = (2..20).any(|seed| split_scenarios(&scenes(6), 0.6, seed) != a);
        assert!(differs);
    }

    #[test]
    fn both_splits_keep_a_scenario_at_extreme_fractions() {
        for f in [0.01, 0.99] {
            let s = split_scenarios(&scenes(1), f, 0);
            assert!(!s.train.is_empty() && !s.test.is_empty(), "{f}: {s:?}");
        }
        let one = split_scenarios(&[("a".into(), "urban".into())], 0.6, 0);
        assert_eq!((one.train.len(), one.test.len()), (1, 0));
    }

    #[test]
    fn empty_lists_are_named_with_the_file_and_who_needs_them() {
        let split = SplitFile { train: vec![], val: vec![], test: vec!["a".into()] };
        let root = Path::new("data");
        require_scenarios(&split, root, &[SplitList::Test], "x").unwrap();
        let msg = require_scenarios(&split, root, &[SplitList::Test, SplitList::Train], "`aod astar-experts` plans")
            .unwrap_err()
            .to_string();
        assert_eq!(
            msg,
            format!(
                "{}: `train` is empty, but `aod astar-experts` plans on the train scenarios: list at least one scenario in `train`",
                root.join("split.json").display()
            )
        );
    }

    #[test]
    fn a_split_without_val_holds_out_every_fifth_training_scenario_once() {
        let mut s = split_scenarios(&scenes(6), 0.6, 7);
        let train = s.train.clone();
        let held = hold_out_validation(&mut s);
        // 11 training scenarios: round(2.2) = 2 held out, at sorted positions 2 and 8.
        assert_eq!(held, vec![train[2].clone(), train[8].clone()]);
        assert_eq!(s.val, held);
        assert_eq!(s.train.len(), 9);
        assert!(s.train.iter().all(|n| !held.contains(n)));
        // Once set, `val` stays as it is; one training scenario is never held out.
        assert!(hold_out_validation(&mut s).is_empty());
        let mut one = SplitFile { train: vec!["a".into()], val: vec![], test: vec![] };
        assert!(hold_out_validation(&mut one).is_empty());
        let mut two = SplitFile { train: vec!["b".into(), "a".into()], val: vec![], test: vec![] };
        assert_eq!(hold_out_validation(&mut two), vec!["b".to_string()]);
        assert_eq!(two.train, vec!["a".to_string()]);
    }

    #[test]
    fn a_training_limit_keeps_the_first_scenarios_in_the_files_order_and_names_a_bad_one() {
        let mut s = SplitFile { train: vec!["b".into(), "a".into(), "c".into()], val: vec![], test: vec![] };
        limit_train(&mut s, Path::new("d"), None, "x.train_scenarios").unwrap();
        assert_eq!(s.train.len(), 3);
        limit_train(&mut s, Path::new("d"), Some(2), "x.train_scenarios").unwrap();
        assert_eq!(s.train, vec!["b".to_string(), "a".to_string()], "the file's order, not sorted");
        let msg = limit_train(&mut s, Path::new("d"), Some(5), "detector.train_scenarios").unwrap_err().to_string();
        assert!(msg.starts_with("detector.train_scenarios is 5, but "), "{msg}");
        assert!(msg.contains("split.json lists 2 training scenarios"), "{msg}");
    }

    #[test]
    fn smoke_split_keeps_one_test_scenario() {
        let s = split_scenarios(&scenes(1), 0.6, 0);
        assert_eq!((s.train.len(), s.test.len()), (2, 1));
    }
}
