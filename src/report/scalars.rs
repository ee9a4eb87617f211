//! `training_scalars.png`: what every training stage logged besides its checkpoints' mAP, one
//! small panel per quantity, read from each stage's `train_log.csv`: the detector's losses
//! (total, classification, box, centerness) by step; behaviour cloning's losses and batch
//! accuracy by step; DQN's losses (total, TD, L_P), mean max-Q and epsilon by update; DCCL's
//! loss, mean max-Q and epsilon by step. Lines of one panel differ by dash and marker as well
//! as by colour, so the figure reads in grey.

use super::plot::{FONT, save_png, white_canvas};
use crate::artifacts::{RunDir, TrainedPolicy};
use anyhow::{Context, Result};
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// One panel's size in pixels; the figure has two columns.
pub const PANEL: (u32, u32) = (640, 330);
/// Points drawn per line at most: longer logs are thinned to every k-th row (the last kept).
const MAX_POINTS: usize = 1500;

/// One quantity of one stage: a panel.
#[derive(Debug, Clone, PartialEq)]
pub struct ScalarPanel {
    /// `dqn: TD loss`.
    pub title: String,
    /// The log, relative to the run folder.
    pub log_file: String,
    /// The x column (`step`, `update`).
    pub x_column: String,
    /// Per line: its column and its points (rows where the cell is filled).
    pub series: Vec<(String, Vec<(f64, f64)>)>,
}

/// The stages' logs and what is drawn of them: (stage, log file, x column, [(title, columns)]).
type Spec = (&'static str, PathBuf, &'static str, Vec<(&'static str, Vec<&'static str>)>);

/// The detector's loss columns: the total, then its head's parts (FCOS's `cls`, `bbox`,
/// `centerness`; RetinaNet's `cls`, `bbox`; CenterNet's `heatmap`, `size`, `offset`), named
/// by the log's own header: every column but `epoch`, `step` and `seconds`.
fn detector_losses(path: &Path) -> Vec<&'static str> {
    const KNOWN: [&str; 7] = ["loss", "cls", "bbox", "centerness", "heatmap", "size", "offset"];
    let header = std::fs::read_to_string(path).ok().and_then(|t| t.lines().next().map(str::to_string));
    match header {
        Some(h) => {
            let names: Vec<&str> = h.split(',').map(str::trim).collect();
            // The total always: a log without it is refused, naming the column.
            std::iter::once("loss").chain(KNOWN[1..].iter().copied().filter(|k| names.contains(k))).collect()
        }
        // No log: nothing is read (the stage is skipped).
        None => vec!["loss"],
    }
}

fn specs(run: &RunDir) -> Vec<Spec> {
    let detector_log = run.detector().log();
    vec![
        ("detector", detector_log.clone(), "step", vec![("losses", detector_losses(&detector_log))]),
        (
            "bc",
            run.policy(TrainedPolicy::Bc).log(),
            "step",
            vec![("losses", vec!["loss", "bc_loss", "prediction_loss"]), ("batch accuracy", vec!["accuracy"])],
        ),
        (
            "dqn",
            run.policy(TrainedPolicy::Dqn).log(),
            "update",
            vec![
                ("losses", vec!["loss", "td_loss", "prediction_loss"]),
                ("mean max Q", vec!["mean_max_q"]),
                ("epsilon", vec!["epsilon"]),
            ],
        ),
        (
            "dccl",
            run.policy(TrainedPolicy::Dccl).log(),
            "step",
            vec![("loss", vec!["loss"]), ("mean max Q", vec!["mean_max_q"]), ("epsilon", vec!["epsilon"])],
        ),
    ]
}

/// The panels of every stage of `run` whose log exists, in stage order. A log without one of
/// the columns is an error naming the file and the column; a cell that is not a number names
/// the line too.
pub fn load_panels(run: &RunDir) -> Result<Vec<ScalarPanel>> {
    let mut panels = Vec::new();
    for (stage, path, x, wanted) in specs(run) {
        if !path.exists() {
            continue;
        }
        let rel = path.strip_prefix(&run.dir).unwrap_or(&path).display().to_string();
        let columns: Vec<&str> = wanted.iter().flat_map(|(_, c)| c.iter().copied()).collect();
        let mut data = read_columns(&path, x, &columns)?;
        for (title, cols) in wanted {
            let series = cols
                .iter()
                .map(|c| (c.to_string(), crate::metrics::thin(&data.remove(*c).unwrap_or_default(), MAX_POINTS)))
                .collect();
            panels.push(ScalarPanel {
                title: format!("{stage}: {title}"),
                log_file: rel.clone(),
                x_column: x.into(),
                series,
            });
        }
    }
    Ok(panels)
}

/// `columns` of the CSV log `path` against its `x` column: per column, the rows with a filled,
/// finite cell.
fn read_columns(path: &Path, x: &str, columns: &[&str]) -> Result<std::collections::HashMap<String, Vec<(f64, f64)>>> {
    let mut reader =
        csv::ReaderBuilder::new().from_path(path).with_context(|| format!("reading {}", path.display()))?;
    let header = reader.headers().with_context(|| format!("reading {}", path.display()))?.clone();
    let at = |name: &str| -> Result<usize> {
        header.iter().position(|h| h == name).with_context(|| {
            format!("{}: line 1: the header has no `{name}` column; make the log again with its stage", path.display())
        })
    };
    let xi = at(x)?;
    let idx: Vec<(String, usize)> = columns.iter().map(|c| Ok((c.to_string(), at(c)?))).collect::<Result<_>>()?;
    let mut out: std::collections::HashMap<String, Vec<(f64, f64)>> =
        columns.iter().map(|c| (c.to_string(), Vec::new())).collect();
    for record in reader.records() {
        let record = record.with_context(|| format!("reading {}", path.display()))?;
        let line = record.position().map_or(0, csv::Position::line);
        let number = |i: usize, name: &str| -> Result<Option<f64>> {
            match record.get(i).map(str::trim) {
                None | Some("") => Ok(None),
                Some(v) => v.parse::<f64>().map(|n| n.is_finite().then_some(n)).map_err(|_| {
                    anyhow::anyhow!("{}: line {line}: column `{name}`: `{v}` is not a number", path.display())
                }),
            }
        };
        let Some(xv) = number(xi, x)? else { continue };
        for (name, i) in &idx {
            if let Some(v) = number(*i, name)? {
                out.get_mut(name).expect("every column has an entry").push((xv, v));
            }
        }
    }
    Ok(out)
}

