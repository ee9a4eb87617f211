//! A 2-D convolution with its own weight gradient, as a burn backend extension: the forward
//! pass and the input gradient are burn's (`conv2d`, `conv2d_x_backward`); the weight gradient
//! is one matrix product over the whole batch, the output gradient `[c_out, b * h_out * w_out]`
//! times the input's im2col columns `[b * h_out * w_out, c_in * k_h * k_w]`.
//!
//! Why: burn 0.22.1's default weight gradient, which Flex does not override, is a convolution
//! of the input by the output gradient with their batch and channel dims swapped: its "kernel"
//! is the whole output map and its output only the k_h x k_w kernel, so its matrix products are
//! thin (9 rows for a 3x3 kernel). Measured with `cargo bench --bench conv` on the policy
//! encoder's shapes (32 maps), this weight gradient is about as fast as burn's on the 64-channel
//! 16 x 20 blocks and about a third faster on the 256-channel 4 x 5 ones; a behaviour-cloning step
//! (`cargo bench --bench policy`, `policy/bc_step_batch16`) was 10-18% faster with it, so the
//! policy encoder uses it. The detector keeps burn's (no measurable difference on its step).
//!
//! [`conv2d`] is the entry point: it takes and returns ordinary tensors, on any device, tracked or
//! not; [`Conv2dExt::forward_fast`] applies it to a `Conv2d` module.

// NdArray is deprecated in burn 0.22.1 but stays selectable (`--backend ndarray`): the
// extension must route it too, and the macro's expansion names it.
#![allow(deprecated)]

use burn::backend::NdArray;
use burn::backend::autodiff::NodeId;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Backend, Dispatch, Flex, TensorMetadata, backend_extension};
use burn::nn::PaddingConfig2d;
use burn::nn::conv::Conv2d;
use burn::tensor::ops::ConvOptions;
use burn::tensor::{Shape, Tensor, TensorData};

/// The convolution whose weight gradient is computed from im2col columns.
#[backend_extension(Flex, NdArray, Autodiff)]
pub trait ColumnGradConv: Backend {
    /// `conv2d(x, weight)` without bias; under autodiff, the weight gradient of this module's doc.
    fn conv2d_column_grad(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        options: ConvOptions<2>,
    ) -> FloatTensor<Self> {
        Self::conv2d(x, weight, None, options)
    }
}

impl ColumnGradConv for Flex {}
impl ColumnGradConv for NdArray {}

impl<B: Backend + ColumnGradConv, C: CheckpointStrategy> ColumnGradConv for Autodiff<B, C> {
    fn conv2d_column_grad(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        options: ConvOptions<2>,
    ) -> FloatTensor<Self> {
        #[derive(Debug)]
        struct ColumnGrad;

        impl<B: Backend> Backward<B, 2> for ColumnGrad {
            type State = (NodeId, NodeId, ConvOptions<2>);

            fn backward(self, ops: Ops<Self::State, 2>, grads: &mut Gradients, checkpointer: &mut Checkpointer) {
                let [node_x, node_weight] = ops.parents;
                let grad = grads.consume::<B>(&ops.node);
                let (x_state, weight_state, options) = ops.state;
                let x = checkpointer.retrieve_node_output::<B::FloatTensorPrimitive>(x_state);
                let weight = checkpointer.retrieve_node_output::<B::FloatTensorPrimitive>(weight_state);
                if let Some(node) = node_weight {
                    let g = weight_grad::<B>(x.clone(), weight.clone(), grad.clone(), &options);
                    grads.register::<B>(node.id, g);
                }
                if let Some(node) = node_x {
                    grads.register::<B>(node.id, B::conv2d_x_backward(x, weight, grad, options));
                }
            }
        }

        match ColumnGrad.prepare::<C>([x.node(), weight.node()]).compute_bound().stateful() {
            OpsKind::Tracked(mut prep) => {
                let x_state = prep.checkpoint(&x);
                let weight_state = prep.checkpoint(&weight);
                let out = B::conv2d(x.into_primitive(), weight.into_primitive(), None, options.clone());
                prep.finish((x_state, weight_state, options), out)
            }
            OpsKind::UnTracked(prep) => {
                prep.finish(B::conv2d(x.into_primitive(), weight.into_primitive(), None, options))
            }
        }
    }
}

