//! Planning a campaign before running it: what a trial costs, timed on a few of its trials.

use crate::campaign::Campaign;
use crate::error::Result;
use crate::experiment::Experiment;
use std::time::Instant;

/// Wall time of a campaign's trials, measured on a sample of them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrialTiming {
    /// Mean seconds a trial, on one thread.
    pub seconds_per_trial: f64,
    /// Trials timed.
    pub timed: usize,
}

impl TrialTiming {
    /// Estimated seconds for `trials` trials on `threads` threads (trials are independent,
    /// so the estimate divides; it ignores the store's writes, a few per cent).
    pub fn seconds_for(&self, trials: u64, threads: usize) -> f64 {
        self.seconds_per_trial * trials as f64 / threads.max(1) as f64
    }
}

/// Times repetition 0 of up to `samples` points spread evenly over the campaign's list
/// (the first points of a sweep are often the fault-free or cheapest ones, which would
/// underestimate). Errors as a trial does (a setting the system refuses).
pub fn time_trials(campaign: &Campaign, samples: usize) -> Result<TrialTiming> {
    let experiment = Experiment::new(campaign);
    let start = Instant::now();
    let mut timed = 0;
    for index in sampled_points(campaign.points.len(), samples) {
        experiment.run(&campaign.points[index], 0)?;
        timed += 1;
    }
    Ok(TrialTiming {
        seconds_per_trial: start.elapsed().as_secs_f64() / timed.max(1) as f64,
        timed,
    })
}

/// Up to `samples` (at least 1) indices of `points` points, evenly spaced from the first
/// to the last, each once.
fn sampled_points(points: usize, samples: usize) -> Vec<usize> {
    let samples = samples.clamp(1, points.max(1));
    match (points, samples) {
        (0, _) => Vec::new(),
        (_, 1) => vec![0],
        _ => (0..samples)
            .map(|k| k * (points - 1) / (samples - 1))
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_estimate_scales_with_trials_and_divides_by_threads() {
        let timing = TrialTiming {
            seconds_per_trial: 0.5,
            timed: 4,
        };
        assert_eq!(timing.seconds_for(100, 1), 50.0);
        assert_eq!(timing.seconds_for(100, 4), 12.5);
        assert_eq!(timing.seconds_for(100, 0), 50.0);
    }

    #[test]
    fn points_are_sampled_evenly_from_first_to_last() {
        assert_eq!(sampled_points(5, 3), [0, 2, 4]);
        assert_eq!(sampled_points(10, 4), [0, 3, 6, 9]);
        assert_eq!(sampled_points(3, 50), [0, 1, 2]);
        assert_eq!(sampled_points(7, 1), [0]);
        assert!(sampled_points(0, 4).is_empty());
    }

    #[test]
    fn points_are_sampled_from_first_to_last() {
        let text = "[campaign]\nname = \"t\"\nseed = 1\nrepetitions = 1\n[system]\nenv = \"gridworld\"\nmap = \"low\"\nepisodes = 50\n[[sweep]]\nmodel = \"flip\"\nber = [0.01, 0.02, 0.03, 0.04, 0.05]\n";
        let campaign = Campaign::parse(text, "t.toml", |p| Err(format!("no {p}"))).unwrap();
        assert_eq!(time_trials(&campaign, 3).unwrap().timed, 3);
        assert_eq!(time_trials(&campaign, 50).unwrap().timed, 5);
    }
}
