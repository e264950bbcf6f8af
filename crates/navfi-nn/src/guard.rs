//! Range-based anomaly detection for inference (the paper's Sec. 5.2), and a Ranger-style
//! clip-to-bound baseline.
//!
//! A [`RangeProfile`] holds, per inference buffer, the smallest and largest value fault-free
//! passes wrote there. At inference, [`RangeGuard::check`] (called from the forward hook,
//! after a buffer is written and before it is read) flags every value outside
//! `(margin * low, margin * high)` (the bounds widened by `margin`, 1.1 by default, away from
//! zero); with fixed point it compares only the sign and integer bits, as the paper's
//! hardware would (`floor` of the value against `floor` of the bounds), unless asked to
//! compare whole values ([`GuardComparison::WholeValue`]: every bit, as a float guard
//! does; what a format without integer bits, like Q(1,0,7), needs). A flagged value is
//! read as zero ([`GuardMode::Zero`]: the operations on it are skipped) or as the nearest
//! bound ([`GuardMode::Clip`]). Only the view that reads see changes, as a one-read
//! overlay: stored words stay as they are. Every flag counts as an alarm.

//!
//! The profile is memory too: each site's bounds are a two-word buffer `guard.<site>` in the
//! site's own format (its observed values are exactly representable there). It is stored
//! with the policy (see `navfi_rl::drone::agent::policy_bytes`) and is a fault site only for a
//! fault whose site pattern asks for it by name: an alternative that starts with
//! [`PROFILE_PREFIX`] (`guard.*`, `guard.fc1.*`). `*` or `*.weights` never reach it.

use crate::error::{Error, Result};
use crate::network::Network;
use navfi_core::{Buffer, Format, SitePattern};

/// What every profile buffer's name starts with.
pub const PROFILE_PREFIX: &str = "guard.";

/// Whether `pattern` asks for the guard's profile: one of its alternatives starts with
/// [`PROFILE_PREFIX`] literally.
pub fn asks_for_profile(pattern: &SitePattern) -> bool {
    profile_part(pattern).is_some()
}

/// The alternatives of `pattern` that ask for the guard's profile, as a pattern of their own
/// (`None` if there are none): what a fault strikes of the profile, so that `guard.x|*`
/// reaches `guard.x` there, not the whole profile.
pub fn profile_part(pattern: &SitePattern) -> Option<SitePattern> {
    let part: Vec<&str> = pattern
        .as_str()
        .split('|')
        .filter(|alternative| alternative.starts_with(PROFILE_PREFIX))
        .collect();
    (!part.is_empty()).then(|| SitePattern::new(part.join("|")))
}

/// Which bits of a fixed-point value the guard compares with the bounds (a float value is
/// compared whole either way).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GuardComparison {
    /// The sign and integer bits (`floor` of the value against `floor` of the bounds): the
    /// paper's hardware. Blind to every flip below the binary point, so in a format of
    /// range [-1, 1) or narrower it flags only values that leave the range's integer part.
    #[default]
    IntegerBits,
    /// Every bit: the value itself against the bounds.
    WholeValue,
}

impl GuardComparison {
    /// The name in campaign files: `integer-bits` or `whole-value`.
    pub const fn name(&self) -> &'static str {
        match self {
            Self::IntegerBits => "integer-bits",
            Self::WholeValue => "whole-value",
        }
    }

    /// Whether it is the paper's comparison (what campaign files without the key mean).
    pub fn is_integer_bits(&self) -> bool {
        *self == Self::IntegerBits
    }
}

/// What a flagged value is read as.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GuardMode {
    /// Zero: the paper's guard.
    Zero,
    /// The nearest widened bound: the Ranger baseline.
    Clip,
}

/// Per-site value ranges of fault-free inference: for each profiled site, a buffer
/// `guard.<site>` of two words, the smallest and the largest value seen, in the site's
/// format.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RangeProfile {
    bounds: Vec<Buffer>,
}

