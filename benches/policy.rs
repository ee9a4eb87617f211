//! Policy speed (the paper's Tables III and V): one decision at batch 1 and a batch of 256
//! over the cache, for 1 and 5 FPN levels (a branch of the encoder per level), and one
//! behaviour-cloning step at batch 16 (F_t and F_{t+1} encoded together).
//! `cargo bench --bench policy`.

use aod::backend::{BackendKind, device, training_device};
use aod::policy::net::{HISTORY, Policy, PolicyInput};
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::activation::log_softmax;
use burn::tensor::{Device, Distribution, Tensor};
use criterion::{Criterion, criterion_group, criterion_main};

fn input(b: usize, channels: usize, dev: &Device) -> PolicyInput {
    PolicyInput {
        features: Tensor::random([b, channels, 16, 20], Distribution::Normal(0.0, 1.0), dev),
        boxes: Tensor::zeros([b, 100], dev),
        camera: Tensor::zeros([b, 29], dev),
        history: Tensor::zeros([b, HISTORY * 7], dev),
    }
}

fn bench_policy(c: &mut Criterion) {
    let dev = device(BackendKind::Flex, 0);
    for levels in [1, 5] {
        let p = Policy::new(&vec![64; levels], 100, 29, &dev);
        let one = input(1, 64 * levels, &dev);
        c.bench_function(&format!("policy/decide_batch1_levels{levels}"), |b| b.iter(|| p.forward(&one).into_data()));
    }
    let p = Policy::new(&[64], 100, 29, &dev);
    let many = input(256, 64, &dev);
    c.bench_function("policy/decide_batch256", |b| b.iter(|| p.forward(&many).into_data()));

    let ad = training_device(BackendKind::Flex, 0);
    let mut model = Some(Policy::new(&[64], 100, 29, &ad));
    let mut optim = AdamConfig::new().init();
    let x = input(16, 64, &ad);
    let next = Tensor::random([16, 64, 16, 20], Distribution::Normal(0.0, 1.0), &ad);
    let target = Tensor::<2>::zeros([16, 7], &ad).slice_fill([0..16, 6..7], 1.0);
    c.bench_function("policy/bc_step_batch16", |b| {
        b.iter(|| {
            let m = model.take().unwrap();
            let enc = m.encode(Tensor::cat(vec![x.features.clone(), next.clone()], 0));
            let now = enc.clone().narrow(0, 0, 16);
            let logits = m.head(now.clone(), &x);
            let pred = m.predict_action(now, enc.narrow(0, 16, 16));
            let loss = (log_softmax(logits, 1) * target.clone()).sum_dim(1).mean().neg()
                - (log_softmax(pred, 1) * target.clone()).sum_dim(1).mean();
            let grads = GradientsParams::from_grads(loss.backward(), &m);
            model = Some(optim.step(1e-3, m, grads));
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench_policy
}
criterion_main!(benches);
