//! CenterNet (Zhou et al., "Objects as Points", 2019) on our FPN: every object is the peak of a
//! class heatmap at its box centre, with its size and the sub-cell offset of the centre
//! regressed there.
//!
//! - **The level it reads**: P3 (stride 8), the finest FPN level and the one the policy reads,
//!   brought to stride 4, CenterNet's output stride, by a 4x4 transposed convolution of stride
//!   2 (the up-convolution of CenterNet's ResNet and DLA heads) and a 3x3 conv + GroupNorm +
//!   ReLU. At stride 8 a 10-pixel vehicle (CARLA-AOD's far views) spans about one cell and two
//!   neighbours' centres often share it; at stride 4 they do not. The policy still reads P3,
//!   and DCCL P3 to P7, as for every head.
//! - **Branches** (CenterNet's): heatmap (3x3 conv, ReLU, 1x1 conv to the classes; bias
//!   -2.19, sigmoid probability 0.1 at the start), size (to w and h in output cells) and
//!   offset (to the centre's fraction of a cell), each from its own 3x3 conv.
//! - **Targets**: for a box of `w x h` output cells, centre `c = (cx, cy) / 4`, cell
//!   `floor(c)`, a Gaussian of standard deviation `(2 r + 1) / 6` around that cell on its
//!   class's heatmap (the maximum where objects overlap), with `r` CornerNet's radius for a
//!   minimum IoU of 0.3 ([`gaussian_radius`] and [`MIN_OVERLAP`] as MMDetection's
//!   `CenterNetHead`: the three quadratic roots solved properly), floored, at least 0; the
//!   size `(w, h)` and the offset `c - floor(c)` at that cell. Two objects on one cell: the
//!   later one's size and offset (as CenterNet's target loop).
//! - **Losses**: the penalty-reduced focal loss on the heatmap (alpha 2, beta 4) divided by
//!   the number of objects; L1 on size (weight 0.1) and offset (weight 1) at the object
//!   cells, each divided by twice the number of objects (the mean over both coordinates).
//! - **Decoding**: sigmoid heatmap, a peak where it equals its 3x3 maximum (max-pooling), the
//!   best `max_detections` peaks above `score_threshold`, box `(cell + offset) * 4 +- size *
//!   4 / 2`, clipped. No NMS, as the paper.

use super::decode::{DecodeConfig, clip_corners, sigmoid};
use super::head::{ConvGnRelu, conv3};
use super::targets::trainable_box;
use crate::metrics::Detection;
use burn::module::{Module, Param};
use burn::nn::conv::{Conv2d, Conv2dConfig, ConvTranspose2d, ConvTranspose2dConfig};
use burn::tensor::activation::{relu, sigmoid as sigmoid_t};
use burn::tensor::{Device, Int, Tensor, TensorData};

/// The output stride: P3's 8 halved.
pub const OUTPUT_STRIDE: usize = 4;
/// The minimum IoU of the Gaussian radius: MMDetection's `CenterNetHead` 0.3 (CornerNet's
/// code used 0.7 with a formula that overestimates the radius; with the radius solved
/// properly, 0.7 gives a radius of 0 to any box under about 8 cells, a one-cell target).
pub const MIN_OVERLAP: f32 = 0.3;
/// Heatmap focal loss exponents (alpha on the prediction, beta on the Gaussian).
pub const HEATMAP_ALPHA: f32 = 2.0;
/// See [`HEATMAP_ALPHA`].
pub const HEATMAP_BETA: f32 = 4.0;
/// Weight of the size loss.
pub const SIZE_WEIGHT: f32 = 0.1;
/// Weight of the offset loss.
pub const OFFSET_WEIGHT: f32 = 1.0;

/// One branch: 3x3 conv, ReLU, 1x1 conv.
#[derive(Module, Debug)]
struct Branch {
    conv: Conv2d,
    out: Conv2d,
}

impl Branch {
    fn new(channels: usize, outputs: usize, device: &Device) -> Self {
        Self {
            conv: conv3(channels, channels, device),
            out: Conv2dConfig::new([channels, outputs], [1, 1]).init(device),
        }
    }

    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        self.out.forward(relu(self.conv.forward(x)))
    }
}

