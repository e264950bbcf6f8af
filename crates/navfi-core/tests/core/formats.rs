//! Formats against independent references: the `fixed` crate for the paper's fixed point
//! formats, a table of every IEEE half word for fp16 and bf16, and first principles elsewhere.

use navfi_core::{Encoding, FixedPoint, FloatFormat, Format, TrialSeed};
use proptest::prelude::*;

/// A fixed point format of any valid shape and encoding.
fn any_fixed() -> impl Strategy<Value = FixedPoint> {
    (0u8..=1, -8i8..=31, 0u8..=39, any::<bool>()).prop_filter_map(
        "width 2..=32, a sign bit for sign-magnitude",
        |(s, i, f, sign_magnitude)| {
            let encoding = if sign_magnitude {
                Encoding::SignMagnitude
            } else {
                Encoding::TwosComplement
            };
            FixedPoint::with_encoding(s, i, f, encoding)
        },
    )
}

/// A sign-magnitude format and its two's complement twin of the same shape.
fn sign_magnitude_and_twin() -> impl Strategy<Value = (FixedPoint, FixedPoint)> {
    (-8i8..=31, 0u8..=39).prop_filter_map("width 2..=32", |(i, f)| {
        Some((FixedPoint::sign_magnitude(i, f)?, FixedPoint::new(1, i, f)?))
    })
}

