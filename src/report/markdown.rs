//! The report's tables as markdown: policies (the paper's Table II), speed (Table III) and the
//! ablations (Tables IV to VI), each beside the paper's own numbers.

use super::paper;
use crate::eval::EvalResults;
use crate::study::summary::SeedSummary;
use crate::study::{StudyRow, StudyTable};
use crate::table::Table;
use serde_json::Value;
use std::fmt::Write;

/// A number as a table shows it: integers bare, three decimals below 10 (shortest form when
/// that is shorter, e.g. a learning rate 0.0005), one decimal above.
pub fn fmt_number(v: f64) -> String {
    if !v.is_finite() {
        return "–".to_string();
    }
    if v.fract() == 0.0 && v.abs() < 1e9 {
        return format!("{v:.0}");
    }
    let shortest = format!("{v}");
    let decimals = shortest.split('.').nth(1).map_or(0, str::len);
    if v.abs() >= 10.0 {
        format!("{v:.1}")
    } else if decimals <= 3 || (v.abs() < 0.01 && decimals <= 6) {
        shortest
    } else if v.abs() >= 0.01 {
        format!("{v:.3}")
    } else {
        format!("{v:.2e}")
    }
}

fn signed(v: f64) -> String {
    format!("{v:+.3}")
}

fn percent(v: f64) -> String {
    format!("{:.0}%", v * 100.0)
}

/// The paper's column name of our policy `name`, for the table's first column.
fn paper_name(name: &str) -> Option<&'static str> {
    paper::TABLE_II_COLUMNS.iter().find(|(_, n)| *n == name).map(|&(c, _)| c)
}

/// `name` as Table II lists it: with the paper's column name where that differs.
fn paper_label(name: &str) -> String {
    match paper_name(name) {
        Some(c) if !c.eq_ignore_ascii_case(name) => format!("{name} ({c})"),
        _ => name.to_string(),
    }
}

/// The policies table (Table II) beside the paper's row `dataset` (its dataset and detector).
pub fn policies_table(results: &EvalResults, dataset: paper::PaperRow) -> String {
    let original = results.policies.get("original").map(|p| p.map);
    let paper_original = dataset.original();
    let header: Vec<String> = [
        "policy",
        "mAP@0.5",
        "vs original",
        "gap closed",
        "mean steps",
        "better / same / worse",
        "perception gain",
        "paper mAP@0.5",
        "paper vs original",
    ]
    .map(String::from)
    .to_vec();
    let blind = results.perception_gains();
    let mut rows = Vec::new();
    for (name, p) in results.ordered() {
        let label = if name == "oracle" {
            "oracle (per-image best within the step limit)".to_string()
        } else {
            paper_label(name)
        };
        let paper_map = dataset.table_ii(name);
        rows.push(vec![
            label,
            format!("{:.3}", p.map),
            original.map_or("–".into(), |o| signed(p.map - o)),
            p.gap_closed.map_or("–".into(), |g| format!("{g:.3}")),
            format!("{:.2}", p.mean_steps),
            format!("{} / {} / {}", percent(p.improved), percent(p.same), percent(p.worse)),
            blind
                .as_ref()
                .and_then(|b| b.gains.iter().find(|(n, _)| n == name))
                .map_or("–".into(), |(_, g)| signed(*g)),
            paper_map.map_or("–".into(), |m| format!("{m:.3}")),
            paper_map.map_or("–".into(), |m| signed(m - paper_original)),
        ]);
    }
    for (&(column, name), m) in paper::TABLE_II_COLUMNS.iter().zip(dataset.values()) {
        if !results.policies.contains_key(name) {
            let mut row = vec![format!("{name} ({column}): not evaluated here")];
            row.extend(["–"; 6].map(String::from));
            row.push(format!("{m:.3}"));
            row.push(signed(m - paper_original));
            rows.push(row);
        }
    }
    Table::new(&header).with_rows(&rows).markdown()
}

