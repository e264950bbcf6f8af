//! Choosing an action from Q-values, for every agent: greedy with ties to the lowest index
//! (evaluation), or with exact or near ties broken at random (training). NaN is never
//! preferred.

use navfi_core::TrialRng;
use rand::RngExt;

/// The greedy action of a row of Q-values: the largest, ties to the lowest index, NaN never
/// preferred (a row of NaN gives action 0). What evaluation acts on, for every agent (Grid World's 4 values, the drone's 25).
#[inline]
pub fn greedy_lowest_ties(row: &[f32]) -> usize {
    let mut best = 0;
    for action in 1..row.len() {
        if row[action] > row[best] || row[best].is_nan() {
            best = action;
        }
    }
    best
}

/// A greedy decision ([`greedy_lowest_ties`]) and how close it was: what a golden-run
/// comparison records of each step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    /// The action taken.
    pub action: usize,
    /// The chosen value less the best other one (0 for a tie); `None` when a value of the row
    /// is NaN or infinite.
    pub margin: Option<f32>,
}

impl Decision {
    /// Whether a NaN or infinite Q-value reached the decision.
    pub fn non_finite(&self) -> bool {
        self.margin.is_none()
    }
}

/// The greedy decision of a row: [`greedy_lowest_ties`]'s action and its margin.
#[inline]
pub fn decide(row: &[f32]) -> Decision {
    let action = greedy_lowest_ties(row);
    let finite = row.iter().all(|v| v.is_finite());
    let margin = finite.then(|| {
        let others = row
            .iter()
            .enumerate()
            .filter(|&(a, _)| a != action)
            .fold(f32::NEG_INFINITY, |best, (_, &v)| best.max(v));
        row[action] - others
    });
    Decision { action, margin }
}

/// The largest value of a row, NaN ignored (a row of NaN gives -infinity).
#[inline]
pub fn max_value(row: &[f32]) -> f32 {
    // `if v > best` rather than `f32::max`: the same on non-NaN values and one instruction.
    row.iter().fold(
        f32::NEG_INFINITY,
        |best, &v| if v > best { v } else { best },
    )
}

/// The greedy action with ties broken uniformly at random; the stream is drawn from only
/// when there is a tie. NaN is never preferred (a row of NaN gives action 0). Branch-free
/// but for ties: the maximum, then the mask of actions that reach it.
#[inline]
pub fn greedy_random_ties<const N: usize>(row: &[f32; N], rng: &mut TrialRng) -> usize {
    greedy_near_ties(row, 0.0, rng)
}

/// The greedy action with every action within `tolerance` of the largest value counted as a
/// tie, ties broken uniformly at random (tolerance 0: exact ties only). The stream is drawn
/// from only when there is a tie; NaN is never preferred (a row of NaN gives action 0).
#[inline]
pub fn greedy_near_ties<const N: usize>(
    row: &[f32; N],
    tolerance: f32,
    rng: &mut TrialRng,
) -> usize {
    let best = max_value(row);
    let floor = best - tolerance;
    let mut maxima = 0u32;
    for (action, &value) in row.iter().enumerate() {
        maxima |= ((value >= floor) as u32) << action;
    }
    if maxima & maxima.wrapping_sub(1) == 0 {
        // One maximum (or none: a row of NaN, where trailing_zeros is 32).
        return maxima.trailing_zeros() as usize % N;
    }
    // The k-th set bit, k uniform among the ties.
    for _ in 0..rng.random_range(0..maxima.count_ones()) {
        maxima &= maxima - 1;
    }
    maxima.trailing_zeros() as usize
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_decision_keeps_the_greedy_action_and_its_margin_and_flags_non_finite_rows() {
        let decision = decide(&[0.5, 0.75, 0.25, 0.75]);
        assert_eq!((decision.action, decision.margin), (1, Some(0.0)));
        let decision = decide(&[0.5, 0.25, -1.0, 0.125]);
        assert_eq!((decision.action, decision.margin), (0, Some(0.25)));
        let decision = decide(&[f32::NAN, 0.25, 1.0, 0.125]);
        assert_eq!(decision.action, 2);
        assert!(decision.non_finite());
        assert!(decide(&[f32::INFINITY, 0.0]).non_finite());
    }
}
