//! One even-parity bit a word: a read that finds an odd number of ones across the word and
//! its parity bit sees an error (it cannot say which bit); an even number of flipped bits
//! reads as clean.

use super::Overhead;

/// One extra bit for a word of `bits` bits.
pub fn overhead(bits: u32) -> Overhead {
    Overhead {
        data_bits: bits,
        extra_bits: 1,
    }
}

/// The parity bit of `word`: set when the word has an odd number of ones.
pub fn encode(word: u32) -> bool {
    word.count_ones() & 1 == 1
}

/// Whether a read of `word` with its stored parity bit sees an error.
pub fn detects(word: u32, parity: bool) -> bool {
    encode(word) != parity
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_odd_number_of_flips_is_seen_and_an_even_one_missed() {
        let word = 0b1011_0000_1111_0001u32;
        let parity = encode(word);
        assert!(!parity, "eight ones");
        assert!(!detects(word, parity));
        assert!(detects(word ^ 1, parity));
        assert!(!detects(word ^ 0b11, parity), "two flips pass");
        assert!(detects(word ^ 0b111, parity));
        // A flip of the parity bit itself is an error too.
        assert!(detects(word, !parity));
        assert_eq!(overhead(16).fraction(), 1.0 / 16.0);
    }
}
