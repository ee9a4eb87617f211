//! The FCOS-style detector (Section III-A: the frozen base model whose shallowest FPN features
//! and boxes the policy sees), in burn: backbone, FPN P3 to P7, shared head, FCOS targets and
//! losses, decoding with class-wise NMS, training.

pub mod backbone;
pub mod decode;
pub mod ema;
pub mod fpn;
pub mod head;
pub mod levels;
pub mod loss;
pub mod model;
pub mod nms;
mod stage;
pub mod targets;
pub mod train;
pub mod trained;

pub use stage::{DetectorOutcome, detector_stage};

use crate::config::DetectorConfig;
use crate::metrics::Detection;
use burn::tensor::{Device, Tensor};
use decode::{DecodeConfig, decode};
use levels::LevelSpec;
use model::{Fcos, images_to_tensor};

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

/// Runs `model` (in eval mode, on a plain device) on `images` and decodes its boxes.
pub fn detect(
    model: &Fcos,
    images: &[&image::RgbImage],
    levels: &[LevelSpec],
    n_classes: usize,
    cfg: &DecodeConfig,
    device: &Device,
) -> Detections {
    let Some(first) = images.first() else {
        return Detections { boxes: Vec::new(), features: Vec::new() };
    };
    let (w, h) = first.dimensions();
    let out = model.forward(images_to_tensor(images, device));
    let n = levels::n_locations(levels);
    let read = |t: burn::tensor::TensorData| t.try_to_vec::<f32>().expect("float tensor data");
    let cls = read(out.head.cls_logits.into_data());
    let ltrb = read(out.head.ltrb.into_data());
    let ctr = read(out.head.centerness.into_data());
    let boxes = (0..images.len())
        .map(|b| {
            decode(
                levels,
                &cls[b * n * n_classes..(b + 1) * n * n_classes],
                &ltrb[b * n * 4..(b + 1) * n * 4],
                &ctr[b * n..(b + 1) * n],
                n_classes,
                w as f32,
                h as f32,
                cfg,
            )
        })
        .collect();
    Detections { boxes, features: out.features }
}
