//! The detector (Section III-A: the frozen base model whose shallowest FPN features and boxes
//! the policy sees), in burn: backbone, FPN P3 to P7, and one of five heads (`detector.head`:
//! FCOS, ATSS, RetinaNet, CenterNet, Faster R-CNN; [`heads`]) with their targets, losses and
//! decoding; training.

pub mod anchors;
pub mod atss;
pub mod backbone;
pub mod centernet;
pub mod decode;
pub mod ema;
pub mod faster_rcnn;
pub mod fpn;
pub mod head;
pub mod heads;
pub mod levels;
pub mod loss;
pub mod model;
pub mod nms;
pub mod retinanet;
mod stage;
pub mod targets;
pub mod train;
pub mod trained;

pub use stage::{DetectorOutcome, detector_stage};

use crate::config::DetectorConfig;
use crate::metrics::Detection;
use burn::tensor::{Device, Tensor};
use decode::DecodeConfig;
use heads::HeadPlan;
use model::{Detector, images_to_tensor};

/// The decoding settings of a detector config.
pub fn decode_config(cfg: &DetectorConfig) -> DecodeConfig {
    DecodeConfig {
        score_threshold: cfg.score_threshold as f32,
        top_k_per_level: cfg.top_k_per_level,
        nms_iou: cfg.nms_iou,
        max_detections: cfg.max_detections,
    }
}

/// Detections of a batch of same-size images and their FPN features (P3 to P7).
pub struct Detections {
    /// Per image, descending score.
    pub boxes: Vec<Vec<Detection>>,
    /// P3 to P7, `[b, fpn_channels, h_l, w_l]`.
    pub features: Vec<Tensor<4>>,
}

/// Runs `model` (in eval mode, on a plain device) on `images` and decodes its boxes by `plan`
/// (the model's head, for the images' size).
pub fn detect(
    model: &Detector,
    images: &[&image::RgbImage],
    plan: &HeadPlan,
    cfg: &DecodeConfig,
    device: &Device,
) -> Detections {
    if images.is_empty() {
        return Detections { boxes: Vec::new(), features: Vec::new() };
    }
    let out = model.forward(images_to_tensor(images, device), plan);
    Detections { boxes: plan.decode(out.head, cfg), features: out.features }
}
