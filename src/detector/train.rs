//! Training the detector (`aod train --stage detector`) on the training scenarios only, and
//! its evaluation on the test scenarios: mAP@0.5 overall, per class, per distance and per
//! latitude, and how much the per-image mAP varies across a scenario's views.
//!
//! The loop reads top to bottom: shuffle the training images (seeded per epoch, so a resumed
//! run draws the same batches), augment (horizontal flip, photometric jitter), assign FCOS
//! targets, forward, loss, backward, Adam step, and the weights' moving average when
//! `ema_decay` is on; checkpoint and log after every epoch.

use super::ema::WeightEma;
use super::heads::HeadPlan;
use super::model::{Detector, images_to_tensor};
use super::{decode_config, detect};
use crate::config::ExperimentConfig;
use crate::dataset::{Dataset, ImageEntry};
use crate::grid::CameraState;
use crate::metrics::{Detection, GtBox, IOU_50, ImageBoxes, image_map50, voc_map};
use crate::seeds::{DETECTOR_EPOCH, DETECTOR_SAMPLING, mix_seed};
use crate::training::{
    Cell, MetricsLog, ResumeRules, check_finite, clear_checkpoint_marker, clear_finished_marker, load_module,
    load_optimizer, save_module_atomic, save_optimizer_atomic,
};
use anyhow::{Context, Result, bail};
use burn::module::Module;
use burn::optim::decay::WeightDecayConfig;
use burn::optim::grad_clipping::GradientClippingConfig;
use burn::optim::{AdamConfig, GradientsParams};
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

pub use crate::artifacts::DetectorFiles;

/// Progress saved with every checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Epochs finished.
    pub epochs_done: usize,
    /// Optimizer steps taken.
    pub steps: usize,
    /// Mean loss of the last finished epoch.
    pub last_epoch_loss: f64,
    /// Updates folded into the weights' moving average (0 without one).
    #[serde(default)]
    pub ema_updates: usize,
}

/// One training image in memory with its ground truth.
#[derive(Clone)]
struct Sample {
    image: image::RgbImage,
    boxes: Vec<[f32; 4]>,
    classes: Vec<usize>,
}

/// The ground truth of an image as metric boxes.
pub fn gt_boxes(entry: &ImageEntry) -> Vec<GtBox> {
    entry.objects.iter().map(|o| GtBox { class: o.class, bbox: o.bbox.map(f64::from), crowd: false }).collect()
}

/// Flips an image and its boxes left to right.
fn hflip(s: &Sample) -> Sample {
    let w = s.image.width() as f32;
    Sample {
        image: image::imageops::flip_horizontal(&s.image),
        boxes: s.boxes.iter().map(|b| [w - b[0] - b[2], b[1], b[2], b[3]]).collect(),
        classes: s.classes.clone(),
    }
}

/// Zooms by a random factor in [1 / (1 + amount), 1 + amount] about a random point: the
/// scaled image is cropped or padded (with its mean colour) back to the original size; boxes
/// follow, clipped, and a box left with under 40% of its area (or under 2 px) is dropped.
fn scale_jitter(s: &Sample, amount: f32, rng: &mut StdRng) -> Sample {
    if amount <= 0.0 {
        return s.clone();
    }
    let (w, h) = s.image.dimensions();
    let scale = rng.random_range(1.0 / (1.0 + amount)..1.0 + amount);
    let (nw, nh) = (((w as f32 * scale).round() as u32).max(1), ((h as f32 * scale).round() as u32).max(1));
    let resized = image::imageops::resize(&s.image, nw, nh, image::imageops::FilterType::Triangle);
    let offset = |n: u32, size: u32, rng: &mut StdRng| -> i64 {
        if n >= size { -(rng.random_range(0..=n - size) as i64) } else { rng.random_range(0..=size - n) as i64 }
    };
    let (ox, oy) = (offset(nw, w, rng), offset(nh, h, rng));
    let n = (w * h) as f32;
    let mean = s.image.pixels().fold([0.0f32; 3], |a, p| [a[0] + p[0] as f32, a[1] + p[1] as f32, a[2] + p[2] as f32]);
    let fill = image::Rgb(mean.map(|v| (v / n).round() as u8));
    let mut image = image::RgbImage::from_pixel(w, h, fill);
    image::imageops::overlay(&mut image, &resized, ox, oy);
    let (mut boxes, mut classes) = (Vec::new(), Vec::new());
    for (b, &c) in s.boxes.iter().zip(&s.classes) {
        let x0 = b[0] * scale + ox as f32;
        let y0 = b[1] * scale + oy as f32;
        let (x1, y1) = (x0 + b[2] * scale, y0 + b[3] * scale);
        let (cx0, cy0, cx1, cy1) = (x0.max(0.0), y0.max(0.0), x1.min(w as f32), y1.min(h as f32));
        let (cw, ch) = (cx1 - cx0, cy1 - cy0);
        if cw >= 2.0 && ch >= 2.0 && cw * ch >= 0.4 * (x1 - x0) * (y1 - y0) {
            boxes.push([cx0, cy0, cw, ch]);
            classes.push(c);
        }
    }
    Sample { image, boxes, classes }
}

