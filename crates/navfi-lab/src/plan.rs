//! Planning a campaign before running it: what a trial costs, timed on a few of its trials.

use crate::campaign::{Campaign, Seeding};
use crate::error::Result;
use crate::experiment::Experiment;
use std::time::Instant;

/// Wall time of a campaign's trials, measured on a sample of them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrialTiming {
    /// Mean seconds a trial, on one thread, without the one-time setup.
    pub seconds_per_trial: f64,
    /// Seconds of what every trial shares, made once a run (a Grid World inference
    /// campaign's fault-free policy, trained before its first trial); 0 where none is.
    pub setup_seconds: f64,
    /// Trials timed.
    pub timed: usize,
    /// How many of them went on from their repetition's fault-free run (a paired Grid
    /// World DQN training campaign's forked trials, see `Experiment::forked_runs`).
    pub forked: u64,
}

impl TrialTiming {
    /// Estimated seconds for `trials` trials on `threads` threads: the setup once, then the
    /// trials, which are independent, so their part divides (it ignores the store's
    /// writes, a few per cent).
    pub fn seconds_for(&self, trials: u64, threads: usize) -> f64 {
        self.setup_seconds + self.seconds_per_trial * trials as f64 / threads.max(1) as f64
    }
}

/// How long the timing goes on past its first samples where trials are cheap: cheap
/// trials differ most between points (a rollout under heavy faults walks to its step cap,
/// a fault-free one takes the shortest path), and four of them say little.
const TIMING_BUDGET_SECONDS: f64 = 0.5;

/// Times the one-time setup (`Experiment::prepare`), then repetition 0 of `samples` points
/// spread evenly over the campaign's list (the first points of a sweep are often the
/// fault-free or cheapest ones, which would underestimate), then, while the timing has
/// taken under half a second, the other points and further repetitions in order, up to
/// every trial of the campaign. Timing the setup apart keeps an inference campaign's policy
/// training out of its per-trial cost: inside the first timed trial it made a Grid World
/// DQN inference trial look 40 times dearer than it is. A paired campaign's first samples
/// are a whole repetition: its trials share that repetition's fault-free run (forking),
/// whose cost a few samples would put on one of them. Errors as a trial does (a setting
/// the system refuses).
pub fn time_trials(campaign: &Campaign, samples: usize) -> Result<TrialTiming> {
    let experiment = Experiment::new(campaign);
    let setup = Instant::now();
    experiment.prepare()?;
    let setup_seconds = setup.elapsed().as_secs_f64();
    let samples = match campaign.seeding {
        Seeding::PerPoint => samples,
        Seeding::Paired => campaign.points.len(),
    };
    let first = sampled_points(campaign.points.len(), samples);
    let points = campaign.points.len();
    let first_ref = &first;
    let rest = (0..campaign.repetitions.per_point()).flat_map(move |repetition| {
        (0..points)
            .filter(move |index| repetition > 0 || !first_ref.contains(index))
            .map(move |index| (index, repetition))
    });
    let start = Instant::now();
    let mut timed = 0;
    for (index, repetition) in first.iter().map(|&index| (index, 0)).chain(rest) {
        if timed >= first.len() && start.elapsed().as_secs_f64() >= TIMING_BUDGET_SECONDS {
            break;
        }
        experiment.run(&campaign.points[index], repetition)?;
        timed += 1;
    }
    Ok(TrialTiming {
        seconds_per_trial: start.elapsed().as_secs_f64() / timed.max(1) as f64,
        setup_seconds,
        timed,
        forked: experiment.forked_runs(),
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
    fn the_estimate_scales_with_trials_and_divides_by_threads_but_not_the_setup() {
        let timing = TrialTiming {
            seconds_per_trial: 0.5,
            setup_seconds: 0.0,
            timed: 4,
            forked: 0,
        };
        assert_eq!(timing.seconds_for(100, 1), 50.0);
        assert_eq!(timing.seconds_for(100, 4), 12.5);
        assert_eq!(timing.seconds_for(100, 0), 50.0);
        let with_setup = TrialTiming {
            setup_seconds: 3.0,
            ..timing
        };
        // The setup is made once, whatever the threads.
        assert_eq!(with_setup.seconds_for(100, 4), 15.5);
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
        // Cheap trials: timed past the first samples, but never more than the campaign has.
        let timed = time_trials(&campaign, 3).unwrap().timed;
        assert!((3..=5).contains(&timed), "{timed}");
        assert_eq!(time_trials(&campaign, 50).unwrap().timed, 5);
    }
}
