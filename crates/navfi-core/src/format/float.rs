//! IEEE-754 binary floating point formats: fp32, fp16 and bfloat16.

use half::{bf16, f16};
use rand::{Rng, RngExt};

/// An IEEE-754 binary format. Encoding from f32 is bit-exact: round to nearest, ties to even,
/// overflow to infinity (IEEE, not saturating), NaN and infinities kept (a NaN stays a NaN).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FloatFormat {
    /// binary32: 1 sign, 8 exponent, 23 mantissa bits.
    Fp32,
    /// binary16: 1 sign, 5 exponent, 10 mantissa bits.
    Fp16,
    /// bfloat16: 1 sign, 8 exponent, 7 mantissa bits (the top half of an fp32).
    Bf16,
}

impl FloatFormat {
    /// Total width in bits.
    pub const fn bits(&self) -> u32 {
        match self {
            Self::Fp32 => 32,
            Self::Fp16 | Self::Bf16 => 16,
        }
    }

    /// Number of exponent bits.
    pub const fn exponent_bits(&self) -> u32 {
        match self {
            Self::Fp32 | Self::Bf16 => 8,
            Self::Fp16 => 5,
        }
    }

    /// Number of mantissa (stored significand) bits.
    pub const fn mantissa_bits(&self) -> u32 {
        self.bits() - 1 - self.exponent_bits()
    }

    /// Mask of the low `bits()` bits of a word.
    pub const fn word_mask(&self) -> u32 {
        u32::MAX >> (32 - self.bits())
    }

    /// Largest finite value.
    pub fn max_value(&self) -> f64 {
        match self {
            Self::Fp32 => f32::MAX as f64,
            Self::Fp16 => f16::MAX.to_f64(),
            Self::Bf16 => bf16::MAX.to_f64(),
        }
    }

    /// Smallest positive (subnormal) value.
    pub fn resolution(&self) -> f64 {
        self.decode(1) as f64
    }

    /// Distance from 1.0 to the next larger value.
    pub fn epsilon(&self) -> f64 {
        2f64.powi(-(self.mantissa_bits() as i32))
    }

    /// Encodes `x` to the nearest value, ties to even.
    pub fn encode(&self, x: f32) -> u32 {
        match self {
            Self::Fp32 => x.to_bits(),
            Self::Fp16 => f16::from_f32(x).to_bits() as u32,
            Self::Bf16 => bf16::from_f32(x).to_bits() as u32,
        }
    }

    /// Decodes a word (bits above `bits()` are ignored).
    pub fn decode(&self, word: u32) -> f32 {
        match self {
            Self::Fp32 => f32::from_bits(word),
            Self::Fp16 => f16::from_bits(word as u16).to_f32(),
            Self::Bf16 => bf16::from_bits(word as u16).to_f32(),
        }
    }

    /// Encodes `x` with stochastic rounding between its two neighbours, rounding to the upper
    /// one with probability `(x - lower) / (upper - lower)`, so the expected value is `x`.
    /// Values already representable, NaN, infinities and values beyond the largest finite one
    /// encode as [`encode`](Self::encode) does. Draws exactly one `f64` from `rng` whatever
    /// the value. fp32 holds every f32, so it only draws.
    pub fn encode_stochastic<R: Rng + ?Sized>(&self, x: f32, rng: &mut R) -> u32 {
        self.encode_stochastic_with(x, rng.random::<f64>())
    }

    /// Stochastic rounding with the caller's uniform draw `uniform` in [0, 1): the upper
    /// neighbour exactly when `uniform` is below `(x - lower) / (upper - lower)`.
    pub fn encode_stochastic_with(&self, x: f32, uniform: f64) -> u32 {
        let draw = uniform;
        let nearest = self.encode(x);
        let nearest_value = self.decode(nearest);
        if !x.is_finite() || !nearest_value.is_finite() || nearest_value == x {
            return nearest;
        }
        let (lower, upper) = if nearest_value < x {
            (nearest, self.next_up(nearest))
        } else {
            (self.next_down(nearest), nearest)
        };
        let (low, high) = (self.decode(lower) as f64, self.decode(upper) as f64);
        if !high.is_finite() || !low.is_finite() {
            return nearest;
        }
        if draw < (x as f64 - low) / (high - low) {
            upper
        } else {
            lower
        }
    }

    /// The word of the next larger value of a finite, non-NaN word (toward +infinity).
    fn next_up(&self, word: u32) -> u32 {
        let sign = 1 << (self.bits() - 1);
        if word == sign {
            1 // -0 to the smallest positive subnormal
        } else if word & sign == 0 {
            word + 1
        } else {
            word - 1
        }
    }

    /// The word of the next smaller value of a finite, non-NaN word (toward -infinity).
    fn next_down(&self, word: u32) -> u32 {
        let sign = 1 << (self.bits() - 1);
        if word == 0 {
            sign | 1 // +0 to the largest negative subnormal
        } else if word & sign == 0 {
            word - 1
        } else {
            word + 1
        }
    }
}
