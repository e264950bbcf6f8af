//! Redundancy codes for memory words, exactly as the hardware behaves: the baselines the
//! paper argues are too costly for edge systems, here so that their cost and coverage can be
//! measured against the range guard.
//!
//! - [`secded`]: a Hamming SEC-DED (72, 64) code per 64-bit group of data: single errors
//!   corrected, double errors detected, and three or more may pass silently or be
//!   "corrected" into a wrong word, as the code does.
//! - [`parity`]: one even-parity bit a word: an odd number of flipped bits detected, an
//!   even number missed.
//! - [`tmr`]: triple modular redundancy, three copies voted bit by bit.
//!
//! Each code states its memory overhead in extra bits ([`Overhead`]); what a read costs is
//! for the benches to measure.

pub mod parity;
pub mod secded;
pub mod tmr;

/// The extra memory a code stores: `extra_bits` for every `data_bits` of data.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Overhead {
    /// Data bits a unit of the code protects.
    pub data_bits: u32,
    /// Extra bits it stores for them.
    pub extra_bits: u32,
}

impl Overhead {
    /// Extra bits as a fraction of the data bits (0.125 for SEC-DED (72, 64)).
    pub fn fraction(&self) -> f64 {
        self.extra_bits as f64 / self.data_bits as f64
    }
}
