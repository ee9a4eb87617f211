//! `trajectories_<policy>.png`: a few logged episodes as strips of the images the camera saw
//! (the paper's Fig. 9), one row per episode, with the detector's boxes (green) and the ground
//! truth (yellow) drawn on each image, and the step, the per-image mAP and the action taken
//! written under it. Images are downscaled; the canvas is an `image::RgbImage` that plotters
//! draws the boxes and text on.

use super::plot::{FONT, save_png};
use crate::grid::Action;
use crate::record::{EpisodeLog, LoggedBox, LoggedEpisode};
use anyhow::Result;
use image::{Rgb, RgbImage, imageops};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::{Path, PathBuf};

/// Episodes shown at most.
pub const MAX_EPISODES: usize = 4;
/// The largest thumbnail, width and height in pixels.
const THUMB_MAX: (u32, u32) = (192, 144);
/// Space above the rows for the title and the legend.
const HEADER_H: u32 = 70;
/// Space above each row for its title.
const ROW_TITLE_H: u32 = 30;
/// Space below each image for its two caption lines.
const CAPTION_H: u32 = 44;
/// Gap after each row, and between images.
const GAP: u32 = 14;
/// Left and right margin.
const MARGIN: u32 = 16;

/// Detection boxes.
const DETECTION: RGBColor = RGBColor(0, 200, 60);
/// Ground-truth boxes.
const GROUND_TRUTH: RGBColor = RGBColor(255, 214, 0);

/// What a trajectory figure shows.
#[derive(Debug, Clone, PartialEq)]
pub struct StripSummary {
    /// The policy whose episodes are shown.
    pub policy: String,
    /// Episodes shown.
    pub shown: usize,
    /// Episodes of that policy in the log.
    pub logged: usize,
    /// Images that could not be read (drawn as grey placeholders).
    pub missing_images: Vec<PathBuf>,
}

/// The policy to show: `dqn` when the log has its episodes, else the first logged one.
pub fn pick_policy(log: &EpisodeLog) -> Option<&str> {
    if log.episodes.iter().any(|e| e.policy == "dqn") {
        return Some("dqn");
    }
    log.episodes.first().map(|e| e.policy.as_str())
}

/// Up to [`MAX_EPISODES`] episodes of `policy`: the longest (ties: the earlier), in log order.
pub fn pick_episodes<'a>(log: &'a EpisodeLog, policy: &str) -> Vec<&'a LoggedEpisode> {
    let mut mine: Vec<(usize, &LoggedEpisode)> =
        log.episodes.iter().filter(|e| e.policy == policy && !e.steps.is_empty()).enumerate().collect();
    mine.sort_by_key(|(i, e)| (std::cmp::Reverse(e.steps.len()), *i));
    mine.truncate(MAX_EPISODES);
    mine.sort_by_key(|(i, _)| *i);
    mine.into_iter().map(|(_, e)| e).collect()
}

/// The thumbnail size for images of `size`, aspect kept: a whole multiple of it when it fits
/// [`THUMB_MAX`] (so small images stay crisp and their captions readable), else the largest
/// downscaled size that fits.
fn thumb_size(size: [u32; 2]) -> (u32, u32) {
    let (w, h) = (size[0].max(1), size[1].max(1));
    let k = (THUMB_MAX.0 / w).min(THUMB_MAX.1 / h);
    if k >= 1 {
        return (w * k, h * k);
    }
    let s = (f64::from(THUMB_MAX.0) / f64::from(w)).min(f64::from(THUMB_MAX.1) / f64::from(h));
    (((f64::from(w) * s).round() as u32).max(1), ((f64::from(h) * s).round() as u32).max(1))
}

/// What is written under an image about the action taken there.
fn action_text(a: Option<Action>) -> String {
    match a {
        Some(Action::Stop) => "stop".to_string(),
        Some(a) => format!("→ {a}"),
        None => "(step cap)".to_string(),
    }
}

