//! Detector speed on the default 160 x 128 images, per head (`detector.head`): inference at
//! batch 1 and batch 8 (forward + decode), one training step at batch 8 (targets, forward,
//! loss, backward, Adam), and the target assignment of one image; for Faster R-CNN also its
//! RoIAlign of 300 RoIs (the test proposals of one image) on P3 to P6, and inference at batch
//! 8 with 100 and 1000 test proposals (`detector.test_proposals`, 300 above). Threads: set
//! `RAYON_NUM_THREADS` (1 or 2) to compare. `cargo bench --bench detector`; one head:
//! `cargo bench --bench detector -- retinanet`.

use aod::backend::{BackendKind, device, training_device};
use aod::config::{DetectorConfig, DetectorHead};
use aod::detector::decode::DecodeConfig;
use aod::detector::detect;
use aod::detector::faster_rcnn::{ROI_LEVELS, roi_align};
use aod::detector::heads::HeadPlan;
use aod::detector::model::{Detector, images_to_tensor};
use burn::optim::{AdamConfig, GradientsParams};
use criterion::{Criterion, criterion_group, criterion_main};

fn bench_detector(c: &mut Criterion) {
    let image = image::RgbImage::from_fn(160, 128, |x, y| image::Rgb([(x * 3) as u8, (y * 5) as u8, 90]));
    let batch: Vec<&image::RgbImage> = vec![&image; 8];
    let boxes = [[40.0, 50.0, 20.0, 14.0], [100.0, 30.0, 34.0, 20.0]];
    for head in DetectorHead::ALL {
        let name = head.name();
        let cfg = DetectorConfig { head, ..DetectorConfig::default() };
        let plan = HeadPlan::new(&cfg, 160, 128, 4);
        let dev = device(BackendKind::Flex, 0);
        let model = Detector::new(&cfg, 4, &dev);
        let dc = DecodeConfig::default();
        c.bench_function(&format!("detector/{name}/infer_batch1"), |b| {
            b.iter(|| detect(&model, &[&image], &plan, &dc, &dev))
        });
        c.bench_function(&format!("detector/{name}/infer_batch8"), |b| {
            b.iter(|| detect(&model, &batch, &plan, &dc, &dev))
        });
        c.bench_function(&format!("detector/{name}/assign"), |b| b.iter(|| plan.targets(&boxes, &[0, 1])));
        if head == DetectorHead::FasterRcnn {
            // 300 RoIs of 8 to 80 px spread over the image, as many on each level as sizes give.
            let rois: Vec<[f32; 4]> = (0..300)
                .map(|i| {
                    let side = 8.0 + (i % 10) as f32 * 8.0;
                    [(i * 37 % 120) as f32, (i * 53 % 90) as f32, side, side * 0.75]
                })
                .collect();
            let features = model.forward(images_to_tensor(&[&image], &dev), &plan).features;
            let rois = vec![rois];
            c.bench_function(&format!("detector/{name}/roi_align_300"), |b| {
                b.iter(|| roi_align(&features[..ROI_LEVELS], plan.two_stage(), &rois, &dev).into_data())
            });
            for n in [100, 1000] {
                let plan = HeadPlan::new(&DetectorConfig { test_proposals: n, ..cfg.clone() }, 160, 128, 4);
                c.bench_function(&format!("detector/{name}/infer_batch8_proposals_{n}"), |b| {
                    b.iter(|| detect(&model, &batch, &plan, &dc, &dev))
                });
            }
        }

        let ad = training_device(BackendKind::Flex, 0);
        let mut train_model = Some(Detector::new(&cfg, 4, &ad));
        let mut optim = AdamConfig::new().init();
        c.bench_function(&format!("detector/{name}/train_step_batch8"), |b| {
            b.iter(|| {
                let targets: Vec<_> = (0..8).map(|_| plan.targets(&boxes, &[0, 1])).collect();
                let m = train_model.take().expect("model");
                let out = m.forward_train(images_to_tensor(&batch, &ad), &plan, &targets, 0);
                let loss = plan.loss(&out.head, &targets, &ad);
                let grads = GradientsParams::from_grads(loss.total.backward(), &m);
                train_model = Some(optim.step(1e-3, m, grads));
            })
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench_detector
}
criterion_main!(benches);
