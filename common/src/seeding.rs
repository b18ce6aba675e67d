//! Seeded random streams: one per (actor, env copy), one per actor for action sampling and one
//! per evaluation episode, all derived from the run's master seed, so a run is reproducible, no
//! two streams overlap, and no stream depends on which process draws it.

use rand::rngs::StdRng;
use rand::SeedableRng;

/// SplitMix64 finaliser: decorrelates nearby integers.
pub fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The stream for purpose `purpose` of actor `actor`, env copy `index`.
pub fn stream(seed: u64, actor: u64, purpose: u64, index: u64) -> StdRng {
    StdRng::seed_from_u64(mix(mix(mix(seed) ^ actor) ^ (purpose << 32) ^ index))
}

/// Purpose codes of [`stream`].
pub mod purpose {
    /// Environment resets of one env copy.
    pub const ENV: u64 = 1;
    /// Action sampling of one actor.
    pub const ACTION: u64 = 2;
    /// Evaluation episodes (index: the episode).
    pub const EVAL: u64 = 3;
    /// Random actions of one evaluation episode (the random control; index: the episode).
    pub const EVAL_ACTION: u64 = 4;
}

/// Seed of the final (and `dail eval`) evaluation: distinct from every training-time stream.
pub fn final_eval_seed(seed: u64) -> u64 {
    mix(seed ^ 0x5EED_E7A1)
}