/// The CenterNet head on P3.
#[derive(Module, Debug)]
pub struct CenterNetHead {
    up: ConvTranspose2d,
    refine: ConvGnRelu,
    heatmap: Branch,
    size: Branch,
    offset: Branch,
}

/// What the head gives, at stride 4.
#[derive(Debug, Clone)]
pub struct CenterNetOutput {
    /// Class heatmap logits `[b, classes, h, w]`.
    pub heatmap: Tensor<4>,
    /// Box width and height in output cells `[b, 2, h, w]`.
    pub size: Tensor<4>,
    /// Centre offset within the cell `[b, 2, h, w]`.
    pub offset: Tensor<4>,
}

impl CenterNetHead {
    /// A head for `channels`-wide P3 and `n_classes` classes.
    pub fn new(channels: usize, groups: usize, n_classes: usize, device: &Device) -> Self {
        let mut heatmap = Branch::new(channels, n_classes, device);
        heatmap.out.bias = heatmap.out.bias.map(|b| Param::from_tensor(b.val().zeros_like() - 2.19));
        Self {
            up: ConvTranspose2dConfig::new([channels, channels], [4, 4])
                .with_stride([2, 2])
                .with_padding([1, 1])
                .init(device),
            refine: ConvGnRelu::new(channels, groups, device),
            heatmap,
            size: Branch::new(channels, 2, device),
            offset: Branch::new(channels, 2, device),
        }
    }

    /// # Shapes
    /// P3 `[b, c, h, w]` -> heatmap `[b, classes, 2h, 2w]`, size and offset `[b, 2, 2h, 2w]`
    pub fn forward(&self, p3: Tensor<4>) -> CenterNetOutput {
        let x = self.refine.forward(relu(self.up.forward(p3)));
        CenterNetOutput {
            heatmap: self.heatmap.forward(x.clone()),
            size: self.size.forward(x.clone()),
            offset: self.offset.forward(x),
        }
    }
}

/// CornerNet's Gaussian radius (in cells) for a box of `height x width` cells: the largest
/// shift of a corner pair that keeps an IoU of `min_overlap` with the box, the least of the
/// three cases (both corners in, both out, one each), as MMDetection's `gaussian_radius`.
pub fn gaussian_radius(height: f32, width: f32, min_overlap: f32) -> f32 {
    let (a1, b1, c1) = (1.0, height + width, width * height * (1.0 - min_overlap) / (1.0 + min_overlap));
    let r1 = (b1 - (b1 * b1 - 4.0 * a1 * c1).sqrt()) / (2.0 * a1);
    let (a2, b2, c2) = (4.0, 2.0 * (height + width), (1.0 - min_overlap) * width * height);
    let r2 = (b2 - (b2 * b2 - 4.0 * a2 * c2).sqrt()) / (2.0 * a2);
    let (a3, b3, c3) = (4.0 * min_overlap, -2.0 * min_overlap * (height + width), (min_overlap - 1.0) * width * height);
    let r3 = (b3 + (b3 * b3 - 4.0 * a3 * c3).sqrt()) / (2.0 * a3);
    r1.min(r2).min(r3)
}

/// One image's CenterNet targets at stride 4.
#[derive(Debug, Clone, PartialEq)]
pub struct CenterNetTargets {
    /// Output cells high.
    pub height: usize,
    /// Output cells wide.
    pub width: usize,
    /// `classes x height x width` Gaussians, 1 at each object's cell.
    pub heatmap: Vec<f32>,
    /// Per object cell (row-major index): its size `(w, h)` and offset `(dx, dy)` in cells.
    pub objects: Vec<(usize, [f32; 2], [f32; 2])>,
}