/// The values of a float tensor primitive, row-major. Flex and NdArray read synchronously: the
/// future is ready at its first poll.
fn host_values<B: Backend>(x: FloatTensor<B>) -> Vec<f32> {
    let mut read = std::pin::pin!(B::float_into_data(x));
    let mut cx = std::task::Context::from_waker(std::task::Waker::noop());
    match read.as_mut().poll(&mut cx) {
        std::task::Poll::Ready(data) => {
            data.expect("a CPU tensor reads").convert::<f32>().into_vec().expect("f32 values")
        }
        std::task::Poll::Pending => panic!("conv2d_column_grad runs on CPU backends, whose reads are synchronous"),
    }
}

/// The im2col columns of `x` (`[b, c, h, w]` values) for a `[c_out, c, k_h, k_w]` convolution
/// with `options` and an `[h_out, w_out]` output: `[b * h_out * w_out, c * k_h * k_w]`, row-major,
/// one row per output position (image-major), column `(c * k_h + i) * k_w + j` holding channel c
/// at kernel offset (i, j), zero in the padding.
fn im2col(
    x: &[f32],
    [b, c, h, w]: [usize; 4],
    [kh, kw]: [usize; 2],
    options: &ConvOptions<2>,
    [oh, ow]: [usize; 2],
) -> Vec<f32> {
    use rayon::prelude::*;
    let [(top, _), (left, _)] = options.padding;
    let ([sh, sw], [dh, dw]) = (options.stride, options.dilation);
    let row = c * kh * kw;
    let mut cols = vec![0.0f32; b * oh * ow * row];
    cols.par_chunks_mut(oh * ow * row).enumerate().for_each(|(bi, image)| {
        let xi = &x[bi * c * h * w..(bi + 1) * c * h * w];
        for ci in 0..c {
            let plane = &xi[ci * h * w..(ci + 1) * h * w];
            for i in 0..kh {
                for j in 0..kw {
                    let col = (ci * kh + i) * kw + j;
                    for oy in 0..oh {
                        let iy = (oy * sh + i * dh) as isize - top as isize;
                        if iy < 0 || iy >= h as isize {
                            continue; // padding rows stay zero
                        }
                        let src = &plane[iy as usize * w..(iy as usize + 1) * w];
                        for ox in 0..ow {
                            let ix = (ox * sw + j * dw) as isize - left as isize;
                            if ix >= 0 && ix < w as isize {
                                image[(oy * ow + ox) * row + col] = src[ix as usize];
                            }
                        }
                    }
                }
            }
        }
    });
    cols
}

/// The weight gradient of `conv2d(x, weight)` for the output gradient `grad`: one matrix
/// product `grad [c_out, b * L] @ columns [b * L, c_in k_h k_w]` over the batch's output
/// positions L. Grouped convolutions use burn's own.
fn weight_grad<B: Backend>(
    x: FloatTensor<B>,
    weight: FloatTensor<B>,
    grad: FloatTensor<B>,
    options: &ConvOptions<2>,
) -> FloatTensor<B> {
    if options.groups != 1 {
        return B::conv2d_weight_backward(x, weight, grad, options.clone());
    }
    let device = x.device();
    let x_dims: [usize; 4] = x.shape().dims();
    let [c_out, c_in, kh, kw] = weight.shape().dims();
    let [b, _, oh, ow] = grad.shape().dims();
    let columns = im2col(&host_values::<B>(x), x_dims, [kh, kw], options, [oh, ow]);
    let columns = B::float_from_data(TensorData::new(columns, [b * oh * ow, c_in * kh * kw]), &device);
    // [b, c_out, oh, ow] -> [c_out, b * oh * ow]
    let g = B::float_reshape(
        B::float_swap_dims(B::float_reshape(grad, Shape::new([b, c_out, oh * ow])), 0, 1),
        Shape::new([c_out, b * oh * ow]),
    );
    B::float_reshape(B::float_matmul(g, columns), Shape::new([c_out, c_in, kh, kw]))
}

/// `conv2d(x, weight)` (no bias) with the im2col weight gradient of this module.
///
/// # Shapes
/// `[b, c_in, h, w]`, `[c_out, c_in, k_h, k_w]` -> `[b, c_out, h_out, w_out]`
pub fn conv2d(x: Tensor<4>, weight: Tensor<4>, options: ConvOptions<2>) -> Tensor<4> {
    Tensor::from_dispatch(<Dispatch as ColumnGradConv>::conv2d_column_grad(
        x.into_dispatch(),
        weight.into_dispatch(),
        options,
    ))
}

/// [`conv2d`] for a burn `Conv2d` module.
pub trait Conv2dExt {
    /// The module's forward pass (its padding, stride, dilation, groups and bias) through
    /// [`conv2d`]: the same values as `Conv2d::forward`, a faster weight gradient.
    fn forward_fast(&self, x: Tensor<4>) -> Tensor<4>;
}

