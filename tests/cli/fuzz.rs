//! Property tests over the loaders of hand-editable files: the dataset's three JSON files, the
//! experiment config and `aod map`'s ground truth and detections. Each case takes a valid file,
//! applies one random mutation (truncation, a bit flip, a JSON value of another type, a huge
//! or non-finite number, a deleted key or element, a duplicated key) and loads it through the
//! path-taking entry point the commands use. Properties: no panic (proptest catches and
//! shrinks one), and an error names a file: the path (config, `aod map`) or the dataset file.
//!
//! Cases per target: [`cases`] (`PROPTEST_CASES` overrides the default, e.g.
//! `PROPTEST_CASES=5000 cargo test --test cli fuzz`).

use crate::util::{Fixture, TestDir};
use proptest::prelude::*;
use proptest::test_runner::{Config, TestCaseError, TestRunner};
use serde_json::Value;
use std::path::Path;

const SMOKE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/smoke.json");
const MAP_FIXTURE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/map/crowded.json");

/// Cases per file: `PROPTEST_CASES`, or `default`.
fn cases(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(default)
}

fn runner(cases: u32) -> TestRunner {
    // No regression files written into the source tree; the seed is proptest's (random).
    TestRunner::new(Config { cases, failure_persistence: None, ..Config::default() })
}

/// One mutation of a JSON file. Node and byte indices are taken modulo what the file has.
#[derive(Debug, Clone)]
enum Mutation {
    /// Cut the file at this byte.
    Truncate(usize),
    /// Flip one bit of one byte.
    FlipBit(usize, u8),
    /// Replace a value (any node, the root too) by one of another type.
    Swap(usize, usize),
    /// Replace a value by a raw number token: huge, out of range or non-finite.
    Token(usize, usize),
    /// Remove an object's key or an array's element.
    Delete(usize),
    /// Repeat an object's key, with another value.
    Duplicate(usize, usize),
}

/// Values of every JSON type.
const SWAPS: [&str; 10] = ["0", "-1", "1.5", "\"x\"", "\"\"", "null", "true", "[]", "{}", "[1, \"a\", {\"b\": null}]"];
/// Numbers a loader must refuse or take without panicking (JSON has no NaN or Infinity, but
/// Python's json.dump writes them).
const TOKENS: [&str; 12] = [
    "1e308",
    "-1e308",
    "1e400",
    "-1e400",
    "9223372036854775807",
    "-9223372036854775808",
    "18446744073709551616",
    "1e-400",
    "NaN",
    "Infinity",
    "-Infinity",
    "4294967296",
];

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        any::<usize>().prop_map(Mutation::Truncate),
        (any::<usize>(), 0..8u8).prop_map(|(i, b)| Mutation::FlipBit(i, b)),
        (any::<usize>(), any::<usize>()).prop_map(|(n, k)| Mutation::Swap(n, k)),
        (any::<usize>(), any::<usize>()).prop_map(|(n, k)| Mutation::Token(n, k)),
        any::<usize>().prop_map(Mutation::Delete),
        (any::<usize>(), any::<usize>()).prop_map(|(n, k)| Mutation::Duplicate(n, k)),
    ]
}

/// One step of a path into a JSON value.
#[derive(Debug, Clone)]
enum Seg {
    Key(String),
    Index(usize),
}

/// Every node's path, in pre-order (the root first).
fn paths(v: &Value, prefix: &mut Vec<Seg>, out: &mut Vec<Vec<Seg>>) {
    out.push(prefix.clone());
    match v {
        Value::Object(m) => {
            for (k, c) in m {
                prefix.push(Seg::Key(k.clone()));
                paths(c, prefix, out);
                prefix.pop();
            }
        }
        Value::Array(a) => {
            for (i, c) in a.iter().enumerate() {
                prefix.push(Seg::Index(i));
                paths(c, prefix, out);
                prefix.pop();
            }
        }
        _ => {}
    }
}

fn node<'a>(v: &'a mut Value, path: &[Seg]) -> &'a mut Value {
    path.iter().fold(v, |v, s| match s {
        Seg::Key(k) => &mut v[k.as_str()],
        Seg::Index(i) => &mut v[*i],
    })
}

const PLACEHOLDER: &str = "__aod_fuzz__";