/// Table II over seeds: per policy the mean test mAP@0.5 over the study's seeds, its 95%
/// bootstrap interval, the mean gap closed, and the paper's figure of row `dataset` beside it;
/// then one line per compared pair saying whether the seeds resolve its order.
pub fn seed_policies_table(s: &SeedSummary, dataset: paper::PaperRow) -> String {
    let paper_original = dataset.original();
    let header: Vec<String> = ["policy", "mean mAP@0.5", "95% CI", "gap closed", "paper mAP@0.5", "paper vs original"]
        .map(String::from)
        .to_vec();
    let mut rows = Vec::new();
    for name in &s.order {
        let Some(p) = s.policies.get(name) else { continue };
        let paper_map = dataset.table_ii(name);
        rows.push(vec![
            paper_label(name),
            format!("{:.3}", p.mean),
            format!("{:.3} to {:.3}", p.mean_ci.lo, p.mean_ci.hi),
            s.mean_gap_closed.get(name).copied().flatten().map_or("–".into(), |g| format!("{g:.3}")),
            paper_map.map_or("–".into(), |m| format!("{m:.3}")),
            paper_map.map_or("–".into(), |m| signed(m - paper_original)),
        ]);
    }
    let mut out = Table::new(&header).with_rows(&rows).markdown();
    out.push('\n');
    for c in &s.comparisons {
        let p = &c.probability_of_improvement;
        let _ = writeln!(
            out,
            "- {} vs {}: P(X > Y) = {:.2} (95% CI {:.2} to {:.2}), difference of means {:+.3}: {}.",
            c.x,
            c.y,
            p.point,
            p.lo,
            p.hi,
            c.mean_difference.point,
            if c.verdict == "not resolved" { "not resolved by these seeds".to_string() } else { c.verdict.clone() }
        );
    }
    out
}

/// The speed section (Table III): the deployed loop of every timed policy per thread count,
/// and the paper's row of `head`.
pub fn speed_section(results: &EvalResults, head: crate::config::DetectorHead) -> String {
    let mut out = String::new();
    let timed: Vec<_> = results.speed.iter().filter(|s| !s.runs.is_empty()).collect();
    if timed.is_empty() {
        out.push_str(
            "_No speed run in `eval/results.json`: `aod eval` times the deployed loop when a trained \
             policy exists and `--speed-episodes` is above 0._\n",
        );
    } else {
        let header: Vec<String> =
            ["policy", "levels", "threads", "steps timed", "steps/s", "detector ms/step", "policy ms/step"]
                .map(String::from)
                .to_vec();
        let mut rows = Vec::new();
        for s in &timed {
            for r in &s.runs {
                rows.push(vec![
                    s.policy.clone(),
                    s.levels.map_or("–".into(), |l| l.to_string()),
                    r.threads.to_string(),
                    r.steps.to_string(),
                    format!("{:.1}", r.steps_per_s),
                    format!("{:.2}", r.detector_ms_per_step),
                    format!("{:.2}", r.policy_ms_per_step),
                ]);
            }
        }
        for (name, fps) in paper::table_iii(head) {
            let mut row = vec![format!("paper: {name} ({})", head.display_name())];
            row.extend(["–"; 3].map(String::from));
            row.push(format!("{fps:.1}"));
            row.extend(["–"; 2].map(String::from));
            rows.push(row);
        }
        out.push_str(&Table::new(&header).with_rows(&rows).markdown());
        // The paper's claim is a ratio (ours over DCCL); set ours beside it where both ran.
        let one_thread =
            |name: &str| timed.iter().find(|s| s.policy == name).and_then(|s| s.runs.iter().find(|r| r.threads == 1));
        if let (Some(d), Some(c)) = (one_thread("dqn"), one_thread("dccl")) {
            let [(_, paper_dccl), (_, paper_ours)] = paper::table_iii(head);
            let _ = writeln!(
                out,
                "\nOn one thread `dqn` makes {:.2}x the steps per second of `dccl` ({:.1} against {:.1}); the \
                 paper's {} row gives {:.2}x ({paper_ours:.1} against {paper_dccl:.1}).",
                d.steps_per_s / c.steps_per_s,
                d.steps_per_s,
                c.steps_per_s,
                head.display_name(),
                paper_ours / paper_dccl
            );
        }
        out.push_str(
            "\nA step is one decision of the deployed loop: the detector on the live image (batch 1), \
             the policy's inputs from its output, the policy and the masked choice (images decoded \
             beforehand). The paper counts steps per second the same way (its \"FPS\"), for a full-size \
             MMDetection FCOS on its GPU workstation (Xeon E5-2620, RTX Titan); ours is a small detector \
             on a CPU, so the absolute numbers do not compare; the ratio of policy to detector time and \
             the change with threads do.\n",
        );
    }
    let cache_speed: Vec<String> = results
        .ordered()
        .into_iter()
        .filter(|(n, _)| !crate::eval::BASELINES.contains(n))
        .map(|(n, p)| format!("{n} {:.0}", p.steps_per_s))
        .collect();
    if !cache_speed.is_empty() {
        let _ = writeln!(
            out,
            "\nOver the cache (features looked up, no detector run) the evaluation made these decisions \
             per second: {}.",
            cache_speed.join(", ")
        );
    }
    out
}

