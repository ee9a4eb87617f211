//! Where a training step's convolution time goes, on the policy encoder's first and last block
//! shapes in behaviour cloning (F_t and F_{t+1} of a batch of 16: 32 maps): a 3x3 convolution's
//! forward, and its backward for the input alone, for the weight alone, and for both, through
//! burn's `conv2d` and through aod's (`aod::backend::conv`: the same forward and input gradient,
//! the weight gradient from im2col columns). Each backward figure includes its forward.
//! `cargo bench --bench conv`.

use aod::backend::conv::conv2d as aod_conv2d;
use aod::backend::{BackendKind, training_device};
use burn::tensor::module::conv2d;
use burn::tensor::ops::ConvOptions;
use burn::tensor::{Distribution, Tensor};
use criterion::{Criterion, criterion_group, criterion_main};

fn bench_conv(c: &mut Criterion) {
    let ad = training_device(BackendKind::Flex, 0);
    // (name, batch, channels, height, width): block 1 at 16 x 20, block 5 at 4 x 5.
    for (name, b, ch, h, w) in [("64ch_16x20", 32, 64, 16, 20), ("256ch_4x5", 32, 256, 4, 5)] {
        let x = Tensor::<4>::random([b, ch, h, w], Distribution::Normal(0.0, 1.0), &ad);
        let wt = Tensor::<4>::random([ch, ch, 3, 3], Distribution::Normal(0.0, 0.05), &ad);
        let opts = ConvOptions::new([1, 1], [1, 1], [1, 1], 1);
        c.bench_function(&format!("conv/{name}/forward"), |bn| {
            bn.iter(|| conv2d(x.clone(), wt.clone(), None, opts.clone()).into_data())
        });
        let parts = [("backward_input", true, false), ("backward_weight", false, true), ("backward_both", true, true)];
        for ((part, gx, gw), ours) in parts.into_iter().flat_map(|p| [(p, false), (p, true)]) {
            if ours && !gw {
                continue; // the same input gradient as burn's
            }
            let label = format!("conv/{name}/{part}{}", if ours { "_aod" } else { "" });
            c.bench_function(&label, |bn| {
                bn.iter(|| {
                    let xi = if gx { x.clone().require_grad() } else { x.clone() };
                    let wi = if gw { wt.clone().require_grad() } else { wt.clone() };
                    let y = if ours { aod_conv2d(xi, wi, opts.clone()) } else { conv2d(xi, wi, None, opts.clone()) };
                    y.sum().backward()
                })
            });
        }
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench_conv
}
criterion_main!(benches);
