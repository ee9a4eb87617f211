//! `detector_ap.png`: the trained detector's test figures from `detector/metrics.json` as bars:
//! AP@0.5 per class, mAP@0.5 per camera distance and per latitude, each panel with the overall
//! mAP@0.5 as a dashed line; and, where the file has them (detectors trained since they are
//! logged), the precision-recall curve of each class at IoU 0.5, the classes told apart by
//! dash and marker as well as colour.

use super::plot::{FONT, save_png, white_canvas};
use crate::artifacts::RunDir;
use anyhow::{Context, Result, bail};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use serde_json::Value;
use std::path::Path;

/// One panel's size in pixels; three or four side by side.
pub const PANEL: (u32, u32) = (520, 380);
/// The bars' colour.
pub const BAR: RGBColor = RGBColor(0, 114, 178);

/// The detector's test figures the figure draws.
#[derive(Debug, Clone, PartialEq)]
pub struct DetectorBars {
    /// mAP@0.5 over the test images.
    pub map50: f64,
    /// (class, AP@0.5; `None` without ground truth).
    pub per_class: Vec<(String, Option<f64>)>,
    /// (distance in metres, mAP@0.5), nearest first.
    pub per_distance: Vec<(f64, f64)>,
    /// (latitude in degrees, mAP@0.5), lowest first.
    pub per_latitude: Vec<(f64, f64)>,
    /// (class, its precision-recall curve as (recall, precision)); empty when not logged.
    pub pr: Vec<(String, Vec<(f64, f64)>)>,
}

impl DetectorBars {
    /// Panels in the figure: the three bar panels, and the curves when there are some.
    pub fn panels(&self) -> u32 {
        if self.pr.is_empty() { 3 } else { 4 }
    }
}

/// The bars of `run`'s detector; `None` when it has no `metrics.json` (not trained). A file
/// without the fields is an error naming it and the field.
pub fn load_bars(run: &RunDir) -> Result<Option<DetectorBars>> {
    let path = run.detector().metrics();
    if !path.exists() {
        return Ok(None);
    }
    let m: Value = crate::fsutil::read_json_file(&path)?;
    let t = &m["test"];
    let missing =
        |f: &str| format!("{}: no `test.{f}`; make it again with `aod train --stage detector`", path.display());
    let map50 = t["map50"].as_f64().with_context(|| missing("map50"))?;
    let per_class = t["ap50_per_class"]
        .as_object()
        .with_context(|| missing("ap50_per_class"))?
        .iter()
        .map(|(k, v)| (k.clone(), v.as_f64()))
        .collect();
    let pairs = |f: &str| -> Result<Vec<(f64, f64)>> {
        let a = t[f].as_array().with_context(|| missing(f))?;
        a.iter()
            .map(|p| match (p[0].as_f64(), p[1].as_f64()) {
                (Some(x), Some(y)) => Ok((x, y)),
                _ => bail!("{}: `test.{f}` holds {p}, not a [value, mAP] pair", path.display()),
            })
            .collect()
    };
    let mut pr = Vec::new();
    if let Some(curves) = t.get("pr50_per_class").and_then(Value::as_object) {
        for (class, points) in curves {
            let bad =
                || format!("{}: `test.pr50_per_class.{class}` is not a list of [recall, precision]", path.display());
            let pts = points.as_array().with_context(bad)?;
            let curve = pts
                .iter()
                .map(|p| match (p[0].as_f64(), p[1].as_f64()) {
                    (Some(r), Some(q)) => Ok((r, q)),
                    _ => Err(anyhow::anyhow!(bad())),
                })
                .collect::<Result<Vec<_>>>()?;
            pr.push((class.clone(), curve));
        }
    }
    Ok(Some(DetectorBars {
        map50,
        per_class,
        per_distance: pairs("map50_per_distance")?,
        per_latitude: pairs("map50_per_latitude")?,
        pr,
    }))
}

