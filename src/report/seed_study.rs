//! `seed_intervals.png`: the seed study of `aod study seeds` (`seeds/summary.json`, DESIGN.md
//! "Splits and evidence", rliable's intervals). Top panel: per policy the mean test mAP@0.5
//! over the seeds as a dot, its 95% stratified-bootstrap interval as a bar and every seed's
//! figure as a small cross. Bottom panel: the probability of improvement P(X > Y) of each
//! compared pair with its interval, beside a line at 1/2 (an ordering is claimed only where the
//! interval excludes it).

use super::plot::{FONT, padded_range, policy_colour, save_png, white_canvas};
use crate::artifacts::RunDir;
use crate::stats::Interval;
use crate::study::seeds::MAKE_SEEDS;
use crate::study::summary::SeedSummary;
use anyhow::{Context, Result};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::{Path, PathBuf};

/// The summary's path relative to the run folder.
pub const SUMMARY_FILE: &str = "seeds/summary.json";
/// Width of the figure in pixels.
pub const WIDTH: u32 = 1100;
/// Height of one row of a panel, and of a panel's title and x axis.
const ROW_H: u32 = 44;
const PANEL_EXTRA_H: u32 = 150;
/// Width of the row names left of each panel and of the figures' column right of it.
const NAMES_W: u32 = 230;
const VALUES_W: u32 = 250;

/// `run`'s seed-study summary (`seeds/summary.json`, where `aod study seeds` writes it).
pub fn summary_path(run: &RunDir) -> PathBuf {
    run.dir.join(SUMMARY_FILE)
}

/// Loads `run`'s seed-study summary; `Ok(None)` when the file does not exist.
pub fn load_summary(run: &RunDir) -> Result<Option<SeedSummary>> {
    let path = summary_path(run);
    if !path.exists() {
        return Ok(None);
    }
    let s = crate::fsutil::read_json_file(&path)
        .with_context(|| format!("{} is invalid: make it again with `{MAKE_SEEDS}`", path.display()))?;
    Ok(Some(s))
}

/// The policies of `s` the figure shows, in the summary's order (those with figures).
fn policies(s: &SeedSummary) -> Vec<&str> {
    s.order.iter().map(String::as_str).filter(|n| s.policies.contains_key(*n)).collect()
}

/// Height of a panel of `rows` rows.
fn panel_h(rows: usize) -> u32 {
    PANEL_EXTRA_H + ROW_H * rows.max(1) as u32
}

/// Width and height of the figure of `s`: the comparisons' panel only where there are some.
pub fn size(s: &SeedSummary) -> (u32, u32) {
    let n = s.comparisons.len();
    (WIDTH, panel_h(policies(s).len()) + if n == 0 { 0 } else { panel_h(n) })
}

/// Draws the figure of `s` into `path`.
pub fn draw_seed_intervals(s: &SeedSummary, path: &Path) -> Result<()> {
    let (w, h) = size(s);
    let mut buf = white_canvas(w, h);
    draw(s, &mut buf).map_err(|e| anyhow::anyhow!("drawing {}: {e}", path.display()))?;
    save_png(path, &buf, w, h)
}

/// One row of a panel: its name, point and interval, its seeds, colour and right-hand text.
struct Row {
    name: String,
    interval: Interval,
    seeds: Vec<f64>,
    colour: RGBColor,
    text: String,
}

const GREY: RGBColor = RGBColor(150, 150, 150);

