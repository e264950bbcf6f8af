//! Metrics of runs: convergence after a fault, and the bit statistics of a stored policy.

use navfi_core::Buffer;
use serde::Serialize;

/// The first index `e >= from` such that `greedy_success[e..]` are all true: the episode
/// from which the greedy policy reaches the goal and keeps doing so for the rest of the run.
/// `None` if the run ends in failure (or `from` is past its end).
///
/// The paper's "episodes to converge" after a fault at episode k is
/// `converged_from(success, k) - k`.
pub fn converged_from(greedy_success: &[bool], from: usize) -> Option<usize> {
    if from >= greedy_success.len() || !greedy_success[greedy_success.len() - 1] {
        return None;
    }
    let last_failure = greedy_success[from..].iter().rposition(|&ok| !ok);
    Some(match last_failure {
        Some(offset) => from + offset + 1,
        None => from,
    })
}

/// The paper's convergence criterion (its Fig. 6: "episodes taken to converge (>95%
/// success rate)"): the greedy policy's success rate over a window of consecutive
/// episodes' greedy evaluations exceeds a rate. navfi's defaults: [`STEADY_WINDOW`] and
/// [`STEADY_SUCCESS_RATE`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct SteadyCriterion {
    /// Greedy evaluations (one after each training episode) the rate is taken over; at
    /// least 1.
    pub window: u32,
    /// The success rate the window must exceed (strictly), in [0, 1).
    pub success_rate: f64,
}

/// The default window of [`SteadyCriterion`]: 50 episodes, the paper's detection window y.
pub const STEADY_WINDOW: u32 = 50;

/// The default rate of [`SteadyCriterion`]: the paper's 95%.
pub const STEADY_SUCCESS_RATE: f64 = 0.95;

impl Default for SteadyCriterion {
    fn default() -> Self {
        Self {
            window: STEADY_WINDOW,
            success_rate: STEADY_SUCCESS_RATE,
        }
    }
}

impl SteadyCriterion {
    /// The first episode `e >= from` such that the greedy evaluations after episodes
    /// `e .. e + window` succeed more often than `success_rate`: where the agent reached its
    /// steady exploitation state. `None` when no full window from `from` on qualifies (the
    /// run ends first). O(length of the run).
    pub fn steady_from(&self, greedy_success: &[bool], from: usize) -> Option<usize> {
        let window = self.window.max(1) as usize;
        if from + window > greedy_success.len() {
            return None;
        }
        // More than rate x window successes, in integers: successes > floor(rate x window).
        let needed = (self.success_rate * window as f64).floor() as usize + 1;
        let mut successes = greedy_success[from..from + window]
            .iter()
            .filter(|&&ok| ok)
            .count();
        let mut start = from;
        loop {
            if successes >= needed {
                return Some(start);
            }
            if start + window >= greedy_success.len() {
                return None;
            }
            successes -= greedy_success[start] as usize;
            successes += greedy_success[start + window] as usize;
            start += 1;
        }
    }
}

/// A histogram of values over equal-width bins from `low` to `high` (the last bin includes
/// `high`). Values that are not finite are counted apart.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Histogram {
    /// Lower edge of the first bin.
    pub low: f64,
    /// Upper edge of the last bin.
    pub high: f64,
    /// Count per bin.
    pub counts: Vec<u64>,
    /// NaN and infinite values, not in any bin.
    pub not_finite: u64,
}

impl Histogram {
    /// `bins` (at least 1) equal bins over `[low, high]`; values outside are clamped into the
    /// end bins.
    pub fn of(values: &[f32], low: f64, high: f64, bins: usize) -> Self {
        let bins = bins.max(1);
        let mut counts = vec![0u64; bins];
        let mut not_finite = 0;
        let width = (high - low) / bins as f64;
        for &value in values {
            if !value.is_finite() {
                not_finite += 1;
                continue;
            }
            let bin = if width > 0.0 {
                (((value as f64 - low) / width).floor().max(0.0) as usize).min(bins - 1)
            } else {
                0
            };
            counts[bin] += 1;
        }
        Self {
            low,
            high,
            counts,
            not_finite,
        }
    }

    /// The edges of bin `i`.
    pub fn bin(&self, i: usize) -> (f64, f64) {
        let width = (self.high - self.low) / self.counts.len() as f64;
        (
            self.low + width * i as f64,
            self.low + width * (i + 1) as f64,
        )
    }
}