/// The learning rate at optimizer step `step` of `total`: linear warm-up, then a cosine from
/// `base` down to `base * final_fraction`.
pub fn learning_rate_at(step: usize, total: usize, base: f64, warmup: usize, final_fraction: f64) -> f64 {
    let warm = if warmup == 0 { 1.0 } else { ((step + 1) as f64 / warmup as f64).min(1.0) };
    let progress = (step as f64 / total.max(1) as f64).min(1.0);
    let cosine = 0.5 * (1.0 + (std::f64::consts::PI * progress).cos());
    base * warm * (final_fraction + (1.0 - final_fraction) * cosine)
}

/// Permutes the colour channels by one of the five non-identity orders, at random.
fn shuffle_channels(img: &mut image::RgbImage, rng: &mut StdRng) {
    const ORDERS: [[usize; 3]; 5] = [[0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]];
    let o = ORDERS[rng.random_range(0..ORDERS.len())];
    for p in img.pixels_mut() {
        let c = p.0;
        p.0 = [c[o[0]], c[o[1]], c[o[2]]];
    }
}

/// Random brightness, contrast and saturation, each by a factor in [1 - a, 1 + a].
fn photometric(img: &mut image::RgbImage, amplitude: f32, rng: &mut StdRng) {
    if amplitude <= 0.0 {
        return;
    }
    let mut f = || rng.random_range(1.0 - amplitude..1.0 + amplitude);
    let (brightness, contrast, saturation) = (f(), f(), f());
    let mean: f32 = img.pixels().map(|p| (p[0] as f32 + p[1] as f32 + p[2] as f32) / 3.0).sum::<f32>()
        / (img.width() * img.height()).max(1) as f32;
    for p in img.pixels_mut() {
        let grey = (p[0] as f32 + p[1] as f32 + p[2] as f32) / 3.0;
        for c in 0..3 {
            let v = grey + (p[c] as f32 - grey) * saturation;
            let v = (mean + (v - mean) * contrast) * brightness;
            p[c] = v.round().clamp(0.0, 255.0) as u8;
        }
    }
}

/// Loads every image of `scenarios` (in dataset order) into memory.
fn load_samples(ds: &Dataset, split: &[String]) -> Result<Vec<(CameraState, String, Sample)>> {
    let entries: Vec<(&crate::dataset::Scenario, &ImageEntry)> = ds
        .scenarios
        .iter()
        .filter(|s| split.contains(&s.name))
        .flat_map(|s| s.images.iter().map(move |e| (s, e)))
        .collect();
    entries
        .par_iter()
        .map(|(sc, e)| {
            let image = ds
                .read_image(sc, e.camera)
                .with_context(|| format!("state {} outside the grid", e.camera))?
                .with_context(|| format!("reading {}", e.file_name))?;
            let boxes = e.objects.iter().map(|o| o.bbox).collect();
            let classes = e.objects.iter().map(|o| o.class).collect();
            Ok((e.camera, sc.name.clone(), Sample { image, boxes, classes }))
        })
        .collect()
}

