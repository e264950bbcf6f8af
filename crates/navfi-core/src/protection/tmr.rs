//! Triple modular redundancy: a word stored three times, read as the bitwise majority of the
//! copies. Faults strike each copy on their own: a bit is read wrong only where two copies
//! are wrong at that bit.

use super::Overhead;

/// Two extra copies of a word of `bits` bits.
pub fn overhead(bits: u32) -> Overhead {
    Overhead {
        data_bits: bits,
        extra_bits: 2 * bits,
    }
}

/// The bitwise majority of three copies.
pub fn vote(a: u32, b: u32, c: u32) -> u32 {
    (a & b) | (a & c) | (b & c)
}

/// The bits where the copies disagree (what a scrubber would see and repair).
pub fn disagreement(a: u32, b: u32, c: u32) -> u32 {
    (a ^ b) | (a ^ c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_wrong_copy_a_bit_is_outvoted_and_two_are_not() {
        let word = 0x3c5au32;
        assert_eq!(vote(word, word, word), word);
        // Each copy wrong at other bits: every bit outvoted.
        assert_eq!(vote(word ^ 1, word ^ 2, word ^ 4), word);
        assert_eq!(disagreement(word ^ 1, word ^ 2, word ^ 4), 0b111);
        // Two copies wrong at the same bit: that bit reads wrong.
        assert_eq!(vote(word ^ 8, word ^ 8, word), word ^ 8);
        assert_eq!(vote(word ^ 8, word ^ 9, word ^ 1), word ^ 9);
        assert_eq!(overhead(16).fraction(), 2.0);
    }
}
