//! Number formats: how a real number is held in a word.
//!
//! A [`Format`] maps an `f32` to a word of [`Format::bits`] bits (held in the low bits of a
//! `u32`) and back. Bit 0 is the least significant bit of the word. Each format has named
//! [`BitField`]s (sign, integer, fraction for fixed point; sign, exponent, mantissa for
//! floats) that fault selectors refer to.
//!
//! Formats parse from `Q(1,4,11)`, `q1.4.11`, `fp32`, `fp16` and `bf16` (case-insensitive),
//! sign-magnitude fixed point from `Q(1,4,11,sm)` or `sm1.4.11`, and display as `Q(1,4,11)`,
//! `Q(1,4,11,sm)`, `fp16`, ... so the text form round-trips.

mod fixed;
mod float;

pub use fixed::{Encoding, FIXED_BITS, FixedPoint, MIN_INTEGER_BITS};
pub use float::FloatFormat;

use crate::error::{Error, Result};
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// A number format: fixed point or IEEE float. Small, `Copy`, and cheap to match on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Format {
    /// Fixed point Q(s,i,f), two's complement or sign-magnitude.
    Fixed(FixedPoint),
    /// IEEE-754 binary floating point.
    Float(FloatFormat),
}

/// The named fields of a word (ordered from the most significant, as [`Format::fields`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FieldKind {
    /// The sign bit (the top bit of a signed format).
    Sign,
    /// The integer bits of a fixed point format.
    Integer,
    /// The fraction bits of a fixed point format.
    Fraction,
    /// The exponent bits of a float.
    Exponent,
    /// The stored significand bits of a float.
    Mantissa,
}

impl FieldKind {
    /// The lowercase name used in selectors and output.
    pub const fn name(&self) -> &'static str {
        match self {
            Self::Sign => "sign",
            Self::Integer => "integer",
            Self::Fraction => "fraction",
            Self::Exponent => "exponent",
            Self::Mantissa => "mantissa",
        }
    }
}

/// A contiguous run of bits of a word: bits `low .. low + width`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub struct BitField {
    /// Which field this is.
    pub kind: FieldKind,
    /// Position of its least significant bit.
    pub low: u32,
    /// Its width in bits (never 0: empty fields are not listed).
    pub width: u32,
}

impl BitField {
    /// The mask of this field's bits in a word.
    pub const fn mask(&self) -> u32 {
        (u32::MAX >> (32 - self.width)) << self.low
    }

    /// This field's bits of `word`, shifted down to bit 0.
    pub const fn extract(&self, word: u32) -> u32 {
        (word & self.mask()) >> self.low
    }
}

/// The built-in formats that `navfi formats` lists: the paper's 8-bit and 16-bit fixed point
/// formats in two's complement and in sign-magnitude, and the three IEEE formats. Any other
/// Q(s,i,f) parses too.
pub const BUILTIN: &[Format] = &[
    Format::fixed(1, 0, 7),
    Format::fixed(1, 2, 5),
    Format::fixed(1, 3, 4),
    Format::fixed(1, 7, 0),
    Format::fixed(1, 4, 11),
    Format::fixed(1, 7, 8),
    Format::fixed(1, 10, 5),
    Format::sign_magnitude(0, 7),
    Format::sign_magnitude(4, 11),
    Format::sign_magnitude(7, 8),
    Format::sign_magnitude(10, 5),
    Format::Float(FloatFormat::Fp32),
    Format::Float(FloatFormat::Fp16),
    Format::Float(FloatFormat::Bf16),
];

impl Format {
    /// Q(s,i,f) for constants; panics (at compile time in a const) on an invalid width. Use
    /// [`FixedPoint::new`] or parsing for input.
    pub const fn fixed(sign_bits: u8, integer_bits: i8, fraction_bits: u8) -> Self {
        match FixedPoint::new(sign_bits, integer_bits, fraction_bits) {
            Some(q) => Self::Fixed(q),
            None => panic!("invalid fixed point format"),
        }
    }

