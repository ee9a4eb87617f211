//! The FCOS head, shared across levels: a classification tower and a box tower of 3x3 conv,
//! GroupNorm and ReLU; class logits from the first, box distances and centerness from the
//! second (torchvision's layout). Box distances are `softplus(x) * stride` pixels: normalised
//! by the stride as MMDetection's `norm_on_bbox`, but softplus rather than ReLU, so a branch
//! that starts negative still gets a gradient (with ReLU a dead branch kept the GIoU loss at 1).
//! The class bias starts at -log((1 - 0.01) / 0.01) (FCOS's prior).

use burn::module::{Module, Param};
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{GroupNorm, GroupNormConfig, PaddingConfig2d};
use burn::tensor::activation::{relu, softplus};
use burn::tensor::{Device, Tensor};

/// 3x3 conv, GroupNorm, ReLU.
#[derive(Module, Debug)]
pub struct ConvGnRelu {
    conv: Conv2d,
    norm: GroupNorm,
}

/// A 3x3 convolution with padding 1.
pub(super) fn conv3(c_in: usize, c_out: usize, device: &Device) -> Conv2d {
    Conv2dConfig::new([c_in, c_out], [3, 3]).with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1)).init(device)
}

impl ConvGnRelu {
    /// A layer of `channels` in and out, GroupNorm of `groups`.
    pub(super) fn new(channels: usize, groups: usize, device: &Device) -> Self {
        Self { conv: conv3(channels, channels, device), norm: GroupNormConfig::new(groups, channels).init(device) }
    }

    /// # Shapes
    /// `[b, c, h, w]` -> `[b, c, h, w]`
    pub(super) fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        relu(self.norm.forward(self.conv.forward(x)))
    }
}

/// A tower of `convs` [`ConvGnRelu`] layers of `channels`.
pub(super) fn tower(convs: usize, channels: usize, groups: usize, device: &Device) -> Vec<ConvGnRelu> {
    (0..convs).map(|_| ConvGnRelu::new(channels, groups, device)).collect()
}

/// `x` through every layer of `tower`, in order.
pub(super) fn run_tower(tower: &[ConvGnRelu], x: Tensor<4>) -> Tensor<4> {
    tower.iter().fold(x, |x, layer| layer.forward(x))
}

/// `conv` with every bias at `-ln((1 - p) / p)`: a sigmoid output that starts at probability
/// `p` (FCOS's and RetinaNet's 0.01, so that the many background locations do not swamp the
/// first steps).
pub(super) fn with_prior(mut conv: Conv2d, p: f32) -> Conv2d {
    let prior = -((1.0 - p) / p).ln();
    conv.bias = conv.bias.map(|b| Param::from_tensor(b.val().zeros_like() + prior));
    conv
}

/// The shared head.
#[derive(Module, Debug)]
pub struct FcosHead {
    cls_tower: Vec<ConvGnRelu>,
    box_tower: Vec<ConvGnRelu>,
    cls_logits: Conv2d,
    bbox_reg: Conv2d,
    centerness: Conv2d,
}

/// The head's outputs for all levels, locations concatenated (level 0 first, row-major).
#[derive(Debug, Clone)]
pub struct HeadOutput {
    /// Class logits `[b, n, classes]`.
    pub cls_logits: Tensor<3>,
    /// Distances (left, top, right, bottom) in pixels `[b, n, 4]`.
    pub ltrb: Tensor<3>,
    /// Centerness logits `[b, n]`.
    pub centerness: Tensor<2>,
}

impl FcosHead {
    /// A head for `channels`-wide levels with `convs` tower layers and `n_classes` classes.
    pub fn new(channels: usize, convs: usize, groups: usize, n_classes: usize, device: &Device) -> Self {
        let cls_logits = with_prior(conv3(channels, n_classes, device), 0.01);
        Self {
            cls_tower: tower(convs, channels, groups, device),
            box_tower: tower(convs, channels, groups, device),
            cls_logits,
            bbox_reg: conv3(channels, 4, device),
            centerness: conv3(channels, 1, device),
        }
    }

    /// # Shapes
    /// levels `[b, c, h_l, w_l]` with `strides` -> logits `[b, n, k]`, ltrb `[b, n, 4]`, centerness `[b, n]`
    pub fn forward(&self, levels: &[Tensor<4>], strides: &[usize]) -> HeadOutput {
        let (mut cls, mut reg, mut ctr) = (Vec::new(), Vec::new(), Vec::new());
        let flat = |x: Tensor<4>| {
            let [b, c, h, w] = x.dims();
            x.reshape([b, c, h * w]).swap_dims(1, 2) // [b, hw, c]
        };
        for (x, &stride) in levels.iter().zip(strides) {
            let c = run_tower(&self.cls_tower, x.clone());
            let r = run_tower(&self.box_tower, x.clone());
            cls.push(flat(self.cls_logits.forward(c)));
            reg.push(flat(softplus(self.bbox_reg.forward(r.clone()), 1.0) * stride as f32));
            let ct = flat(self.centerness.forward(r)); // [b, hw, 1]
            let [b, n, _] = ct.dims();
            ctr.push(ct.reshape([b, n]));
        }
        HeadOutput { cls_logits: Tensor::cat(cls, 1), ltrb: Tensor::cat(reg, 1), centerness: Tensor::cat(ctr, 1) }
    }
}
