//! The FPN levels FCOS predicts on: strides 8 to 128 (P3 to P7), their feature-map sizes for
//! an image size, their locations, and the per-level regression ranges.

/// Stride of P3, the shallowest level; level `l` (0-based) has stride `8 << l`.
pub const P3_STRIDE: usize = 8;
/// Number of FPN levels (P3 to P7), as FCOS.
pub const N_LEVELS: usize = crate::config::FPN_LEVELS;
/// FCOS's regression-range edges for an 800-pixel shorter side (the paper's MMDetection setting).
pub const FCOS_RANGE_EDGES_800: [f32; 4] = [64.0, 128.0, 256.0, 512.0];

/// One FPN level.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LevelSpec {
    /// Pixels per feature cell.
    pub stride: usize,
    /// Feature-map height in cells.
    pub height: usize,
    /// Feature-map width in cells.
    pub width: usize,
    /// A box is assigned here when its largest regression distance lies in [min, max) pixels.
    pub range: (f32, f32),
}

impl LevelSpec {
    /// Number of locations on the level.
    pub fn len(&self) -> usize {
        self.height * self.width
    }

    /// Whether the level has no location.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Image position (x, y) of location `(row, col)`: FCOS's `stride * j + stride / 2`.
    pub fn location(&self, row: usize, col: usize) -> (f32, f32) {
        let half = (self.stride / 2) as f32;
        ((col * self.stride) as f32 + half, (row * self.stride) as f32 + half)
    }
}

/// Output size of a 3x3 stride-2 convolution with padding 1 (how each level halves).
pub fn halve(n: usize) -> usize {
    n.div_ceil(2)
}

/// The levels for a `width` x `height` image: P3 at stride 8 (the image halved three times),
/// each next level halved again. Regression ranges are FCOS's, scaled by the shorter image
/// side over 800, with the first level open at 0 and the last open to infinity.
pub fn level_specs(width: usize, height: usize) -> Vec<LevelSpec> {
    let scale = width.min(height) as f32 / 800.0;
    let edges: Vec<f32> = FCOS_RANGE_EDGES_800.iter().map(|e| e * scale).collect();
    let (mut h, mut w) = (height, width);
    for _ in 0..3 {
        h = halve(h);
        w = halve(w);
    }
    (0..N_LEVELS)
        .map(|l| {
            let spec = LevelSpec {
                stride: P3_STRIDE << l,
                height: h,
                width: w,
                range: (
                    if l == 0 { 0.0 } else { edges[l - 1] },
                    if l + 1 == N_LEVELS { f32::INFINITY } else { edges[l] },
                ),
            };
            h = halve(h);
            w = halve(w);
            spec
        })
        .collect()
}

/// `levels` with every regression-range edge multiplied by `scale` (the first level still
/// opens at 0 and the last is still open to infinity).
pub fn with_range_scale(levels: Vec<LevelSpec>, scale: f32) -> Vec<LevelSpec> {
    levels.into_iter().map(|l| LevelSpec { range: (l.range.0 * scale, l.range.1 * scale), ..l }).collect()
}

/// Total number of locations over `levels`.
pub fn n_locations(levels: &[LevelSpec]) -> usize {
    levels.iter().map(LevelSpec::len).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_of_the_default_image_size() {
        let l = level_specs(160, 128);
        let sizes: Vec<_> = l.iter().map(|s| (s.stride, s.width, s.height)).collect();
        assert_eq!(sizes, [(8, 20, 16), (16, 10, 8), (32, 5, 4), (64, 3, 2), (128, 2, 1)]);
        assert_eq!(n_locations(&l), 320 + 80 + 20 + 6 + 2);
        // Ranges scale with the shorter side: 128 / 800 = 0.16.
        assert_eq!(l[0].range, (0.0, 64.0 * 0.16));
        assert_eq!(l[1].range, (64.0 * 0.16, 128.0 * 0.16));
        assert_eq!(l[4].range.1, f32::INFINITY);
        assert_eq!(l[0].location(0, 0), (4.0, 4.0));
        assert_eq!(l[1].location(2, 3), (56.0, 40.0));
        let doubled = with_range_scale(l, 2.0);
        assert_eq!(doubled[0].range, (0.0, 128.0 * 0.16));
        assert_eq!(doubled[1].range, (128.0 * 0.16, 256.0 * 0.16));
        assert_eq!(doubled[4].range.1, f32::INFINITY);
    }
}
