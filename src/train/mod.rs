//! Training the policy: behaviour cloning on the A-star experts, then Double DQN over the
//! cache environment; DCCL, the paper's baseline, as its authors built it; the data these stages read ([`RlData`]) and the
//! stages themselves as `aod train` and `aod run` call them.

pub mod bc;
pub mod checkpoint;
pub mod data;
pub mod dccl;
pub mod dqn;
pub mod env;
pub mod replay;
mod stages;

pub use data::{RlData, load_dataset};
pub use stages::{
    ExpertsFile, ExpertsOutcome, TrainOptions, bc_stage, dccl_stage, dqn_stage, experts_stage, read_experts,
};

use crate::grid::Action;
use crate::policy::input::rows_tensor;
use burn::tensor::activation::log_softmax;
use burn::tensor::{Device, Tensor};

/// Cross-entropy of `logits` `[b, n_actions]` against one-hot `targets` `[b, n_actions]`, mean over the batch
/// (L_BC and L_P, Eqs. 1 and 2).
pub(crate) fn cross_entropy(logits: Tensor<2>, targets: Tensor<2>) -> Tensor<1> {
    (log_softmax(logits, 1) * targets).sum_dim(1).mean().neg().reshape([1])
}

/// `[b, n_actions]` one-hot rows of `actions`.
pub(crate) fn actions_one_hot(
    actions: impl IntoIterator<Item = Action>,
    n_actions: usize,
    device: &Device,
) -> Tensor<2> {
    let rows: Vec<Vec<f32>> = actions
        .into_iter()
        .map(|a| {
            let mut v = vec![0.0; n_actions];
            v[a.index()] = 1.0;
            v
        })
        .collect();
    rows_tensor(&rows, n_actions, device)
}