/// The targets of `boxes` (`[x, y, w, h]` pixels, class `classes[k]`) on an output map of
/// `width x height` cells for `n_classes` classes. Boxes with w or h <= 0, a NaN coordinate or
/// a centre outside the map are skipped.
///
/// # Panics
/// When `boxes` and `classes` differ in length, or a class is not below `n_classes` (caller bugs).
pub fn centernet_targets(
    width: usize,
    height: usize,
    n_classes: usize,
    boxes: &[[f32; 4]],
    classes: &[usize],
) -> CenterNetTargets {
    assert_eq!(boxes.len(), classes.len(), "centernet_targets: {} boxes but {} classes", boxes.len(), classes.len());
    let mut heatmap = vec![0.0f32; n_classes * height * width];
    let mut objects: Vec<(usize, [f32; 2], [f32; 2])> = Vec::new();
    let s = OUTPUT_STRIDE as f32;
    for (&b, &class) in boxes.iter().zip(classes) {
        assert!(class < n_classes, "centernet_targets: class {class} of {n_classes}");
        if !trainable_box(b) {
            continue;
        }
        let (cx, cy) = ((b[0] + b[2] / 2.0) / s, (b[1] + b[3] / 2.0) / s);
        let (col, row) = (cx.floor(), cy.floor());
        if col < 0.0 || row < 0.0 || col >= width as f32 || row >= height as f32 {
            continue;
        }
        let (col, row) = (col as usize, row as usize);
        let (w, h) = (b[2] / s, b[3] / s);
        let radius = gaussian_radius(h.ceil(), w.ceil(), MIN_OVERLAP).floor().max(0.0) as usize;
        let sigma = (2 * radius + 1) as f32 / 6.0;
        let plane = &mut heatmap[class * height * width..(class + 1) * height * width];
        for r in row.saturating_sub(radius)..(row + radius + 1).min(height) {
            for c in col.saturating_sub(radius)..(col + radius + 1).min(width) {
                let (dy, dx) = (r as f32 - row as f32, c as f32 - col as f32);
                let g = (-(dx * dx + dy * dy) / (2.0 * sigma * sigma)).exp();
                let v = &mut plane[r * width + c];
                *v = v.max(g);
            }
        }
        let cell = row * width + col;
        let object = (cell, [w, h], [cx - col as f32, cy - row as f32]);
        match objects.iter_mut().find(|o| o.0 == cell) {
            Some(o) => *o = object,
            None => objects.push(object),
        }
    }
    CenterNetTargets { height, width, heatmap, objects }
}

/// The CenterNet losses of a batch: `(heatmap, size, offset)`, already weighted.
pub fn centernet_loss<T: std::borrow::Borrow<CenterNetTargets>>(
    out: &CenterNetOutput,
    targets: &[T],
    device: &Device,
) -> (Tensor<1>, Tensor<1>, Tensor<1>) {
    let [b, k, h, w] = out.heatmap.dims();
    assert_eq!(targets.len(), b, "one target set per image");
    let mut gauss = Vec::with_capacity(b * k * h * w);
    let (mut idx, mut size, mut offset) = (Vec::new(), Vec::new(), Vec::new());
    for (i, t) in targets.iter().map(std::borrow::Borrow::borrow).enumerate() {
        assert_eq!((t.height, t.width, t.heatmap.len()), (h, w, k * h * w), "targets match the output map");
        gauss.extend_from_slice(&t.heatmap);
        for &(cell, s, o) in &t.objects {
            idx.push((i * h * w + cell) as i64);
            size.extend_from_slice(&s);
            offset.extend_from_slice(&o);
        }
    }
    let n_obj = gauss.iter().filter(|&&g| g == 1.0).count().max(1) as f32;
    let gauss = Tensor::<4>::from_data(TensorData::new(gauss, [b, k, h, w]), device);
    let heat = penalty_reduced_focal_sum(out.heatmap.clone(), gauss) / n_obj;
    if idx.is_empty() {
        let zero = Tensor::<1>::zeros([1], device);
        return (heat, zero.clone(), zero);
    }
    let p = idx.len();
    let idx = Tensor::<1, Int>::from_data(TensorData::new(idx, [p]), device);
    // [b, 2, h, w] -> [b * h * w, 2], rows in (image, cell) order.
    let at = |t: Tensor<4>| t.swap_dims(1, 2).swap_dims(2, 3).reshape([b * h * w, 2]).select(0, idx.clone());
    let l1 = |pred: Tensor<2>, target: Vec<f32>| {
        (pred - Tensor::<2>::from_data(TensorData::new(target, [p, 2]), device)).abs().sum() / (2 * p) as f32
    };
    let size = l1(at(out.size.clone()), size) * SIZE_WEIGHT;
    let offset = l1(at(out.offset.clone()), offset) * OFFSET_WEIGHT;
    (heat, size, offset)
}

