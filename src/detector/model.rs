//! The whole FCOS-style detector: backbone, FPN (P3 to P7) and shared head. `forward` returns
//! the head's outputs and the FPN feature maps (all levels, so the cache can keep the
//! shallowest or several).

use super::backbone::Backbone;
use super::fpn::Fpn;
use super::head::{FcosHead, HeadOutput};
use super::levels::{N_LEVELS, P3_STRIDE};
use crate::config::DetectorConfig;
use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};

/// ImageNet mean and standard deviation per channel (the normalisation MMDetection uses).
pub const IMAGENET_MEAN: [f32; 3] = [0.485, 0.456, 0.406];
/// ImageNet standard deviation per channel.
pub const IMAGENET_STD: [f32; 3] = [0.229, 0.224, 0.225];

/// The detector.
#[derive(Module, Debug)]
pub struct Fcos {
    backbone: Backbone,
    fpn: Fpn,
    head: FcosHead,
}

/// What one forward pass gives.
#[derive(Debug, Clone)]
pub struct FcosOutput {
    /// Class logits, box distances and centerness for every location.
    pub head: HeadOutput,
    /// P3 to P7, `[b, fpn_channels, h_l, w_l]`.
    pub features: Vec<Tensor<4>>,
}

/// Strides of P3 to P7.
pub fn strides() -> [usize; N_LEVELS] {
    std::array::from_fn(|l| P3_STRIDE << l)
}

impl Fcos {
    /// A freshly initialised detector for `n_classes` classes.
    pub fn new(cfg: &DetectorConfig, n_classes: usize, device: &Device) -> Self {
        let c = cfg.backbone_channels;
        Self {
            backbone: Backbone::new(c, device),
            fpn: Fpn::new([c[2], c[3], c[4]], cfg.fpn_channels, device),
            head: FcosHead::new(cfg.fpn_channels, cfg.head_convs, cfg.group_norm_groups, n_classes, device),
        }
    }

    /// # Shapes
    /// images `[b, 3, h, w]` (normalised) -> head outputs over all locations, and P3..P7.
    pub fn forward(&self, images: Tensor<4>) -> FcosOutput {
        let features = self.fpn.forward(self.backbone.forward(images));
        let head = self.head.forward(&features, &strides());
        FcosOutput { head, features }
    }
}

/// Normalised `[b, 3, h, w]` tensor of RGB images of one size.
pub fn images_to_tensor(images: &[&image::RgbImage], device: &Device) -> Tensor<4> {
    let (w, h) = images.first().map_or((0, 0), |i| i.dimensions());
    let (w, h) = (w as usize, h as usize);
    let mut data = vec![0.0f32; images.len() * 3 * h * w];
    for (b, img) in images.iter().enumerate() {
        for (x, y, px) in img.enumerate_pixels() {
            for c in 0..3 {
                let v = px[c] as f32 / 255.0;
                data[((b * 3 + c) * h + y as usize) * w + x as usize] = (v - IMAGENET_MEAN[c]) / IMAGENET_STD[c];
            }
        }
    }
    Tensor::from_data(TensorData::new(data, [images.len(), 3, h, w]), device)
}