/// A panel: its title, its x axis and its (label, value) bars.
type Panel = (String, &'static str, Vec<(String, Option<f64>)>);

/// Draws `bars` into `path`.
pub fn draw_bars(bars: &DetectorBars, path: &Path) -> Result<()> {
    let (w, h) = (PANEL.0 * bars.panels(), PANEL.1);
    let mut buf = white_canvas(w, h);
    draw(bars, &mut buf, (w, h)).map_err(|e| anyhow::anyhow!("drawing {}: {e}", path.display()))?;
    save_png(path, &buf, w, h)
}

fn draw(bars: &DetectorBars, buf: &mut [u8], size: (u32, u32)) -> Result<(), Box<dyn std::error::Error>> {
    let root = BitMapBackend::with_buffer(buf, size).into_drawing_area();
    root.fill(&WHITE)?;
    let panels: [Panel; 3] = [
        ("AP@0.5 per class".into(), "class", bars.per_class.clone()),
        (
            "mAP@0.5 per distance".into(),
            "distance (m)",
            bars.per_distance.iter().map(|&(d, m)| (format!("{d:.0}"), Some(m))).collect(),
        ),
        (
            "mAP@0.5 per latitude".into(),
            "latitude (deg)",
            bars.per_latitude.iter().map(|&(l, m)| (format!("{l:.0}"), Some(m))).collect(),
        ),
    ];
    let areas = root.split_evenly((1, bars.panels() as usize));
    if let Some(area) = areas.get(3) {
        draw_pr(&bars.pr, area)?;
    }
    for ((title, x_desc, values), area) in panels.into_iter().zip(areas) {
        let n = values.len().max(1);
        let labels: Vec<String> = values.iter().map(|(l, _)| l.clone()).collect();
        let mut chart = ChartBuilder::on(&area)
            .caption(title, (FONT, 20))
            .margin(14)
            .x_label_area_size(45)
            .y_label_area_size(55)
            // NOTE: a segmented range `0..k` has k + 1 slots, one per value of `0..=k`.
            .build_cartesian_2d((0..n - 1).into_segmented(), 0.0..1.0)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(n)
            .x_label_formatter(&|x| match x {
                SegmentValue::CenterOf(i) => labels.get(*i).cloned().unwrap_or_default(),
                _ => String::new(),
            })
            .y_label_formatter(&|y| format!("{y:.1}"))
            .x_desc(x_desc)
            .y_desc("AP@0.5")
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 15))
            .max_light_lines(1)
            .light_line_style(RGBColor(240, 240, 240))
            .draw()?;
        chart.draw_series(values.iter().enumerate().filter_map(|(i, (_, v))| {
            let v = (*v)?;
            let mut bar =
                Rectangle::new([(SegmentValue::Exact(i), 0.0), (SegmentValue::Exact(i + 1), v)], BAR.filled());
            bar.set_margin(0, 0, 8, 8);
            Some(bar)
        }))?;
        // Each bar's value over it; "no GT" where a class has no test box.
        let centre = Pos::new(HPos::Center, VPos::Bottom);
        for (i, (_, v)) in values.iter().enumerate() {
            let (text, y) = match v {
                Some(v) => (format!("{v:.3}"), *v),
                None => ("no GT".to_string(), 0.0),
            };
            chart.draw_series([Text::new(
                text,
                (SegmentValue::CenterOf(i), (y + 0.02).min(0.97)),
                (FONT, 14).into_font().color(&BLACK).pos(centre),
            )])?;
        }
        chart.draw_series(DashedLineSeries::new(
            [(SegmentValue::Exact(0), bars.map50), (SegmentValue::Last, bars.map50)],
            8,
            5,
            RGBColor(90, 90, 90).stroke_width(2),
        ))?;
    }
    root.present()?;
    Ok(())
}

/// Curve styles by class position: colour, dash and gap (`None`: solid).
const CURVES: [(RGBColor, Option<(u32, u32)>); 4] = [
    (RGBColor(0, 114, 178), None),
    (RGBColor(213, 94, 0), Some((10, 6))),
    (RGBColor(0, 158, 115), Some((3, 4))),
    (RGBColor(204, 121, 167), Some((14, 4))),
];

