//! The encoder of F_t (Section III-C, Fig. 4): 7 residual blocks, each two 3x3 conv +
//! BatchNorm + ReLU with a skip (a 1x1 projection where the channels change), two 2x2
//! max-pools, global average pooling to 256 values.

use burn::module::Module;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::pool::{MaxPool2d, MaxPool2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, PaddingConfig2d};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};

/// Output channels of the 7 blocks; the last is the embedding size (256).
pub const ENCODER_CHANNELS: [usize; 7] = [64, 64, 128, 128, 256, 256, 256];
/// The blocks after which a 2x2 max-pool halves the map (0-based).
pub const POOL_AFTER: [usize; 2] = [1, 3];

fn conv3x3(c_in: usize, c_out: usize, device: &Device) -> Conv2d {
    Conv2dConfig::new([c_in, c_out], [3, 3])
        .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
        .with_bias(false)
        .init(device)
}

/// conv-BN-ReLU, conv-BN, plus the (projected) input, then ReLU.
#[derive(Module, Debug)]
pub struct ResBlock {
    c1: Conv2d,
    n1: BatchNorm,
    c2: Conv2d,
    n2: BatchNorm,
    proj: Option<Conv2d>,
}

impl ResBlock {
    /// A block from `c_in` to `c_out` channels.
    pub fn new(c_in: usize, c_out: usize, device: &Device) -> Self {
        Self {
            c1: conv3x3(c_in, c_out, device),
            n1: BatchNormConfig::new(c_out).init(device),
            c2: conv3x3(c_out, c_out, device),
            n2: BatchNormConfig::new(c_out).init(device),
            proj: (c_in != c_out).then(|| Conv2dConfig::new([c_in, c_out], [1, 1]).with_bias(false).init(device)),
        }
    }

    /// # Shapes
    /// `[b, c_in, h, w]` -> `[b, c_out, h, w]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let skip = match &self.proj {
            Some(p) => p.forward(x.clone()),
            None => x.clone(),
        };
        let y = relu(self.n1.forward(self.c1.forward(x)));
        relu(self.n2.forward(self.c2.forward(y)) + skip)
    }
}

/// The encoder.
#[derive(Module, Debug)]
pub struct Encoder {
    blocks: Vec<ResBlock>,
    pool: MaxPool2d,
}

impl Encoder {
    /// An encoder of `in_channels`-channel feature maps.
    pub fn new(in_channels: usize, device: &Device) -> Self {
        let mut c = in_channels;
        let blocks = ENCODER_CHANNELS
            .iter()
            .map(|&out| {
                let b = ResBlock::new(c, out, device);
                c = out;
                b
            })
            .collect();
        Self { blocks, pool: MaxPool2dConfig::new([2, 2]).with_strides([2, 2]).init() }
    }

    /// # Shapes
    /// `[b, in_channels, h, w]` (h, w >= 4) -> `[b, 256]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<2> {
        let mut x = x;
        for (i, block) in self.blocks.iter().enumerate() {
            x = block.forward(x);
            if POOL_AFTER.contains(&i) {
                x = self.pool.forward(x);
            }
        }
        let [b, c, h, w] = x.dims();
        x.reshape([b, c, h * w]).mean_dim(2).reshape([b, c]) // global average pool
    }
}