/// What training reports at the end.
#[derive(Debug, Clone, Serialize)]
pub struct TrainReport {
    /// Epochs done, by this call and those it resumed.
    pub epochs_trained: usize,
    /// Mean loss of the last epoch.
    pub final_loss: f64,
    /// Seconds spent training in this call.
    pub seconds: f64,
    /// Training images per second in this call (0 when it had no epoch left to train).
    pub images_per_s: f64,
}

/// What a resumed detector run's config may change ([`ExperimentConfig::check_resume`]): the
/// other stages' sections, where the run folder is, and the decode settings, which apply after
/// training (the test figures are computed afresh). `detector.epochs` may grow to train longer;
/// NOTE: the learning-rate schedule spans the new total, so the epochs before the checkpoint
/// followed the shorter one, and the weights are not those of an uninterrupted longer run. The
/// backend is compared too: another backend's arithmetic differs in the last bits.
pub const DETECTOR_RESUME: ResumeRules = ResumeRules {
    free: &[
        "name",
        "runs_dir",
        "cache",
        "heldout",
        "environment",
        "policy",
        "bc",
        "dqn",
        "dccl",
        "ablate",
        "detector.score_threshold",
        "detector.top_k_per_level",
        "detector.nms_iou",
        "detector.max_detections",
        "detector.test_proposals",
    ],
    may_grow: &["detector.epochs"],
};

/// [`DETECTOR_RESUME`] for a held-out fold's detector: `heldout.folds` decides which
/// scenarios the fold trains on, so it must not change.
pub const FOLD_RESUME: ResumeRules = ResumeRules {
    free: &[
        "name",
        "runs_dir",
        "cache",
        "environment",
        "policy",
        "bc",
        "dqn",
        "dccl",
        "ablate",
        "detector.score_threshold",
        "detector.top_k_per_level",
        "detector.nms_iou",
        "detector.max_detections",
        "detector.test_proposals",
    ],
    may_grow: &["detector.epochs"],
};