    /// Sign-magnitude Q(1,i,f) for constants; panics (at compile time in a const) on an
    /// invalid width.
    pub const fn sign_magnitude(integer_bits: i8, fraction_bits: u8) -> Self {
        match FixedPoint::sign_magnitude(integer_bits, fraction_bits) {
            Some(q) => Self::Fixed(q),
            None => panic!("invalid fixed point format"),
        }
    }

    /// The default format of Grid World policies: Q(1,0,7), 8 bits over [-1, 1).
    pub const DEFAULT_8_BIT: Self = Self::fixed(1, 0, 7);

    /// Width of a word in bits, 2 to 32.
    pub const fn bits(&self) -> u32 {
        match self {
            Self::Fixed(q) => q.bits(),
            Self::Float(f) => f.bits(),
        }
    }

    /// Mask of the low `bits()` bits.
    pub const fn word_mask(&self) -> u32 {
        match self {
            Self::Fixed(q) => q.word_mask(),
            Self::Float(f) => f.word_mask(),
        }
    }

    /// Encodes `x` to the nearest representable value, ties to even. Fixed point saturates at
    /// its range ends and maps NaN to 0; floats follow IEEE (overflow to infinity, NaN kept).
    #[inline]
    pub fn encode(&self, x: f32) -> u32 {
        match self {
            Self::Fixed(q) => q.encode(x),
            Self::Float(f) => f.encode(x),
        }
    }

    /// Encodes `x` with stochastic rounding from `rng` (unbiased within the range); draws
    /// exactly one `f64` per call whatever the value.
    #[inline]
    pub fn encode_stochastic<R: Rng + ?Sized>(&self, x: f32, rng: &mut R) -> u32 {
        match self {
            Self::Fixed(q) => q.encode_stochastic(x, rng),
            Self::Float(f) => f.encode_stochastic(x, rng),
        }
    }

    /// Stochastic rounding with the caller's uniform draw in [0, 1) (see
    /// [`encode_stochastic`](Self::encode_stochastic), which draws it from a stream).
    #[inline]
    pub fn encode_stochastic_with(&self, x: f32, uniform: f64) -> u32 {
        match self {
            Self::Fixed(q) => q.encode_stochastic_with(x, uniform),
            Self::Float(f) => f.encode_stochastic_with(x, uniform),
        }
    }

    /// Decodes a word to f32 (exact for every built-in format; see [`FixedPoint::decode`]
    /// for wide fixed point formats). Bits above `bits()` are ignored.
    #[inline]
    pub fn decode(&self, word: u32) -> f32 {
        match self {
            Self::Fixed(q) => q.decode(word),
            Self::Float(f) => f.decode(word),
        }
    }

    /// Whether some word of the format decodes to NaN or an infinity: the floats do, fixed
    /// point never does.
    pub const fn has_non_finite(&self) -> bool {
        matches!(self, Self::Float(_))
    }

    /// Whether `word` decodes to a finite value (always, for fixed point).
    #[inline]
    pub fn is_finite_word(&self, word: u32) -> bool {
        match self {
            Self::Fixed(_) => true,
            Self::Float(f) => f.decode(word).is_finite(),
        }
    }

    /// Decodes a word exactly, as f64.
    pub fn decode_f64(&self, word: u32) -> f64 {
        match self {
            Self::Fixed(q) => q.decode_f64(word),
            Self::Float(f) => f.decode(word) as f64,
        }
    }

    /// Encodes `values` into `words` (same length; panics otherwise), matching on the format
    /// once rather than per value.
    pub fn encode_slice(&self, values: &[f32], words: &mut [u32]) {
        assert_eq!(values.len(), words.len(), "encode_slice: length mismatch");
        match self {
            Self::Fixed(q) => words
                .iter_mut()
                .zip(values)
                .for_each(|(w, &x)| *w = q.encode(x)),
            Self::Float(f) => words
                .iter_mut()
                .zip(values)
                .for_each(|(w, &x)| *w = f.encode(x)),
        }
    }

