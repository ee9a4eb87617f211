//! The one place that makes the burn `Device`: the Flex CPU backend by default (measured
//! ~27x faster than NdArray for training here), NdArray selectable.

use burn::tensor::Device;
use serde::{Deserialize, Serialize};

/// The CPU backends aod can run on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum BackendKind {
    /// burn's Flex CPU backend (default).
    #[default]
    Flex,
    /// burn's NdArray backend (slow convolution backward; for comparison).
    Ndarray,
}

/// The inference device of `kind`, seeded.
pub fn device(kind: BackendKind, seed: u64) -> Device {
    let dev = match kind {
        BackendKind::Flex => Device::flex(),
        #[allow(deprecated)]
        BackendKind::Ndarray => Device::ndarray(),
    };
    dev.seed(seed);
    dev
}

/// The training device of `kind` (the same device with autodiff), seeded.
pub fn training_device(kind: BackendKind, seed: u64) -> Device {
    device(kind, seed).autodiff()
}

/// Serialises the unit tests that seed burn's RNG or draw from it: Flex keeps one RNG for the
/// whole process, so a test running beside another would see its draws interleaved.
#[cfg(test)]
pub(crate) fn rng_lock() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}
