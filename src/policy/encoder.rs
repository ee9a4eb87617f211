//! The encoder of F_t (Section III-C, Fig. 4): 7 residual blocks, each two 3x3 conv +
//! BatchNorm + ReLU with a skip (a 1x1 projection where the channels change), two 2x2
//! max-pools, global average pooling to 256 values. Its convolutions compute their weight
//! gradient with [`crate::backend::conv`] (burn's values up to float rounding, faster to train).
//!
//! With several FPN levels (the layers ablation) every level has
//! a branch of its own, the same 7 blocks with their own weights, and the 256-value outputs
//! are concatenated: `256 * levels` values. So each level costs a whole encoder pass, the
//! feature-processing overhead the paper avoids by reading the shallowest level alone.

use crate::backend::conv::Conv2dExt;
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

    /// Channels of the block's input.
    pub fn in_channels(&self) -> usize {
        self.c1.weight.dims()[1]
    }

    /// # Shapes
    /// `[b, c_in, h, w]` -> `[b, c_out, h, w]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let skip = match &self.proj {
            Some(p) => p.forward_fast(x.clone()),
            None => x.clone(),
        };
        let y = relu(self.n1.forward(self.c1.forward_fast(x)));
        relu(self.n2.forward(self.c2.forward_fast(y)) + skip)
    }
}

/// What distinguishes the encoder of `levels` levels from earlier layouts in fingerprints and
/// ablation rows: `None` for one level (unchanged since the first release), a tag for the
/// per-level branches (several levels used to be concatenated into one encoder).
pub fn layout_tag(levels: usize) -> Option<&'static str> {
    (levels > 1).then_some("a branch per level")
}

/// Width of one branch's output.
pub const BRANCH_WIDTH: usize = ENCODER_CHANNELS[ENCODER_CHANNELS.len() - 1];

/// The 7 blocks of one level's branch.
fn branch_blocks(in_channels: usize, device: &Device) -> Vec<ResBlock> {
    let mut c = in_channels;
    ENCODER_CHANNELS
        .iter()
        .map(|&out| {
            let b = ResBlock::new(c, out, device);
            c = out;
            b
        })
        .collect()
}

/// One further level's branch.
#[derive(Module, Debug)]
pub struct Branch {
    blocks: Vec<ResBlock>,
}

/// The encoder: the shallowest level's branch (the paper's whole encoder), then one branch per
/// further level.
// NOTE: the first branch keeps the field `blocks` of the one-level encoder, so one-level
// checkpoints load unchanged.
#[derive(Module, Debug)]
pub struct Encoder {
    blocks: Vec<ResBlock>,
    pool: MaxPool2d,
    deeper: Vec<Branch>,
}

impl Encoder {
    /// An encoder of F_t made of levels of `level_channels` channels each, concatenated along
    /// the channels in that order.
    ///
    /// # Panics
    /// If `level_channels` is empty.
    pub fn new(level_channels: &[usize], device: &Device) -> Self {
        assert!(!level_channels.is_empty(), "the encoder needs at least one level");
        Self {
            blocks: branch_blocks(level_channels[0], device),
            pool: MaxPool2dConfig::new([2, 2]).with_strides([2, 2]).init(),
            deeper: level_channels[1..].iter().map(|&c| Branch { blocks: branch_blocks(c, device) }).collect(),
        }
    }

    /// Number of levels (branches).
    pub fn levels(&self) -> usize {
        1 + self.deeper.len()
    }

    /// Width of the output, [`BRANCH_WIDTH`] per level.
    pub fn width(&self) -> usize {
        BRANCH_WIDTH * self.levels()
    }

    /// One branch on its level's map, to [`BRANCH_WIDTH`] values.
    fn branch(&self, blocks: &[ResBlock], x: Tensor<4>) -> Tensor<2> {
        let mut x = x;
        for (i, block) in blocks.iter().enumerate() {
            x = block.forward(x);
            if POOL_AFTER.contains(&i) {
                x = self.pool.forward(x);
            }
        }
        let [b, c, h, w] = x.dims();
        x.reshape([b, c, h * w]).mean_dim(2).reshape([b, c]) // global average pool
    }

    /// # Shapes
    /// `[b, sum of level channels, h, w]` (h, w >= 4) -> `[b, 256 * levels]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<2> {
        if self.deeper.is_empty() {
            return self.branch(&self.blocks, x); // the paper's one level: no slicing, no concatenation
        }
        let branches = std::iter::once(self.blocks.as_slice()).chain(self.deeper.iter().map(|b| b.blocks.as_slice()));
        let mut c0 = 0;
        let mut outs = Vec::with_capacity(self.levels());
        for blocks in branches {
            let c = blocks[0].in_channels();
            outs.push(self.branch(blocks, x.clone().narrow(1, c0, c)));
            c0 += c;
        }
        Tensor::cat(outs, 1)
    }
}