/// Which paper table a study mirrors, and a title.
pub fn study_title(study: &str) -> &'static str {
    match study {
        "hparams" => "Discount factor and learning rate (Table IV)",
        "layers" => "Number of feature layers (Table V)",
        "components" => "Components (Table VI)",
        _ => "Ablation",
    }
}

/// The column of `t` whose name (lowercase) matches one of `names` exactly or contains one.
fn find_column<'a>(t: &'a StudyTable, names: &[&str]) -> Option<&'a str> {
    t.columns.iter().map(String::as_str).find(|c| {
        let c = c.to_lowercase();
        names.iter().any(|n| c == *n || c.contains(n))
    })
}

/// One ablation study: our table (with the paper's matching entry beside each row where rows
/// can be matched by their values) and the paper's table.
pub fn ablation_section(study: &str, ours: Option<&StudyTable>, file: &str, dataset: paper::PaperDataset) -> String {
    let mut out = String::new();
    match ours {
        Some(t) => {
            let mut header = vec!["configuration".to_string()];
            header.extend(t.columns.iter().cloned());
            let cell = |r: &StudyRow, c: &str| match r.values.get(c) {
                Some(Value::Number(v)) => v.as_f64().map_or_else(|| v.to_string(), fmt_number),
                Some(Value::String(s)) => s.clone(),
                Some(Value::Null) | None => "–".to_string(),
                Some(v) => v.to_string(),
            };
            let number = |r: &StudyRow, c: Option<&str>| c.and_then(|c| r.values.get(c)?.as_f64());
            // The paper's entry of each row, where the study's key columns identify one.
            let extra: Option<(Vec<String>, Vec<Vec<String>>)> = match study {
                "layers" => find_column(t, &["levels", "layers"]).map(|col| {
                    let cells = t
                        .rows
                        .iter()
                        .map(|r| match number(r, Some(col)).and_then(|l| paper::table_v(dataset, l)) {
                            Some((m, fps)) => vec![format!("{m:.3}"), format!("{fps:.1}")],
                            None => vec!["–".into(), "–".into()],
                        })
                        .collect();
                    (vec![format!("paper mAP ({})", dataset.name()), "paper FPS".into()], cells)
                }),
                "hparams" => {
                    let g = find_column(t, &["gamma", "γ", "discount"]);
                    let l = find_column(t, &["lr", "learning"]);
                    (g.is_some() && l.is_some()).then(|| {
                        let cells = t
                            .rows
                            .iter()
                            .map(|r| match (number(r, g), number(r, l)) {
                                (Some(g), Some(l)) => {
                                    vec![paper::table_iv(g, l).map_or("–".into(), |m| format!("{m:.3}"))]
                                }
                                _ => vec!["–".into()],
                            })
                            .collect();
                        (vec!["paper mAP".into()], cells)
                    })
                }
                "components" => {
                    let cells = t
                        .rows
                        .iter()
                        .map(|r| vec![paper::table_vi(dataset, &r.name).map_or("–".into(), |m| format!("{m:.3}"))])
                        .collect();
                    Some((vec![format!("paper mAP ({})", dataset.name())], cells))
                }
                _ => None,
            };
            let mut rows: Vec<Vec<String>> = t
                .rows
                .iter()
                .map(|r| std::iter::once(r.name.clone()).chain(t.columns.iter().map(|c| cell(r, c))).collect())
                .collect();
            if let Some((cols, cells)) = extra {
                header.extend(cols);
                for (row, more) in rows.iter_mut().zip(cells) {
                    row.extend(more);
                }
            }
            let _ = writeln!(out, "Ours (`{file}`):\n");
            out.push_str(&Table::new(&header).with_rows(&rows).markdown());
            if let Some(note) = Some(t.note.as_str()).filter(|n| !n.trim().is_empty()) {
                let _ = writeln!(out, "\n_{}_", note.trim());
            }
            if let Some(line) = t.missing_note() {
                let _ = writeln!(out, "\n_{line}_");
            }
        }
        None => {
            let _ = writeln!(out, "_Not run: `{file}` is missing; `aod ablate --study {study}` makes it._");
        }
    }
    out.push('\n');
    out.push_str(&paper_ablation(study));
    out
}

