//! `scenes.png`: the scenes study of `aod study scenes` (`scenes/summary.json`). Left panel:
//! per learned policy, the perception gain (the policy's test mAP@0.5 less the strongest blind
//! control's) against the number of training scenes, the mean over seeds with its 95%
//! bootstrap interval as a bar, a dashed line at 0. Right panel: behaviour cloning's
//! expert-action accuracy on the training and on the test scenarios' experts. Policies and
//! curves are told apart by marker and dash as well as by colour.

use super::plot::{FONT, padded_range, policy_colour, save_png, white_canvas};
use crate::artifacts::RunDir;
use crate::stats::Summary;
use crate::study::scenes::{LEARNED, MAKE_SCENES, ScenesSummary};
use anyhow::{Context, Result};
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// The summary's path relative to the run folder.
pub const SUMMARY_FILE: &str = "scenes/summary.json";
/// The figure's size in pixels.
pub const SIZE: (u32, u32) = (1200, 480);

/// `run`'s scenes-study summary; `Ok(None)` when the file does not exist.
pub fn load_summary(run: &RunDir) -> Result<Option<ScenesSummary>> {
    let path: PathBuf = run.dir.join(SUMMARY_FILE);
    if !path.exists() {
        return Ok(None);
    }
    let s = crate::fsutil::read_json_file(&path)
        .with_context(|| format!("{} is invalid: make it again with `{MAKE_SCENES}`", path.display()))?;
    Ok(Some(s))
}

/// Draws the figure of `s` into `path`.
pub fn draw_scenes(s: &ScenesSummary, path: &Path) -> Result<()> {
    let mut buf = white_canvas(SIZE.0, SIZE.1);
    draw(s, &mut buf).map_err(|e| anyhow::anyhow!("drawing {}: {e}", path.display()))?;
    save_png(path, &buf, SIZE.0, SIZE.1)
}

/// One curve: its legend, its points (x position, summary), colour, and whether it is dashed.
struct Curve<'a> {
    name: String,
    points: Vec<(f64, &'a Summary)>,
    colour: RGBColor,
    dashed: bool,
    marker: usize,
}

fn draw(s: &ScenesSummary, buf: &mut [u8]) -> Result<(), Box<dyn std::error::Error>> {
    let root = BitMapBackend::with_buffer(buf, SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    let (left, right) = root.split_horizontally(SIZE.0 * 11 / 20);
    // Sizes at even steps, labelled by their scene counts (they grow by factors, e.g. 11, 33, 99).
    let x = |i: usize| i as f64;
    let labels: Vec<String> = s.sizes.iter().map(|p| p.scenes.to_string()).collect();
    let gains: Vec<Curve> = LEARNED
        .iter()
        .enumerate()
        .map(|(i, &name)| Curve {
            name: name.to_string(),
            points: s
                .sizes
                .iter()
                .enumerate()
                .filter_map(|(j, p)| p.policies.get(name).map(|q| (x(j), &q.perception_gain)))
                .collect(),
            colour: policy_colour(name, 6 + i),
            dashed: i == 1,
            marker: i,
        })
        .filter(|c| !c.points.is_empty())
        .collect();
    let title = format!("perception gain over the strongest blind control ({} seeds)", s.seeds.len());
    panel(&left, &title, "test mAP@0.5 gain", &labels, &gains, Some(0.0))?;
    let accuracy = vec![
        Curve {
            name: "training experts".into(),
            points: s.sizes.iter().enumerate().map(|(j, p)| (x(j), &p.bc_train_accuracy)).collect(),
            colour: RGBColor(90, 90, 90),
            dashed: false,
            marker: 0,
        },
        Curve {
            name: "test experts".into(),
            points: s.sizes.iter().enumerate().map(|(j, p)| (x(j), &p.bc_test_accuracy)).collect(),
            colour: policy_colour("bc", 7),
            dashed: true,
            marker: 1,
        },
    ];
    panel(&right, "behaviour cloning: expert-action accuracy", "accuracy", &labels, &accuracy, None)?;
    root.present()?;
    Ok(())
}

/// One panel: every curve's means joined by a line, its intervals as bars, a marker per point.
fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    y_desc: &str,
    labels: &[String],
    curves: &[Curve],
    reference: Option<f64>,
) -> Result<(), Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    let mut values: Vec<f64> =
        curves.iter().flat_map(|c| c.points.iter().flat_map(|(_, s)| [s.mean_ci.lo, s.mean_ci.hi, s.mean])).collect();
    values.extend(reference);
    let (y0, y1) = padded_range(&values, 0.01);
    let n = labels.len().max(1);
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 20))
        .margin(20)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(-0.4..n as f64 - 0.6, y0..y1)?;
    chart
        .configure_mesh()
        .x_labels(n)
        .x_label_formatter(&|v| {
            let i = v.round();
            if (v - i).abs() < 1e-6 && i >= 0.0 {
                labels.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .y_label_formatter(&|v| format!("{v:.2}"))
        .x_desc("training scenes")
        .y_desc(y_desc)
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .light_line_style(RGBColor(240, 240, 240))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()?;
    if let Some(r) = reference {
        chart.draw_series(DashedLineSeries::new([(-0.4, r), (n as f64 - 0.6, r)], 7, 5, BLACK.stroke_width(2)))?;
    }
    for (k, c) in curves.iter().enumerate() {
        // Side by side at each size, so that the bars do not cover one another.
        let shift = (k as f64 - (curves.len() as f64 - 1.0) / 2.0) * 0.06;
        let line: Vec<(f64, f64)> = c.points.iter().map(|(x, s)| (x + shift, s.mean)).collect();
        let style = c.colour.stroke_width(2);
        let legend = if c.dashed {
            chart.draw_series(DashedLineSeries::new(line.clone(), 9, 6, style))?
        } else {
            chart.draw_series(LineSeries::new(line.clone(), style))?
        };
        let colour = c.colour;
        legend
            .label(c.name.clone())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(3)));
        for (x, s) in &c.points {
            let bar = c.colour.stroke_width(2);
            chart.draw_series(LineSeries::new([(x + shift, s.mean_ci.lo), (x + shift, s.mean_ci.hi)], bar))?;
        }
        let filled = c.colour.filled();
        match c.marker % 3 {
            0 => chart.draw_series(line.iter().map(|&p| Circle::new(p, 6, filled)))?,
            1 => chart.draw_series(line.iter().map(|&p| TriangleMarker::new(p, 7, filled)))?,
            _ => chart.draw_series(line.iter().map(|&p| Cross::new(p, 6, c.colour.stroke_width(3))))?,
        };
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(200, 200, 200))
        .label_font((FONT, 15))
        .position(SeriesLabelPosition::LowerRight)
        .draw()?;
    Ok(())
}