/// `text` with `m` applied.
fn mutate(text: &[u8], m: &Mutation) -> Vec<u8> {
    let value: Value = serde_json::from_slice(text).expect("the seed file is JSON");
    let mut all = Vec::new();
    paths(&value, &mut Vec::new(), &mut all);
    let pick = |n: usize, keep: &dyn Fn(&Vec<Seg>) -> bool| -> Option<Vec<Seg>> {
        let some: Vec<&Vec<Seg>> = all.iter().filter(|p| keep(p)).collect();
        (!some.is_empty()).then(|| some[n % some.len()].clone())
    };
    let mut v = value.clone();
    let replaced = |v: &Value, raw: &str| -> Vec<u8> {
        serde_json::to_string_pretty(v).unwrap().replacen(&format!("\"{PLACEHOLDER}\""), raw, 1).into_bytes()
    };
    match *m {
        Mutation::Truncate(i) => text[..i % text.len()].to_vec(),
        Mutation::FlipBit(i, b) => {
            let mut t = text.to_vec();
            t[i % text.len()] ^= 1 << b;
            t
        }
        Mutation::Swap(n, k) => {
            let p = pick(n, &|_| true).unwrap();
            *node(&mut v, &p) = Value::String(PLACEHOLDER.into());
            replaced(&v, SWAPS[k % SWAPS.len()])
        }
        Mutation::Token(n, k) => {
            let p = pick(n, &|_| true).unwrap();
            *node(&mut v, &p) = Value::String(PLACEHOLDER.into());
            replaced(&v, TOKENS[k % TOKENS.len()])
        }
        Mutation::Delete(n) => {
            let Some(p) = pick(n, &|p| !p.is_empty()) else { return text.to_vec() };
            let (last, parent) = p.split_last().unwrap();
            match (node(&mut v, parent), last) {
                (Value::Object(m), Seg::Key(k)) => {
                    m.remove(k);
                }
                (Value::Array(a), Seg::Index(i)) => {
                    a.remove(*i);
                }
                _ => unreachable!("a path follows the value"),
            }
            serde_json::to_vec_pretty(&v).unwrap()
        }
        Mutation::Duplicate(n, k) => {
            let Some(p) = pick(n, &|p| matches!(p.last(), Some(Seg::Key(_)))) else { return text.to_vec() };
            let (Some(Seg::Key(key)), parent) = (p.last(), &p[..p.len() - 1]) else { unreachable!() };
            let Value::Object(m) = node(&mut v, parent) else { unreachable!() };
            // A placeholder key, renamed to the original in the text: serde_json maps hold
            // each key once.
            let dup: Value = serde_json::from_str(SWAPS[k % SWAPS.len()]).unwrap();
            m.insert(PLACEHOLDER.into(), dup);
            let key = serde_json::to_string(key).unwrap();
            serde_json::to_string_pretty(&v).unwrap().replacen(&format!("\"{PLACEHOLDER}\""), &key, 1).into_bytes()
        }
    }
}

/// Whether `m` writes a NaN or Infinity token (which JSON does not have).
fn writes_non_finite(m: &Mutation) -> bool {
    matches!(m, Mutation::Token(_, k) if ["NaN", "Infinity", "-Infinity"].contains(&TOKENS[k % TOKENS.len()]))
}

/// Fails the case unless an error of a file with a NaN or Infinity token says why.
fn explains_non_finite(m: &Mutation, message: &str) -> Result<(), TestCaseError> {
    if writes_non_finite(m) {
        prop_assert!(message.contains("NaN and Infinity are not JSON numbers"), "no hint: {message}");
    }
    Ok(())
}

/// Fails the case unless `message` names one of `files`.
fn names_a_file(message: &str, files: &[&str]) -> Result<(), TestCaseError> {
    prop_assert!(files.iter().any(|f| message.contains(f)), "the error names none of {files:?}: {message}");
    Ok(())
}

/// Mutates `file` of a valid dataset and loads it: every error names a dataset file.
fn fuzz_dataset_file(file: &'static str) {
    let td = TestDir::new();
    let fx = Fixture::new(&td, "data");
    let path = fx.root.join(file);
    let good = std::fs::read(&path).unwrap();
    aod::dataset::Dataset::load(&fx.root).expect("the fixture loads");
    let started = std::time::Instant::now();
    let n = cases(1000);
    let (refused, loaded) = (std::cell::Cell::new(0), std::cell::Cell::new(0));
    runner(n)
        .run(&mutation(), |m| {
            std::fs::write(&path, mutate(&good, &m)).unwrap();
            let result = aod::dataset::Dataset::load(&fx.root);
            std::fs::write(&path, &good).unwrap();
            match result {
                Ok(_) => loaded.set(loaded.get() + 1),
                Err(e) => {
                    refused.set(refused.get() + 1);
                    // The mutated file, or the one a changed value points to (an image, the split).
                    let message = e.to_string();
                    names_a_file(&message, &[file, "grid.json", "annotations.json", "split.json", "images/"])?;
                    explains_non_finite(&m, &message)?;
                }
            }
            Ok(())
        })
        .unwrap();
    eprintln!(
        "fuzz {file}: {n} cases ({} refused, {} loaded) in {:.1} s",
        refused.get(),
        loaded.get(),
        started.elapsed().as_secs_f64()
    );
}