/// The precision-recall panel.
fn draw_pr(
    pr: &[(String, Vec<(f64, f64)>)],
    area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
) -> Result<(), Box<dyn std::error::Error>> {
    let mut chart = ChartBuilder::on(area)
        .caption("precision-recall per class (IoU 0.5)", (FONT, 20))
        .margin(14)
        .x_label_area_size(45)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..1.0, 0.0..1.02)?;
    chart
        .configure_mesh()
        .x_desc("recall")
        .y_desc("precision")
        .x_label_formatter(&|x| format!("{x:.1}"))
        .y_label_formatter(&|y| format!("{y:.1}"))
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .max_light_lines(1)
        .light_line_style(RGBColor(240, 240, 240))
        .draw()?;
    for (k, (class, curve)) in pr.iter().enumerate() {
        let (colour, dash) = CURVES[k % CURVES.len()];
        let style = colour.stroke_width(2);
        let series = match dash {
            None => chart.draw_series(LineSeries::new(curve.clone(), style))?,
            Some((d, g)) => chart.draw_series(DashedLineSeries::new(curve.clone(), d, g, style))?,
        };
        // The class's marker at its curve's end (its recall at the score threshold), and in the legend.
        let end = curve.last().copied();
        match k % 4 {
            0 => {
                series.label(class.as_str()).legend(move |p| Circle::new((p.0 + 10, p.1), 4, colour.filled()));
                chart.draw_series(end.map(|e| Circle::new(e, 5, colour.filled())))?;
            }
            1 => {
                series.label(class.as_str()).legend(move |p| TriangleMarker::new((p.0 + 10, p.1), 5, colour.filled()));
                chart.draw_series(end.map(|e| TriangleMarker::new(e, 6, colour.filled())))?;
            }
            2 => {
                series.label(class.as_str()).legend(move |p| Cross::new((p.0 + 10, p.1), 4, colour.stroke_width(2)));
                chart.draw_series(end.map(|e| Cross::new(e, 5, colour.stroke_width(2))))?;
            }
            _ => {
                series
                    .label(class.as_str())
                    .legend(move |p| Rectangle::new([(p.0 + 6, p.1 - 4), (p.0 + 14, p.1 + 4)], colour.filled()));
                chart.draw_series(
                    end.map(|e| EmptyElement::at(e) + Rectangle::new([(-4, -4), (4, 4)], colour.filled())),
                )?;
            }
        }
    }
    chart
        .configure_series_labels()
        .border_style(RGBColor(200, 200, 200))
        .background_style(WHITE.mix(0.85))
        .label_font((FONT, 14))
        .position(SeriesLabelPosition::LowerLeft)
        .draw()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_detectors_metrics_become_three_bar_panels_and_a_bad_file_is_named() {
        let root = tempfile::tempdir().unwrap();
        let run = RunDir::new(root.path());
        assert_eq!(load_bars(&run).unwrap(), None, "no detector: no figure");
        let m = serde_json::json!({"test": {
            "map50": 0.6,
            "ap50_per_class": {"bus": 0.9, "car": 0.5, "van": null},
            "map50_per_distance": [[40.0, 0.8], [80.0, 0.3]],
            "map50_per_latitude": [[30.0, 0.4], [60.0, 0.7]],
            "pr50_per_class": {"bus": [[0.5, 1.0], [1.0, 0.8]], "car": [[0.2, 1.0], [0.4, 0.5], [0.6, 0.3]]}
        }});
        crate::fsutil::write_json_atomic(&run.detector().metrics(), &m).unwrap();
        let bars = load_bars(&run).unwrap().unwrap();
        assert_eq!(bars.per_class[2], ("van".to_string(), None));
        assert_eq!(bars.per_distance, vec![(40.0, 0.8), (80.0, 0.3)]);
        let png = root.path().join("d.png");
        super::super::plot::register_fonts().unwrap();
        draw_bars(&bars, &png).unwrap();
        let img = image::open(&png).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (4 * PANEL.0, PANEL.1));
        assert_eq!(bars.pr[1].1, vec![(0.2, 1.0), (0.4, 0.5), (0.6, 0.3)]);
        // The curves' panel draws both classes' colours.
        let has = |c: RGBColor| {
            (3 * PANEL.0..4 * PANEL.0).any(|x| (0..PANEL.1).any(|y| img.get_pixel(x, y).0 == [c.0, c.1, c.2]))
        };
        assert!(has(CURVES[0].0) && has(CURVES[1].0));
        // Bars in each of the three panels; the 0.8 bar (near) is taller than the 0.3 one (far).
        let bar_rows = |x0: u32, x1: u32| {
            (0..PANEL.1).filter(|&y| (x0..x1).any(|x| img.get_pixel(x, y).0 == [BAR.0, BAR.1, BAR.2])).count()
        };
        for k in 0..3 {
            assert!(bar_rows(k * PANEL.0, (k + 1) * PANEL.0) > 20, "panel {k}");
        }
        let mid = PANEL.0 + PANEL.0 / 2 + 27; // the distance panel's plot area, split in two bars
        assert!(bar_rows(PANEL.0, mid) > bar_rows(mid, 2 * PANEL.0), "near above far");
        crate::fsutil::write_json_atomic(&run.detector().metrics(), &serde_json::json!({"test": {"map50": 0.6}}))
            .unwrap();
        let err = load_bars(&run).unwrap_err().to_string();
        assert!(err.contains("metrics.json") && err.contains("test.ap50_per_class"), "{err}");
    }
}