    /// Decodes `words` into `values` (same length; panics otherwise).
    pub fn decode_slice(&self, words: &[u32], values: &mut [f32]) {
        assert_eq!(values.len(), words.len(), "decode_slice: length mismatch");
        match self {
            Self::Fixed(q) => values
                .iter_mut()
                .zip(words)
                .for_each(|(x, &w)| *x = q.decode(w)),
            Self::Float(f) => values
                .iter_mut()
                .zip(words)
                .for_each(|(x, &w)| *x = f.decode(w)),
        }
    }

    /// Smallest finite value.
    pub fn min_value(&self) -> f64 {
        match self {
            Self::Fixed(q) => q.min_value(),
            Self::Float(f) => -f.max_value(),
        }
    }

    /// Largest finite value.
    pub fn max_value(&self) -> f64 {
        match self {
            Self::Fixed(q) => q.max_value(),
            Self::Float(f) => f.max_value(),
        }
    }

    /// Smallest positive value: one step `2^-f` for fixed point, the smallest subnormal for
    /// floats.
    pub fn resolution(&self) -> f64 {
        match self {
            Self::Fixed(q) => q.resolution(),
            Self::Float(f) => f.resolution(),
        }
    }

    /// The fields of a word from the most significant down; empty fields are left out.
    pub fn fields(&self) -> Vec<BitField> {
        let mut fields = Vec::with_capacity(3);
        let mut push = |kind, low, width| {
            if width > 0 {
                fields.push(BitField { kind, low, width });
            }
        };
        match self {
            Self::Fixed(q) => {
                // A negative `i` leaves no integer field, and only the fraction bits that
                // fit below the sign: Q(1,-2,9)'s word is a sign and 7 fraction bits.
                let magnitude = q.bits() - q.sign_bits() as u32;
                let integer = q.integer_bits().max(0) as u32;
                push(FieldKind::Sign, magnitude, q.sign_bits() as u32);
                push(FieldKind::Integer, magnitude - integer, integer);
                push(FieldKind::Fraction, 0, magnitude - integer);
            }
            Self::Float(x) => {
                let (e, m) = (x.exponent_bits(), x.mantissa_bits());
                push(FieldKind::Sign, e + m, 1);
                push(FieldKind::Exponent, m, e);
                push(FieldKind::Mantissa, 0, m);
            }
        }
        fields
    }

    /// The field of the given kind, or [`Error::FieldNotInFormat`] when the format has none
    /// (or an empty one).
    pub fn field(&self, kind: FieldKind) -> Result<BitField> {
        self.fields()
            .into_iter()
            .find(|f| f.kind == kind)
            .ok_or_else(|| Error::FieldNotInFormat {
                format: self.to_string(),
                field: kind.name(),
            })
    }
}

impl fmt::Display for Format {
    fn fmt(&self, out: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Fixed(q) => write!(
                out,
                "Q({},{},{}{})",
                q.sign_bits(),
                q.integer_bits(),
                q.fraction_bits(),
                match q.encoding() {
                    Encoding::TwosComplement => "",
                    Encoding::SignMagnitude => ",sm",
                }
            ),
            Self::Float(FloatFormat::Fp32) => out.write_str("fp32"),
            Self::Float(FloatFormat::Fp16) => out.write_str("fp16"),
            Self::Float(FloatFormat::Bf16) => out.write_str("bf16"),
        }
    }
}

impl FromStr for Format {
    type Err = Error;

