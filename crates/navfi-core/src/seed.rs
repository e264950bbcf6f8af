//! Trial seeds: every trial's randomness derived from (campaign seed, point key, repetition).
//!
//! A trial never draws from a shared generator, so its result does not depend on thread
//! count, order, shard or resumption. The derivation is fixed and documented so that another
//! tool (or a later navfi) can reproduce it:
//!
//! ```text
//! mix(z)    = splitmix64 finaliser of z + 0x9E3779B97F4A7C15:
//!             z = (z ^ z >> 30) * 0xBF58476D1CE4E5B9; z = (z ^ z >> 27) * 0x94D049BB133111EB;
//!             z ^ z >> 31                                  (wrapping arithmetic on u64)
//! fnv1a(s)  = 64-bit FNV-1a of the UTF-8 bytes of s
//! seed      = mix(mix(mix(campaign_seed) ^ fnv1a(point_key)) ^ repetition)
//! stream(s) = Xoshiro256PlusPlus::seed_from_u64(mix(seed ^ fnv1a(purpose)))
//! ```
//!
//! `seed_from_u64` of rand_xoshiro 0.8 expands the 64-bit seed with SplitMix64. Separate
//! purposes ("faults", "exploration", ...) give separate streams, so that adding a fault, or a
//! mitigation, does not shift the random numbers the rest of the trial sees: paired designs
//! compare like with like.

use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

/// The random generator of a trial stream: portable and fast (pinned by golden tests).
pub type TrialRng = Xoshiro256PlusPlus;

/// The 64-bit seed of one trial; see the [module docs](self) for its derivation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(transparent)]
pub struct TrialSeed(u64);

impl TrialSeed {
    /// The seed of repetition `repetition` of the point whose canonical key is `point_key`,
    /// in the campaign seeded with `campaign_seed`.
    pub fn derive(campaign_seed: u64, point_key: &str, repetition: u64) -> Self {
        Self(mix(mix(mix(campaign_seed) ^ fnv1a(point_key)) ^ repetition))
    }

    /// A seed given directly (from a store or a command line).
    pub const fn from_value(value: u64) -> Self {
        Self(value)
    }

    /// The seed's value.
    pub const fn value(&self) -> u64 {
        self.0
    }

    /// The independent stream of this trial for `purpose`.
    pub fn stream(&self, purpose: &str) -> TrialRng {
        TrialRng::seed_from_u64(mix(self.0 ^ fnv1a(purpose)))
    }
}

/// The splitmix64 step: a bijective mixer of `z + 0x9E3779B97F4A7C15`.
pub const fn mix(z: u64) -> u64 {
    let mut z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// 64-bit FNV-1a of the bytes of `text`.
pub const fn fnv1a(text: &str) -> u64 {
    fnv1a_bytes(text.as_bytes())
}

/// 64-bit FNV-1a of `bytes` (file checksums).
pub const fn fnv1a_bytes(bytes: &[u8]) -> u64 {
    let mut hash = 0xCBF2_9CE4_8422_2325u64;
    let mut i = 0;
    while i < bytes.len() {
        hash = (hash ^ bytes[i] as u64).wrapping_mul(0x0000_0100_0000_01B3);
        i += 1;
    }
    hash
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn reference_values_of_the_building_blocks() {
        // Published test vectors: FNV-1a("") and FNV-1a("a"); splitmix64 from state 0.
        assert_eq!(fnv1a(""), 0xCBF2_9CE4_8422_2325);
        assert_eq!(fnv1a("a"), 0xAF63_DC4C_8601_EC8C);
        assert_eq!(mix(0), 0xE220_A839_7B1D_CDAF);
    }

    #[test]
    fn seeds_differ_by_every_input() {
        let base = TrialSeed::derive(1, "ber=0.01", 0);
        assert_ne!(base, TrialSeed::derive(2, "ber=0.01", 0));
        assert_ne!(base, TrialSeed::derive(1, "ber=0.02", 0));
        assert_ne!(base, TrialSeed::derive(1, "ber=0.01", 1));
        assert_eq!(base, TrialSeed::derive(1, "ber=0.01", 0));
        let mut a = base.stream("faults");
        let mut b = base.stream("exploration");
        assert_ne!(a.next_u64(), b.next_u64());
    }
}
