//! `training_curves.png`: the RL stages' checkpoints over training, read from
//! `policy-dqn/train_log.csv` (by update) and `policy-dccl/train_log.csv` (by step): the
//! validation and the test mAP@0.5 at every evaluation, one panel per policy, with the
//! checkpoint the stage chose (its best validation figure, `best_update` / `best_step` in its
//! `metrics.json`) marked. Checkpoints are chosen on the val scenarios (DESIGN.md, "Splits and
//! evidence"); the test curve is drawn to be read, never to choose.

use super::plot::{FONT, padded_range, policy_colour, save_png, white_canvas};
use crate::artifacts::{RunDir, TrainedPolicy};
use anyhow::{Context, Result, bail};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

/// Width of the figure and height of one policy's panel, in pixels.
pub const PANEL_SIZE: (u32, u32) = (1100, 420);
/// Width of the legend column on the right of each panel.
const LEGEND_W: u32 = 250;
/// The colour of the chosen checkpoint's vertical line: a bluish dark grey (no text pixel has it).
pub const CHOSEN_LINE: RGBColor = RGBColor(70, 70, 110);
/// The log's validation and test columns (both stages name them so).
const VALIDATION_COLUMN: &str = "validation_map";
const TEST_COLUMN: &str = "test_map";

/// One evaluation row of a training log: where at least one of the mAP cells is filled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evaluation {
    /// The update (DQN) or step (DCCL) of the row.
    pub at: u64,
    /// mAP@0.5 on the val scenarios.
    pub validation: Option<f64>,
    /// mAP@0.5 on the test scenarios (logged beside it, never used to choose).
    pub test: Option<f64>,
}

/// What a training log holds for the figure.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainLog {
    /// The evaluation rows, in file order.
    pub evaluations: Vec<Evaluation>,
    /// The last update or step logged (of any row): how far training went.
    pub last: u64,
}

/// The checkpoint a stage chose, from its `metrics.json`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chosen {
    /// Its update or step (0: the start, before any update).
    pub at: u64,
    /// Its validation figure.
    pub validation: f64,
}

/// One RL policy's curves.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainingCurve {
    /// The policy's name (`dqn`, `dccl`).
    pub policy: &'static str,
    /// The log, relative to the run folder (`policy-dqn/train_log.csv`).
    pub log_file: String,
    /// What the x axis counts: `update` or `step` (the log's column).
    pub x_column: &'static str,
    /// The log's rows.
    pub log: TrainLog,
    /// The validation figure at the start (update 0, a candidate too), from `metrics.json`.
    pub start_validation: Option<f64>,
    /// The chosen checkpoint; `None` while training has not finished (no `metrics.json`).
    pub chosen: Option<Chosen>,
    /// What the validation figure measures (`metrics.json`'s `validation_metric`).
    pub validation_metric: String,
}

impl TrainingCurve {
    /// The test figure logged at the chosen checkpoint, if any row has it.
    pub fn test_at_chosen(&self) -> Option<f64> {
        let c = self.chosen?;
        self.log.evaluations.iter().find(|e| e.at == c.at).and_then(|e| e.test)
    }

    /// The validation points, the start's first where no row is at 0.
    fn validation_points(&self) -> Vec<(f64, f64)> {
        let mut v: Vec<(f64, f64)> = Vec::new();
        if let Some(s) = self.start_validation
            && !self.log.evaluations.iter().any(|e| e.at == 0)
        {
            v.push((0.0, s));
        }
        v.extend(self.log.evaluations.iter().filter_map(|e| Some((e.at as f64, e.validation?))));
        v
    }

    fn test_points(&self) -> Vec<(f64, f64)> {
        self.log.evaluations.iter().filter_map(|e| Some((e.at as f64, e.test?))).collect()
    }
}

/// The RL stages, their log's x column and the `metrics.json` field of their checkpoint.
const RL_STAGES: [(TrainedPolicy, &str, &str); 2] =
    [(TrainedPolicy::Dccl, "step", "best_step"), (TrainedPolicy::Dqn, "update", "best_update")];

/// The curves of every RL policy of `run` whose `train_log.csv` exists, in table order (dccl,
/// dqn). Errors name the file (and for the log, the line and the column) that is malformed.
pub fn load_curves(run: &RunDir) -> Result<Vec<TrainingCurve>> {
    let mut curves = Vec::new();
    for (p, x_column, best_field) in RL_STAGES {
        let files = run.policy(p);
        let path = files.log();
        if !path.exists() {
            continue;
        }
        let log = read_train_log(&path, x_column)?;
        let (mut start_validation, mut chosen, mut validation_metric) = (None, None, "mAP@0.5".to_string());
        let metrics_path = files.metrics();
        if metrics_path.exists() {
            let invalid = || format!("{} is invalid: make it again with `{}`", metrics_path.display(), p.make_with());
            let m: serde_json::Value = crate::fsutil::read_json_file(&metrics_path).with_context(invalid)?;
            let number = |key: &str| m.get(key).and_then(serde_json::Value::as_f64);
            let (Some(at), Some(validation)) =
                (m.get(best_field).and_then(serde_json::Value::as_u64), number("best_validation_map"))
            else {
                bail!("{}: no `{best_field}` and `best_validation_map`", invalid());
            };
            chosen = Some(Chosen { at, validation });
            start_validation = number("start_validation_map");
            if let Some(label) = m.get("validation_metric").and_then(serde_json::Value::as_str) {
                validation_metric = label.to_string();
            }
        }
        curves.push(TrainingCurve {
            policy: p.name(),
            log_file: relative_log(p),
            x_column,
            log,
            start_validation,
            chosen,
            validation_metric,
        });
    }
    Ok(curves)
}

