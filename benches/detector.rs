//! Detector speed on the default 160 x 128 images: inference at batch 1 and batch 8
//! (forward + decode) and one training step at batch 8. Threads: set `RAYON_NUM_THREADS`
//! (1 or 2) to compare. `cargo bench --bench detector`.

use aod::backend::{BackendKind, device, training_device};
use aod::config::DetectorConfig;
use aod::detector::decode::DecodeConfig;
use aod::detector::detect;
use aod::detector::levels::level_specs;
use aod::detector::loss::{BoxLossWeighting, fcos_loss};
use aod::detector::model::{Fcos, images_to_tensor};
use aod::detector::targets::assign_targets;
use burn::optim::{AdamConfig, GradientsParams};
use criterion::{Criterion, criterion_group, criterion_main};

fn bench_detector(c: &mut Criterion) {
    let cfg = DetectorConfig::default();
    let levels = level_specs(160, 128);
    let image = image::RgbImage::from_fn(160, 128, |x, y| image::Rgb([(x * 3) as u8, (y * 5) as u8, 90]));
    let dev = device(BackendKind::Flex, 0);
    let model = Fcos::new(&cfg, 4, &dev);
    let dc = DecodeConfig::default();
    c.bench_function("detector/infer_batch1", |b| b.iter(|| detect(&model, &[&image], &levels, 4, &dc, &dev)));
    let batch: Vec<&image::RgbImage> = vec![&image; 8];
    c.bench_function("detector/infer_batch8", |b| b.iter(|| detect(&model, &batch, &levels, 4, &dc, &dev)));

    let ad = training_device(BackendKind::Flex, 0);
    let mut train_model = Some(Fcos::new(&cfg, 4, &ad));
    let mut optim = AdamConfig::new().init();
    let targets: Vec<_> = (0..8).map(|_| assign_targets(&levels, &[[40.0, 50.0, 20.0, 14.0]], &[0], 1.5)).collect();
    c.bench_function("detector/train_step_batch8", |b| {
        b.iter(|| {
            let m = train_model.take().expect("model");
            let out = m.forward(images_to_tensor(&batch, &ad));
            let loss = fcos_loss(&out.head, &targets, 0.25, 2.0, BoxLossWeighting::Uniform, &ad);
            let grads = GradientsParams::from_grads(loss.total.backward(), &m);
            train_model = Some(optim.step(1e-3, m, grads));
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench_detector
}
criterion_main!(benches);