/// An f32 spread over (and a little past) the range of `q`, plus some exact ties.
fn value_near(q: FixedPoint) -> impl Strategy<Value = f32> {
    let (low, high) = (q.min_value() * 1.25 - 1.0, q.max_value() * 1.25 + 1.0);
    let tie = (
        q.min_value().ceil() as i64..=q.max_value().floor() as i64,
        0u32..4,
    )
        .prop_map(move |(k, half)| (k as f64 + half as f64 * 0.5 * q.resolution()) as f32);
    prop_oneof![
        4 => (low..high).prop_map(|x| x as f32),
        1 => tie,
        1 => any::<f32>().prop_filter("finite", |x| x.is_finite()),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    /// decode(encode(x)) is the representable value nearest x, ties to the even word, and
    /// saturates outside the range.
    #[test]
    fn fixed_encode_is_nearest_ties_to_even(
        (q, x) in any_fixed().prop_flat_map(|q| (Just(q), value_near(q)))
    ) {
        let word = q.encode(x);
        prop_assert_eq!(word & !q.word_mask(), 0);
        let decoded = q.decode_f64(word);
        let x = x as f64;
        if x >= q.max_value() {
            prop_assert_eq!(decoded, q.max_value());
        } else if x <= q.min_value() {
            prop_assert_eq!(decoded, q.min_value());
        } else {
            let error = (decoded - x).abs();
            let half = q.resolution() / 2.0;
            prop_assert!(error <= half, "{x} -> {decoded}");
            if error == half {
                prop_assert_eq!(q.int_of_word(word) & 1, 0, "tie of {} not to even", x);
            }
        }
    }

    /// Stochastic rounding lands on a neighbour of x and is unbiased: over 4,000 draws the
    /// mean is within 6 standard errors (each draw is within one step, so sd <= step/2).
    #[test]
    fn fixed_stochastic_rounding_is_unbiased(
        (q, x, seed) in any_fixed()
            .prop_filter("enough steps", |q| q.bits() >= 4 && q.bits() <= 24)
            .prop_flat_map(|q| {
                let (low, high) = (q.min_value(), q.max_value());
                (Just(q), (low..high).prop_map(|x| x as f32), any::<u64>())
            })
    ) {
        let mut rng = TrialSeed::from_value(seed).stream("rounding");
        let draws = 4000;
        let step = q.resolution();
        let mut sum = 0.0;
        for _ in 0..draws {
            let value = q.decode_f64(q.encode_stochastic(x, &mut rng));
            prop_assert!((value - x as f64).abs() < step, "{} -> {}", x, value);
            sum += value;
        }
        let bound = 6.0 * (step / 2.0) / (draws as f64).sqrt();
        prop_assert!((sum / draws as f64 - x as f64).abs() <= bound);
    }

    /// A sign-magnitude word is its two's complement twin's value (the twin's range cut to
    /// the symmetric one) as a sign bit and a magnitude: set sign exactly for a negative
    /// value, magnitude `|k|`, never -0; and negating a value flips only the sign bit.
    #[test]
    fn sign_magnitude_words_are_sign_and_magnitude_of_the_twin(
        ((sm, twin), x) in sign_magnitude_and_twin()
            .prop_flat_map(|(sm, twin)| (Just((sm, twin)), value_near(twin)))
    ) {
        let top = 1u32 << (sm.bits() - 1);
        let word = sm.encode(x);
        prop_assert_eq!(word & !sm.word_mask(), 0);
        // The twin rounds to its own range, one step wider below: cut it to sm's.
        let reference = twin.int_of_word(twin.encode(x)).max(-((top - 1) as i64));
        prop_assert_eq!(sm.int_of_word(word), reference, "{}", x);
        prop_assert_eq!(word & top != 0, reference < 0, "sign of {}", x);
        prop_assert_eq!((word & (top - 1)) as u64, reference.unsigned_abs());
        if word != 0 {
            prop_assert_eq!(sm.encode(-x), word ^ top, "-{}", x);
        }
    }

    /// Q(1,0,7), Q(1,4,11), Q(1,7,8) and Q(1,10,5) give the words of the `fixed` crate's
    /// saturating, ties-to-even conversion.
    #[test]
    fn paper_formats_match_the_fixed_crate(x in -2000.0f32..2000.0, scale in 0u32..3) {
        use fixed::types::{I1F7, I5F11, I8F8, I11F5};
        let x = x / 10f32.powi(scale as i32);
        let ours = |s, i, f| Format::fixed(s, i, f).encode(x);
        prop_assert_eq!(ours(1, 0, 7), I1F7::saturating_from_num(x).to_bits() as u8 as u32);
        prop_assert_eq!(ours(1, 4, 11), I5F11::saturating_from_num(x).to_bits() as u16 as u32);
        prop_assert_eq!(ours(1, 7, 8), I8F8::saturating_from_num(x).to_bits() as u16 as u32);
        prop_assert_eq!(ours(1, 10, 5), I11F5::saturating_from_num(x).to_bits() as u16 as u32);
    }

    #[test]
    fn fp16_and_bf16_encode_like_the_reference(bits in any::<u32>()) {
        let x = f32::from_bits(bits);
        for (format, reference) in [(FloatFormat::Fp16, &*FP16), (FloatFormat::Bf16, &*BF16)] {
            let word = format.encode(x);
            if x.is_nan() {
                prop_assert!(format.decode(word).is_nan());
            } else {
                prop_assert_eq!(word, reference.encode(x), "{:?} of {}", format, x);
            }
        }
    }

    /// Stochastic rounding to fp16 and bf16 gives one of the two reference neighbours of x,
    /// with a mean within 6 standard errors of x.
    #[test]
    fn float_stochastic_rounding_is_unbiased(x in -60000.0f32..60000.0, seed in any::<u64>()) {
        let mut rng = TrialSeed::from_value(seed).stream("rounding");
        for (format, reference) in [(FloatFormat::Fp16, &*FP16), (FloatFormat::Bf16, &*BF16)] {
            let (low, high) = reference.neighbours(x);
            let draws = 4000;
            let mut sum = 0.0;
            for _ in 0..draws {
                let value = format.decode(format.encode_stochastic(x, &mut rng)) as f64;
                prop_assert!(value == low || value == high, "{:?}: {} -> {}", format, x, value);
                sum += value;
            }
            let bound = 6.0 * ((high - low) / 2.0) / (draws as f64).sqrt();
            prop_assert!((sum / draws as f64 - x as f64).abs() <= bound);
        }
    }
}

/// Every non-negative finite word of an IEEE half-width format with its exact value, from the
/// format's definition, plus the infinity word standing for the next power of two (so that
/// overflow rounds to infinity exactly as ties-to-even demands).
struct HalfReference {
    exponent_bits: u32,
    mantissa_bits: u32,
    values: Vec<f64>,
}

impl HalfReference {
    fn new(exponent_bits: u32, mantissa_bits: u32) -> Self {
        let bias = (1i32 << (exponent_bits - 1)) - 1;
        let infinity = ((1u32 << exponent_bits) - 1) << mantissa_bits;
        let values = (0..=infinity)
            .map(|word| {
                let exponent = (word >> mantissa_bits) as i32;
                let mantissa = (word & ((1 << mantissa_bits) - 1)) as f64;
                let scale = 2f64.powi(mantissa_bits as i32);
                if exponent == 0 {
                    mantissa / scale * 2f64.powi(1 - bias)
                } else {
                    (1.0 + mantissa / scale) * 2f64.powi(exponent - bias)
                }
            })
            .collect();
        Self {
            exponent_bits,
            mantissa_bits,
            values,
        }
    }

    fn decode(&self, word: u32) -> f64 {
        let sign = 1u32 << (self.exponent_bits + self.mantissa_bits);
        let magnitude = word & (sign - 1);
        let infinity = (self.values.len() - 1) as u32;
        let value = if magnitude > infinity {
            f64::NAN
        } else if magnitude == infinity {
            f64::INFINITY
        } else {
            self.values[magnitude as usize]
        };
        if word & sign != 0 { -value } else { value }
    }

    /// The representable values just below and just above finite `x` (equal when exact).
    fn neighbours(&self, x: f32) -> (f64, f64) {
        let magnitude = (x as f64).abs();
        let above = self.values.partition_point(|&v| v < magnitude);
        let (low, high) = if self.values[above] == magnitude {
            (magnitude, magnitude)
        } else {
            (self.values[above - 1], self.values[above])
        };
        if x < 0.0 { (-high, -low) } else { (low, high) }
    }

    fn encode(&self, x: f32) -> u32 {
        let sign = if x.is_sign_negative() {
            1u32 << (self.exponent_bits + self.mantissa_bits)
        } else {
            0
        };
        let magnitude = (x as f64).abs();
        let above = self.values.partition_point(|&v| v < magnitude);
        let word = if above == self.values.len() {
            above - 1
        } else if above == 0 || self.values[above] == magnitude {
            above
        } else {
            let (low, high) = (self.values[above - 1], self.values[above]);
            match (magnitude - low).partial_cmp(&(high - magnitude)).unwrap() {
                std::cmp::Ordering::Less => above - 1,
                std::cmp::Ordering::Greater => above,
                std::cmp::Ordering::Equal => {
                    if above % 2 == 0 {
                        above
                    } else {
                        above - 1
                    }
                }
            }
        };
        sign | word as u32
    }
}

static FP16: std::sync::LazyLock<HalfReference> =
    std::sync::LazyLock::new(|| HalfReference::new(5, 10));
static BF16: std::sync::LazyLock<HalfReference> =
    std::sync::LazyLock::new(|| HalfReference::new(8, 7));

#[test]
fn every_half_word_decodes_like_the_reference() {
    for (format, reference) in [(FloatFormat::Fp16, &*FP16), (FloatFormat::Bf16, &*BF16)] {
        for word in 0..=0xFFFFu32 {
            let (ours, theirs) = (format.decode(word) as f64, reference.decode(word));
            assert!(
                ours == theirs || (ours.is_nan() && theirs.is_nan()),
                "{format:?} {word:#x}"
            );
            // A word that decodes to a number encodes back to itself (NaN and -0 included).
            if !theirs.is_nan() {
                assert_eq!(
                    format.encode(format.decode(word)),
                    word,
                    "{format:?} {word:#x}"
                );
            }
        }
    }
}

#[test]
fn nan_and_infinities_are_kept() {
    for format in [
        Format::Float(FloatFormat::Fp16),
        Format::Float(FloatFormat::Bf16),
        Format::Float(FloatFormat::Fp32),
    ] {
        assert!(format.decode(format.encode(f32::NAN)).is_nan());
        assert_eq!(format.decode(format.encode(f32::INFINITY)), f32::INFINITY);
        assert_eq!(
            format.decode(format.encode(f32::NEG_INFINITY)),
            f32::NEG_INFINITY
        );
        let mut rng = TrialSeed::from_value(1).stream("x");
        assert!(
            format
                .decode(format.encode_stochastic(f32::NAN, &mut rng))
                .is_nan()
        );
    }
    let fp32 = Format::Float(FloatFormat::Fp32);
    assert_eq!(fp32.encode(f32::from_bits(0x7FC0_1234)), 0x7FC0_1234);
}

#[test]
fn builtin_ranges_are_the_papers() {
    let range = |text: &str| {
        let f: Format = text.parse().unwrap();
        (f.bits(), f.min_value(), f.max_value(), f.resolution())
    };
    assert_eq!(
        range("q1.4.11"),
        (16, -16.0, 16.0 - 2f64.powi(-11), 2f64.powi(-11))
    );
    assert_eq!(
        range("q1.7.8"),
        (16, -128.0, 128.0 - 2f64.powi(-8), 2f64.powi(-8))
    );
    assert_eq!(
        range("q1.10.5"),
        (16, -1024.0, 1024.0 - 2f64.powi(-5), 2f64.powi(-5))
    );
    assert_eq!(
        range("q1.0.7"),
        (8, -1.0, 1.0 - 2f64.powi(-7), 2f64.powi(-7))
    );
    assert_eq!(range("fp16"), (16, -65504.0, 65504.0, 2f64.powi(-24)));
}
