//! The policy (Section III-C): the encoder of F_t, the head that reads F_t, D_t, C_t and HA_t,
//! and the action predictor; plus the plain-Rust inputs and the mask of valid moves.

pub mod encoder;
pub mod input;
pub mod net;

pub use net::{Policy, PolicyHeads, PolicyInput};

use crate::artifacts::PolicyFiles;
use crate::config::ExperimentConfig;
use crate::grid::ViewGrid;
use anyhow::Result;
use burn::tensor::Device;
use input::FeatureTable;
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
    let levels = table.level_channels.len();
    let hint = if levels > 1 {
        format!(
            " (a {levels}-level policy has an encoder branch per level; one trained before that layout must be retrained)"
        )
    } else {
        String::new()
    };
    let policy = Policy::new(&table.level_channels, table.box_values, grid.n_views() + grid.n_scale(), device);
    let policy = crate::training::load_module_hinted(policy, &files.weights(), &hint)?;
    Ok((policy, cfg))
}

/// encoder(F_t) of the records `records` under `policy` (eval mode, batches of 128), as rows of
/// a table-sized buffer `[table.len() * 256 L]` (zeros at the other records): what the heads
/// read when the same images come back step after step.
pub fn embed_records(policy: &Policy, table: &FeatureTable, records: &[usize], device: &Device) -> Vec<f32> {
    let width = policy.embedding_width();
    let mut out = vec![0.0f32; table.len() * width];
    for chunk in records.chunks(128) {
        let e = policy.encode(table.features_tensor(chunk, device));
        let e: Vec<f32> = e.into_data().try_to_vec::<f32>().expect("float embeddings");
        for (&r, row) in chunk.iter().zip(e.chunks(width)) {
            out[r * width..(r + 1) * width].copy_from_slice(row);
        }
    }
    out
}
