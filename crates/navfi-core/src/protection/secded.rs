//! Hamming SEC-DED (72, 64): 64 data bits, 7 Hamming check bits and one overall parity bit.
//!
//! The codeword's bits are numbered 0..72: position 0 is the overall parity bit, positions
//! 1, 2, 4, ..., 64 (the powers of two) the Hamming check bits, and the 64 other positions
//! (3, 5, 6, 7, 9, ...) the data bits in order, data bit 0 at position 3. The Hamming check
//! bits make the XOR of the positions of all set bits 0; the overall bit makes the number of
//! set bits even. A read computes the syndrome (that XOR) and the overall parity:
//!
//! | syndrome | parity | read as |
//! |---|---|---|
//! | 0 | even | clean |
//! | any | odd | one error, at the syndrome's position (0: the parity bit), corrected; a syndrome past 71 is detected |
//! | not 0 | even | two errors: detected, not corrected |
//!
//! Three errors have odd parity and are "corrected" at the position their syndrome names:
//! into a fourth wrong bit when that is a data position, silently.

use super::Overhead;

/// What the code stores beyond the data: 8 bits for 64.
pub const OVERHEAD: Overhead = Overhead {
    data_bits: 64,
    extra_bits: 8,
};

/// The codeword position of each data bit (`DATA_POSITIONS[k]` for data bit `k`).
const DATA_POSITIONS: [u8; 64] = data_positions();

const fn data_positions() -> [u8; 64] {
    let mut positions = [0u8; 64];
    let (mut k, mut position) = (0, 1u8);
    while k < 64 {
        position += 1;
        if !position.is_power_of_two() {
            positions[k] = position;
            k += 1;
        }
    }
    positions
}

/// For each check bit i, the data bits whose position has bit i set.
const SYNDROME_MASKS: [u64; 7] = syndrome_masks();

const fn syndrome_masks() -> [u64; 7] {
    let mut masks = [0u64; 7];
    let mut k = 0;
    while k < 64 {
        let mut i = 0;
        while i < 7 {
            if DATA_POSITIONS[k] & (1 << i) != 0 {
                masks[i] |= 1 << k;
            }
            i += 1;
        }
        k += 1;
    }
    masks
}

/// XOR of the positions of the set data bits: bit i is the parity of the data under mask i
/// (seven population counts, not a loop over the set bits).
fn data_syndrome(data: u64) -> u32 {
    let mut syndrome = 0u32;
    for (i, mask) in SYNDROME_MASKS.iter().enumerate() {
        syndrome |= ((data & mask).count_ones() & 1) << i;
    }
    syndrome
}

/// The 8 check bits of `data`: bit `i` (0..7) the Hamming check bit at position 2^i, bit 7
/// the overall parity bit.
pub fn encode(data: u64) -> u8 {
    let hamming = data_syndrome(data) as u8 & 0x7f;
    let ones = data.count_ones() + hamming.count_ones();
    hamming | (((ones & 1) as u8) << 7)
}

/// What a read of a codeword found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decoded {
    /// No error seen; the data as stored.
    Clean(u64),
    /// One error seen and corrected (or an error in a check bit, which leaves the data as it
    /// was): the data after the correction, and the codeword position corrected. Three
    /// errors read this way too, at a wrong position.
    Corrected {
        /// The data as corrected.
        data: u64,
        /// The codeword position (0..72) the decoder flipped back.
        position: u32,
    },
    /// An error the code cannot correct (two errors, or a syndrome outside the word): the
    /// data as read, uncorrected.
    Detected(u64),
}

impl Decoded {
    /// The data the read returns.
    pub fn data(&self) -> u64 {
        match *self {
            Self::Clean(data) | Self::Corrected { data, .. } | Self::Detected(data) => data,
        }
    }
}

/// Reads the codeword of `data` and `check` (as stored, faults included).
pub fn decode(data: u64, check: u8) -> Decoded {
    let syndrome = data_syndrome(data) ^ (check as u32 & 0x7f);
    let odd = (data.count_ones() + check.count_ones()) & 1 == 1;
    match (syndrome, odd) {
        (0, false) => Decoded::Clean(data),
        (0, true) => Decoded::Corrected { data, position: 0 },
        (s, true) if s.is_power_of_two() => Decoded::Corrected { data, position: s },
        (s, true) => match DATA_POSITIONS.iter().position(|&p| p as u32 == s) {
            Some(k) => Decoded::Corrected {
                data: data ^ (1 << k),
                position: s,
            },
            None => Decoded::Detected(data),
        },
        (_, false) => Decoded::Detected(data),
    }
}

