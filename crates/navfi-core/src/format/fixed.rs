//! Fixed point Q(s,i,f), in two's complement or sign-magnitude.

use rand::{Rng, RngExt};

/// How a signed fixed point word holds its integer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Encoding {
    /// The integer `k` in two's complement: range `[-2^i, 2^i - 2^-f]`, one zero.
    #[default]
    TwosComplement,
    /// The sign in the top bit and `|k|` in the bits below (the paper's "Q(sign, integer,
    /// fraction)" with the sign its own field): range `[-(2^i - 2^-f), 2^i - 2^-f]`. Two
    /// words mean zero: writes store +0 (word 0; a negative value that rounds to zero, and
    /// `-0.0`, store +0 too), and -0 (the sign bit alone, which only a fault makes) decodes
    /// to `+0.0`.
    SignMagnitude,
}

/// A fixed point format Q(s,i,f): `s` sign bits (0 or 1), `i` integer bits and `f` fraction
/// bits, `s + i + f` between 2 and 32. A word holds an integer `k` in its low `s + i + f`
/// bits, in two's complement (the default) or, for signed formats, as sign and magnitude
/// (see [`Encoding`]), and means `k * 2^-f`.
///
/// `i` may be negative (down to [`MIN_INTEGER_BITS`], so `f` is at most 64): the word then
/// holds only fraction bits below `2^i`, so Q(1,-2,9) is 8 bits over `[-0.25, 0.25)` in
/// steps of `2^-9`, the quantization range chosen from a weight bound (weight clipping,
/// Stutz et al., MLSys 2021), where a flipped sign bit moves a value by `2^i`, not 1.
///
/// Signed range: `[-2^i, 2^i - 2^-f]` (sign-magnitude: `[-(2^i - 2^-f), 2^i - 2^-f]`);
/// unsigned: `[0, 2^i - 2^-f]`; resolution `2^-f`. Both encoders saturate at the range ends
/// (`+inf` to the largest value, `-inf` to the smallest) and encode NaN as 0, since fixed
/// point has no NaN.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct FixedPoint {
    integer_bits: i8,
    fraction_bits: u8,
    encoding: Encoding,
    // Functions of Q(s,i,f) and the encoding, computed once for the hot paths (so equality
    // and hashing are still theirs); the sign bit is `min_int < 0`, which keeps the struct
    // at 56 bytes. Floats are kept as their bits to stay `Eq`.
    bits: u8,
    word_mask: u32,
    min_int: i64,
    max_int: i64,
    min_scaled: u64,
    max_scaled: u64,
    scale: u64,
    resolution: u64,
}

/// Smallest and largest total widths of a fixed point format.
pub const FIXED_BITS: std::ops::RangeInclusive<u32> = 2..=32;

/// The fewest integer bits a fixed point format may have (a range of `2^-32`).
pub const MIN_INTEGER_BITS: i8 = -32;

impl FixedPoint {
    /// Q(s,i,f), or `None` when `s > 1`, the width `s + i + f` is outside 2..=32 or `i` is
    /// below [`MIN_INTEGER_BITS`].
    pub const fn new(sign_bits: u8, integer_bits: i8, fraction_bits: u8) -> Option<Self> {
        Self::with_encoding(
            sign_bits,
            integer_bits,
            fraction_bits,
            Encoding::TwosComplement,
        )
    }

    /// Q(1,i,f) in sign-magnitude, or `None` when the width `1 + i + f` is outside 2..=32
    /// or `i` is below [`MIN_INTEGER_BITS`].
    pub const fn sign_magnitude(integer_bits: i8, fraction_bits: u8) -> Option<Self> {
        Self::with_encoding(1, integer_bits, fraction_bits, Encoding::SignMagnitude)
    }