/// Trains the detector described by `cfg.detector` on `ds`'s training scenarios into `files`,
/// continuing from the last checkpoint when `resume` gives the rules the current config must
/// meet against the checkpoint's. `max_steps` stops early (tests).
pub fn train_detector(
    cfg: &ExperimentConfig,
    ds: &Dataset,
    files: &DetectorFiles,
    resume: Option<&ResumeRules>,
    max_steps: Option<usize>,
    quiet: bool,
) -> Result<(Detector, TrainReport)> {
    let d = &cfg.detector;
    let resume = match resume {
        // Checked before anything is written: a refused resume leaves the folder as it was.
        Some(rules) if files.state().exists() => {
            cfg.check_resume(&files.dir, rules)?;
            true
        }
        _ => false,
    };
    clear_finished_marker(&files.metrics())?; // a killed run must not look finished
    if !resume {
        clear_checkpoint_marker(&files.state())?; // nor leave an earlier run's checkpoint to resume
    }
    std::fs::create_dir_all(&files.dir).with_context(|| format!("creating {}", files.dir.display()))?;
    let device = crate::backend::training_device(d.backend, cfg.seed);
    let n_classes = ds.categories.len();
    let plan = HeadPlan::new(d, ds.width as usize, ds.height as usize, n_classes);

    let mut model = Detector::new(d, n_classes, &device);
    let mut adam = AdamConfig::new().with_weight_decay(Some(WeightDecayConfig::new(d.weight_decay as f32)));
    if d.grad_clip_norm > 0.0 {
        adam = adam.with_grad_clipping(Some(GradientClippingConfig::Norm(d.grad_clip_norm as f32)));
    }
    let mut optim = adam.init();
    let mut ema = (d.ema_decay > 0.0).then(|| WeightEma::new(d.ema_decay));
    let mut state = TrainState { epochs_done: 0, steps: 0, last_epoch_loss: f64::NAN, ema_updates: 0 };
    // The loss parts are the head's (FCOS's: cls, bbox, centerness).
    let log_header: Vec<&str> =
        ["epoch", "step", "loss"].into_iter().chain(plan.loss_names().iter().copied()).chain(["seconds"]).collect();
    let mut log = if resume {
        state = crate::fsutil::read_json_file(&files.state())?;
        if let Some(ema) = &mut ema {
            if !files.live_weights().exists() {
                bail!(
                    "cannot resume {} with `detector.ema_decay` on: {} is missing (the checkpoint was made without \
                     the moving average); train from the start",
                    files.dir.display(),
                    files.live_weights().display()
                );
            }
            let average = load_module(model.clone(), &files.weights())?;
            ema.resume(&average.valid(), state.ema_updates);
            model = load_module(model, &files.live_weights())?;
        } else {
            model = load_module(model, &files.weights())?;
        }
        optim = load_optimizer(optim, &files.optimizer())?;
        // Rows a killed run logged after this checkpoint are dropped.
        MetricsLog::resume(&files.log(), &log_header, "step", state.steps)?
    } else {
        MetricsLog::create(&files.log(), &log_header, "step")?
    };
    crate::fsutil::write_json_atomic(&files.config(), cfg)?;

    let samples = load_samples(ds, &ds.split.train)?;
    if samples.is_empty() {
        bail!("the training split of {} has no images", ds.root.display());
    }
    let steps_per_epoch = samples.len().div_ceil(d.batch_size);
    let total = (d.epochs.saturating_sub(state.epochs_done) * steps_per_epoch).min(max_steps.unwrap_or(usize::MAX));
    let pb = crate::progress::bar(total as u64, "detector", quiet);
    let start = std::time::Instant::now();
    // A finished run that is resumed trains nothing and reports its last epoch's loss.
    let (mut trained, mut taken, mut last_loss) = (0usize, 0usize, state.last_epoch_loss);
    'epochs: for epoch in state.epochs_done..d.epochs {
        // Seeded per epoch: a resumed run draws the same batches and augmentations.
        let mut rng = StdRng::seed_from_u64(mix_seed(&[cfg.seed, DETECTOR_EPOCH, epoch as u64]));
        let mut order: Vec<usize> = (0..samples.len()).collect();
        order.shuffle(&mut rng);
        let (mut sum, mut count) = (0.0f64, 0usize);
        for batch in order.chunks(d.batch_size) {
            if taken >= total {
                last_loss = sum / count.max(1) as f64;
                break 'epochs;
            }
            // Augment, then assign targets on the augmented boxes.
            let augmented: Vec<Sample> = batch
                .iter()
                .map(|&i| {
                    let s = &samples[i].2;
                    let flipped = if rng.random_bool(d.hflip_probability) { hflip(s) } else { s.clone() };
                    let mut a = scale_jitter(&flipped, d.scale_jitter as f32, &mut rng);
                    photometric(&mut a.image, d.photometric_jitter as f32, &mut rng);
                    if rng.random_bool(d.channel_shuffle_probability) {
                        shuffle_channels(&mut a.image, &mut rng);
                    }
                    a
                })
                .collect();
            let targets: Vec<_> = augmented.iter().map(|a| plan.targets(&a.boxes, &a.classes)).collect();
            let images: Vec<&image::RgbImage> = augmented.iter().map(|a| &a.image).collect();
            // Faster R-CNN's sampling: drawn per step, so a resumed run draws the same.
            let sampling = mix_seed(&[cfg.seed, DETECTOR_SAMPLING, (state.steps + count) as u64]);
            let out = model.forward_train(images_to_tensor(&images, &device), &plan, &targets, sampling);
            let loss = plan.loss(&out.head, &targets, &device);
            // The total first, then the head's parts.
            let parts: Vec<f32> =
                std::iter::once(&loss.total).chain(&loss.parts).map(|t| t.clone().into_scalar()).collect();
            check_finite(parts[0], |loss| {
                format!(
                    "the loss became {loss} at epoch {epoch}, step {}; the last good checkpoint (after {} epochs) is kept in {}",
                    state.steps + count,
                    state.epochs_done,
                    files.dir.display()
                )
            })?;
            let grads = GradientsParams::from_grads(loss.total.backward(), &model);
            let lr = learning_rate_at(
                state.steps + count,
                d.epochs * steps_per_epoch,
                d.learning_rate,
                d.warmup_steps,
                d.final_lr_fraction,
            );
            model = optim.step(lr, model, grads);
            if let Some(ema) = &mut ema {
                ema.update(&model.valid());
            }
            taken += 1;
            sum += parts[0] as f64;
            count += 1;
            let step = state.steps + count;
            let seconds = Cell::fixed(start.elapsed().as_secs_f64(), 1);
            let row: Vec<Cell> = [epoch.into(), step.into()]
                .into_iter()
                .chain(parts.iter().map(|&p| p.into()))
                .chain([seconds])
                .collect();
            log.row(&row)?;
            pb.set_message(format!("loss {:.3}", sum / count as f64));
            pb.inc(1);
            trained += batch.len();
        }
        last_loss = sum / count.max(1) as f64;
        // Checkpoint: weights (the live ones too with a moving average), optimizer, then the
        // state that says they are complete.
        if let Some(ema) = &ema {
            save_module_atomic(model.clone(), &files.live_weights())?;
            save_module_atomic(ema.apply(model.valid()), &files.weights())?;
        } else {
            save_module_atomic(model.clone(), &files.weights())?;
        }
        save_optimizer_atomic(&optim, &files.optimizer())?;
        state = TrainState {
            epochs_done: epoch + 1,
            steps: state.steps + count,
            last_epoch_loss: last_loss,
            ema_updates: ema.as_ref().map_or(0, WeightEma::updates),
        };
        crate::fsutil::write_json_atomic(&files.state(), &state)?;
        let line = format!("epoch {}/{}: loss {last_loss:.4}", epoch + 1, d.epochs);
        crate::progress::say(&pb, quiet, line);
    }
    pb.finish_and_clear();
    let seconds = start.elapsed().as_secs_f64();
    let report = TrainReport {
        epochs_trained: state.epochs_done,
        final_loss: last_loss,
        seconds,
        images_per_s: trained as f64 / seconds.max(1e-9),
    };
    // The deployed weights: the moving average when there is one.
    let model = match &ema {
        Some(ema) => ema.apply(model.valid()),
        None => model,
    };
    Ok((model, report))
}