/// Draws the episodes of `policy` from `log` into `path`.
pub fn draw_trajectories(log: &EpisodeLog, policy: &str, path: &Path) -> Result<StripSummary> {
    let episodes = pick_episodes(log, policy);
    let logged = log.episodes.iter().filter(|e| e.policy == policy).count();
    anyhow::ensure!(!episodes.is_empty(), "the episode log has no episodes of `{policy}`");
    let (tw, th) = thumb_size(log.image_size);
    let longest = episodes.iter().map(|e| e.steps.len()).max().unwrap_or(1) as u32;
    let row_h = ROW_TITLE_H + th + CAPTION_H + GAP;
    let width = (2 * MARGIN + longest * (tw + GAP)).max(760);
    let height = HEADER_H + episodes.len() as u32 * row_h;
    let mut canvas = RgbImage::from_pixel(width, height, Rgb([255, 255, 255]));

    // Paste the thumbnails first; remember how each maps image pixels to canvas pixels.
    let mut missing = Vec::new();
    let mut placed: Vec<Vec<Placed>> = Vec::new();
    for (r, ep) in episodes.iter().enumerate() {
        let y = HEADER_H + r as u32 * row_h + ROW_TITLE_H;
        let mut row = Vec::new();
        for (c, step) in ep.steps.iter().enumerate() {
            let x = MARGIN + c as u32 * (tw + GAP);
            let file = log.dataset.join(&step.image);
            let thumb = load_thumb(&file, (tw, th));
            if thumb.is_none() {
                missing.push(file);
            }
            row.push(paste(&mut canvas, thumb.as_ref(), x, y, (tw, th)));
        }
        placed.push(row);
    }

    let title = format!(
        "{policy}: {} of {logged} logged episode{}, one row each, left to right from the start image",
        episodes.len(),
        if logged == 1 { "" } else { "s" }
    );
    let (w, h) = canvas.dimensions();
    draw_overlay(&mut canvas, (w, h), &title, &episodes, &placed, (tw, th))
        .map_err(|e| anyhow::anyhow!("drawing {}: {e}", path.display()))?;
    save_png(path, canvas.as_raw(), w, h)?;
    Ok(StripSummary { policy: policy.to_string(), shown: episodes.len(), logged, missing_images: missing })
}

/// Image pairs a predictions mosaic shows at most.
pub const MOSAIC_IMAGES: usize = 8;
/// Image pairs per row of the mosaic.
const MOSAIC_COLUMNS: usize = 2;

/// `predictions.png`: up to [`MOSAIC_IMAGES`] distinct images of the episode log (every
/// policy's steps in log order, spread evenly over them), each twice side by side: the
/// detector's boxes with their class and score on the left, the ground truth on the right.
/// Returns how many images it shows; missing images are grey.
pub fn draw_predictions(log: &EpisodeLog, path: &Path) -> Result<usize> {
    let mut seen = std::collections::HashSet::new();
    let distinct: Vec<&crate::record::LoggedStep> = log
        .episodes
        .iter()
        .flat_map(|e| e.steps.iter().map(move |s| (e, s)))
        .filter(|(_, s)| seen.insert(s.image.clone()))
        .map(|(_, s)| s)
        .collect();
    anyhow::ensure!(!distinct.is_empty(), "the episode log has no image to show");
    let n = distinct.len().min(MOSAIC_IMAGES);
    let chosen: Vec<&crate::record::LoggedStep> = (0..n).map(|i| distinct[i * distinct.len() / n]).collect();
    let (tw, th) = thumb_size(log.image_size);
    let cols = MOSAIC_COLUMNS.min(n) as u32;
    let rows = n.div_ceil(MOSAIC_COLUMNS) as u32;
    let pair_w = 2 * tw + GAP;
    let width = (2 * MARGIN + cols * (pair_w + 2 * GAP)).max(760);
    let row_h = th + CAPTION_H / 2 + GAP + ROW_TITLE_H / 2;
    let height = HEADER_H + rows * row_h;
    let mut canvas = RgbImage::from_pixel(width, height, Rgb([255, 255, 255]));
    let mut placed = Vec::new();
    for (i, step) in chosen.iter().enumerate() {
        let (r, c) = ((i / MOSAIC_COLUMNS) as u32, (i % MOSAIC_COLUMNS) as u32);
        let y = HEADER_H + r * row_h;
        let x0 = MARGIN + c * (pair_w + 2 * GAP);
        let thumb = load_thumb(&log.dataset.join(&step.image), (tw, th));
        for x in [x0, x0 + tw + GAP] {
            placed.push(paste(&mut canvas, thumb.as_ref(), x, y, (tw, th)));
        }
    }
    let (w, h) = canvas.dimensions();
    draw_mosaic_overlay(&mut canvas, (w, h), &chosen, &placed, (tw, th))
        .map_err(|e| anyhow::anyhow!("drawing {}: {e}", path.display()))?;
    save_png(path, canvas.as_raw(), w, h)?;
    Ok(n)
}