impl RangeProfile {
    /// The fault-free value range of every site of `network`: the parameters as stored, and
    /// each inference buffer over a pass of each of `inputs` (each as many values as the
    /// network takes), in order. Passes run on a copy: `network` is not changed.
    pub fn of_passes<N, I>(network: &N, inputs: impl IntoIterator<Item = I>) -> Self
    where
        N: Network + Clone,
        I: AsRef<[f32]>,
    {
        let mut clean = network.clone();
        let mut profile = Self::default();
        for parameters in clean.parameters() {
            profile.observe(parameters);
        }
        for input in inputs {
            clean.forward(input.as_ref(), &mut |buffer| profile.observe(buffer));
        }
        profile
    }

    /// Widens the range of `buffer`'s site to cover its current values (call from the hook of
    /// fault-free profiling passes). A buffer with no finite value leaves the profile as it is.
    pub fn observe(&mut self, buffer: &Buffer) {
        let (low, high) = buffer
            .values()
            .iter()
            .filter(|v| v.is_finite())
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), &v| {
                (l.min(v), h.max(v))
            });
        if low > high {
            return;
        }
        let name = format!("{PROFILE_PREFIX}{}", buffer.name());
        match self.bounds.iter_mut().find(|b| b.name() == name) {
            Some(bounds) => {
                let (old_low, old_high) = (bounds.get(0), bounds.get(1));
                bounds.write(0, &[old_low.min(low), old_high.max(high)]);
            }
            None => self.bounds.push(
                Buffer::from_values(name, buffer.format(), &[low, high])
                    .expect("two words fit any buffer"),
            ),
        }
    }

    /// The range of a site, if profiled, as its bounds' buffer reads now (faults included).
    pub fn range(&self, site: &str) -> Option<(f32, f32)> {
        self.bounds_of(site).map(|b| (b.get(0), b.get(1)))
    }

    fn bounds_of(&self, site: &str) -> Option<&Buffer> {
        self.bounds.iter().find(|b| {
            b.name()
                .strip_prefix(PROFILE_PREFIX)
                .is_some_and(|rest| rest == site)
        })
    }

    /// The bounds' buffers, in the order sites were first observed.
    pub fn buffers(&self) -> Vec<&Buffer> {
        self.bounds.iter().collect()
    }

    /// The bounds' buffers, for fault injection.
    pub fn buffers_mut(&mut self) -> Vec<&mut Buffer> {
        self.bounds.iter_mut().collect()
    }

    /// A profile from stored bounds (e.g. read from a policy file). Errors on a buffer whose
    /// name does not start with [`PROFILE_PREFIX`] or that is not two words.
    pub fn from_buffers(bounds: Vec<Buffer>) -> Result<Self> {
        for buffer in &bounds {
            if !buffer.name().starts_with(PROFILE_PREFIX) || buffer.len() != 2 {
                return Err(Error::BadProfile {
                    site: buffer.name().to_string(),
                    reason: format!(
                        "a profile buffer is named {PROFILE_PREFIX}<site> and holds 2 words (low, high); this one holds {}",
                        buffer.len()
                    ),
                });
            }
        }
        Ok(Self { bounds })
    }

    /// The format of a site's bounds, if profiled.
    pub fn format(&self, site: &str) -> Option<Format> {
        self.bounds_of(site).map(|b| b.format())
    }
}

/// A guard: a profile, a margin and a mode. Alarms accumulate in `alarms`.
#[derive(Debug, Clone, PartialEq)]
pub struct RangeGuard {
    profile: RangeProfile,
    margin: f32,
    mode: GuardMode,
    comparison: GuardComparison,
    /// Values flagged so far.
    pub alarms: u64,
    /// Scratch: the indices one check flagged (kept to reuse its allocation).
    flagged: Vec<u32>,
}

impl RangeGuard {
    /// A guard with the paper's margin of 1.1.
    pub fn new(profile: RangeProfile, mode: GuardMode) -> Self {
        Self {
            profile,
            margin: 1.1,
            mode,
            comparison: GuardComparison::IntegerBits,
            alarms: 0,
            flagged: Vec::new(),
        }
    }

    /// The guard comparing `comparison`'s bits of a fixed-point value (the paper's guard:
    /// [`GuardComparison::IntegerBits`], what [`new`](Self::new) makes).
    pub fn comparing(mut self, comparison: GuardComparison) -> Self {
        self.comparison = comparison;
        self
    }

    /// Which bits of a fixed-point value it compares.
    pub fn comparison(&self) -> GuardComparison {
        self.comparison
    }

    /// The profile it checks against (as faults left it).
    pub fn profile(&self) -> &RangeProfile {
        &self.profile
    }

