//! What every figure shares: the bundled font (so text draws on a machine without system
//! fonts), the colour map of the heatmaps, the policies' line colours, and PNG encoding of an
//! in-memory RGB canvas (written atomically, never by the backend itself).

use anyhow::{Context, Result};
use image::ImageEncoder;
use plotters::style::{FontStyle, RGBColor};
use std::path::Path;
use std::sync::OnceLock;

/// The font family name figures ask for.
pub const FONT: &str = "sans-serif";

/// DejaVu Sans 2.37 (Bitstream Vera licence, see `assets/fonts/LICENSE-DejaVu.txt`).
static DEJAVU_SANS: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// Registers the bundled font under [`FONT`] (once per process; later calls are free).
pub fn register_fonts() -> Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| plotters::style::register_font(FONT, FontStyle::Normal, DEJAVU_SANS).is_ok());
    anyhow::ensure!(ok, "the bundled font DejaVuSans.ttf could not be parsed");
    Ok(())
}

/// A white RGB8 canvas of `width x height` pixels, row-major, for `BitMapBackend::with_buffer`.
pub fn white_canvas(width: u32, height: u32) -> Vec<u8> {
    vec![255; width as usize * height as usize * 3]
}

/// Encodes an RGB8 canvas as PNG and writes it to `path` atomically.
pub fn save_png(path: &Path, rgb: &[u8], width: u32, height: u32) -> Result<()> {
    let mut bytes = Vec::new();
    image::codecs::png::PngEncoder::new(&mut bytes)
        .write_image(rgb, width, height, image::ExtendedColorType::Rgb8)
        .with_context(|| format!("encoding {}", path.display()))?;
    crate::fsutil::write_atomic(path, &bytes)
}

/// An axis range for `values` in [0, 1]: their span padded by a tenth (at least 0.02) and
/// snapped outward to multiples of `step`, inside [0, 1] and at least one `step` wide. Without
/// finite values, [0, 1].
pub fn padded_range(values: &[f64], step: f64) -> (f64, f64) {
    let finite = values.iter().copied().filter(|v| v.is_finite());
    let (lo, hi) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if lo > hi {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.1).max(0.02);
    // NOTE: a hair of slack, so a bound that is a multiple of `step` up to rounding stays put.
    let y0 = (((lo - pad) / step + 1e-9).floor() * step).max(0.0);
    let y1 = (((hi + pad) / step - 1e-9).ceil() * step).min(1.0).max(y0 + step);
    (y0, y1)
}

/// The colour of `v` in [0, 1] on viridis (plotters' colour map, matplotlib's default:
/// perceptually uniform, readable in grey and by most colour-blind readers); clamped, NaN grey.
pub fn colour_of(v: f64) -> RGBColor {
    if !v.is_finite() {
        return RGBColor(128, 128, 128);
    }
    plotters::style::colors::colormaps::ViridisRGB::get_color(v.clamp(0.0, 1.0))
}

/// Whether text on `c` should be dark (the background is light).
pub fn dark_text_on(c: RGBColor) -> bool {
    0.299 * f64::from(c.0) + 0.587 * f64::from(c.1) + 0.114 * f64::from(c.2) > 140.0
}

/// The line colour of a policy: fixed for the known ones (so figures of two runs agree), from
/// a palette by position for others.
pub fn policy_colour(name: &str, position: usize) -> RGBColor {
    match name {
        "original" => RGBColor(120, 120, 120),
        "random" => RGBColor(230, 159, 0),
        "oracle" => RGBColor(0, 0, 0),
        "bc" => RGBColor(0, 114, 178),
        "dqn" => RGBColor(213, 94, 0),
        "dccl" => RGBColor(0, 158, 115),
        _ => {
            const OTHERS: [RGBColor; 4] =
                [RGBColor(204, 121, 167), RGBColor(86, 180, 233), RGBColor(140, 86, 75), RGBColor(188, 189, 34)];
            OTHERS[position % OTHERS.len()]
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colour_map_runs_from_dark_purple_to_yellow() {
        assert_eq!(colour_of(0.0), RGBColor(68, 1, 84));
        assert_eq!(colour_of(1.0), RGBColor(254, 232, 37));
        assert_eq!(colour_of(2.0), colour_of(1.0));
        assert!(!dark_text_on(colour_of(0.0)));
        assert!(dark_text_on(colour_of(1.0)));
        register_fonts().unwrap();
        register_fonts().unwrap();
    }

    #[test]
    fn padded_ranges_snap_outward_inside_the_unit_interval() {
        let (lo, hi) = padded_range(&[0.62, 0.71, f64::NAN], 0.05);
        assert!((lo - 0.60).abs() < 1e-12 && (hi - 0.75).abs() < 1e-12, "{lo} {hi}");
        assert_eq!(padded_range(&[0.0, 1.0], 0.05), (0.0, 1.0));
        assert_eq!(padded_range(&[], 0.05), (0.0, 1.0));
        let (lo, hi) = padded_range(&[0.5], 0.01);
        assert!((lo - 0.48).abs() < 1e-9 && (hi - 0.52).abs() < 1e-9, "{lo} {hi}");
    }
}