    /// Q(s,i,f) in `encoding`, or `None` when `s > 1`, the width is outside 2..=32, `i` is
    /// below [`MIN_INTEGER_BITS`], or the encoding is sign-magnitude without a sign bit.
    pub const fn with_encoding(
        sign_bits: u8,
        integer_bits: i8,
        fraction_bits: u8,
        encoding: Encoding,
    ) -> Option<Self> {
        let total = sign_bits as i32 + integer_bits as i32 + fraction_bits as i32;
        if sign_bits > 1
            || integer_bits < MIN_INTEGER_BITS
            || total < *FIXED_BITS.start() as i32
            || total > *FIXED_BITS.end() as i32
        {
            return None;
        }
        let total = total as u32;
        let signed = sign_bits == 1;
        if !signed && matches!(encoding, Encoding::SignMagnitude) {
            return None;
        }
        let (min_int, max_int) = match (signed, encoding) {
            (false, _) => (0, (1i64 << total) - 1),
            (true, Encoding::TwosComplement) => (-(1i64 << (total - 1)), (1i64 << (total - 1)) - 1),
            (true, Encoding::SignMagnitude) => {
                (-((1i64 << (total - 1)) - 1), (1i64 << (total - 1)) - 1)
            }
        };
        Some(Self {
            integer_bits,
            fraction_bits,
            encoding,
            bits: total as u8,
            word_mask: u32::MAX >> (32 - total),
            min_int,
            max_int,
            min_scaled: (min_int as f64).to_bits(),
            max_scaled: (max_int as f64).to_bits(),
            scale: exp2_bits(fraction_bits as i32),
            resolution: exp2_bits(-(fraction_bits as i32)),
        })
    }

    /// Whether the format has a sign bit.
    pub const fn signed(&self) -> bool {
        self.min_int < 0
    }

    /// How a word holds its integer (unsigned formats report two's complement, which for
    /// them is plain binary).
    pub const fn encoding(&self) -> Encoding {
        self.encoding
    }

    /// Whether words hold sign and magnitude.
    #[inline]
    const fn is_sign_magnitude(&self) -> bool {
        matches!(self.encoding, Encoding::SignMagnitude)
    }

    /// Number of sign bits: 1 or 0.
    pub const fn sign_bits(&self) -> u8 {
        self.signed() as u8
    }

    /// Number of integer bits `i`; negative for a range narrower than `[-1, 1)`.
    pub const fn integer_bits(&self) -> i8 {
        self.integer_bits
    }

    /// Number of fraction bits `f`.
    pub const fn fraction_bits(&self) -> u8 {
        self.fraction_bits
    }

    /// Total width `s + i + f`, 2 to 32.
    #[inline]
    pub const fn bits(&self) -> u32 {
        self.bits as u32
    }

    /// Mask of the low `bits()` bits of a word.
    #[inline]
    pub const fn word_mask(&self) -> u32 {
        self.word_mask
    }

    /// The value of one step, `2^-f`.
    #[inline]
    pub fn resolution(&self) -> f64 {
        f64::from_bits(self.resolution)
    }

    /// Smallest representable value.
    pub fn min_value(&self) -> f64 {
        self.min_int as f64 * self.resolution()
    }

    /// Largest representable value.
    pub fn max_value(&self) -> f64 {
        self.max_int as f64 * self.resolution()
    }

    /// `scaled` clamped to the integer range and rounded to the nearest integer, ties to
    /// even, as the word holding it.
    ///
    /// Adding and subtracting 1.5 * 2^52 rounds any |z| < 2^51 to an integer, ties to even, in
    /// IEEE arithmetic, and leaves that integer in two's complement in the low bits of the
    /// sum: one add instead of a call to `rint`, which x86-64's baseline lacks. Clamping
    /// first is exact because the range ends are integers.
    /// In sign-magnitude the integer is read back from the sum's low 52 bits (which hold
    /// `2^51 + k`) and split into sign and magnitude; zero is always +0.
    #[inline]
    fn word_of_nearest(&self, scaled: f64) -> u32 {
        let clamped = self.clamp(scaled);
        let sum = (clamped + ROUNDING_MAGIC).to_bits();
        if self.is_sign_magnitude() {
            let k = (sum & ((1 << 52) - 1)) as i64 - (1 << 51);
            let sign = ((k < 0) as u32) << (self.bits - 1);
            sign | k.unsigned_abs() as u32
        } else {
            sum as u32 & self.word_mask
        }
    }

    /// `scaled` limited to the integer range.
    #[inline]
    fn clamp(&self, scaled: f64) -> f64 {
        scaled.clamp(
            f64::from_bits(self.min_scaled),
            f64::from_bits(self.max_scaled),
        )
    }

    /// `x * 2^f` exactly (f32 to f64 and a power of two lose nothing), NaN as 0.
    #[inline]
    fn scaled(&self, x: f32) -> f64 {
        if x.is_nan() {
            0.0
        } else {
            x as f64 * f64::from_bits(self.scale)
        }
    }

    /// Encodes `x` to the nearest representable value, ties to even, saturating.
    #[inline]
    pub fn encode(&self, x: f32) -> u32 {
        self.word_of_nearest(self.scaled(x))
    }

