//! The one place that makes the burn `Device`: the Flex CPU backend by default (measured
//! ~27x faster than NdArray for training here), NdArray selectable; and [`conv`], the policy
//! encoder's convolution with its own weight gradient.

pub mod conv;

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

/// While alive, this thread treats subnormal floats as zero (x86-64's MXCSR flush-to-zero and
/// denormals-are-zero bits; a no-op elsewhere); dropping it restores the previous mode.
///
/// Long optimiser runs on small heads drift some values into the subnormal range, where every
/// multiply takes a slow microcode path.
// NOTE: MXCSR is per thread: this covers work on the calling thread only.
pub struct FlushSubnormals {
    #[cfg(target_arch = "x86_64")]
    saved: u32,
}

/// MXCSR's flush-to-zero (bit 15) and denormals-are-zero (bit 6).
#[cfg(target_arch = "x86_64")]
const FTZ_DAZ: u32 = 0x8040;

impl FlushSubnormals {
    /// Switches the calling thread to flushing subnormals.
    #[allow(deprecated)] // _mm_getcsr/_mm_setcsr: the replacement is inline assembly
    pub fn on() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            // SAFETY: reading and setting MXCSR's FTZ and DAZ bits changes only how this
            // thread's SSE/AVX arithmetic treats subnormals; no memory is involved.
            let saved = unsafe { std::arch::x86_64::_mm_getcsr() };
            unsafe { std::arch::x86_64::_mm_setcsr(saved | FTZ_DAZ) };
            Self { saved }
        }
        #[cfg(not(target_arch = "x86_64"))]
        Self {}
    }
}

impl Drop for FlushSubnormals {
    #[allow(deprecated)]
    fn drop(&mut self) {
        // SAFETY: restores the mode saved by `on`.
        #[cfg(target_arch = "x86_64")]
        unsafe {
            std::arch::x86_64::_mm_setcsr(self.saved)
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn subnormal_results_are_flushed_while_the_guard_lives() {
        let product = || std::hint::black_box(1.0e-30f32) * std::hint::black_box(1.0e-10f32);
        assert!(product() > 0.0 && !product().is_normal(), "1e-40 is subnormal");
        {
            let _ftz = FlushSubnormals::on();
            assert_eq!(product(), 0.0);
            // Subnormal inputs count as zero too.
            assert_eq!(std::hint::black_box(1.0e-40f32) * std::hint::black_box(2.0f32), 0.0);
        }
        assert!(product() > 0.0, "the mode is restored on drop");
    }
}
