//! The encoder of F_t (Section III-C, Fig. 4): 7 residual blocks, each two 3x3 conv +
//! BatchNorm + ReLU with a skip (a 1x1 projection where the channels change), two 2x2
//! max-pools, global average pooling to 256 values. Its convolutions compute their weight
//! gradient with [`crate::backend::conv`] (burn's values up to float rounding, faster to train).
//!
//! With several FPN levels (the layers ablation) every level has a branch of its own, the same
//! 7 blocks with their own weights, and the 256-value outputs are concatenated: `256 * levels`
//! values. A branch max-pools only while its map is larger than the map P3's branch pools down
//! to, so a level read at its own size (`policy.deeper_levels: own_size`) skips the pools its
//! smaller map does not need (P4 pools once, P5 and deeper never) and costs less than P3's
//! branch; a level resized to P3's size (`resized`) costs a whole P3 branch.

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
/// per-level branches (several levels used to be concatenated into one encoder), another for
/// the deeper levels at their own size.
pub fn layout_tag(levels: usize, deeper: crate::config::DeeperLevels) -> Option<&'static str> {
    use crate::config::DeeperLevels;
    (levels > 1).then_some(match deeper {
        DeeperLevels::Resized => "a branch per level",
        DeeperLevels::OwnSize => "a branch per level, each at its own size",
    })
}

/// Concatenates two batches of F_t level by level (along the batch).
pub fn cat_batches(a: Vec<Tensor<4>>, b: Vec<Tensor<4>>) -> Vec<Tensor<4>> {
    a.into_iter().zip(b).map(|(a, b)| Tensor::cat(vec![a, b], 0)).collect()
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
    /// An encoder of F_t made of levels of `level_channels` channels each, shallowest first.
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

    /// One branch on its level's map, to [`BRANCH_WIDTH`] values: it pools after the blocks of
    /// [`POOL_AFTER`] while its map is at least twice `floor` (the size P3's branch ends at) in
    /// both directions.
    fn branch(&self, blocks: &[ResBlock], x: Tensor<4>, floor: [usize; 2]) -> Tensor<2> {
        let x = self.branch_map(blocks, x, floor);
        let [b, c, h, w] = x.dims();
        x.reshape([b, c, h * w]).mean_dim(2).reshape([b, c]) // global average pool
    }

    /// A branch's last map, before the global average pool.
    fn branch_map(&self, blocks: &[ResBlock], x: Tensor<4>, floor: [usize; 2]) -> Tensor<4> {
        let mut x = x;
        for (i, block) in blocks.iter().enumerate() {
            x = block.forward(x);
            let [_, _, h, w] = x.dims();
            if POOL_AFTER.contains(&i) && h >= 2 * floor[0] && w >= 2 * floor[1] {
                x = self.pool.forward(x);
            }
        }
        x
    }

    /// F_t, one map per level, shallowest (P3) first; a deeper level's map may be smaller.
    ///
    /// # Shapes
    /// `[b, c_l, h_l, w_l]` per level (P3's h, w >= 4) -> `[b, 256 * levels]`
    ///
    /// # Panics
    /// If the number of maps or their channels differ from the encoder's levels.
    pub fn forward(&self, levels: Vec<Tensor<4>>) -> Tensor<2> {
        assert_eq!(levels.len(), self.levels(), "one map per level");
        let [_, _, h0, w0] = levels[0].dims();
        let floor = [h0 / 4, w0 / 4]; // where P3's two pools take it
        let branches = std::iter::once(self.blocks.as_slice()).chain(self.deeper.iter().map(|b| b.blocks.as_slice()));
        let mut outs: Vec<Tensor<2>> = branches
            .zip(levels)
            .map(|(blocks, x)| {
                assert_eq!(x.dims()[1], blocks[0].in_channels(), "channels of a level");
                self.branch(blocks, x, floor)
            })
            .collect();
        if outs.len() == 1 {
            return outs.pop().expect("one level"); // the paper's one level: no concatenation
        }
        Tensor::cat(outs, 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::{BackendKind, device};
    use burn::tensor::Distribution;

    #[test]
    fn a_branch_pools_down_to_where_p3s_branch_ends_and_no_further() {
        let _rng = crate::backend::rng_lock();
        let dev = device(BackendKind::Flex, 1);
        let e = Encoder::new(&[4, 4], &dev);
        let floor = [4, 5]; // P3 of a 128 x 160 image is 16 x 20; two pools take it to 4 x 5
        let last = |blocks: &[ResBlock], h, w| {
            let x = Tensor::<4>::random([1, 4, h, w], Distribution::Normal(0.0, 1.0), &dev);
            e.branch_map(blocks, x, floor).dims()
        };
        // P3 pools twice, P4 (8 x 10) once, P5 (4 x 5) and the smaller P6, P7 never; a deeper
        // level resized to P3's size pools twice as P3 does.
        let deeper = &e.deeper[0].blocks;
        assert_eq!(last(&e.blocks, 16, 20), [1, 256, 4, 5]);
        assert_eq!(last(deeper, 8, 10), [1, 256, 4, 5]);
        assert_eq!(last(deeper, 4, 5), [1, 256, 4, 5]);
        assert_eq!(last(deeper, 2, 3), [1, 256, 2, 3]);
        assert_eq!(last(deeper, 1, 2), [1, 256, 1, 2]);
        assert_eq!(last(deeper, 16, 20), [1, 256, 4, 5]);
        // An odd P3 (15 x 17) still pools twice, to 3 x 4; its P4 (8 x 9) then once.
        assert_eq!(
            e.branch_map(&e.blocks, Tensor::random([1, 4, 15, 17], Distribution::Normal(0.0, 1.0), &dev), [3, 4])
                .dims(),
            [1, 256, 3, 4]
        );
        assert_eq!(
            e.branch_map(deeper, Tensor::random([1, 4, 8, 9], Distribution::Normal(0.0, 1.0), &dev), [3, 4]).dims(),
            [1, 256, 4, 4]
        );
    }
}
