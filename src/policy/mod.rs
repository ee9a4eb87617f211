//! The policy (Section III-C): the encoder of F_t, the head that reads F_t, D_t, C_t and HA_t,
//! and the action predictor; plus the plain-Rust inputs and the mask of valid moves.

pub mod dccl;
pub mod encoder;
pub mod input;
pub mod net;

pub use dccl::{DcclAgent, DcclNet, DcclTable};
pub use net::{Policy, PolicyHeads, PolicyInput};

use crate::artifacts::PolicyFiles;
use crate::cache::LevelShape;
use crate::config::{ExperimentConfig, PolicyConfig};
use crate::grid::{Action, CameraState, ViewGrid};
use anyhow::Result;
use burn::tensor::{Device, Tensor};
use input::{FeatureTable, Observation};
use net::HISTORY;

/// A trained Q-network with the inputs it reads, as the evaluation, the checkpoint choice and
/// the deployed loop run it: each record's images encoded once, then heads per step.
pub trait Agent: Sync {
    /// FPN levels it reads.
    fn levels(&self) -> usize;

    /// Its per-record embeddings of `records` (eval mode) as rows of a buffer with a row for
    /// every record of its table (zeros at the others).
    fn embed_records(&self, records: &[usize], device: &Device) -> Vec<f32>;

    /// Q-values `[b * n_actions]` (row-major) of `obs` from [`Agent::embed_records`]' buffer.
    fn q_from_embeddings(&self, emb: &[f32], grid: &ViewGrid, obs: &[Observation], device: &Device) -> Vec<f32>;

    /// Q-values `[7]` of one live image: the detector's maps of its levels (each
    /// `[channels, h, w]` at its own size), its boxes vector D_t, the camera state and history.
    fn q_live(
        &self,
        maps: &[Vec<f32>],
        boxes: &[f32],
        grid: &ViewGrid,
        state: CameraState,
        history: &[Option<Action>; HISTORY],
        device: &Device,
    ) -> Vec<f32>;
}

/// The paper's policy with the table it reads and the inputs it was trained with.
pub struct AodAgent<'a> {
    /// The policy (eval mode).
    pub policy: Policy,
    /// Its inputs.
    pub table: &'a FeatureTable,
    /// Which inputs reach it (D_t and C_t may be switched off).
    pub inputs: PolicyConfig,
    /// The shapes of the levels it reads, for live maps.
    pub shapes: Vec<LevelShape>,
}

impl<'a> AodAgent<'a> {
    /// `policy` reading `table`, trained with `inputs`, over a cache whose levels are `levels`.
    pub fn new(policy: Policy, table: &'a FeatureTable, inputs: &PolicyConfig, levels: &[LevelShape]) -> Self {
        let shapes = levels[..inputs.feature_levels].to_vec();
        Self { policy, table, inputs: inputs.clone(), shapes }
    }
}

impl Agent for AodAgent<'_> {
    fn levels(&self) -> usize {
        self.inputs.feature_levels
    }

    fn embed_records(&self, records: &[usize], device: &Device) -> Vec<f32> {
        embed_records(&self.policy, self.table, records, device)
    }

    fn q_from_embeddings(&self, emb: &[f32], grid: &ViewGrid, obs: &[Observation], device: &Device) -> Vec<f32> {
        let width = self.policy.embedding_width();
        self.policy
            .head(input::embedding_tensor(emb, width, obs, device), &input::side_input(self.table, grid, obs, device))
            .into_data()
            .try_to_vec::<f32>()
            .expect("float values")
    }

    fn q_live(
        &self,
        maps: &[Vec<f32>],
        boxes: &[f32],
        grid: &ViewGrid,
        state: CameraState,
        history: &[Option<Action>; HISTORY],
        device: &Device,
    ) -> Vec<f32> {
        let mut boxes = boxes.to_vec();
        if !self.inputs.boxes_input {
            boxes.fill(0.0);
        }
        let input = PolicyInput {
            features: input::live_features(maps, &self.shapes, &self.table.shapes, device),
            boxes: input::rows_tensor(&[boxes], self.table.box_values, device),
            camera: input::rows_tensor(&[self.table.camera(grid, state)], grid.camera_values(), device),
            history: input::rows_tensor(
                &[input::history_one_hot(history, grid.n_actions())],
                HISTORY * grid.n_actions(),
                device,
            ),
        };
        self.policy.forward(&input).into_data().try_to_vec::<f32>().expect("float values")
    }
}
use std::path::Path;

/// Loads the trained policy of folder `dir` for inputs shaped as `table` on `grid`, with the
/// config it was trained with. Its weights must be the ones its training finished with, made
/// from the inputs `made_from` names (`("cache", id)`); else the error names `make_with`.
pub fn load_policy(
    dir: &Path,
    table: &FeatureTable,
    grid: &ViewGrid,
    device: &Device,
    made_from: &[(&str, &str)],
    make_with: &str,
) -> Result<(Policy, ExperimentConfig)> {
    let files = PolicyFiles::new(dir);
    // The weights as training finished them, trained on the inputs in use now.
    crate::provenance::check(dir, made_from, make_with)?;
    let cfg = ExperimentConfig::load(&files.config())?;
    let levels = table.shapes.len();
    let hint = if levels > 1 {
        format!(
            " (a {levels}-level policy has an encoder branch per level; one trained before that layout must be retrained)"
        )
    } else {
        String::new()
    };
    let policy = Policy::for_grid(&table.level_channels(), table.box_values, grid, device);
    let policy = crate::training::load_module_hinted(policy, &files.weights(), &hint)?;
    Ok((policy, cfg))
}

/// encoder(F_t) of the records `records` under `policy` (eval mode, batches of 128), as rows of
/// a table-sized buffer `[table.len() * 256 L]` (zeros at the other records): what the heads
/// read when the same images come back step after step.
pub fn embed_records(policy: &Policy, table: &FeatureTable, records: &[usize], device: &Device) -> Vec<f32> {
    embed_in_batches(table.len(), policy.embedding_width(), records, |chunk| {
        policy.encode(table.features_tensor(chunk, device))
    })
}

/// `encode` of `records` in batches of 128, as `width`-wide rows of a buffer with a row for each
/// of `len` records (zeros at the others).
pub fn embed_in_batches(
    len: usize,
    width: usize,
    records: &[usize],
    encode: impl Fn(&[usize]) -> Tensor<2>,
) -> Vec<f32> {
    let mut out = vec![0.0f32; len * width];
    for chunk in records.chunks(128) {
        let e: Vec<f32> = encode(chunk).into_data().try_to_vec::<f32>().expect("float embeddings");
        for (&r, row) in chunk.iter().zip(e.chunks(width)) {
            out[r * width..(r + 1) * width].copy_from_slice(row);
        }
    }
    out
}