    /// Encodes `x` with stochastic rounding: rounds up from `x`'s lower neighbour with
    /// probability equal to the distance to it in steps, so the expected decoded value is `x`
    /// (within the range). Draws exactly one `f64` from `rng`, even when `x` is on the grid, so
    /// a caller's stream advances the same way whatever the values.
    #[inline]
    pub fn encode_stochastic<R: Rng + ?Sized>(&self, x: f32, rng: &mut R) -> u32 {
        self.encode_stochastic_with(x, rng.random::<f64>())
    }

    /// Stochastic rounding with the caller's uniform draw `uniform` in [0, 1): rounds up
    /// exactly when `uniform` is below the distance from `x`'s lower neighbour, in steps.
    #[inline]
    pub fn encode_stochastic_with(&self, x: f32, uniform: f64) -> u32 {
        let scaled = self.clamp(self.scaled(x));
        let nearest = (scaled + ROUNDING_MAGIC) - ROUNDING_MAGIC;
        let floor = if nearest > scaled {
            nearest - 1.0
        } else {
            nearest
        };
        let up = uniform < scaled - floor;
        self.word_of_nearest(floor + up as u8 as f64)
    }

    /// The integer a word holds (sign-extended for signed formats; sign-magnitude's -0 is
    /// 0); bits above `bits()` are ignored.
    #[inline]
    pub const fn int_of_word(&self, word: u32) -> i64 {
        let spare = 32 - self.bits as u32;
        if self.is_sign_magnitude() {
            let magnitude = (word & (self.word_mask >> 1)) as i64;
            if word & (1 << (self.bits - 1)) != 0 {
                -magnitude
            } else {
                magnitude
            }
        } else if self.signed() {
            ((word << spare) as i32 >> spare) as i64
        } else {
            (word & self.word_mask) as i64
        }
    }

    /// Decodes a word exactly.
    #[inline]
    pub fn decode_f64(&self, word: u32) -> f64 {
        self.int_of_word(word) as f64 * self.resolution()
    }

    /// Decodes a word to f32: exact for formats of up to 25 bits (signed) or 24 (unsigned),
    /// otherwise the nearest f32 (ties to even) of the exact value.
    #[inline]
    pub fn decode(&self, word: u32) -> f32 {
        self.decode_f64(word) as f32
    }
}

/// 1.5 * 2^52: see [`FixedPoint::word_of_nearest`].
const ROUNDING_MAGIC: f64 = 6_755_399_441_055_744.0;