#[test]
fn fuzz_dataset_annotations() {
    fuzz_dataset_file("annotations.json");
}

#[test]
fn fuzz_dataset_grid() {
    fuzz_dataset_file("grid.json");
}

#[test]
fn fuzz_dataset_split() {
    fuzz_dataset_file("split.json");
}

#[test]
fn fuzz_config() {
    let td = TestDir::new();
    let path = td.join("exp.json");
    let good = std::fs::read(SMOKE).unwrap();
    aod::config::ExperimentConfig::load(Path::new(SMOKE)).expect("the smoke config loads");
    let shown = path.display().to_string();
    let started = std::time::Instant::now();
    let n = cases(3000);
    let (refused, loaded) = (std::cell::Cell::new(0), std::cell::Cell::new(0));
    runner(n)
        .run(&mutation(), |m| {
            std::fs::write(&path, mutate(&good, &m)).unwrap();
            match aod::config::ExperimentConfig::load(&path) {
                Ok(_) => loaded.set(loaded.get() + 1),
                Err(e) => {
                    refused.set(refused.get() + 1);
                    let message = format!("{e:#}");
                    names_a_file(&message, &[&shown])?;
                    explains_non_finite(&m, &message)?;
                }
            }
            Ok(())
        })
        .unwrap();
    eprintln!(
        "fuzz config: {n} cases ({} refused, {} loaded) in {:.1} s",
        refused.get(),
        loaded.get(),
        started.elapsed().as_secs_f64()
    );
}

/// Mutates the ground truth (`which` = "gt") or the detections of `aod map`'s fixture.
fn fuzz_map(which: &str) {
    let td = TestDir::new();
    let fixture: Value = serde_json::from_slice(&std::fs::read(MAP_FIXTURE).unwrap()).unwrap();
    let (gt, dets) = (td.join("gt.json"), td.join("dets.json"));
    std::fs::write(&gt, serde_json::to_vec_pretty(&fixture["gt"]).unwrap()).unwrap();
    std::fs::write(&dets, serde_json::to_vec_pretty(&fixture["detections"]).unwrap()).unwrap();
    aod::metrics::report::map_files(&gt, &dets, true).expect("the fixture evaluates");
    let path = if which == "gt" { gt.clone() } else { dets.clone() };
    let good = std::fs::read(&path).unwrap();
    let shown = path.display().to_string();
    let started = std::time::Instant::now();
    let n = cases(1000);
    let (refused, loaded) = (std::cell::Cell::new(0), std::cell::Cell::new(0));
    runner(n)
        .run(&mutation(), |m| {
            std::fs::write(&path, mutate(&good, &m)).unwrap();
            let result = aod::metrics::report::map_files(&gt, &dets, true);
            std::fs::write(&path, &good).unwrap();
            match result {
                Ok(_) => loaded.set(loaded.get() + 1),
                Err(e) => {
                    refused.set(refused.get() + 1);
                    let message = format!("{e:#}");
                    names_a_file(&message, &[&shown])?;
                    explains_non_finite(&m, &message)?;
                }
            }
            Ok(())
        })
        .unwrap();
    eprintln!(
        "fuzz map {which}: {n} cases ({} refused, {} loaded) in {:.1} s",
        refused.get(),
        loaded.get(),
        started.elapsed().as_secs_f64()
    );
}

#[test]
fn fuzz_map_ground_truth() {
    fuzz_map("gt");
}

#[test]
fn fuzz_map_detections() {
    fuzz_map("detections");
}

#[test]
fn mutations_do_what_they_say() {
    let text = br#"{"a": [1, 2], "b": {"c": "x"}}"#;
    let parse = |m| serde_json::from_slice::<Value>(&mutate(text, &m));
    // Nodes in pre-order: root, a, a[0], a[1], b, b.c.
    assert_eq!(parse(Mutation::Swap(2, 5)).unwrap()["a"][0], Value::Null);
    assert_eq!(parse(Mutation::Swap(0, 7)).unwrap(), serde_json::json!([]));
    assert!(String::from_utf8(mutate(text, &Mutation::Token(5, 8))).unwrap().contains("\"c\": NaN"));
    assert_eq!(parse(Mutation::Delete(1)).unwrap()["a"], serde_json::json!([2]));
    assert_eq!(parse(Mutation::Delete(0)).unwrap().get("a"), None);
    let dup = String::from_utf8(mutate(text, &Mutation::Duplicate(2, 0))).unwrap();
    assert_eq!(dup.matches("\"c\"").count(), 2, "{dup}");
    assert_eq!(mutate(text, &Mutation::Truncate(3)), &text[..3]);
    assert_eq!(mutate(text, &Mutation::FlipBit(0, 0))[0], b'{' ^ 1);
}
