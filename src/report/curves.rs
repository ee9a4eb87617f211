//! `map_per_step.png`: the test set's mAP@0.5 after t = 0..max steps, one line per policy
//! (the paper's Fig. 8).

use super::plot::{FONT, policy_colour, save_png, white_canvas};
use crate::eval::EvalResults;
use anyhow::Result;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

/// Width and height of the figure in pixels.
pub const SIZE: (u32, u32) = (1100, 620);
/// Width of the legend column on the right.
const LEGEND_W: u32 = 210;

/// Draws the curves of every policy of `results` (in table order) into `path`.
pub fn draw_map_per_step(results: &EvalResults, path: &Path) -> Result<()> {
    let (w, h) = SIZE;
    let mut buf = white_canvas(w, h);
    draw(results, &mut buf).map_err(|e| anyhow::anyhow!("drawing {}: {e}", path.display()))?;
    save_png(path, &buf, w, h)
}

fn draw(results: &EvalResults, buf: &mut [u8]) -> Result<(), Box<dyn std::error::Error>> {
    let rows = results.ordered();
    let max_t = results.max_steps;
    let values = rows.iter().flat_map(|(_, p)| p.map_per_step.iter().copied()).filter(|v| v.is_finite());
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    // Pad the data range by a tenth and snap it outward to 0.05, inside [0, 1].
    let pad = ((hi - lo) * 0.1).max(0.02);
    let y0 = (((lo - pad) / 0.05).floor() * 0.05).max(0.0);
    let y1 = (((hi + pad) / 0.05).ceil() * 0.05).min(1.0).max(y0 + 0.05);

    let root = BitMapBackend::with_buffer(buf, SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    // The legend gets its own column on the right, so it never hides a line.
    let (plot, legend) = root.split_horizontally(SIZE.0 - LEGEND_W);
    let mut chart = ChartBuilder::on(&plot)
        .caption(format!("mAP@0.5 of the {} set after t steps", results.split), (FONT, 26))
        .margin(20)
        .x_label_area_size(55)
        .y_label_area_size(75)
        .build_cartesian_2d(-0.2f64..max_t as f64 + 0.2, y0..y1)?;
    chart
        .configure_mesh()
        .x_labels(max_t + 1)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| format!("{y:.2}"))
        .x_desc("step t")
        .y_desc("mAP@0.5")
        .label_style((FONT, 17))
        .axis_desc_style((FONT, 19))
        .max_light_lines(1)
        .light_line_style(RGBColor(240, 240, 240))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()?;
    let left = Pos::new(HPos::Left, VPos::Center);
    legend.draw(&Text::new("policy (final mAP)", (10, 80), (FONT, 17).into_font().color(&BLACK).pos(left)))?;
    for (i, (name, p)) in rows.iter().enumerate() {
        let colour = policy_colour(name, i);
        let points: Vec<(f64, f64)> = p.map_per_step.iter().enumerate().map(|(t, &m)| (t as f64, m)).collect();
        chart.draw_series(LineSeries::new(points.clone(), colour.stroke_width(3)))?;
        chart.draw_series(points.into_iter().map(|pt| Circle::new(pt, 4, colour.filled())))?;
        let y = 112 + 28 * i as i32;
        legend.draw(&PathElement::new(vec![(10, y), (40, y)], colour.stroke_width(3)))?;
        legend.draw(&Circle::new((25, y), 4, colour.filled()))?;
        let label = format!("{name} ({:.3})", p.map);
        legend.draw(&Text::new(label, (48, y), (FONT, 17).into_font().color(&BLACK).pos(left)))?;
    }
    root.present()?;
    Ok(())
}