/// The paper's table of `study`, as printed (FCOS).
fn paper_ablation(study: &str) -> String {
    let mut out = String::new();
    match study {
        "hparams" => {
            let _ = writeln!(
                out,
                "The paper's Table IV (mAP@0.5, rows γ, columns learning rate; its best entry is Table II's \
                 CARLA-AOD FCOS result):\n"
            );
            let lrs: Vec<f64> = paper::TABLE_IV.iter().take(5).map(|&(_, l, _)| l).collect();
            let mut header = vec!["γ \\ lr".to_string()];
            header.extend(lrs.iter().map(|&l| fmt_number(l)));
            let rows: Vec<Vec<String>> = paper::TABLE_IV
                .chunks(5)
                .map(|c| {
                    std::iter::once(fmt_number(c[0].0)).chain(c.iter().map(|&(_, _, m)| format!("{m:.3}"))).collect()
                })
                .collect();
            out.push_str(&Table::new(&header).with_rows(&rows).markdown());
        }
        "layers" => {
            let _ = writeln!(
                out,
                "The paper's Table V (mAP@0.5 of its method; originals without AOD: SA {:.3}, VP {:.3}, \
                 CARLA-AOD {:.3}):\n",
                paper::TABLE_V_ORIGINAL[0],
                paper::TABLE_V_ORIGINAL[1],
                paper::TABLE_V_ORIGINAL[2]
            );
            let header = ["layers", "SA", "VP", "CARLA-AOD", "FPS"].map(String::from).to_vec();
            let rows: Vec<Vec<String>> = paper::TABLE_V
                .iter()
                .map(|&(l, m, fps)| {
                    vec![
                        l.to_string(),
                        format!("{:.3}", m[0]),
                        format!("{:.3}", m[1]),
                        format!("{:.3}", m[2]),
                        format!("{fps:.1}"),
                    ]
                })
                .collect();
            out.push_str(&Table::new(&header).with_rows(&rows).markdown());
            out.push_str(
                "\n(The paper's one-layer CARLA-AOD entry, 0.830, differs from the 0.873 its Tables II and VI \
                 give for the same final model; quoted as printed.)\n",
            );
        }
        "components" => {
            let _ = writeln!(out, "The paper's Table VI (mAP@0.5):\n");
            let header = ["components", "SA", "VP", "CARLA-AOD"].map(String::from).to_vec();
            let rows: Vec<Vec<String>> = paper::TABLE_VI
                .iter()
                .map(|&(name, m)| {
                    vec![name.to_string(), format!("{:.3}", m[0]), format!("{:.3}", m[1]), format!("{:.3}", m[2])]
                })
                .collect();
            out.push_str(&Table::new(&header).with_rows(&rows).markdown());
        }
        _ => {}
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_print_as_a_reader_expects() {
        assert_eq!(fmt_number(1.0), "1");
        assert_eq!(fmt_number(0.63), "0.63");
        assert_eq!(fmt_number(0.631_234), "0.631");
        assert_eq!(fmt_number(0.0005), "0.0005");
        assert_eq!(fmt_number(0.000_123_456_7), "1.23e-4");
        assert_eq!(fmt_number(48.123), "48.1");
        assert_eq!(fmt_number(f64::NAN), "–");
    }
}