    fn from_str(input: &str) -> Result<Self> {
        let bad = |reason: &str| Error::UnknownFormat {
            input: input.to_string(),
            reason: reason.to_string(),
        };
        let text = input.trim().to_ascii_lowercase();
        match text.as_str() {
            "fp32" | "f32" | "float32" => return Ok(Self::Float(FloatFormat::Fp32)),
            "fp16" | "f16" | "float16" | "half" => return Ok(Self::Float(FloatFormat::Fp16)),
            "bf16" | "bfloat16" => return Ok(Self::Float(FloatFormat::Bf16)),
            _ => {}
        }
        // `sm1.4.11` is sign-magnitude; `Q(...)` takes an optional fourth part, the encoding.
        let (body, mut encoding) = match text.strip_prefix("sm") {
            Some(body) => (body, Some(Encoding::SignMagnitude)),
            None => (
                text.strip_prefix('q')
                    .ok_or_else(|| bad("not a known name and does not start with Q or sm"))?,
                None,
            ),
        };
        let mut parts: Vec<&str> =
            if let Some(inner) = body.strip_prefix('(').and_then(|b| b.strip_suffix(')')) {
                inner.split(',').map(str::trim).collect()
            } else {
                body.split('.').collect()
            };
        if parts.len() == 4 && encoding.is_none() && body.starts_with('(') {
            encoding = Some(match parts.pop().expect("four parts") {
                "sm" => Encoding::SignMagnitude,
                "tc" | "2c" => Encoding::TwosComplement,
                other => {
                    return Err(bad(&format!(
                        "`{other}` is not an encoding (sm: sign-magnitude, tc: two's complement)"
                    )));
                }
            });
        }
        if parts.len() != 3 {
            return Err(bad(
                "a fixed point format has three numbers: sign, integer, fraction",
            ));
        }
        // The integer part alone may be negative (a range narrower than [-1, 1)).
        let mut numbers = [0i64; 3];
        for (k, (slot, part)) in numbers.iter_mut().zip(&parts).enumerate() {
            let part = part.trim();
            *slot = part
                .parse::<i64>()
                .ok()
                .filter(|&n| (n >= 0 || k == 1) && n.abs() <= 255)
                .ok_or_else(|| bad(&format!("`{part}` is not a bit count")))?;
        }
        let [s, i, f] = numbers;
        if s > 1 {
            return Err(bad("the sign part must be 0 or 1"));
        }
        if !(2..=32).contains(&(s + i + f)) {
            return Err(bad(&format!("{} bits in all", s + i + f)));
        }
        if i < i64::from(fixed::MIN_INTEGER_BITS) {
            return Err(bad(&format!(
                "at least {} integer bits (a range of 2^{})",
                fixed::MIN_INTEGER_BITS,
                fixed::MIN_INTEGER_BITS
            )));
        }
        let encoding = encoding.unwrap_or_default();
        if s == 0 && encoding == Encoding::SignMagnitude {
            return Err(bad(
                "sign-magnitude needs the sign bit: the sign part must be 1",
            ));
        }
        // Every refusal of `with_encoding` was checked above (sign part, width, integer
        // bits, sign-magnitude's sign), and each part fits its type.
        Ok(Self::Fixed(
            FixedPoint::with_encoding(s as u8, i as i8, f as u8, encoding)
                .expect("the parts were checked"),
        ))
    }
}

