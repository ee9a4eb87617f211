//! The whole detector: backbone, FPN (P3 to P7) and the head `detector.head` names (FCOS,
//! ATSS, RetinaNet, CenterNet or Faster R-CNN; [`super::heads`]). `forward` returns the head's
//! outputs and the FPN feature maps (all levels, so the cache can keep the shallowest or
//! several), which are the same whatever the head. Faster R-CNN's second stage depends on the
//! training targets (its RoIs are sampled against them), so training calls
//! [`Detector::forward_train`].
//!
//! FCOS and ATSS share the field `head` (the FCOS head's layout, so the weights of a detector
//! trained before the other heads existed load unchanged); RetinaNet, CenterNet and Faster
//! R-CNN have a field each. The fields of the other heads are `None` and hold no weights.

use super::backbone::Backbone;
use super::centernet::CenterNetHead;
use super::faster_rcnn::FasterRcnnHead;
use super::fpn::Fpn;
use super::head::FcosHead;
use super::heads::{HeadOutputs, HeadPlan, HeadTargets};
use super::levels::{N_LEVELS, P3_STRIDE};
use super::retinanet::RetinaHead;
use crate::config::{DetectorConfig, DetectorHead};
use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};

/// ImageNet mean and standard deviation per channel (the normalisation MMDetection uses).
pub const IMAGENET_MEAN: [f32; 3] = [0.485, 0.456, 0.406];
/// ImageNet standard deviation per channel.
pub const IMAGENET_STD: [f32; 3] = [0.229, 0.224, 0.225];

/// The detector.
#[derive(Module, Debug)]
pub struct Detector {
    backbone: Backbone,
    fpn: Fpn,
    /// FCOS's and ATSS's head.
    head: Option<FcosHead>,
    /// RetinaNet's head.
    retina: Option<RetinaHead>,
    /// CenterNet's head.
    centernet: Option<CenterNetHead>,
    /// Faster R-CNN's RPN and box head.
    faster_rcnn: Option<FasterRcnnHead>,
}

/// What one forward pass gives.
#[derive(Debug, Clone)]
pub struct DetectorOutput {
    /// The head's outputs.
    pub head: HeadOutputs,
    /// P3 to P7, `[b, fpn_channels, h_l, w_l]`.
    pub features: Vec<Tensor<4>>,
}

/// Strides of P3 to P7.
pub fn strides() -> [usize; N_LEVELS] {
    std::array::from_fn(|l| P3_STRIDE << l)
}

impl Detector {
    /// A freshly initialised detector with `cfg.head` for `n_classes` classes.
    pub fn new(cfg: &DetectorConfig, n_classes: usize, device: &Device) -> Self {
        let c = cfg.backbone_channels;
        let (ch, convs, groups) = (cfg.fpn_channels, cfg.head_convs, cfg.group_norm_groups);
        // In this order: the initial weights are drawn backbone, FPN, head, so an FCOS
        // detector's are those of the builds before the other heads, seed for seed.
        let backbone = Backbone::new(c, device);
        let fpn = Fpn::new([c[2], c[3], c[4]], ch, device);
        let (mut head, mut retina, mut centernet, mut faster_rcnn) = (None, None, None, None);
        match cfg.head {
            DetectorHead::Fcos | DetectorHead::Atss => head = Some(FcosHead::new(ch, convs, groups, n_classes, device)),
            DetectorHead::Retinanet => {
                let anchors = super::anchors::AnchorSpec::retinanet().per_location();
                retina = Some(RetinaHead::new(ch, convs, groups, n_classes, anchors, device));
            }
            DetectorHead::Centernet => centernet = Some(CenterNetHead::new(ch, groups, n_classes, device)),
            DetectorHead::FasterRcnn => {
                let anchors = super::anchors::AnchorSpec::rpn().per_location();
                faster_rcnn = Some(FasterRcnnHead::new(ch, anchors, n_classes, device));
            }
        }
        Self { backbone, fpn, head, retina, centernet, faster_rcnn }
    }

    /// The forward pass of inference, `plan` the head's for the images' size.
    ///
    /// # Shapes
    /// images `[b, 3, h, w]` (normalised) -> the head's outputs, and P3..P7.
    pub fn forward(&self, images: Tensor<4>, plan: &HeadPlan) -> DetectorOutput {
        self.run(images, plan, None)
    }

    /// The forward pass of training: the same as [`Detector::forward`] for the one-stage heads;
    /// Faster R-CNN samples its anchors and RoIs against `targets` (one per image), drawing by
    /// `seed`.
    ///
    /// # Panics
    /// When a Faster R-CNN's `targets` are another head's (a caller bug).
    pub fn forward_train(
        &self,
        images: Tensor<4>,
        plan: &HeadPlan,
        targets: &[HeadTargets],
        seed: u64,
    ) -> DetectorOutput {
        self.run(images, plan, Some((targets, seed)))
    }

    fn run(&self, images: Tensor<4>, plan: &HeadPlan, train: Option<(&[HeadTargets], u64)>) -> DetectorOutput {
        let features = self.fpn.forward(self.backbone.forward(images));
        let head = if let Some(h) = &self.head {
            HeadOutputs::Dense(h.forward(&features, &strides()))
        } else if let Some(h) = &self.retina {
            HeadOutputs::Anchors(h.forward(&features))
        } else if let Some(h) = &self.centernet {
            HeadOutputs::Points(h.forward(features[0].clone()))
        } else if let Some(h) = &self.faster_rcnn {
            let train: Option<(Vec<_>, u64)> = train.map(|(t, seed)| {
                let own = t.iter().map(|t| match t {
                    HeadTargets::TwoStage(t) => t,
                    _ => panic!("Faster R-CNN trained on another head's targets"),
                });
                (own.collect(), seed)
            });
            let train = train.as_ref().map(|(t, seed)| (t.as_slice(), *seed));
            HeadOutputs::TwoStage(Box::new(h.forward(&features, plan.two_stage(), train)))
        } else {
            unreachable!("Detector::new always sets one head")
        };
        DetectorOutput { head, features }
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