impl Conv2dExt for Conv2d {
    fn forward_fast(&self, x: Tensor<4>) -> Tensor<4> {
        let PaddingConfig2d::Explicit(top, left, bottom, right) = self.padding else {
            return self.forward(x); // the project's convolutions all pad explicitly
        };
        let options =
            ConvOptions::new_with_padding(self.stride, [(top, bottom), (left, right)], self.dilation, self.groups);
        let y = conv2d(x, self.weight.val(), options);
        match &self.bias {
            Some(bias) => {
                let c = bias.dims()[0];
                y + bias.val().reshape([1, c, 1, 1])
            }
            None => y,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::{BackendKind, training_device};
    use burn::tensor::Distribution;

    fn max_relative_gap(a: Tensor<4>, b: Tensor<4>) -> f32 {
        let (a, b): (Vec<f32>, Vec<f32>) = (a.into_data().try_to_vec().unwrap(), b.into_data().try_to_vec().unwrap());
        let scale = b.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1e-12);
        a.iter().zip(&b).fold(0.0f32, |m, (x, y)| m.max((x - y).abs())) / scale
    }

    /// Values and both gradients against burn's own `conv2d`, for the shapes the project uses
    /// (3x3 same padding, a 1x1 projection, a stride-2 3x3 as in the detector's backbone) and
    /// an asymmetric padding and a dilation.
    #[test]
    fn values_and_gradients_match_burns_conv2d() {
        check_against_burn(BackendKind::Flex);
    }

    /// NdArray stays selectable (`--backend ndarray`): the extension routes it too.
    #[test]
    fn values_and_gradients_match_burns_conv2d_on_ndarray() {
        check_against_burn(BackendKind::Ndarray);
    }

    fn check_against_burn(kind: BackendKind) {
        let _rng = crate::backend::rng_lock();
        let ad = training_device(kind, 7);
        type Case = (usize, [usize; 4], usize, [usize; 2], [(usize, usize); 2], [usize; 2]);
        // (batch, [c_in, c_out, h, w], kernel, stride, padding, dilation)
        let cases: [Case; 5] = [
            (4, [8, 16, 11, 13], 3, [1, 1], [(1, 1), (1, 1)], [1, 1]),
            (3, [8, 12, 9, 10], 1, [1, 1], [(0, 0), (0, 0)], [1, 1]),
            (2, [6, 8, 17, 14], 3, [2, 2], [(1, 1), (1, 1)], [1, 1]),
            (2, [5, 7, 9, 8], 3, [1, 2], [(0, 2), (1, 0)], [1, 1]),
            (2, [4, 6, 12, 12], 3, [1, 1], [(2, 2), (2, 2)], [2, 2]),
        ];
        for (b, [c_in, c_out, h, w], k, stride, padding, dilation) in cases {
            let case = format!("b {b} c {c_in}->{c_out} {h}x{w} k {k} stride {stride:?} padding {padding:?}");
            let x = Tensor::<4>::random([b, c_in, h, w], Distribution::Normal(0.0, 1.0), &ad);
            let wt = Tensor::<4>::random([c_out, c_in, k, k], Distribution::Normal(0.0, 0.3), &ad);
            let options = ConvOptions::new_with_padding(stride, padding, dilation, 1);
            let reference = burn::tensor::module::conv2d(x.clone(), wt.clone(), None, options.clone());
            // A loss that weights every output differently, so that a misplaced gradient shows.
            let weights = Tensor::<4>::random(reference.dims(), Distribution::Normal(0.0, 1.0), &ad);
            let run = |ours: bool| {
                let (xi, wi) = (x.clone().require_grad(), wt.clone().require_grad());
                let y = if ours {
                    conv2d(xi.clone(), wi.clone(), options.clone())
                } else {
                    burn::tensor::module::conv2d(xi.clone(), wi.clone(), None, options.clone())
                };
                let grads = (y.clone() * weights.clone()).sum().backward();
                (y.inner(), xi.grad(&grads).expect("an input gradient"), wi.grad(&grads).expect("a weight gradient"))
            };
            let (o, t) = (run(true), run(false));
            assert_eq!(max_relative_gap(o.0, t.0), 0.0, "forward {case}");
            let gx = max_relative_gap(o.1, t.1);
            assert!(gx < 1e-5, "input gradient {case}: relative gap {gx}");
            let gw = max_relative_gap(o.2, t.2);
            assert!(gw < 1e-5, "weight gradient {case}: relative gap {gw}");
        }
    }
}