/// CornerNet's penalty-reduced focal loss summed over every element: `-(1 - p)^alpha ln p`
/// where the Gaussian is 1, `-(1 - g)^beta p^alpha ln(1 - p)` elsewhere.
pub fn penalty_reduced_focal_sum(logits: Tensor<4>, gauss: Tensor<4>) -> Tensor<1> {
    let p = sigmoid_t(logits.clone());
    // ln p = -softplus(-x), ln(1 - p) = -softplus(x): finite for any logit.
    let ln_p = burn::tensor::activation::softplus(logits.clone().neg(), 1.0).neg();
    let ln_q = burn::tensor::activation::softplus(logits, 1.0).neg();
    let pos = gauss.clone().equal_elem(1.0).float();
    let neg = pos.clone().neg() + 1.0;
    let pos_term = (p.clone().neg() + 1.0).powf_scalar(HEATMAP_ALPHA) * ln_p * pos;
    let neg_term = (gauss.neg() + 1.0).powf_scalar(HEATMAP_BETA) * p.powf_scalar(HEATMAP_ALPHA) * ln_q * neg;
    (pos_term + neg_term).sum().neg()
}

/// Turns one image's outputs into detections, best first: `heatmap` is `classes x h x w`
/// logits, `size` and `offset` `2 x h x w` (channel-major, as the tensors are laid out).
#[allow(clippy::too_many_arguments)]
pub fn decode_centernet(
    heatmap: &[f32],
    size: &[f32],
    offset: &[f32],
    n_classes: usize,
    width: usize,
    height: usize,
    image_w: f32,
    image_h: f32,
    cfg: &DecodeConfig,
) -> Vec<Detection> {
    let plane = width * height;
    assert_eq!(
        heatmap.len(),
        n_classes * plane,
        "decode_centernet: heatmap must hold {n_classes} x {height} x {width}"
    );
    assert_eq!((size.len(), offset.len()), (2 * plane, 2 * plane), "decode_centernet: size and offset are 2 x h x w");
    let mut peaks: Vec<(usize, usize, f32)> = Vec::new();
    for class in 0..n_classes {
        let logits = &heatmap[class * plane..(class + 1) * plane];
        for r in 0..height {
            for c in 0..width {
                let v = logits[r * width + c];
                // A peak equals the 3x3 maximum around it (max-pooling with padding 1).
                let is_peak = (r.saturating_sub(1)..(r + 2).min(height))
                    .all(|rr| (c.saturating_sub(1)..(c + 2).min(width)).all(|cc| logits[rr * width + cc] <= v));
                let score = sigmoid(v);
                if is_peak && score > cfg.score_threshold {
                    peaks.push((class, r * width + c, score));
                }
            }
        }
    }
    // Stable: equal scores keep class, then cell order.
    peaks.sort_by(|a, b| b.2.total_cmp(&a.2));
    peaks.truncate(cfg.max_detections);
    let s = OUTPUT_STRIDE as f32;
    peaks
        .into_iter()
        .filter_map(|(class, cell, score)| {
            let (r, c) = ((cell / width) as f32, (cell % width) as f32);
            let cx = (c + offset[cell]) * s;
            let cy = (r + offset[plane + cell]) * s;
            let (w, h) = (size[cell].max(0.0) * s, size[plane + cell].max(0.0) * s);
            let bbox = clip_corners([cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0], image_w, image_h)?;
            Some(Detection { class, bbox: bbox.map(f64::from), score: f64::from(score) })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn device() -> Device {
        Device::flex()
    }

    #[test]
    fn the_radius_is_the_tightest_of_cornernets_three_cases() {
        for (h, w) in [(10.0f32, 10.0f32), (4.0, 12.0), (30.0, 7.0)] {
            for o in [0.3f32, 0.7] {
                let r = gaussian_radius(h, w, o);
                assert!(r > 0.0 && r < h.min(w) / 2.0, "{r}");
                // The box moved by r on both axes, shrunk by 2r, grown by 2r: each keeps an
                // IoU of at least `o`, and the tightest is at `o`.
                let shifted = (h - r) * (w - r) / (2.0 * h * w - (h - r) * (w - r));
                let shrunk = (h - 2.0 * r) * (w - 2.0 * r) / (h * w);
                let grown = h * w / ((h + 2.0 * r) * (w + 2.0 * r));
                let least = shifted.min(shrunk).min(grown);
                assert!((least - o).abs() < 1e-4, "({h}, {w}) at {o}: r {r}, IoUs {shifted} {shrunk} {grown}");
            }
        }
    }

    #[test]
    fn targets_put_a_unit_peak_at_the_centre_cell_and_size_and_offset_there() {
        // A 24 x 16 px box centred at (42, 30): cell (10, 7), offset (0.5, 0.5), size 6 x 4 cells.
        let t = centernet_targets(40, 32, 2, &[[30.0, 22.0, 24.0, 16.0]], &[1]);
        let cell = 7 * 40 + 10;
        assert_eq!(t.objects, vec![(cell, [6.0, 4.0], [0.5, 0.5])]);
        assert_eq!(t.heatmap[32 * 40 + cell], 1.0);
        assert!(t.heatmap[..32 * 40].iter().all(|&v| v == 0.0), "class 0 stays empty");
        assert_eq!(t.heatmap.iter().filter(|&&v| v == 1.0).count(), 1);
        // The Gaussian falls off with distance from the peak, within the radius.
        let r = gaussian_radius(4.0, 6.0, MIN_OVERLAP).floor() as usize;
        assert!(r >= 1, "the test needs a radius of a cell at least");
        let v1 = t.heatmap[32 * 40 + cell + 1];
        assert!(v1 > 0.0 && v1 < 1.0);
        let sigma = (2 * r + 1) as f32 / 6.0;
        assert!((v1 - (-1.0 / (2.0 * sigma * sigma)).exp()).abs() < 1e-6);
        assert_eq!(t.heatmap[32 * 40 + cell + r + 1], 0.0, "nothing beyond the radius");
    }

    #[test]
    fn overlapping_gaussians_keep_the_maximum() {
        let a = centernet_targets(40, 32, 1, &[[30.0, 22.0, 24.0, 16.0]], &[0]);
        let b = centernet_targets(40, 32, 1, &[[38.0, 22.0, 24.0, 16.0]], &[0]);
        let both = centernet_targets(40, 32, 1, &[[30.0, 22.0, 24.0, 16.0], [38.0, 22.0, 24.0, 16.0]], &[0, 0]);
        for i in 0..both.heatmap.len() {
            assert_eq!(both.heatmap[i], a.heatmap[i].max(b.heatmap[i]));
        }
        assert_eq!(both.objects.len(), 2);
    }

    #[test]
    fn the_heatmap_loss_is_least_at_the_targets() {
        let dev = device();
        // 8 x 8 cells: a radius of 1 cell.
        let t = centernet_targets(16, 16, 1, &[[10.0, 10.0, 32.0, 32.0]], &[0]);
        let logit = |p: f32| (p / (1.0 - p)).ln();
        let loss_at = |f: &dyn Fn(f32) -> f32| -> f32 {
            let x: Vec<f32> = t.heatmap.iter().map(|&g| f(g)).collect();
            let x = Tensor::<4>::from_data(TensorData::new(x, [1, 1, 16, 16]), &dev);
            let g = Tensor::<4>::from_data(TensorData::new(t.heatmap.clone(), [1, 1, 16, 16]), &dev);
            penalty_reduced_focal_sum(x, g).into_scalar()
        };
        // Sure at the peak, sure of background elsewhere: near zero.
        let right = loss_at(&|g| if g == 1.0 { 12.0 } else { -12.0 });
        assert!(right < 1e-3, "{right}");
        // Unsure at the peak costs; a high score near the peak costs less than far from it.
        let unsure = loss_at(&|g| if g == 1.0 { 0.0 } else { -12.0 });
        assert!(unsure > 0.1);
        let near = loss_at(&|g| {
            if g == 1.0 {
                12.0
            } else if g > 0.0 {
                logit(0.5)
            } else {
                -12.0
            }
        });
        let far = {
            let mut x: Vec<f32> = t.heatmap.iter().map(|&g| if g == 1.0 { 12.0 } else { -12.0 }).collect();
            let n = t.heatmap.iter().filter(|&&g| g > 0.0 && g < 1.0).count();
            // The same number of cells at p = 0.5, but where the Gaussian is 0.
            let mut left = n;
            for (i, g) in t.heatmap.iter().enumerate() {
                if *g == 0.0 && left > 0 {
                    x[i] = logit(0.5);
                    left -= 1;
                }
            }
            let x = Tensor::<4>::from_data(TensorData::new(x, [1, 1, 16, 16]), &dev);
            let g = Tensor::<4>::from_data(TensorData::new(t.heatmap.clone(), [1, 1, 16, 16]), &dev);
            let v: f32 = penalty_reduced_focal_sum(x, g).into_scalar();
            assert!(n > 0);
            v
        };
        assert!(near < far, "near {near} far {far}");
    }

    #[test]
    fn size_and_offset_losses_are_zero_at_the_targets_and_l1_away_from_them() {
        let dev = device();
        let t = centernet_targets(8, 8, 1, &[[10.0, 10.0, 12.0, 8.0]], &[0]);
        let (cell, s, o) = t.objects[0];
        let map = |v: [f32; 2], shift: f32| {
            let mut d = vec![0.0f32; 2 * 64];
            d[cell] = v[0] + shift;
            d[64 + cell] = v[1] + shift;
            Tensor::<4>::from_data(TensorData::new(d, [1, 2, 8, 8]), &dev)
        };
        let out = |shift: f32| CenterNetOutput {
            heatmap: Tensor::zeros([1, 1, 8, 8], &dev),
            size: map(s, shift),
            offset: map(o, shift),
        };
        let (_, s0, o0) = centernet_loss(&out(0.0), std::slice::from_ref(&t), &dev);
        assert!(s0.into_scalar::<f32>().abs() < 1e-6 && o0.into_scalar::<f32>().abs() < 1e-6);
        let (_, s1, o1) = centernet_loss(&out(0.5), std::slice::from_ref(&t), &dev);
        assert!((s1.into_scalar::<f32>() - 0.5 * SIZE_WEIGHT).abs() < 1e-6);
        assert!((o1.into_scalar::<f32>() - 0.5 * OFFSET_WEIGHT).abs() < 1e-6);
    }

    #[test]
    fn decoding_reads_peaks_back_as_boxes() {
        let boxes = [[30.0f32, 22.0, 24.0, 16.0], [90.0, 60.0, 10.0, 14.0]];
        let t = centernet_targets(40, 32, 2, &boxes, &[1, 0]);
        let plane = 40 * 32;
        // Logits rise toward each centre: the cells around a peak score above the threshold
        // too, so only the max-pooling keeps them out.
        let heat: Vec<f32> = t.heatmap.iter().map(|&g| if g == 1.0 { 4.0 } else { -3.0 + 6.0 * g }).collect();
        let cfg = DecodeConfig::default();
        let above = heat.iter().filter(|&&v| sigmoid(v) > cfg.score_threshold).count();
        assert!(above > 2, "the test needs non-peak cells above the threshold");
        let (mut size, mut offset) = (vec![0.0f32; 2 * plane], vec![0.0f32; 2 * plane]);
        for &(cell, s, o) in &t.objects {
            size[cell] = s[0];
            size[plane + cell] = s[1];
            offset[cell] = o[0];
            offset[plane + cell] = o[1];
        }
        let dets = decode_centernet(&heat, &size, &offset, 2, 40, 32, 160.0, 128.0, &cfg);
        assert_eq!(dets.len(), 2, "{dets:?}");
        let found = |class: usize, b: [f32; 4]| {
            dets.iter().any(|d| d.class == class && d.bbox.iter().zip(b).all(|(x, y)| (x - f64::from(y)).abs() < 1e-3))
        };
        assert!(found(1, boxes[0]) && found(0, boxes[1]), "{dets:?}");
    }
}
