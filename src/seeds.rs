//! Seeds: [`mix_seed`] derives every stage's seed from the master seed and a named salt, so
//! the salts that must agree across files (the BC device in behaviour cloning and in the
//! ablations' shared BC, say) are spelt once, here. Changing a salt changes results.

/// The detector's per-epoch shuffles and augmentations.
pub const DETECTOR_EPOCH: u64 = 0xDE7;
/// Faster R-CNN's anchor and RoI sampling, per training step.
pub const DETECTOR_SAMPLING: u64 = 0xDE75;
/// A held-out fold detector's seed.
pub const HELDOUT_FOLD: u64 = 0xF01D;
/// Behaviour cloning: its training device (initialisation) and, with the epoch, its shuffles.
pub const BC: u64 = 0xBC;
/// Behaviour cloning: which samples are mirrored (`bc.hflip_probability`), mixed after [`BC`]
/// and the epoch.
pub const BC_MIRROR: u64 = 0xF11B;
/// Double DQN from behaviour cloning: the training device.
pub const DQN_DEVICE: u64 = 0xD9;
/// Double DQN: the exploration and replay draws, mixed after [`DQN_DEVICE`].
pub const DQN_DRAWS: u64 = 1;
/// The DCCL baseline: the training device (a fresh policy's initialisation).
pub const DCCL_DEVICE: u64 = 0xDC;
/// The DCCL baseline: the exploration and replay draws, mixed after [`DCCL_DEVICE`].
pub const DCCL_DRAWS: u64 = 1;
/// An RL-only ablation row: the training device (a fresh policy's initialisation).
pub const RL_ONLY_DEVICE: u64 = 0xAB;
/// The `random` baseline's draws.
pub const RANDOM_POLICY: u64 = 0xE7A1;
/// The dataset generator's per-view render noise.
pub const RENDER_VIEW: u64 = 0x5E45;
/// The dataset generator's train/test split.
pub const SPLIT: u64 = 0x5911;

/// Mixes several numbers into one well-spread 64-bit seed (SplitMix64 finaliser per part).
pub fn mix_seed(parts: &[u64]) -> u64 {
    let mut h: u64 = 0x9E37_79B9_7F4A_7C15;
    for &p in parts {
        h ^= p.wrapping_add(0x9E37_79B9_7F4A_7C15).wrapping_add(h << 6).wrapping_add(h >> 2);
        h = splitmix(h);
    }
    h
}

/// SplitMix64's output function: a fast, well-mixing 64-bit hash.
pub fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_mix_every_part() {
        assert_ne!(mix_seed(&[1, 2]), mix_seed(&[2, 1]));
        assert_ne!(mix_seed(&[0]), mix_seed(&[0, 0]));
        assert_eq!(mix_seed(&[5, 6, 7]), mix_seed(&[5, 6, 7]));
        // The salts are distinct: no two stages draw the same stream by accident.
        let mut salts = vec![
            DETECTOR_EPOCH,
            DETECTOR_SAMPLING,
            HELDOUT_FOLD,
            BC,
            DQN_DEVICE,
            DCCL_DEVICE,
            RL_ONLY_DEVICE,
            RANDOM_POLICY,
        ];
        salts.extend([RENDER_VIEW, SPLIT]);
        let n = salts.len();
        salts.sort();
        salts.dedup();
        assert_eq!(salts.len(), n);
    }
}