/// A trained detector's figures on one split's scenarios (`metrics.json`'s `test` and `val`).
#[derive(Debug, Clone, Serialize)]
pub struct DetectorMetrics {
    /// The head (`fcos`, `retinanet`, `atss`, `centernet`, `faster-rcnn`).
    pub head: crate::config::DetectorHead,
    /// mAP@0.5 of the split's images.
    pub map50: f64,
    /// AP@0.5 per class name (`null` without ground truth).
    pub ap50_per_class: std::collections::BTreeMap<String, Option<f64>>,
    /// Per class with ground truth, its precision-recall curve at IoU 0.5 as `[recall,
    /// precision]` after each detection by descending score, thinned to at most
    /// [`PR_POINTS`] points (every k-th, the last kept).
    pub pr50_per_class: std::collections::BTreeMap<String, Vec<[f64; 2]>>,
    /// mAP@0.5 per distance (metres), nearest first.
    pub map50_per_distance: Vec<(f64, f64)>,
    /// mAP@0.5 per latitude (degrees), lowest first.
    pub map50_per_latitude: Vec<(f64, f64)>,
    /// Over the split's scenarios, the mean of (best view's mAP - mean view's mAP): how much
    /// moving can gain.
    pub mean_best_minus_mean_view_map: f64,
    /// The split's images.
    pub n_images: usize,
    /// Inference images per second during the evaluation (batch 8, all threads).
    pub images_per_s: f64,
}

/// Points kept of each class's precision-recall curve in `metrics.json`.
pub const PR_POINTS: usize = 200;