/// A line's colour, dash and gap in pixels (`None`: solid) and marker.
type LineStyle = (RGBColor, Option<(u32, u32)>, char);

/// Line styles by position in a panel.
const STYLES: [LineStyle; 4] = [
    (RGBColor(0, 114, 178), None, 'o'),
    (RGBColor(213, 94, 0), Some((10, 6)), '^'),
    (RGBColor(0, 158, 115), Some((3, 4)), 's'),
    (RGBColor(120, 120, 120), Some((14, 4)), 'x'),
];

/// Draws `panels` (at least one) two to a row into `path`.
pub fn draw_scalars(panels: &[ScalarPanel], path: &Path) -> Result<()> {
    anyhow::ensure!(!panels.is_empty(), "no training scalars to draw into {}", path.display());
    let rows = panels.len().div_ceil(2) as u32;
    let (w, h) = (PANEL.0 * 2, PANEL.1 * rows);
    let mut buf = white_canvas(w, h);
    draw(panels, &mut buf, (w, h)).map_err(|e| anyhow::anyhow!("drawing {}: {e}", path.display()))?;
    save_png(path, &buf, w, h)
}

fn draw(panels: &[ScalarPanel], buf: &mut [u8], size: (u32, u32)) -> Result<(), Box<dyn std::error::Error>> {
    let root = BitMapBackend::with_buffer(buf, size).into_drawing_area();
    root.fill(&WHITE)?;
    let rows = panels.len().div_ceil(2);
    for (panel, area) in panels.iter().zip(root.split_evenly((rows, 2))) {
        let points: Vec<(f64, f64)> = panel.series.iter().flat_map(|(_, p)| p.iter().copied()).collect();
        let (mut x0, mut x1, mut y0, mut y1) = points
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY), |(a, b, c, d), &(x, y)| {
                (a.min(x), b.max(x), c.min(y), d.max(y))
            });
        if points.is_empty() {
            (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
        }
        let pad = ((y1 - y0) * 0.08).max(1e-6);
        let (y0, y1) = (y0 - pad, y1 + pad);
        let x1 = if x1 > x0 { x1 } else { x0 + 1.0 };
        let mut chart = ChartBuilder::on(&area)
            .caption(&panel.title, (FONT, 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .x_labels(6)
            .y_labels(6)
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&|y| format!("{y:.3}"))
            .x_desc(panel.x_column.as_str())
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 15))
            .max_light_lines(1)
            .light_line_style(RGBColor(240, 240, 240))
            .bold_line_style(RGBColor(215, 215, 215))
            .draw()?;
        for (k, (name, pts)) in panel.series.iter().enumerate() {
            let (colour, dash, marker) = STYLES[k % STYLES.len()];
            let style = colour.stroke_width(2);
            let series = match dash {
                None => chart.draw_series(LineSeries::new(pts.clone(), style))?,
                Some((d, g)) => chart.draw_series(DashedLineSeries::new(pts.clone(), d, g, style))?,
            };
            // The legend shows the line with its marker; markers every eighth of the line too, so
            // lines differ without colour.
            let line = move |p: (i32, i32)| {
                EmptyElement::at(p) + PathElement::new(vec![(0, 0), (24, 0)], colour.stroke_width(2))
            };
            let every = (pts.len() / 8).max(1);
            let at = pts.iter().step_by(every).copied();
            match marker {
                'o' => {
                    series.label(name.as_str()).legend(move |p| line(p) + Circle::new((12, 0), 4, colour.filled()));
                    chart.draw_series(at.map(|p| Circle::new(p, 4, colour.filled())))?;
                }
                '^' => {
                    series
                        .label(name.as_str())
                        .legend(move |p| line(p) + TriangleMarker::new((12, 0), 5, colour.filled()));
                    chart.draw_series(at.map(|p| TriangleMarker::new(p, 5, colour.filled())))?;
                }
                's' => {
                    let square =
                        move |c: (i32, i32)| Rectangle::new([(c.0 - 4, c.1 - 4), (c.0 + 4, c.1 + 4)], colour.filled());
                    series.label(name.as_str()).legend(move |p| line(p) + square((12, 0)));
                    chart.draw_series(at.map(|p| EmptyElement::at(p) + square((0, 0))))?;
                }
                _ => {
                    series
                        .label(name.as_str())
                        .legend(move |p| line(p) + Cross::new((12, 0), 4, colour.stroke_width(2)));
                    chart.draw_series(at.map(|p| Cross::new(p, 4, colour.stroke_width(2))))?;
                }
            }
        }
        chart
            .configure_series_labels()
            .border_style(RGBColor(200, 200, 200))
            .background_style(WHITE.mix(0.85))
            .label_font((FONT, 14))
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
    }
    root.present()?;
    Ok(())
}
