//! One interface over the five heads (`detector.head`): what the model's forward pass gives for
//! each, their training targets, their losses and their decoding, for an image size and a
//! class count fixed by the dataset ([`HeadPlan`]).
//!
//! | head | reads | per location | targets | losses (logged columns) |
//! |---|---|---|---|---|
//! | `fcos` | P3-P7 | classes, ltrb, centerness | [`assign_targets`] | focal, GIoU, centerness BCE (`cls`, `bbox`, `centerness`) |
//! | `atss` | P3-P7 | the same | [`assign_atss`] | focal, GIoU weighted by centerness targets, centerness BCE |
//! | `retinanet` | P3-P7 | 9 anchors x (classes, offsets) | [`assign_retinanet`] | focal, L1 (`cls`, `bbox`) |
//! | `centernet` | P3 at stride 4 | heatmap, size, offset | [`centernet_targets`] | penalty-reduced focal, L1, L1 (`heatmap`, `size`, `offset`) |
//! | `faster-rcnn` | P3-P7 (RPN), P3-P6 (RoIs) | 3 anchors x (objectness, offsets); per RoI classes + background, offsets per class | [`faster_rcnn_targets`], then RoIs sampled in the forward pass | BCE, L1, cross-entropy, L1 (`rpn_cls`, `rpn_bbox`, `cls`, `bbox`) |

use super::anchors::{Anchors, size_scale};
use super::atss::{ATSS_TOP_K, assign_atss};
use super::centernet::{CenterNetOutput, CenterNetTargets, centernet_loss, centernet_targets, decode_centernet};
use super::decode::{DecodeConfig, decode};
use super::faster_rcnn::{
    FasterRcnnOutput, FasterRcnnPlan, FasterRcnnTargets, decode_faster_rcnn, faster_rcnn_loss, faster_rcnn_targets,
    rpn_anchors,
};
use super::head::HeadOutput;
use super::levels::{LevelSpec, level_specs, n_locations, with_range_scale};
use super::loss::{BoxLossWeighting, fcos_loss};
use super::retinanet::{
    RetinaOutput, RetinaTargets, assign_retinanet, decode_retinanet, retinanet_anchors, retinanet_loss,
};
use super::targets::{FcosTargets, assign_targets};
use crate::config::{DetectorConfig, DetectorHead};
use crate::metrics::Detection;
use burn::tensor::{Device, Tensor};

/// A head's outputs for a batch.
#[derive(Debug, Clone)]
pub enum HeadOutputs {
    /// FCOS and ATSS: classes, distances and centerness per location.
    Dense(HeadOutput),
    /// RetinaNet: classes and offsets per anchor.
    Anchors(RetinaOutput),
    /// CenterNet: the stride-4 maps.
    Points(CenterNetOutput),
    /// Faster R-CNN: the RPN's outputs and the box head's on the RoIs (boxed: the largest).
    TwoStage(Box<FasterRcnnOutput>),
}

/// One image's training targets.
#[derive(Debug, Clone, PartialEq)]
pub enum HeadTargets {
    /// FCOS and ATSS.
    Dense(FcosTargets),
    /// RetinaNet.
    Anchors(RetinaTargets),
    /// CenterNet.
    Points(CenterNetTargets),
    /// Faster R-CNN: the RPN's targets and the boxes the RoIs are assigned to.
    TwoStage(FasterRcnnTargets),
}

/// A batch's losses: the sum to back-propagate and the parts [`HeadPlan::loss_names`] names.
#[derive(Debug, Clone)]
pub struct DetectorLoss {
    /// The sum of the parts.
    pub total: Tensor<1>,
    /// The parts, in [`HeadPlan::loss_names`]'s order.
    pub parts: Vec<Tensor<1>>,
}

/// Everything a head needs that depends on the image size and the classes, computed once.
#[derive(Debug, Clone)]
pub struct HeadPlan {
    /// The head.
    pub head: DetectorHead,
    /// P3 to P7 for the image, with the regression ranges FCOS assigns by.
    pub levels: Vec<LevelSpec>,
    /// RetinaNet's anchors, or Faster R-CNN's RPN anchors (empty for the other heads).
    pub anchors: Anchors,
    /// Classes.
    pub n_classes: usize,
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// Anchor sizes against MMDetection's 800-pixel setting.
    pub size_scale: f32,
    /// Faster R-CNN's proposals per image at test.
    pub test_proposals: usize,
    focal_alpha: f32,
    focal_gamma: f32,
    center_radius: f32,
    box_weighting: BoxLossWeighting,
}

