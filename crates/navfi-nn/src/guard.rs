//! Range-based anomaly detection for inference (the paper's Sec. 5.2), and a Ranger-style
//! clip-to-bound baseline.
//!
//! A [`RangeProfile`] holds, per inference buffer, the smallest and largest value fault-free
//! passes wrote there. At inference, [`RangeGuard::check`] (called from the forward hook,
//! after a buffer is written and before it is read) flags every value outside
//! `(margin * low, margin * high)` (the bounds widened by `margin`, 1.1 by default, away from
//! zero); with fixed point it compares only the sign and integer bits, as the paper's
//! hardware would (`floor` of the value against `floor` of the bounds). A flagged value is
//! read as zero ([`GuardMode::Zero`]: the operations on it are skipped) or as the nearest
//! bound ([`GuardMode::Clip`]). Only the view that reads see changes, as a one-read
//! overlay: stored words stay as they are. Every flag counts as an alarm.

use navfi_core::{Buffer, Format};
use std::collections::HashMap;

/// What a flagged value is read as.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GuardMode {
    /// Zero: the paper's guard.
    Zero,
    /// The nearest widened bound: the Ranger baseline.
    Clip,
}

/// Per-site value ranges of fault-free inference.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RangeProfile {
    ranges: HashMap<String, (f32, f32)>,
}

impl RangeProfile {
    /// Widens the range of `buffer`'s site to cover its current values (call from the hook of
    /// fault-free profiling passes).
    pub fn observe(&mut self, buffer: &Buffer) {
        let (low, high) = buffer
            .values()
            .iter()
            .filter(|v| v.is_finite())
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), &v| {
                (l.min(v), h.max(v))
            });
        let entry = self
            .ranges
            .entry(buffer.name().to_string())
            .or_insert((low, high));
        *entry = (entry.0.min(low), entry.1.max(high));
    }

    /// The range of a site, if profiled.
    pub fn range(&self, site: &str) -> Option<(f32, f32)> {
        self.ranges.get(site).copied()
    }
}

/// A guard: a profile, a margin and a mode. Alarms accumulate in `alarms`.
#[derive(Debug, Clone, PartialEq)]
pub struct RangeGuard {
    profile: RangeProfile,
    margin: f32,
    mode: GuardMode,
    /// Values flagged so far.
    pub alarms: u64,
}

impl RangeGuard {
    /// A guard with the paper's margin of 1.1.
    pub fn new(profile: RangeProfile, mode: GuardMode) -> Self {
        Self {
            profile,
            margin: 1.1,
            mode,
            alarms: 0,
        }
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
        let (below, at_or_above) = match buffer.format() {
            Format::Fixed(_) => (low.floor(), high.floor() + 1.0),
            Format::Float(_) => (low, high.next_up()),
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
        let mut flagged = 0;
        for index in 0..buffer.len() {
            let v = buffer.get(index);
            if !inside(v) {
                let replacement = match self.mode {
                    GuardMode::Zero => 0.0,
                    GuardMode::Clip if v > high => high,
                    GuardMode::Clip => low,
                };
                buffer.override_read(index, replacement);
                flagged += 1;
            }
        }
        self.alarms += flagged;
        flagged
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
    fn with_no_faults_the_guard_changes_nothing() {
        let (mut b, mut guard, _) = profiled(&[-0.5, 0.25, 0.75], Format::fixed(1, 3, 12));
        let before = b.values().to_vec();
        assert_eq!(guard.check(&mut b), 0);
        assert_eq!(b.values(), &before[..]);
    }
}
