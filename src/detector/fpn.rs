//! The feature pyramid (FPN): lateral 1x1 convs on C3..C5, a top-down path with nearest
//! upsampling, 3x3 output convs, and P6, P7 by stride-2 3x3 convs on P5 (as FCOS: 5 levels).

use burn::module::Module;
use burn::nn::PaddingConfig2d;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::tensor::activation::relu;
use burn::tensor::module::interpolate;
use burn::tensor::ops::{InterpolateMode, InterpolateOptions};
use burn::tensor::{Device, Tensor};

fn conv(c_in: usize, c_out: usize, k: usize, stride: usize, device: &Device) -> Conv2d {
    let p = k / 2;
    Conv2dConfig::new([c_in, c_out], [k, k])
        .with_stride([stride, stride])
        .with_padding(PaddingConfig2d::Explicit(p, p, p, p))
        .init(device)
}

/// The FPN.
#[derive(Module, Debug)]
pub struct Fpn {
    lateral: Vec<Conv2d>,
    output: Vec<Conv2d>,
    p6: Conv2d,
    p7: Conv2d,
}

impl Fpn {
    /// From backbone channels `[c3, c4, c5]` to `channels` on every level.
    pub fn new(backbone: [usize; 3], channels: usize, device: &Device) -> Self {
        Self {
            lateral: backbone.iter().map(|&c| conv(c, channels, 1, 1, device)).collect(),
            output: (0..3).map(|_| conv(channels, channels, 3, 1, device)).collect(),
            p6: conv(channels, channels, 3, 2, device),
            p7: conv(channels, channels, 3, 2, device),
        }
    }

    /// # Shapes
    /// C3..C5 -> P3..P7, each `[b, channels, h_l, w_l]` with strides 8 to 128.
    pub fn forward(&self, c: [Tensor<4>; 3]) -> Vec<Tensor<4>> {
        let [c3, c4, c5] = c;
        let up = |x: Tensor<4>, like: &Tensor<4>| {
            let [_, _, h, w] = like.dims();
            interpolate(x, InterpolateOptions::new(InterpolateMode::Nearest).with_output_size([h, w]))
        };
        let l5 = self.lateral[2].forward(c5);
        let l4 = self.lateral[1].forward(c4);
        let l4 = up(l5.clone(), &l4) + l4;
        let l3 = self.lateral[0].forward(c3);
        let l3 = up(l4.clone(), &l3) + l3;
        let p5 = self.output[2].forward(l5);
        let p6 = self.p6.forward(p5.clone());
        let p7 = self.p7.forward(relu(p6.clone()));
        vec![self.output[0].forward(l3), self.output[1].forward(l4), p5, p6, p7]
    }
}