/// Evaluates `model` on the scenarios `split` of `ds` (its test or val list).
pub fn evaluate_detector(
    cfg: &ExperimentConfig,
    ds: &Dataset,
    model: &Detector,
    split: &[String],
    quiet: bool,
) -> Result<DetectorMetrics> {
    let d = &cfg.detector;
    let device = crate::backend::device(d.backend, cfg.seed);
    let model = model.valid();
    let n_classes = ds.categories.len();
    let plan = HeadPlan::new(d, ds.width as usize, ds.height as usize, n_classes);
    let dc = decode_config(d);
    let samples = load_samples(ds, split)?;
    let gts: Vec<Vec<GtBox>> =
        ds.scenarios.iter().filter(|s| split.contains(&s.name)).flat_map(|s| s.images.iter().map(gt_boxes)).collect();
    let pb = crate::progress::bar(samples.len() as u64, "evaluate", quiet);
    let start = std::time::Instant::now();
    let mut dets: Vec<Vec<Detection>> = Vec::with_capacity(samples.len());
    for chunk in samples.chunks(8) {
        let images: Vec<&image::RgbImage> = chunk.iter().map(|s| &s.2.image).collect();
        dets.extend(detect(&model, &images, &plan, &dc, &device).boxes);
        pb.inc(chunk.len() as u64);
    }
    pb.finish_and_clear();
    let images_per_s = samples.len() as f64 / start.elapsed().as_secs_f64().max(1e-9);
    let views: Vec<ImageBoxes> = gts.iter().zip(&dets).map(|(gt, dets)| ImageBoxes { gt, dets }).collect();
    let all = voc_map(&views, n_classes, IOU_50);
    let subset = |keep: &dyn Fn(CameraState) -> bool| {
        let v: Vec<ImageBoxes> = views.iter().zip(&samples).filter(|(_, s)| keep(s.0)).map(|(v, _)| *v).collect();
        voc_map(&v, n_classes, IOU_50).map
    };
    let g = &ds.grid;
    let map50_per_distance =
        (0..g.n_scale()).map(|k| (g.distances_m[k], subset(&|s: CameraState| s.scale_idx == k))).collect();
    let map50_per_latitude =
        (0..g.n_lat()).map(|k| (g.latitudes_deg[k], subset(&|s: CameraState| s.lat_idx == k))).collect();
    // Per scenario: best single view minus the mean single view.
    let mut gains = Vec::new();
    for name in split {
        let m: Vec<f64> =
            views.iter().zip(&samples).filter(|(_, s)| &s.1 == name).map(|(v, _)| image_map50(*v, n_classes)).collect();
        if !m.is_empty() {
            gains.push(crate::metrics::best_minus_mean(&m));
        }
    }
    Ok(DetectorMetrics {
        head: d.head,
        map50: all.map,
        ap50_per_class: ds.categories.iter().map(|c| c.name.clone()).zip(all.per_class).collect(),
        pr50_per_class: ds
            .categories
            .iter()
            .enumerate()
            .filter_map(|(k, c)| {
                crate::metrics::ap::class_pr_curve(&views, k, IOU_50).map(|pr| {
                    let points = crate::metrics::thin(&pr, PR_POINTS).into_iter().map(|(r, p)| [r, p]).collect();
                    (c.name.clone(), points)
                })
            })
            .collect(),
        map50_per_distance,
        map50_per_latitude,
        mean_best_minus_mean_view_map: gains.iter().sum::<f64>() / gains.len().max(1) as f64,
        n_images: samples.len(),
        images_per_s,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::{BackendKind, device, training_device};
    use crate::config::{DetectorConfig, DetectorHead};

    fn tiny() -> DetectorConfig {
        DetectorConfig {
            backbone_channels: [8, 8, 16, 16, 16],
            fpn_channels: 16,
            group_norm_groups: 4,
            ..DetectorConfig::default()
        }
    }

    /// A 64 x 64 image with a bright square on grey, and its box.
    fn sample() -> Sample {
        let mut image = image::RgbImage::from_pixel(64, 64, image::Rgb([90, 90, 90]));
        for y in 8..40 {
            for x in 8..40 {
                image.put_pixel(x, y, image::Rgb([220, 40, 40]));
            }
        }
        // Centred on the P4 location (24, 24), 16 px from every side: a P4 target.
        Sample { image, boxes: vec![[8.0, 8.0, 32.0, 32.0]], classes: vec![1] }
    }

    #[test]
    fn a_few_adam_steps_on_one_batch_lower_the_loss_of_every_head() {
        let _rng = crate::backend::rng_lock();
        for head in DetectorHead::ALL {
            let dev = training_device(BackendKind::Flex, 3);
            let cfg = DetectorConfig { head, ..tiny() };
            let mut model = Detector::new(&cfg, 2, &dev);
            let mut optim = AdamConfig::new().init();
            let s = sample();
            let plan = HeadPlan::new(&cfg, 64, 64, 2);
            let targets = vec![plan.targets(&s.boxes, &s.classes)];
            let mut losses = Vec::new();
            for _ in 0..12 {
                let out = model.forward_train(images_to_tensor(&[&s.image], &dev), &plan, &targets, 7);
                let loss = plan.loss(&out.head, &targets, &dev);
                assert_eq!(loss.parts.len(), plan.loss_names().len());
                losses.push(loss.total.clone().into_scalar::<f32>());
                let grads = GradientsParams::from_grads(loss.total.backward(), &model);
                model = optim.step(5e-3, model, grads);
            }
            assert!(losses.iter().all(|l| l.is_finite()), "{head:?}: {losses:?}");
            assert!(losses[11] < 0.85 * losses[0], "{head:?}: {losses:?}");
        }
    }

    #[test]
    fn every_head_has_positives_for_the_sample_box() {
        use crate::detector::heads::HeadTargets;
        for head in DetectorHead::ALL {
            let plan = HeadPlan::new(&DetectorConfig { head, ..tiny() }, 64, 64, 2);
            let s = sample();
            let n = match plan.targets(&s.boxes, &s.classes) {
                HeadTargets::Dense(t) => t.n_positive,
                HeadTargets::Anchors(t) => t.n_positive,
                HeadTargets::Points(t) => t.objects.len(),
                HeadTargets::TwoStage(t) => t.n_positive,
            };
            assert!(n > 0, "{head:?}");
        }
    }

    #[test]
    fn a_checkpoint_saves_and_loads_to_the_same_outputs() {
        let _rng = crate::backend::rng_lock();
        for head in DetectorHead::ALL {
            let dev = device(BackendKind::Flex, 5);
            let cfg = DetectorConfig { head, ..tiny() };
            let model = Detector::new(&cfg, 3, &dev);
            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join("m.bpk");
            model.clone().save_file(&path).unwrap();
            let loaded = Detector::new(&cfg, 3, &device(BackendKind::Flex, 99)).try_load_file(&path).unwrap();
            let s = sample();
            let plan = HeadPlan::new(&cfg, 64, 64, 3);
            let dc = crate::detector::decode::DecodeConfig { score_threshold: 0.0, ..Default::default() };
            let a = detect(&model, &[&s.image], &plan, &dc, &dev);
            let b = detect(&loaded, &[&s.image], &plan, &dc, &dev);
            assert!(!a.boxes[0].is_empty(), "{head:?}");
            assert_eq!(a.boxes, b.boxes, "{head:?}");
            // Another head's weights do not load.
            let other = if head == DetectorHead::Retinanet { DetectorHead::Centernet } else { DetectorHead::Retinanet };
            let cfg = DetectorConfig { head: other, ..tiny() };
            assert!(Detector::new(&cfg, 3, &dev).try_load_file(&path).is_err(), "{head:?} loaded as {other:?}");
        }
    }

    #[test]
    fn forward_gives_every_location_and_five_feature_levels() {
        use crate::detector::heads::HeadOutputs;
        let _rng = crate::backend::rng_lock();
        let dev = device(BackendKind::Flex, 0);
        let s = sample();
        for head in DetectorHead::ALL {
            let cfg = DetectorConfig { head, ..tiny() };
            let model = Detector::new(&cfg, 4, &dev);
            let plan = HeadPlan::new(&cfg, 64, 64, 4);
            let out = model.forward(images_to_tensor(&[&s.image, &s.image], &dev), &plan);
            let n = crate::detector::levels::n_locations(&crate::detector::levels::level_specs(64, 64));
            match out.head {
                HeadOutputs::Dense(h) => {
                    assert_eq!(h.cls_logits.dims(), [2, n, 4]);
                    assert_eq!(h.ltrb.dims(), [2, n, 4]);
                    assert_eq!(h.centerness.dims(), [2, n]);
                    // Distances are never negative (softplus x stride).
                    assert!(h.ltrb.into_data().try_to_vec::<f32>().unwrap().iter().all(|&v| v >= 0.0));
                }
                HeadOutputs::Anchors(h) => {
                    assert_eq!(h.cls_logits.dims(), [2, 9 * n, 4]);
                    assert_eq!(h.deltas.dims(), [2, 9 * n, 4]);
                }
                HeadOutputs::Points(h) => {
                    assert_eq!(h.heatmap.dims(), [2, 4, 16, 16]);
                    assert_eq!(h.size.dims(), [2, 2, 16, 16]);
                    assert_eq!(h.offset.dims(), [2, 2, 16, 16]);
                }
                HeadOutputs::TwoStage(h) => {
                    assert_eq!((h.rpn_logits.dims(), h.rpn_deltas.dims()), ([2, 3 * n], [2, 3 * n, 4]));
                    // At test the RoIs are the proposals, at most 300 an image; no sampling.
                    let r: usize = h.rois.iter().map(Vec::len).sum();
                    assert!(h.rois.iter().all(|p| !p.is_empty() && p.len() <= 300), "{:?}", h.rois.len());
                    assert_eq!((h.roi_logits.dims(), h.roi_deltas.dims()), ([r, 5], [r, 16]));
                    assert!(h.sampled.is_none());
                }
            }
            let sizes: Vec<[usize; 4]> = out.features.iter().map(|f| f.dims()).collect();
            assert_eq!(sizes, [[2, 16, 8, 8], [2, 16, 4, 4], [2, 16, 2, 2], [2, 16, 1, 1], [2, 16, 1, 1]], "{head:?}");
        }
    }

    #[test]
    fn the_learning_rate_warms_up_then_decays_along_a_cosine() {
        assert!((learning_rate_at(0, 1000, 1e-3, 100, 0.05) - 1e-5).abs() < 1e-12);
        assert!(learning_rate_at(99, 1000, 1e-3, 100, 0.05) <= 1e-3);
        assert!((learning_rate_at(1000, 1000, 1e-3, 100, 0.05) - 5e-5).abs() < 1e-12);
        let mid = learning_rate_at(500, 1000, 1e-3, 100, 0.05);
        assert!((mid - 1e-3 * (0.05 + 0.95 * 0.5)).abs() < 1e-9);
    }

    #[test]
    fn zooming_moves_boxes_with_the_pixels() {
        let s = sample();
        let mut rng = StdRng::seed_from_u64(4);
        for _ in 0..10 {
            let z = scale_jitter(&s, 0.25, &mut rng);
            assert_eq!(z.image.dimensions(), (64, 64));
            for b in &z.boxes {
                // The box centre still shows the red rectangle.
                let p = z.image.get_pixel((b[0] + b[2] / 2.0) as u32, (b[1] + b[3] / 2.0) as u32);
                assert!(p[0] > 150 && p[1] < 100, "{p:?} at {b:?}");
                assert!(b[0] >= 0.0 && b[1] >= 0.0 && b[0] + b[2] <= 64.0 && b[1] + b[3] <= 64.0);
            }
        }
    }

    #[test]
    fn flipping_mirrors_the_boxes() {
        let f = hflip(&sample());
        assert_eq!(f.boxes, vec![[64.0 - 8.0 - 32.0, 8.0, 32.0, 32.0]]);
        assert_eq!(f.image.get_pixel(64 - 9, 25), sample().image.get_pixel(8, 25));
    }
}