/// A figure's title, then the legend of its two box colours (detections, ground truth) under
/// it, `spacing` pixels apart, the swatches outlined in black when `outline`.
fn title_and_legend(
    root: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    title: &str,
    labels: [&str; 2],
    outline: bool,
    spacing: u32,
) -> Result<(), Box<dyn std::error::Error>> {
    let px = |v: u32| v as i32;
    let left = Pos::new(HPos::Left, VPos::Center);
    root.draw(&Text::new(title.to_string(), (px(MARGIN), 20), (FONT, 20).into_font().color(&BLACK).pos(left)))?;
    let mut x = MARGIN;
    for (colour, label) in [DETECTION, GROUND_TRUTH].into_iter().zip(labels) {
        root.draw(&Rectangle::new([(px(x), 42), (px(x + 26), 58)], colour.filled()))?;
        if outline {
            root.draw(&Rectangle::new([(px(x), 42), (px(x + 26), 58)], BLACK.stroke_width(1)))?;
        }
        root.draw(&Text::new(label.to_string(), (px(x + 34), 50), (FONT, 16).into_font().color(&BLACK).pos(left)))?;
        x += spacing;
    }
    Ok(())
}

fn draw_mosaic_overlay(
    canvas: &mut RgbImage,
    size: (u32, u32),
    steps: &[&crate::record::LoggedStep],
    placed: &[Placed],
    (tw, th): (u32, u32),
) -> Result<(), Box<dyn std::error::Error>> {
    let buf: &mut [u8] = canvas;
    let root = BitMapBackend::with_buffer(buf, size).into_drawing_area();
    let px = |v: u32| v as i32;
    let left = Pos::new(HPos::Left, VPos::Center);
    let centre = Pos::new(HPos::Center, VPos::Center);
    let title = "Test images: the detector's boxes (left, score ≥ 0.3) beside the ground truth (right)";
    title_and_legend(&root, title, ["detection", "ground truth"], false, 200)?;
    let small = (FONT, 13).into_font();
    for (step, pair) in steps.iter().zip(placed.chunks(2)) {
        for (p, (boxes, colour)) in pair.iter().zip([(&step.detections, DETECTION), (&step.ground_truth, GROUND_TRUTH)])
        {
            root.draw(&Rectangle::new(
                [(px(p.x) - 1, px(p.y) - 1), (px(p.x + tw), px(p.y + th))],
                RGBColor(90, 90, 90).stroke_width(1),
            ))?;
            let Some(scale) = p.scale else {
                root.draw(&Text::new(
                    "image missing".to_string(),
                    (px(p.x + tw / 2), px(p.y + th / 2)),
                    small.clone().color(&BLACK).pos(centre),
                ))?;
                continue;
            };
            for b in boxes.iter() {
                if let Some(r) = box_on_canvas(b, p, scale, (tw, th)) {
                    root.draw(&Rectangle::new(r, colour.stroke_width(2)))?;
                    let label = match b.score {
                        Some(s) => format!("{} {s:.2}", b.label),
                        None => b.label.clone(),
                    };
                    let at = (r[0].0 + 1, (r[0].1 - 7).max(px(p.y) + 6));
                    root.draw(&Text::new(label, at, small.clone().color(&colour).pos(left)))?;
                }
            }
        }
        let [lon, lat, dist] = step.pose;
        let caption = format!("{}  δ {lon}° θ {lat}° λ {dist} m  mAP@0.5 {:.2}", step.image, step.map);
        let p = &pair[0];
        root.draw(&Text::new(caption, (px(p.x), px(p.y + th + 12)), small.clone().color(&BLACK).pos(left)))?;
    }
    root.present()?;
    Ok(())
}

/// The image `file` as a `tw` x `th` thumbnail, with canvas pixels per image pixel (x, y);
/// `None` when it cannot be read. Whole-multiple enlargements repeat pixels; other sizes are
/// filtered.
fn load_thumb(file: &Path, (tw, th): (u32, u32)) -> Option<(RgbImage, (f64, f64))> {
    let rgb = image::open(file).ok()?.to_rgb8();
    let scale = (f64::from(tw) / f64::from(rgb.width()), f64::from(th) / f64::from(rgb.height()));
    let filter = if tw >= rgb.width() && tw % rgb.width() == 0 && th % rgb.height() == 0 {
        imageops::FilterType::Nearest
    } else {
        imageops::FilterType::Triangle
    };
    Some((imageops::resize(&rgb, tw, th, filter), scale))
}

/// Pastes `thumb` (a grey placeholder when `None`) at (`x`, `y`) on `canvas`.
fn paste(
    canvas: &mut RgbImage,
    thumb: Option<&(RgbImage, (f64, f64))>,
    x: u32,
    y: u32,
    (tw, th): (u32, u32),
) -> Placed {
    match thumb {
        Some((t, scale)) => {
            imageops::replace(canvas, t, i64::from(x), i64::from(y));
            Placed { x, y, scale: Some(*scale) }
        }
        None => {
            imageops::replace(canvas, &RgbImage::from_pixel(tw, th, Rgb([200, 200, 200])), i64::from(x), i64::from(y));
            Placed { x, y, scale: None }
        }
    }
}

