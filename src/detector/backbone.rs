//! The backbone: a stem and four stride-2 stages (strides 4, 8, 16, 32) of 3x3 conv, BatchNorm
//! and ReLU; the last three stages feed the FPN (C3, C4, C5).

use burn::module::Module;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, PaddingConfig2d};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};

/// 3x3 convolution (no bias), BatchNorm, ReLU.
#[derive(Module, Debug)]
pub struct ConvBnRelu {
    conv: Conv2d,
    norm: BatchNorm,
}

impl ConvBnRelu {
    /// A block from `c_in` to `c_out` channels with the given stride.
    pub fn new(c_in: usize, c_out: usize, stride: usize, device: &Device) -> Self {
        let conv = Conv2dConfig::new([c_in, c_out], [3, 3])
            .with_stride([stride, stride])
            .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
            .with_bias(false)
            .init(device);
        Self { conv, norm: BatchNormConfig::new(c_out).init(device) }
    }

    /// # Shapes
    /// `[b, c_in, h, w]` -> `[b, c_out, ceil(h / stride), ceil(w / stride)]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        relu(self.norm.forward(self.conv.forward(x)))
    }
}

/// One stage: a stride-2 block then a stride-1 block.
#[derive(Module, Debug)]
pub struct Stage {
    down: ConvBnRelu,
    refine: ConvBnRelu,
}

/// The backbone.
#[derive(Module, Debug)]
pub struct Backbone {
    stem: ConvBnRelu,
    stages: Vec<Stage>,
}

impl Backbone {
    /// `channels` = [stem, stride 4, stride 8, stride 16, stride 32].
    pub fn new(channels: [usize; 5], device: &Device) -> Self {
        let stem = ConvBnRelu::new(3, channels[0], 2, device);
        let stages = (1..5)
            .map(|i| Stage {
                down: ConvBnRelu::new(channels[i - 1], channels[i], 2, device),
                refine: ConvBnRelu::new(channels[i], channels[i], 1, device),
            })
            .collect();
        Self { stem, stages }
    }

    /// # Shapes
    /// `[b, 3, h, w]` -> C3 `[b, c8, h/8, w/8]`, C4 `[b, c16, h/16, w/16]`, C5 `[b, c32, h/32, w/32]`
    pub fn forward(&self, x: Tensor<4>) -> [Tensor<4>; 3] {
        let mut x = self.stem.forward(x);
        let mut out = Vec::with_capacity(3);
        for (i, s) in self.stages.iter().enumerate() {
            x = s.refine.forward(s.down.forward(x));
            if i >= 1 {
                out.push(x.clone());
            }
        }
        let [c3, c4, c5]: [Tensor<4>; 3] = out.try_into().expect("four stages give three outputs");
        [c3, c4, c5]
    }
}