/// Reads a training log `path` (CSV with a header) for its `x_column`, `validation_map` and
/// `test_map` columns; the other columns are not read. An empty mAP cell is a row without that
/// evaluation; a cell that is not a number is an error naming the file, the line and the column.
pub fn read_train_log(path: &Path, x_column: &str) -> Result<TrainLog> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .from_path(path)
        .with_context(|| format!("reading {}", path.display()))?;
    let header = reader.headers().with_context(|| format!("reading {}", path.display()))?.clone();
    let column = |name: &str| -> Result<usize> {
        header.iter().position(|h| h == name).with_context(|| {
            format!(
                "{}: line 1: the header has no `{name}` column (it has: {}); make the log again with the \
                 training stage",
                path.display(),
                header.iter().collect::<Vec<_>>().join(", ")
            )
        })
    };
    let (x, val, test) = (column(x_column)?, column(VALIDATION_COLUMN)?, column(TEST_COLUMN)?);
    let mut log = TrainLog { evaluations: Vec::new(), last: 0 };
    for record in reader.records() {
        let record = record.with_context(|| format!("reading {}", path.display()))?;
        let line = record.position().map_or(0, csv::Position::line);
        let cell = |i: usize, name: &str| -> Result<&str> {
            record.get(i).map(str::trim).with_context(|| format!("{}: line {line}: no `{name}` cell", path.display()))
        };
        let bad = |name: &str, v: &str, what: &str| {
            anyhow::anyhow!("{}: line {line}: column `{name}`: `{v}` is not {what}", path.display())
        };
        let raw = cell(x, x_column)?;
        let at: u64 = raw.parse().map_err(|_| bad(x_column, raw, "a whole number"))?;
        let map = |i: usize, name: &str| -> Result<Option<f64>> {
            let v = cell(i, name)?;
            if v.is_empty() {
                return Ok(None);
            }
            match v.parse::<f64>() {
                Ok(m) if m.is_finite() => Ok(Some(m)),
                _ => Err(bad(name, v, "a finite number")),
            }
        };
        let (validation, test) = (map(val, VALIDATION_COLUMN)?, map(test, TEST_COLUMN)?);
        log.last = log.last.max(at);
        if validation.is_some() || test.is_some() {
            log.evaluations.push(Evaluation { at, validation, test });
        }
    }
    Ok(log)
}

/// Draws `curves` (at least one), one panel each, into `path`.
pub fn draw_training_curves(curves: &[TrainingCurve], path: &Path) -> Result<()> {
    anyhow::ensure!(!curves.is_empty(), "no training curve to draw into {}", path.display());
    let (w, h) = (PANEL_SIZE.0, PANEL_SIZE.1 * curves.len() as u32);
    let mut buf = white_canvas(w, h);
    draw(curves, &mut buf, (w, h)).map_err(|e| anyhow::anyhow!("drawing {}: {e}", path.display()))?;
    save_png(path, &buf, w, h)
}