/// Flips codeword position `position` (0..72) of (`data`, `check`): what a fault in the
/// stored codeword does. Panics past 71.
pub fn flip(data: u64, check: u8, position: u32) -> (u64, u8) {
    assert!(position < 72, "SEC-DED (72, 64) has positions 0..72");
    if position == 0 {
        return (data, check ^ 0x80);
    }
    if position.is_power_of_two() {
        return (data, check ^ (1 << position.trailing_zeros()));
    }
    let k = DATA_POSITIONS
        .iter()
        .position(|&p| p as u32 == position)
        .expect("a non-power-of-two position below 72 holds data");
    (data ^ (1 << k), check)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_check_bits_of_small_words_are_the_hand_computed_ones() {
        assert_eq!(encode(0), 0);
        // Data bit 0 sits at position 3 = 0b11: check bits 1 and 2 set, three ones, so the
        // overall bit is set too.
        assert_eq!(encode(1), 0b1000_0011);
        // Data bit 1 at position 5 = 0b101: check bits 1 and 4, overall set.
        assert_eq!(encode(2), 0b1000_0101);
        // Both: 3 ^ 5 = 6 = 0b110: check bits 2 and 4; four ones, overall clear.
        assert_eq!(encode(3), 0b0000_0110);
        assert_eq!(DATA_POSITIONS[..4], [3, 5, 6, 7]);
        // The masks' syndrome is the XOR of the set bits' positions, for any word.
        for data in [0x0123_4567_89ab_cdefu64, u64::MAX, 1 << 63] {
            let xor = (0..64)
                .filter(|k| data >> k & 1 == 1)
                .fold(0u32, |s, k| s ^ DATA_POSITIONS[k] as u32);
            assert_eq!(data_syndrome(data), xor);
        }
        assert_eq!(DATA_POSITIONS[63], 71);
        assert_eq!(OVERHEAD.fraction(), 0.125);
    }

    #[test]
    fn every_single_error_is_corrected_and_every_double_detected() {
        for data in [
            0u64,
            1,
            0xdead_beef_0123_4567,
            u64::MAX,
            0x8000_0000_0000_0001,
        ] {
            let check = encode(data);
            assert_eq!(decode(data, check), Decoded::Clean(data));
            for a in 0..72 {
                let (d, c) = flip(data, check, a);
                assert_eq!(
                    decode(d, c),
                    Decoded::Corrected { data, position: a },
                    "single error at {a}"
                );
                for b in a + 1..72 {
                    let (d, c) = flip(d, c, b);
                    assert_eq!(decode(d, c), Decoded::Detected(d), "double at {a}, {b}");
                }
            }
        }
    }

    #[test]
    fn a_known_double_is_detected_and_a_triple_passes_or_is_miscorrected() {
        let data = 0x0123_4567_89ab_cdef;
        let check = encode(data);
        // Data bits 0 and 1 (positions 3 and 5): syndrome 6, even parity: detected.
        let (d, c) = flip(data, check, 3);
        let (d, c) = flip(d, c, 5);
        assert_eq!(decode(d, c), Decoded::Detected(data ^ 0b11));
        // Positions 3, 5 and 6 XOR to 0 with odd parity: read as an error in the parity bit,
        // the three data errors returned silently.
        let (d, c) = flip(d, c, 6);
        assert_eq!(
            decode(d, c),
            Decoded::Corrected {
                data: data ^ 0b111,
                position: 0
            }
        );
        // Positions 3, 5 and 9 XOR to 15 (data bit 10): "corrected" into a fourth error.
        let (d, c) = flip(data, check, 3);
        let (d, c) = flip(d, c, 5);
        let (d, c) = flip(d, c, 9);
        let position_15 = DATA_POSITIONS.iter().position(|&p| p == 15).unwrap();
        assert_eq!(position_15, 10);
        let nine = DATA_POSITIONS.iter().position(|&p| p == 9).unwrap();
        assert_eq!(
            decode(d, c),
            Decoded::Corrected {
                data: data ^ 0b11 ^ (1 << nine) ^ (1 << position_15),
                position: 15
            }
        );
    }
}
