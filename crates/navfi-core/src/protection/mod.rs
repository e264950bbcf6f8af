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

/// A redundancy code over a buffer's words, as a campaign names it: what
/// [`crate::fault::ProtectedMemory`] applies when faults strike a coded memory.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Protection {
    /// SEC-DED (72, 64) over each 64-bit group of consecutive words (words of 8, 16 or 32
    /// bits): 8 check bits a group, which faults strike too.
    Secded,
    /// One even-parity bit a word; a detected word reads as zero (a one-read fault: the
    /// word is read again, clean).
    Parity,
    /// Three copies of every word, voted bit by bit; faults strike each copy on their own.
    Tmr,
}

impl Protection {
    /// The name in campaign files: `secded`, `parity`, `tmr`.
    pub const fn name(&self) -> &'static str {
        match self {
            Self::Secded => "secded",
            Self::Parity => "parity",
            Self::Tmr => "tmr",
        }
    }

    /// What the code adds to a write and to a read of its unit, in words: the operation
    /// counts the cost column of a report states (their time is the benches' to measure).
    pub const fn operations(&self) -> (&'static str, &'static str) {
        match self {
            Self::Secded => (
                "8 check bits a 64-bit group (8 masked population counts)",
                "the 8 check bits again, a syndrome, at most one bit corrected",
            ),
            Self::Parity => (
                "1 population count a word",
                "1 population count and a compare a word",
            ),
            Self::Tmr => (
                "2 extra stores a word",
                "2 extra loads and a bitwise vote (3 AND, 2 OR) a word",
            ),
        }
    }

    /// The extra memory for words of `bits` bits.
    pub fn overhead(&self, bits: u32) -> Overhead {
        match self {
            Self::Secded => secded::OVERHEAD,
            Self::Parity => parity::overhead(bits),
            Self::Tmr => tmr::overhead(bits),
        }
    }
}