fn draw(curves: &[TrainingCurve], buf: &mut [u8], size: (u32, u32)) -> Result<(), Box<dyn std::error::Error>> {
    let root = BitMapBackend::with_buffer(buf, size).into_drawing_area();
    root.fill(&WHITE)?;
    let left = Pos::new(HPos::Left, VPos::Center);
    let text = |s: String, at: (i32, i32)| Text::new(s, at, (FONT, 17).into_font().color(&BLACK).pos(left));
    for (i, (curve, panel)) in curves.iter().zip(root.split_evenly((curves.len(), 1))).enumerate() {
        let (val, test) = (curve.validation_points(), curve.test_points());
        let values: Vec<f64> =
            val.iter().chain(&test).map(|&(_, m)| m).chain(curve.chosen.map(|c| c.validation)).collect();
        let (y0, y1) = padded_range(&values, 0.05);
        let x_max = curve.log.last.max(curve.chosen.map_or(0, |c| c.at)).max(1) as f64;
        let (plot, legend) = panel.split_horizontally(PANEL_SIZE.0 - LEGEND_W);
        let mut chart = ChartBuilder::on(&plot)
            .caption(format!("{}: mAP@0.5 per checkpoint ({})", curve.policy, curve.log_file), (FONT, 24))
            .margin(20)
            .x_label_area_size(50)
            .y_label_area_size(75)
            .build_cartesian_2d(-0.02 * x_max..1.02 * x_max, y0..y1)?;
        chart
            .configure_mesh()
            .x_labels(8)
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&|y| format!("{y:.2}"))
            .x_desc(curve.x_column)
            .y_desc("mAP@0.5")
            .label_style((FONT, 16))
            .axis_desc_style((FONT, 18))
            .max_light_lines(1)
            .light_line_style(RGBColor(240, 240, 240))
            .bold_line_style(RGBColor(215, 215, 215))
            .draw()?;
        let colour = policy_colour(curve.policy, i);
        let grey = RGBColor(90, 90, 90);
        // The chosen checkpoint first, so the curves draw over its line.
        if let Some(c) = curve.chosen {
            let x = c.at as f64;
            chart.draw_series(DashedLineSeries::new([(x, y0), (x, y1)], 6, 5, CHOSEN_LINE.stroke_width(2)))?;
            chart.draw_series([Circle::new((x, c.validation), 10, BLACK.stroke_width(3))])?;
        }
        // Validation: solid with dots; test: dashed with triangles.
        chart.draw_series(LineSeries::new(val.clone(), colour.stroke_width(3)))?;
        chart.draw_series(val.iter().map(|&p| Circle::new(p, 4, colour.filled())))?;
        chart.draw_series(DashedLineSeries::new(test.clone(), 9, 6, colour.stroke_width(2)))?;
        chart.draw_series(test.iter().map(|&p| TriangleMarker::new(p, 6, colour.filled())))?;
        if val.is_empty() && test.is_empty() {
            let (cx, cy) = chart.backend_coord(&(0.5 * x_max, 0.5 * (y0 + y1)));
            let centre = Pos::new(HPos::Center, VPos::Center);
            plot.draw(&Text::new(
                "no evaluation logged yet",
                (cx - plot.get_base_pixel().0, cy - plot.get_base_pixel().1),
                (FONT, 20).into_font().color(&grey).pos(centre),
            ))?;
        }

        legend.draw(&PathElement::new(vec![(10, 90), (45, 90)], colour.stroke_width(3)))?;
        legend.draw(&Circle::new((27, 90), 4, colour.filled()))?;
        legend.draw(&text(format!("val ({})", curve.validation_metric), (55, 90)))?;
        legend.draw(&PathElement::new(vec![(10, 120), (22, 120)], colour.stroke_width(2)))?;
        legend.draw(&PathElement::new(vec![(33, 120), (45, 120)], colour.stroke_width(2)))?;
        legend.draw(&TriangleMarker::new((27, 120), 6, colour.filled()))?;
        legend.draw(&text("test (mAP@0.5)".into(), (55, 120)))?;
        match curve.chosen {
            Some(c) => {
                legend.draw(&Circle::new((27, 152), 10, BLACK.stroke_width(3)))?;
                legend.draw(&text(format!("chosen: {} {}", curve.x_column, c.at), (55, 152)))?;
                legend.draw(&text(format!("val {:.4}", c.validation), (55, 178)))?;
                if let Some(t) = curve.test_at_chosen() {
                    legend.draw(&text(format!("test there {t:.4}"), (55, 204)))?;
                }
            }
            None => legend.draw(&text("unfinished: none chosen".into(), (10, 152)))?,
        }
    }
    root.present()?;
    Ok(())
}

/// The report's paragraph under the figure: per policy its evaluations and chosen checkpoint,
/// and how checkpoints are chosen.
pub fn notes(curves: &[TrainingCurve]) -> String {
    let mut s = String::new();
    for c in curves {
        let n = c.log.evaluations.len();
        let chosen = match c.chosen {
            Some(ch) => format!(
                "chosen at {} {}{} (val {} {:.4}{})",
                c.x_column,
                ch.at,
                if ch.at == 0 { ", the start" } else { "" },
                c.validation_metric,
                ch.validation,
                c.test_at_chosen().map_or(String::new(), |t| format!(", test mAP@0.5 {t:.4}"))
            ),
            None => format!("not finished (no `policy-{}/metrics.json`): no checkpoint chosen yet", c.policy),
        };
        s.push_str(&format!(
            "- `{}` (`{}`): {n} evaluation{} up to {} {}; {chosen}.\n",
            c.policy,
            c.log_file,
            if n == 1 { "" } else { "s" },
            c.x_column,
            c.log.last
        ));
    }
    s
}

/// `p`'s training log relative to the run folder (`policy-dqn/train_log.csv`).
fn relative_log(p: TrainedPolicy) -> String {
    RunDir::new(Path::new("")).policy(p).log().display().to_string()
}

/// The RL training logs a report looks for, relative to the run folder, and the commands that
/// make them.
pub fn log_files() -> Vec<(String, &'static str)> {
    RL_STAGES.iter().map(|&(p, _, _)| (relative_log(p), p.make_with())).collect()
}