fn draw(s: &SeedSummary, buf: &mut [u8]) -> Result<(), Box<dyn std::error::Error>> {
    let size = size(s);
    let root = BitMapBackend::with_buffer(buf, size).into_drawing_area();
    root.fill(&WHITE)?;
    let names = policies(s);
    let rows: Vec<Row> = names
        .iter()
        .enumerate()
        .map(|(i, &n)| {
            let p = &s.policies[n];
            Row {
                name: n.to_string(),
                interval: p.mean_ci,
                seeds: p.per_seed.clone(),
                colour: policy_colour(n, i),
                text: format!("{:.4} [{:.4}, {:.4}]", p.mean, p.mean_ci.lo, p.mean_ci.hi),
            }
        })
        .collect();
    let values: Vec<f64> =
        rows.iter().flat_map(|r| r.seeds.iter().copied().chain([r.interval.lo, r.interval.hi])).collect();
    let (x0, x1) = padded_range(&values, 0.01);
    let (top, bottom) = root.split_vertically(panel_h(rows.len()));
    let title =
        format!("test mAP@0.5 over {} seeds: mean and its 95% bootstrap interval; crosses: the seeds", s.seeds.len());
    panel(&top, &title, "test mAP@0.5", (x0, x1), &rows, None)?;

    if !s.comparisons.is_empty() {
        let position = |n: &str| names.iter().position(|m| *m == n).unwrap_or(0);
        let rows: Vec<Row> = s
            .comparisons
            .iter()
            .map(|c| {
                let p = c.probability_of_improvement;
                // The winner's colour where the interval excludes 1/2, grey where it does not.
                let colour = if p.lo > 0.5 {
                    policy_colour(&c.x, position(&c.x))
                } else if p.hi < 0.5 {
                    policy_colour(&c.y, position(&c.y))
                } else {
                    GREY
                };
                Row {
                    name: format!("{} vs {}", c.x, c.y),
                    interval: p,
                    seeds: Vec::new(),
                    colour,
                    text: format!("{:.3} [{:.3}, {:.3}] {}", p.point, p.lo, p.hi, c.verdict),
                }
            })
            .collect();
        let title = "probability of improvement P(X > Y) and its 95% interval; dashed: 1/2";
        panel(&bottom, title, "P(X > Y)", (0.0, 1.0), &rows, Some(0.5))?;
    }
    root.present()?;
    Ok(())
}

/// Draws `rows` top to bottom on `area`: a dot at each point, a bar with end caps over its
/// interval, its seeds as crosses under it, a dashed vertical line at `reference`.
fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    x_desc: &str,
    (x0, x1): (f64, f64),
    rows: &[Row],
    reference: Option<f64>,
) -> Result<(), Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    let n = rows.len().max(1);
    let (plot, values) = area.split_horizontally(WIDTH - VALUES_W);
    let mut chart = ChartBuilder::on(&plot)
        .caption(title, (FONT, 20))
        .margin(20)
        .x_label_area_size(50)
        .y_label_area_size(NAMES_W)
        .build_cartesian_2d(x0..x1, -0.6..n as f64 - 0.4)?;
    chart
        .configure_mesh()
        .disable_y_mesh()
        .y_labels(0)
        .x_labels(10)
        .x_label_formatter(&|x| format!("{x:.2}"))
        .x_desc(x_desc)
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .max_light_lines(1)
        .light_line_style(RGBColor(240, 240, 240))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()?;
    if let Some(r) = reference {
        chart.draw_series(DashedLineSeries::new([(r, -0.6), (r, n as f64 - 0.4)], 7, 5, BLACK.stroke_width(2)))?;
    }
    let right = Pos::new(HPos::Right, VPos::Center);
    let left = Pos::new(HPos::Left, VPos::Center);
    // Text goes by pixel: `backend_coord` gives the canvas's, each area counts from its corner.
    let (plot_x, plot_y) = plot.get_base_pixel();
    let (_, values_y) = values.get_base_pixel();
    for (i, r) in rows.iter().enumerate() {
        let y = (n - 1 - i) as f64; // the first row on top
        let iv = r.interval;
        if iv.lo.is_finite() && iv.hi.is_finite() {
            let style = r.colour.stroke_width(3);
            chart.draw_series(LineSeries::new([(iv.lo, y), (iv.hi, y)], style))?;
            for end in [iv.lo, iv.hi] {
                chart.draw_series(LineSeries::new([(end, y - 0.18), (end, y + 0.18)], style))?;
            }
        }
        chart.draw_series(r.seeds.iter().map(|&v| Cross::new((v, y - 0.3), 5, r.colour.stroke_width(2))))?;
        if iv.point.is_finite() {
            chart.draw_series([Circle::new((iv.point, y), 7, r.colour.filled())])?;
        }
        let (px, py) = chart.backend_coord(&(x0, y));
        let name_style = (FONT, 17).into_font().color(&BLACK).pos(right);
        plot.draw(&Text::new(r.name.clone(), (px - plot_x - 12, py - plot_y), name_style))?;
        let value_style = (FONT, 16).into_font().color(&BLACK).pos(left);
        values.draw(&Text::new(r.text.clone(), (8, py - values_y), value_style))?;
    }
    Ok(())
}