    /// The profile, for fault injection into its bounds.
    pub fn profile_mut(&mut self) -> &mut RangeProfile {
        &mut self.profile
    }

    /// Checks the values reads of `buffer` will see; flagged ones are overlaid with zero or
    /// the bound (stored words unchanged; the overlay ends when the buffer is next written).
    /// Sites without a profile pass unchecked. Returns this check's alarms.
    pub fn check(&mut self, buffer: &mut Buffer) -> u64 {
        let Some((low, high)) = self.profile.range(buffer.name()) else {
            return 0;
        };
        // Widened away from zero, and always holding zero (what a skipped value reads as).
        let (low, high) = (self.margin * low.min(0.0), self.margin * high.max(0.0));
        // With fixed point, floor(v) < floor(low) exactly when v < floor(low), and
        // floor(v) > floor(high) exactly when v >= floor(high) + 1: integer thresholds, no
        // floor per value, and a loop the compiler vectorises.
        let (below, at_or_above) = match (buffer.format(), self.comparison) {
            (Format::Fixed(_), GuardComparison::IntegerBits) => (low.floor(), high.floor() + 1.0),
            (Format::Fixed(_), GuardComparison::WholeValue) | (Format::Float(_), _) => {
                (low, high.next_up())
            }
        };
        // NaN fails both comparisons, so it is flagged.
        let inside = |v: f32| v >= below && v < at_or_above;
        // No early exit: a straight count vectorises, and most checks find nothing.
        if buffer
            .values()
            .iter()
            .fold(0u32, |n, &v| n + !inside(v) as u32)
            == 0
        {
            return 0;
        }
        // Gather the flagged words first (a slice scan), then overlay them.
        let mut flagged = std::mem::take(&mut self.flagged);
        flagged.clear();
        flagged.extend(
            buffer
                .values()
                .iter()
                .enumerate()
                .filter(|&(_, &v)| !inside(v))
                .map(|(index, _)| index as u32),
        );
        for &index in &flagged {
            let v = buffer.get(index as usize);
            let replacement = match self.mode {
                GuardMode::Zero => 0.0,
                GuardMode::Clip if v > high => high,
                GuardMode::Clip => low,
            };
            buffer.override_read(index as usize, replacement);
        }
        let count = flagged.len() as u64;
        flagged.clear();
        self.flagged = flagged;
        self.alarms += count;
        count
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use navfi_core::{FaultModel, FloatFormat};

    fn profiled(values: &[f32], format: Format) -> (Buffer, RangeGuard, RangeGuard) {
        let buffer = Buffer::from_values("fc1.activation", format, values).unwrap();
        let mut profile = RangeProfile::default();
        profile.observe(&buffer);
        (
            buffer,
            RangeGuard::new(profile.clone(), GuardMode::Zero),
            RangeGuard::new(profile, GuardMode::Clip),
        )
    }

    #[test]
    fn a_value_just_outside_the_margin_is_flagged_and_one_just_inside_is_not() {
        let fp32 = Format::Float(FloatFormat::Fp32);
        let (mut b, mut zero, mut clip) = profiled(&[-1.0, 0.5, 2.0], fp32);
        b.write(0, &[-1.09, 2.19, 2.21]); // bounds: -1.1 and 2.2
        assert_eq!(zero.check(&mut b), 1);
        assert_eq!(b.values(), &[-1.09, 2.19, 0.0]);
        assert_eq!(b.word(2), fp32.encode(2.21), "stored word unchanged");
        b.write(0, &[-1.2, 0.0, 3.0]);
        assert_eq!(clip.check(&mut b), 2);
        assert!((b.get(0) + 1.1).abs() < 1e-6 && (b.get(2) - 2.2).abs() < 1e-6);
        assert_eq!((zero.alarms, clip.alarms), (1, 2));
    }

    #[test]
    fn fixed_point_compares_only_sign_and_integer_bits() {
        let q = Format::fixed(1, 7, 8);
        let (mut b, mut guard, _) = profiled(&[0.0, 3.2], q); // high bound 3.52, floor 3
        b.write(0, &[3.9, 4.1]); // floor 3 passes, floor 4 is flagged
        assert_eq!(guard.check(&mut b), 1);
        assert_eq!(b.get(0), q.decode(q.encode(3.9)));
        assert_eq!(b.get(1), 0.0);
        // A flipped high integer bit is caught.
        b.write(0, &[1.0, 1.0]);
        b.fault_memory(0, 13, FaultModel::BitFlip); // +32
        assert_eq!(guard.check(&mut b), 1);
    }

    #[test]
    fn a_whole_value_guard_catches_flips_below_the_binary_point() {
        // Q(1,0,7) weights within [-0.1, 0.1]: no integer bit above the sign to compare.
        let q = Format::fixed(1, 0, 7);
        let (mut b, mut integer_bits, _) = profiled(&[-0.1, 0.05, 0.1], q);
        let mut whole = integer_bits.clone().comparing(GuardComparison::WholeValue);
        assert_eq!(whole.comparison(), GuardComparison::WholeValue);
        assert_eq!(integer_bits.comparison(), GuardComparison::IntegerBits);
        // The top fraction bit (worth 0.5) flipped in the middle word: 0.05 -> 0.55.
        b.fault_memory(1, 6, FaultModel::BitFlip);
        let struck = b.get(1);
        assert!(struck > 0.5, "{struck}");
        assert_eq!(
            integer_bits.check(&mut b),
            0,
            "floor 0 is inside floor [-1, 1)"
        );
        assert_eq!(b.get(1), struck);
        assert_eq!(whole.check(&mut b), 1);
        assert_eq!(b.get(1), 0.0);
        // Inside the widened bound (0.11) passes whole too.
        b.write(0, &[-0.1, 0.0625, 0.1]);
        assert_eq!(whole.check(&mut b), 0);
        // A float buffer is compared whole either way.
        let fp32 = Format::Float(FloatFormat::Fp32);
        let (mut f, mut guard, _) = profiled(&[0.0, 0.1], fp32);
        f.write(0, &[0.0, 0.5]);
        assert_eq!(guard.check(&mut f), 1);
    }

    #[test]
    fn with_no_faults_the_guard_changes_nothing() {
        let (mut b, mut guard, _) = profiled(&[-0.5, 0.25, 0.75], Format::fixed(1, 3, 12));
        let before = b.values().to_vec();
        assert_eq!(guard.check(&mut b), 0);
        assert_eq!(b.values(), &before[..]);
    }

    #[test]
    fn only_patterns_that_name_the_profile_ask_for_it() {
        for (pattern, asks) in [
            ("*", false),
            ("*.weights", false),
            ("fc1.*|*", false),
            ("guard.*", true),
            ("fc1.weights|guard.fc1.*", true),
        ] {
            assert_eq!(
                asks_for_profile(&SitePattern::new(pattern)),
                asks,
                "{pattern}"
            );
        }
    }

    #[test]
    fn a_fault_in_the_profile_changes_what_the_guard_flags() {
        let q = Format::fixed(1, 7, 8);
        let (mut b, mut guard, _) = profiled(&[0.0, 3.2], q);
        assert_eq!(guard.profile().buffers()[0].name(), "guard.fc1.activation");
        b.write(0, &[40.0, 1.0]);
        assert_eq!(guard.check(&mut b), 1, "40 is far outside [0, 3.52]");
        // Flip the high bound's integer bit 14 (+64): 67.2, and 40 passes.
        let bounds = &mut guard.profile_mut().buffers_mut()[0];
        bounds.fault_memory(1, 14, FaultModel::BitFlip);
        assert!((bounds.get(1) - 67.2).abs() < 0.01, "{}", bounds.get(1));
        b.write(0, &[40.0, 1.0]);
        assert_eq!(guard.check(&mut b), 0);
    }

    #[test]
    fn a_profile_is_rebuilt_from_its_buffers_and_refuses_others() {
        let (_, guard, _) = profiled(&[-1.0, 2.0], Format::fixed(1, 7, 8));
        let buffers: Vec<Buffer> = guard.profile().buffers().into_iter().cloned().collect();
        assert_eq!(
            &RangeProfile::from_buffers(buffers).unwrap(),
            guard.profile()
        );
        let stray = Buffer::new("fc1.weights", Format::fixed(1, 7, 8), 2).unwrap();
        assert!(RangeProfile::from_buffers(vec![stray]).is_err());
    }
}