/// Where one image went on the canvas.
struct Placed {
    x: u32,
    y: u32,
    /// Canvas pixels per image pixel (x, y); `None` for a missing image.
    scale: Option<(f64, f64)>,
}

fn draw_overlay(
    canvas: &mut RgbImage,
    size: (u32, u32),
    title: &str,
    episodes: &[&LoggedEpisode],
    placed: &[Vec<Placed>],
    (tw, th): (u32, u32),
) -> Result<(), Box<dyn std::error::Error>> {
    let buf: &mut [u8] = canvas;
    let root = BitMapBackend::with_buffer(buf, size).into_drawing_area();
    let px = |v: u32| v as i32;
    let left = Pos::new(HPos::Left, VPos::Center);
    let centre = Pos::new(HPos::Center, VPos::Center);
    title_and_legend(&root, title, ["detection (score ≥ 0.3)", "ground truth"], true, 260)?;
    let small = (FONT, 15).into_font().color(&BLACK);
    for (ep, row) in episodes.iter().zip(placed) {
        let (first, last) = (&ep.steps[0], &ep.steps[ep.steps.len() - 1]);
        let moves = ep.steps.iter().filter(|s| s.action.is_some_and(|a| a != Action::Stop)).count();
        let [lon, lat, dist] = first.pose;
        let row_title = format!(
            "{}: start at δ {lon}°, θ {lat}°, λ {dist} m; mAP {:.2} → {:.2} after {moves} move{}",
            ep.scenario,
            first.map,
            last.map,
            if moves == 1 { "" } else { "s" }
        );
        let y_title = row[0].y - ROW_TITLE_H / 2;
        root.draw(&Text::new(row_title, (px(MARGIN), px(y_title)), (FONT, 17).into_font().color(&BLACK).pos(left)))?;
        for (step, p) in ep.steps.iter().zip(row) {
            let frame = [(px(p.x) - 1, px(p.y) - 1), (px(p.x + tw), px(p.y + th))];
            root.draw(&Rectangle::new(frame, RGBColor(90, 90, 90).stroke_width(1)))?;
            match p.scale {
                Some(scale) => {
                    // Ground truth first, so the detections stay visible on top of it.
                    for (boxes, colour) in [(&step.ground_truth, GROUND_TRUTH), (&step.detections, DETECTION)] {
                        for b in boxes {
                            if let Some(r) = box_on_canvas(b, p, scale, (tw, th)) {
                                root.draw(&Rectangle::new(r, colour.stroke_width(2)))?;
                            }
                        }
                    }
                }
                None => {
                    let at = (px(p.x + tw / 2), px(p.y + th / 2));
                    root.draw(&Text::new("image missing".to_string(), at, small.pos(centre)))?;
                }
            }
            let cx = px(p.x + tw / 2);
            let line1 = format!("t={}  mAP {:.2}", step.step, step.map);
            root.draw(&Text::new(line1, (cx, px(p.y + th + 12)), small.pos(centre)))?;
            root.draw(&Text::new(action_text(step.action), (cx, px(p.y + th + 31)), small.pos(centre)))?;
        }
    }
    root.present()?;
    Ok(())
}

/// A box's rectangle on the canvas, clipped to its thumbnail; `None` when nothing is left.
fn box_on_canvas(b: &LoggedBox, p: &Placed, (sx, sy): (f64, f64), (tw, th): (u32, u32)) -> Option<[(i32, i32); 2]> {
    let [x, y, w, h] = b.bbox;
    let clip = |v: f64, hi: u32| v.round().clamp(0.0, f64::from(hi.saturating_sub(1))) as i32;
    let (x0, y0) = (clip(x * sx, tw), clip(y * sy, th));
    let (x1, y1) = (clip((x + w) * sx, tw), clip((y + h) * sy, th));
    (x1 > x0 && y1 > y0).then(|| [(p.x as i32 + x0, p.y as i32 + y0), (p.x as i32 + x1, p.y as i32 + y1)])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thumbnails_keep_the_aspect() {
        assert_eq!(thumb_size([640, 480]), (192, 144));
        assert_eq!(thumb_size([320, 160]), (192, 96));
        assert_eq!(thumb_size([160, 128]), (160, 128));
        assert_eq!(thumb_size([64, 48]), (192, 144));
        assert_eq!(action_text(Some(Action::Up)), "→ up");
        assert_eq!(action_text(None), "(step cap)");
    }
}