impl HeadPlan {
    /// The plan of `d.head` for `width x height` images of `n_classes` classes.
    pub fn new(d: &DetectorConfig, width: usize, height: usize, n_classes: usize) -> Self {
        let range = d.regression_range_scale as f32;
        let levels = with_range_scale(level_specs(width, height), range);
        let size_scale = size_scale(width, height, range);
        let anchors = match d.head {
            DetectorHead::Retinanet => retinanet_anchors(&levels, size_scale),
            DetectorHead::FasterRcnn => rpn_anchors(&levels, size_scale),
            _ => Anchors { per_location: 0, boxes: Vec::new(), level: Vec::new() },
        };
        Self {
            head: d.head,
            levels,
            anchors,
            n_classes,
            width,
            height,
            size_scale,
            test_proposals: d.test_proposals,
            focal_alpha: d.focal_alpha as f32,
            focal_gamma: d.focal_gamma as f32,
            center_radius: d.center_sampling_radius as f32,
            box_weighting: d.box_loss_weighting,
        }
    }

    /// The logged names of the loss parts.
    pub fn loss_names(&self) -> &'static [&'static str] {
        match self.head {
            DetectorHead::Fcos | DetectorHead::Atss => &["cls", "bbox", "centerness"],
            DetectorHead::Retinanet => &["cls", "bbox"],
            DetectorHead::Centernet => &["heatmap", "size", "offset"],
            DetectorHead::FasterRcnn => &["rpn_cls", "rpn_bbox", "cls", "bbox"],
        }
    }

    /// CenterNet's output map, (width, height) in cells: P3's doubled.
    pub fn point_map(&self) -> (usize, usize) {
        (self.levels[0].width * 2, self.levels[0].height * 2)
    }

    /// One image's targets for `boxes` (`[x, y, w, h]` pixels) of `classes`.
    pub fn targets(&self, boxes: &[[f32; 4]], classes: &[usize]) -> HeadTargets {
        match self.head {
            DetectorHead::Fcos => HeadTargets::Dense(assign_targets(&self.levels, boxes, classes, self.center_radius)),
            DetectorHead::Atss => {
                HeadTargets::Dense(assign_atss(&self.levels, boxes, classes, self.size_scale, ATSS_TOP_K))
            }
            DetectorHead::Retinanet => HeadTargets::Anchors(assign_retinanet(&self.anchors, boxes, classes)),
            DetectorHead::Centernet => {
                let (w, h) = self.point_map();
                HeadTargets::Points(centernet_targets(w, h, self.n_classes, boxes, classes))
            }
            DetectorHead::FasterRcnn => HeadTargets::TwoStage(faster_rcnn_targets(&self.anchors, boxes, classes)),
        }
    }

    /// What Faster R-CNN's forward pass needs of the plan.
    pub fn two_stage(&self) -> FasterRcnnPlan<'_> {
        FasterRcnnPlan {
            anchors: &self.anchors,
            levels: &self.levels,
            size_scale: self.size_scale,
            width: self.width as f32,
            height: self.height as f32,
            test_proposals: self.test_proposals,
        }
    }

    /// The batch's losses.
    ///
    /// # Panics
    /// When the outputs or targets are another head's (a caller bug).
    pub fn loss(&self, out: &HeadOutputs, targets: &[HeadTargets], device: &Device) -> DetectorLoss {
        let (a, g) = (self.focal_alpha, self.focal_gamma);
        // Each image's targets as the outputs' head made them (borrowed, not copied per batch).
        fn all<'a, T>(targets: &'a [HeadTargets], pick: fn(&'a HeadTargets) -> Option<&'a T>) -> Vec<&'a T> {
            targets.iter().map(|t| pick(t).expect("the outputs' and the targets' heads differ")).collect()
        }
        let parts = match out {
            HeadOutputs::Dense(o) => {
                let t = all(targets, |t| if let HeadTargets::Dense(t) = t { Some(t) } else { None });
                // ATSS weighs the GIoU loss by the centerness targets, as MMDetection's ATSSHead.
                let weighting =
                    if self.head == DetectorHead::Atss { BoxLossWeighting::Centerness } else { self.box_weighting };
                let l = fcos_loss(o, &t, a, g, weighting, device);
                vec![l.cls, l.bbox, l.centerness]
            }
            HeadOutputs::Anchors(o) => {
                let t = all(targets, |t| if let HeadTargets::Anchors(t) = t { Some(t) } else { None });
                let (cls, bbox) = retinanet_loss(o, &t, a, g, device);
                vec![cls, bbox]
            }
            HeadOutputs::Points(o) => {
                let t = all(targets, |t| if let HeadTargets::Points(t) = t { Some(t) } else { None });
                let (heat, size, offset) = centernet_loss(o, &t, device);
                vec![heat, size, offset]
            }
            HeadOutputs::TwoStage(o) => {
                let t = all(targets, |t| if let HeadTargets::TwoStage(t) = t { Some(t) } else { None });
                faster_rcnn_loss(o, &t, device).into()
            }
        };
        let total = parts.iter().skip(1).fold(parts[0].clone(), |acc, p| acc + p.clone());
        DetectorLoss { total, parts }
    }

    /// The detections of every image of a batch's outputs, best first.
    pub fn decode(&self, out: HeadOutputs, cfg: &DecodeConfig) -> Vec<Vec<Detection>> {
        let read = |t: burn::tensor::TensorData| t.try_to_vec::<f32>().expect("float tensor data");
        let (w, h) = (self.width as f32, self.height as f32);
        let k = self.n_classes;
        match out {
            HeadOutputs::Dense(o) => {
                let b = o.cls_logits.dims()[0];
                let n = n_locations(&self.levels);
                let (cls, ltrb, ctr) =
                    (read(o.cls_logits.into_data()), read(o.ltrb.into_data()), read(o.centerness.into_data()));
                (0..b)
                    .map(|i| {
                        decode(
                            &self.levels,
                            &cls[i * n * k..(i + 1) * n * k],
                            &ltrb[i * n * 4..(i + 1) * n * 4],
                            &ctr[i * n..(i + 1) * n],
                            k,
                            w,
                            h,
                            cfg,
                        )
                    })
                    .collect()
            }
            HeadOutputs::Anchors(o) => {
                let b = o.cls_logits.dims()[0];
                let n = self.anchors.boxes.len();
                let (cls, deltas) = (read(o.cls_logits.into_data()), read(o.deltas.into_data()));
                (0..b)
                    .map(|i| {
                        decode_retinanet(
                            &self.anchors,
                            self.levels.len(),
                            &cls[i * n * k..(i + 1) * n * k],
                            &deltas[i * n * 4..(i + 1) * n * 4],
                            k,
                            w,
                            h,
                            cfg,
                        )
                    })
                    .collect()
            }
            HeadOutputs::Points(o) => {
                let [b, _, mh, mw] = o.heatmap.dims();
                let plane = mh * mw;
                let (heat, size, offset) =
                    (read(o.heatmap.into_data()), read(o.size.into_data()), read(o.offset.into_data()));
                (0..b)
                    .map(|i| {
                        decode_centernet(
                            &heat[i * k * plane..(i + 1) * k * plane],
                            &size[i * 2 * plane..(i + 1) * 2 * plane],
                            &offset[i * 2 * plane..(i + 1) * 2 * plane],
                            k,
                            mw,
                            mh,
                            w,
                            h,
                            cfg,
                        )
                    })
                    .collect()
            }
            HeadOutputs::TwoStage(o) => {
                let o = *o;
                let (logits, deltas) = (read(o.roi_logits.into_data()), read(o.roi_deltas.into_data()));
                let mut start = 0;
                o.rois
                    .iter()
                    .map(|rois| {
                        let (a, z) = (start, start + rois.len());
                        start = z;
                        decode_faster_rcnn(
                            rois,
                            &logits[a * (k + 1)..z * (k + 1)],
                            &deltas[a * 4 * k..z * 4 * k],
                            k,
                            w,
                            h,
                            cfg,
                        )
                    })
                    .collect()
            }
        }
    }
}
