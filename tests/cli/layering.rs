//! The crate's layering, as the compiler cannot hold it: `src/lib.rs` lists the top-level
//! modules bottom to top, and a module may use (`crate::<module>`) only modules listed before
//! it, so there is no import cycle between top-level modules; and the CLI (`crate::cli`) is
//! known only to `src/main.rs`, `src/lib.rs`, `src/cli.rs` and `src/commands/`.
//!
//! The same check from a shell: `cargo test --test cli layering`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const SRC: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/src");

/// Every `.rs` file under `dir`.
fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The top-level module a file belongs to (`config` for `src/config.rs`, `cache` for
/// `src/cache/store.rs`).
fn top_module(file: &Path) -> String {
    let rel = file.strip_prefix(SRC).unwrap();
    let first = rel.components().next().unwrap().as_os_str().to_string_lossy().to_string();
    first.trim_end_matches(".rs").to_string()
}

/// The top-level modules `text` names as `crate::<module>`, outside comments and the unit tests.
fn uses(text: &str) -> Vec<String> {
    let code = text.split("#[cfg(test)]\nmod tests").next().unwrap();
    let mut out = Vec::new();
    for line in code.lines().map(str::trim).filter(|l| !l.starts_with("//")) {
        let mut rest = line;
        while let Some(i) = rest.find("crate::") {
            rest = &rest[i + "crate::".len()..];
            let name: String = rest.chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect();
            if !name.is_empty() {
                out.push(name);
            }
        }
    }
    out
}

/// The modules `src/lib.rs` declares, in order.
fn declared_order() -> Vec<String> {
    let lib = std::fs::read_to_string(Path::new(SRC).join("lib.rs")).unwrap();
    lib.lines()
        .filter_map(|l| l.trim().strip_prefix("pub mod ").and_then(|r| r.strip_suffix(';')))
        .map(str::to_string)
        .collect()
}

#[test]
fn layering_modules_use_only_the_modules_below_them_and_the_cli_stays_on_top() {
    let order = declared_order();
    assert!(order.len() > 10 && order.last().map(String::as_str) == Some("commands"), "{order:?}");
    let rank: BTreeMap<&str, usize> = order.iter().enumerate().map(|(i, m)| (m.as_str(), i)).collect();
    let mut files = Vec::new();
    rust_files(Path::new(SRC), &mut files);
    files.sort();
    let mut problems = Vec::new();
    for file in &files {
        let top = top_module(file);
        let text = std::fs::read_to_string(file).unwrap();
        let rel = file.strip_prefix(SRC).unwrap().display().to_string();
        for used in uses(&text) {
            if used == top {
                continue;
            }
            if used == "cli" && !(matches!(top.as_str(), "main" | "lib" | "cli" | "commands")) {
                problems.push(format!("{rel} uses crate::cli (the CLI is known above `commands` only)"));
            }
            let (Some(&me), Some(&it)) = (rank.get(top.as_str()), rank.get(used.as_str())) else {
                continue; // main.rs and lib.rs sit above everything
            };
            if it > me {
                problems.push(format!("{rel} (module `{top}`) uses `{used}`, which lib.rs lists above it"));
            }
        }
    }
    problems.sort();
    problems.dedup();
    assert!(problems.is_empty(), "layering violations:\n{}", problems.join("\n"));
}

#[test]
fn the_layering_check_sees_a_use_and_skips_comments_and_tests() {
    let text = "use crate::cache::FeatureCache;\n// crate::report in a comment\nfn f() { crate::eval::run() }\n\
                #[cfg(test)]\nmod tests {\n    use crate::cli::Cli;\n}\n";
    assert_eq!(uses(text), ["cache", "eval"]);
}