serde_as_text!(Format);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_accepted_spelling_parses() {
        let q = Format::fixed(1, 4, 11);
        for text in [
            "q1.4.11",
            "Q(1,4,11)",
            "Q( 1, 4, 11 )",
            "Q1.4.11",
            " q(1,4,11) ",
        ] {
            assert_eq!(text.parse::<Format>().unwrap(), q, "{text}");
        }
        assert_eq!(
            "FP16".parse::<Format>().unwrap(),
            Format::Float(FloatFormat::Fp16)
        );
        assert_eq!(
            "bf16".parse::<Format>().unwrap(),
            Format::Float(FloatFormat::Bf16)
        );
        assert_eq!(
            "fp32".parse::<Format>().unwrap(),
            Format::Float(FloatFormat::Fp32)
        );
        let sm = Format::sign_magnitude(4, 11);
        for text in [
            "sm1.4.11",
            "SM1.4.11",
            "Q(1,4,11,sm)",
            "q( 1, 4, 11, SM )",
            "sm(1,4,11)",
        ] {
            assert_eq!(text.parse::<Format>().unwrap(), sm, "{text}");
        }
        assert_eq!("Q(1,4,11,tc)".parse::<Format>().unwrap(), q);
        let narrow = Format::fixed(1, -2, 9);
        for text in ["q1.-2.9", "Q(1,-2,9)", "Q( 1, -2, 9 )"] {
            assert_eq!(text.parse::<Format>().unwrap(), narrow, "{text}");
        }
        assert_eq!(narrow.to_string(), "Q(1,-2,9)");
        assert_eq!(
            "sm1.-3.10".parse::<Format>().unwrap().to_string(),
            "Q(1,-3,10,sm)"
        );
        assert_eq!(sm.to_string(), "Q(1,4,11,sm)");
    }

    #[test]
    fn bad_spellings_say_what_is_wrong() {
        for (text, needle) in [
            ("fp8", "does not start with Q"),
            ("sm0.4.4", "needs the sign bit"),
            ("q(1,4,11,xy)", "`xy` is not an encoding"),
            ("sm(1,4,11,sm)", "three numbers"),
            ("q1.4.11.sm", "three numbers"),
            ("q1.4", "three numbers"),
            ("q2.3.3", "sign part"),
            ("q1.20.20", "41 bits"),
            ("q1.0.0", "1 bits"),
            ("q1.x.3", "`x` is not a bit count"),
            ("q-1.2.3", "`-1` is not a bit count"),
            ("q1.2.-3", "`-3` is not a bit count"),
            ("q1.-40.50", "at least -32 integer bits"),
            ("q1.-9.9", "1 bits in all"),
        ] {
            let message = text.parse::<Format>().unwrap_err().to_string();
            assert!(message.contains(needle), "{text}: {message}");
            assert!(message.contains(text), "{text}: {message}");
        }
    }

    #[test]
    fn display_round_trips_for_every_builtin() {
        for format in BUILTIN {
            assert_eq!(format.to_string().parse::<Format>().unwrap(), *format);
        }
    }

    #[test]
    fn fields_tile_the_word() {
        let narrow = [Format::fixed(1, -2, 9), Format::sign_magnitude(-1, 16)];
        for format in BUILTIN.iter().chain(&narrow) {
            let union = format.fields().iter().fold(0u32, |acc, f| {
                assert_eq!(acc & f.mask(), 0, "{format}: overlapping fields");
                acc | f.mask()
            });
            assert_eq!(union, format.word_mask(), "{format}");
        }
        let fp16 = Format::Float(FloatFormat::Fp16);
        assert_eq!(fp16.field(FieldKind::Exponent).unwrap().mask(), 0x7C00);
        let bf16 = Format::Float(FloatFormat::Bf16);
        assert_eq!(bf16.field(FieldKind::Mantissa).unwrap().mask(), 0x007F);
        let q = Format::fixed(1, 0, 7);
        assert_eq!(q.field(FieldKind::Sign).unwrap().mask(), 0x80);
        assert_eq!(narrow[0].field(FieldKind::Sign).unwrap().mask(), 0x80);
        assert_eq!(narrow[0].field(FieldKind::Fraction).unwrap().mask(), 0x7F);
        assert!(narrow[0].field(FieldKind::Integer).is_err());
        assert!(matches!(
            q.field(FieldKind::Integer),
            Err(Error::FieldNotInFormat {
                field: "integer",
                ..
            })
        ));
    }

    #[test]
    fn serde_uses_the_text_form() {
        let json = serde_json::to_string(&Format::fixed(1, 7, 8)).unwrap();
        assert_eq!(json, "\"Q(1,7,8)\"");
        let back: Format = serde_json::from_str("\"q1.10.5\"").unwrap();
        assert_eq!(back, Format::fixed(1, 10, 5));
        let json = serde_json::to_string(&Format::sign_magnitude(7, 8)).unwrap();
        assert_eq!(json, "\"Q(1,7,8,sm)\"");
    }
}