/// The bit-level picture of a stored policy (the paper's Fig. 4b/4d): how many stored bits
/// are 0 and 1, and how the values are spread.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BitStatistics {
    /// Stored bits that are 0.
    pub zeros: u64,
    /// Stored bits that are 1.
    pub ones: u64,
    /// `zeros / ones` (infinite when no bit is 1).
    pub zero_to_one_ratio: f64,
    /// The values, over the format's whole range.
    pub histogram: Histogram,
}

impl BitStatistics {
    /// Statistics of `buffer`'s stored words (not of any armed one-read fault), with the
    /// value histogram in `bins` bins over the format's range.
    pub fn of(buffer: &Buffer, bins: usize) -> Self {
        Self::of_all(&[buffer], bins)
    }

    /// Statistics of several buffers together (a network's weights and biases): bits summed,
    /// one histogram over the widest range of their formats. No buffers: all zero.
    pub fn of_all(buffers: &[&Buffer], bins: usize) -> Self {
        let (mut zeros, mut ones) = (0, 0);
        let (mut low, mut high) = (f64::INFINITY, f64::NEG_INFINITY);
        let mut stored = Vec::new();
        for buffer in buffers {
            let (z, o) = buffer.bit_counts();
            (zeros, ones) = (zeros + z, ones + o);
            let format = buffer.format();
            (low, high) = (low.min(format.min_value()), high.max(format.max_value()));
            stored.extend(buffer.words().iter().map(|&w| format.decode(w)));
        }
        if buffers.is_empty() {
            (low, high) = (0.0, 0.0);
        }
        Self {
            zeros,
            ones,
            zero_to_one_ratio: zeros as f64 / ones as f64,
            histogram: Histogram::of(&stored, low, high, bins),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use navfi_core::Format;

    #[test]
    fn convergence_is_the_start_of_the_final_run_of_successes() {
        let s = [false, true, false, true, true, true];
        assert_eq!(converged_from(&s, 0), Some(3));
        assert_eq!(converged_from(&s, 4), Some(4));
        assert_eq!(converged_from(&[true, true], 0), Some(0));
        assert_eq!(converged_from(&[true, false], 0), None);
        assert_eq!(converged_from(&[true], 1), None);
    }

    #[test]
    fn steady_exploitation_starts_the_first_window_above_the_rate() {
        let criterion = SteadyCriterion {
            window: 4,
            success_rate: 0.7,
        };
        // 0.7 x 4 = 2.8: a window needs 3 successes of 4.
        let s = [false, true, false, true, true, false, true, true];
        assert_eq!(criterion.steady_from(&s, 0), Some(1));
        assert_eq!(criterion.steady_from(&s, 2), Some(3));
        assert_eq!(criterion.steady_from(&s, 5), None);
        assert_eq!(criterion.steady_from(&s, 4), Some(4));
        // The paper's 95% over 50: 48 successes.
        let mut run = vec![true; 100];
        run[10] = false;
        run[30] = false;
        run[50] = false;
        let paper = SteadyCriterion::default();
        assert_eq!(paper.steady_from(&run, 0), Some(0));
        run[20] = false;
        // [0, 50) has 3 failures, [11, 61) too; [21, 71) has 2: 48 of 50.
        assert_eq!(paper.steady_from(&run, 0), Some(21));
        assert_eq!(paper.steady_from(&run[..60], 0), None);
        // Never more than 95%: 2 failures in every window of 20.
        let flicker: Vec<bool> = (0..200).map(|i| i % 10 != 0).collect();
        let twenty = SteadyCriterion {
            window: 20,
            success_rate: 0.95,
        };
        assert_eq!(twenty.steady_from(&flicker, 0), None);
    }

    #[test]
    fn histogram_bins_and_clamps() {
        let h = Histogram::of(
            &[-1.0, -0.5, 0.0, 0.49, 0.5, 1.0, 3.0, f32::NAN],
            -1.0,
            1.0,
            4,
        );
        assert_eq!(h.counts, [1, 1, 2, 3]);
        assert_eq!(h.not_finite, 1);
        assert_eq!(h.bin(1), (-0.5, 0.0));
    }

    #[test]
    fn bit_statistics_count_stored_bits() {
        let b = Buffer::from_values("q", Format::fixed(1, 0, 7), &[0.0, -1.0, 0.5]).unwrap();
        let stats = BitStatistics::of(&b, 2);
        // 0x00, 0x80, 0x40: two ones in 24 bits.
        assert_eq!((stats.zeros, stats.ones), (22, 2));
        assert_eq!(stats.zero_to_one_ratio, 11.0);
        assert_eq!(stats.histogram.counts, [1, 2]);
    }
}