/// The bits of `2^e` as an f64, for |e| well inside the exponent range.
const fn exp2_bits(e: i32) -> u64 {
    ((1023 + e) as u64) << 52
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_format_is_as_small_as_before_the_encoding() {
        assert_eq!(std::mem::size_of::<FixedPoint>(), 56);
        assert_eq!(std::mem::size_of::<crate::Format>(), 56);
    }

    #[test]
    fn widths_outside_two_to_thirty_two_are_refused() {
        assert!(FixedPoint::new(1, 0, 0).is_none());
        assert!(FixedPoint::new(1, 0, 1).is_some());
        assert!(FixedPoint::new(1, 15, 16).is_some());
        assert!(FixedPoint::new(1, 16, 16).is_none());
        assert!(FixedPoint::new(2, 3, 3).is_none());
    }

    #[test]
    fn q_1_4_11_range_and_words() {
        let q = FixedPoint::new(1, 4, 11).unwrap();
        assert_eq!(q.bits(), 16);
        assert_eq!(q.min_value(), -16.0);
        assert_eq!(q.max_value(), 16.0 - 1.0 / 2048.0);
        assert_eq!(q.encode(1.0), 0x0800);
        assert_eq!(q.encode(-1.0), 0xF800);
        assert_eq!(q.decode(0xF800), -1.0);
        assert_eq!(q.encode(100.0), 0x7FFF);
        assert_eq!(q.encode(-100.0), 0x8000);
        assert_eq!(q.encode(f32::NAN), 0);
        assert_eq!(q.encode(f32::INFINITY), 0x7FFF);
    }

    #[test]
    fn sign_magnitude_needs_a_sign_bit_and_is_symmetric() {
        assert!(FixedPoint::with_encoding(0, 4, 4, Encoding::SignMagnitude).is_none());
        assert!(FixedPoint::sign_magnitude(0, 0).is_none());
        assert!(FixedPoint::sign_magnitude(0, 1).is_some());
        assert!(FixedPoint::sign_magnitude(15, 16).is_some());
        assert!(FixedPoint::sign_magnitude(16, 16).is_none());
        let q = FixedPoint::sign_magnitude(4, 11).unwrap();
        assert_eq!(q.bits(), 16);
        assert_eq!(q.max_value(), 16.0 - 1.0 / 2048.0);
        assert_eq!(q.min_value(), -q.max_value());
        assert_ne!(q, FixedPoint::new(1, 4, 11).unwrap());
    }

    #[test]
    fn sign_magnitude_words() {
        let q = FixedPoint::sign_magnitude(4, 11).unwrap();
        assert_eq!(q.encode(1.0), 0x0800);
        assert_eq!(q.encode(-1.0), 0x8800);
        assert_eq!(q.decode(0x8800), -1.0);
        assert_eq!(q.encode(100.0), 0x7FFF);
        assert_eq!(q.encode(-100.0), 0xFFFF);
        assert_eq!(q.encode(f32::NEG_INFINITY), 0xFFFF);
        assert_eq!(q.encode(f32::NAN), 0);
        assert_eq!(q.encode(-0.0), 0);
        assert_eq!(q.encode(-0.4 / 2048.0), 0, "rounds to zero: +0");
        assert_eq!(
            q.decode(0x8000).to_bits(),
            0.0f32.to_bits(),
            "-0 reads +0.0"
        );
        let byte = FixedPoint::sign_magnitude(0, 7).unwrap();
        assert_eq!(byte.encode(-1.0 / 128.0), 0x81);
        assert_eq!(byte.encode(-0.5), 0xC0);
        assert_eq!(byte.encode(-1.0), 0xFF);
        assert_eq!(byte.decode(0xFF), -127.0 / 128.0);
        assert_eq!(
            byte.int_of_word(0x180),
            0,
            "bits above the word are ignored"
        );
    }

    #[test]
    fn negative_integer_bits_narrow_the_range_and_keep_the_width() {
        let q = FixedPoint::new(1, -2, 9).unwrap();
        assert_eq!(q.bits(), 8);
        assert_eq!(q.resolution(), 1.0 / 512.0);
        assert_eq!(q.min_value(), -0.25);
        assert_eq!(q.max_value(), 0.25 - 1.0 / 512.0);
        assert_eq!(q.encode(0.125), 0x40);
        assert_eq!(q.encode(-0.25), 0x80);
        assert_eq!(q.encode(0.9), 0x7F, "saturates at the narrow range");
        assert_eq!(q.decode(0x7F), 127.0 / 512.0);
        // The top bit below the sign is worth 2^-3, a quarter of Q(1,0,7)'s 2^-1.
        assert_eq!(q.decode(0x40) - q.decode(0x00), 0.125);
        let sm = FixedPoint::sign_magnitude(-3, 10).unwrap();
        assert_eq!(sm.encode(-0.0625), 0xC0);
        assert_eq!(sm.max_value(), -sm.min_value());
        assert!(FixedPoint::new(1, MIN_INTEGER_BITS, 40).is_some());
        assert!(FixedPoint::new(1, MIN_INTEGER_BITS - 1, 40).is_none());
        assert!(FixedPoint::new(1, -2, 2).is_none(), "1 bit in all");
    }

    #[test]
    fn ties_go_to_even() {
        let q = FixedPoint::new(1, 0, 7).unwrap();
        let step = 1.0 / 128.0;
        assert_eq!(q.encode(0.5 * step), 0);
        assert_eq!(q.encode(1.5 * step), 2);
        assert_eq!(q.encode(2.5 * step), 2);
        assert_eq!(q.encode(-0.5 * step), 0);
        assert_eq!(q.encode(-1.5 * step), 0xFE);
        let sm = FixedPoint::sign_magnitude(0, 7).unwrap();
        assert_eq!(sm.encode(-0.5 * step), 0);
        assert_eq!(sm.encode(-1.5 * step), 0x82);
        assert_eq!(sm.encode(-2.5 * step), 0x82);
    }

    #[test]
    fn unsigned_formats_clamp_negatives_to_zero() {
        let q = FixedPoint::new(0, 4, 4).unwrap();
        assert_eq!(q.encode(-3.0), 0);
        assert_eq!(q.max_value(), 16.0 - 1.0 / 16.0);
        assert_eq!(q.decode(0xFF), 15.9375);
    }

    #[test]
    fn thirty_two_bit_formats_decode_exactly_in_f64() {
        let q = FixedPoint::new(1, 15, 16).unwrap();
        assert_eq!(q.decode_f64(0x8000_0000), -32768.0);
        assert_eq!(q.decode_f64(0x7FFF_FFFF), 32768.0 - 1.0 / 65536.0);
        let u = FixedPoint::new(0, 16, 16).unwrap();
        assert_eq!(u.decode_f64(u32::MAX), 65536.0 - 1.0 / 65536.0);
    }
}
