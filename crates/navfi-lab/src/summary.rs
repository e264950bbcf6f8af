//! Per-point summaries of a store's trials: estimates with intervals.

use crate::campaign::Axes;
use crate::record::TrialRecord;
use crate::stats::{Interval, bootstrap_mean_interval, mcnemar, mean_interval, wilson};
use serde::Serialize;
use std::collections::BTreeMap;

/// Confidence of every interval in summaries and reports.
pub const CONFIDENCE: f64 = 0.95;

/// What the trials of one point say.
#[derive(Debug, Clone, Serialize)]
pub struct PointSummary {
    /// The point key.
    pub key: String,
    /// Its axis values.
    pub axes: Axes,
    /// Trials.
    pub trials: u64,
    /// Success rate, Wilson interval.
    pub success: Interval,
    /// With extra episodes: success rate before them.
    pub success_before_extra: Option<Interval>,
    /// Mean cumulative reward per training episode (training stage).
    pub mean_reward: Option<Interval>,
    /// Fraction of trials that converged (again) after the fault.
    pub converged: Option<Interval>,
    /// Episodes to converge after the fault, over the trials that did.
    pub episodes_to_converge: Option<Interval>,
    /// Fraction of trials that reached the steady exploitation state (after the fault):
    /// greedy success above 95% over 50 episodes (the paper's Fig. 6 criterion). `None` for
    /// inference, and for records made before navfi measured it.
    pub steady: Option<Interval>,
    /// Episodes (from the fault, or from the start) to the steady exploitation state, over
    /// the trials that reached it: fault-free, the paper's T.
    pub episodes_to_steady: Option<Interval>,
    /// Faults applied per trial.
    pub faults_applied: Interval,
    /// Mean fraction of evaluation rollouts that reached the goal.
    pub success_rate_mean: Interval,
    /// Mean zero-to-one bit ratio of the stored policy, when recorded.
    pub zero_to_one_ratio: Option<f64>,
    /// Value histogram summed over trials, when recorded.
    pub histogram: Option<Vec<u64>>,
    /// Per training episode: mean cumulative reward with its interval, when recorded.
    pub reward_curve: Option<Vec<Interval>>,
    /// Mean exploration rate over training (training stage).
    pub mean_exploration: Option<Interval>,
    /// The largest exploration rate after the schedule's decay (what adjustments raised it to).
    pub max_late_exploration: Option<Interval>,
    /// Adaptive exploration's detections per trial.
    pub detections: Option<Interval>,
    /// Drone: Mean Safe Flight (metres), the t interval over trials.
    pub mean_distance: Option<Interval>,
    /// Gymnasium: the mean return of an episode (each trial's mean over its episodes), the
    /// bootstrap interval over trials (returns are often skewed); `None` otherwise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mean_return: Option<Interval>,
    /// Gymnasium: each `info` metric (each trial's mean over its episodes), the t interval
    /// over the trials that recorded it; empty otherwise.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub info: BTreeMap<String, Interval>,
    /// Faults that left a word NaN or infinite (float formats), when any trial had one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub non_finite: Option<NonFiniteSummary>,
}

/// How often a point's faults made NaN or infinite words, and where.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NonFiniteSummary {
    /// Trials with at least one such fault.
    pub trials: u64,
    /// Such faults over all the point's trials.
    pub faults: u64,
    /// Such faults by site, over all the point's trials.
    pub sites: BTreeMap<String, u64>,
}

/// A mitigation against no mitigation on the same faults: the trials of two points that
/// share their seed key, paired by repetition (identical seeds, identical fault lists).
#[derive(Debug, Clone, Serialize)]
pub struct PairedComparison {
    /// The baseline point (no mitigation).
    pub baseline: String,
    /// The mitigated point.
    pub mitigated: String,
    /// Pairs.
    pub pairs: u64,
    /// Pairs where only the baseline succeeded.
    pub only_baseline: u64,
    /// Pairs where only the mitigated run succeeded.
    pub only_mitigated: u64,
    /// McNemar's exact two-sided p-value of the difference in success.
    pub mcnemar_p: f64,
    /// Success rate difference (mitigated minus baseline), with the t interval of the paired
    /// differences.
    pub success_difference: Interval,
    /// Mean reward difference per training episode (mitigated minus baseline), paired.
    pub reward_difference: Option<Interval>,
    /// Drone: Mean Safe Flight difference (mitigated minus baseline, metres), paired.
    pub distance_difference: Option<Interval>,
}

/// Paired comparisons of every mitigated point with the baseline point of the same seed key.
/// `points` are (key, seed key, mitigation name).
pub fn paired(
    points: &[(String, String, String)],
    records: &[TrialRecord],
) -> Vec<PairedComparison> {
    let mut out = Vec::new();
    for (key, seed_key, _) in points.iter().filter(|p| p.2 != "none") {
        let Some((baseline, _, _)) = points.iter().find(|p| &p.1 == seed_key && p.2 == "none")
        else {
            continue;
        };
        let by_repetition = |point: &str| -> std::collections::BTreeMap<u64, &TrialRecord> {
            records
                .iter()
                .filter(|r| r.point == point)
                .map(|r| (r.repetition, r))
                .collect()
        };
        let (base, mitigated) = (by_repetition(baseline), by_repetition(key));
        let pairs: Vec<(&TrialRecord, &TrialRecord)> = base
            .iter()
            .filter_map(|(rep, b)| mitigated.get(rep).map(|m| (*b, *m)))
            .collect();
        if pairs.is_empty() {
            continue;
        }
        let only_baseline = pairs
            .iter()
            .filter(|(b, m)| b.metrics.success && !m.metrics.success)
            .count() as u64;
        let only_mitigated = pairs
            .iter()
            .filter(|(b, m)| !b.metrics.success && m.metrics.success)
            .count() as u64;
        let differences: Vec<f64> = pairs
            .iter()
            .map(|(b, m)| m.metrics.success as u8 as f64 - b.metrics.success as u8 as f64)
            .collect();
        let rewards: Vec<f64> = pairs
            .iter()
            .filter_map(|(b, m)| Some(m.metrics.mean_reward? - b.metrics.mean_reward?))
            .collect();
        let distances: Vec<f64> = pairs
            .iter()
            .filter_map(|(b, m)| Some(m.metrics.distance? - b.metrics.distance?))
            .collect();
        out.push(PairedComparison {
            baseline: baseline.clone(),
            mitigated: key.clone(),
            pairs: pairs.len() as u64,
            only_baseline,
            only_mitigated,
            mcnemar_p: mcnemar(only_baseline, only_mitigated),
            // A difference of successes (0 or 1 each) lies in [-1, 1], of mean rewards in
            // [-2, 2].
            success_difference: mean_interval(&differences, CONFIDENCE).within(-1.0, 1.0),
            reward_difference: (!rewards.is_empty())
                .then(|| mean_interval(&rewards, CONFIDENCE).within(-2.0, 2.0)),
            distance_difference: (!distances.is_empty())
                .then(|| mean_interval(&distances, CONFIDENCE)),
        });
    }
    out
}

/// Summaries of `records` grouped by point, in the order of `points` (keys with axes);
/// points without trials are left out.
pub fn summarize(points: &[(String, Axes)], records: &[TrialRecord]) -> Vec<PointSummary> {
    // Records made before navfi measured the steady state have none at all; in a store
    // where any trial has one, a point with none never got steady (a rate of 0).
    let steady_measured = records
        .iter()
        .any(|r| r.metrics.episodes_to_steady.is_some());
    points
        .iter()
        .filter_map(|(key, axes)| {
            let trials: Vec<&TrialRecord> = records.iter().filter(|r| &r.point == key).collect();
            (!trials.is_empty()).then(|| summarize_point(key, axes, &trials, steady_measured))
        })
        .collect()
}

/// The point's NaN and infinity faults, `None` when no trial had one.
fn non_finite_summary(trials: &[&TrialRecord]) -> Option<NonFiniteSummary> {
    let mut summary = NonFiniteSummary {
        trials: 0,
        faults: 0,
        sites: BTreeMap::new(),
    };
    for trial in trials {
        let counts = &trial.metrics.non_finite;
        summary.trials += !counts.is_empty() as u64;
        for (site, &count) in counts {
            summary.faults += count;
            *summary.sites.entry(site.clone()).or_default() += count;
        }
    }
    (summary.trials > 0).then_some(summary)
}

fn summarize_point(
    key: &str,
    axes: &Axes,
    trials: &[&TrialRecord],
    steady_measured: bool,
) -> PointSummary {
    let n = trials.len() as u64;
    let count = |f: &dyn Fn(&TrialRecord) -> bool| trials.iter().filter(|r| f(r)).count() as u64;
    let values = |f: &dyn Fn(&TrialRecord) -> Option<f64>| -> Vec<f64> {
        trials.iter().filter_map(|r| f(r)).collect()
    };
    let training = trials[0].metrics.mean_reward.is_some();
    let before: Vec<bool> = trials
        .iter()
        .filter_map(|r| r.metrics.success_before_extra)
        .collect();
    let converge_times = values(&|r| r.metrics.episodes_to_converge.map(|e| e as f64));
    let steady_times = values(&|r| r.metrics.episodes_to_steady.map(|e| e as f64));
    let steady_measured = training && steady_measured;
    let ratios = values(&|r| {
        r.metrics
            .bits
            .map(|(zeros, ones)| zeros as f64 / ones.max(1) as f64)
    });
    let histogram = trials[0].metrics.histogram.as_ref().map(|first| {
        let mut total = vec![0u64; first.len()];
        for trial in trials {
            if let Some(h) = &trial.metrics.histogram {
                total.iter_mut().zip(h).for_each(|(t, c)| *t += c);
            }
        }
        total
    });
    let reward_curve = trials[0].metrics.reward_curve.as_ref().map(|first| {
        (0..first.len())
            .map(|episode| {
                let at: Vec<f64> = trials
                    .iter()
                    .filter_map(|r| {
                        r.metrics
                            .reward_curve
                            .as_ref()
                            .and_then(|c| c.get(episode))
                            .map(|&v| v as f64)
                    })
                    .collect();
                // A training episode's reward is -1, 0 or 1.
                mean_interval(&at, CONFIDENCE).within(-1.0, 1.0)
            })
            .collect()
    });
    PointSummary {
        key: key.to_string(),
        axes: axes.clone(),
        trials: n,
        success: wilson(count(&|r| r.metrics.success), n, CONFIDENCE),
        success_before_extra: (!before.is_empty()).then(|| {
            wilson(
                before.iter().filter(|&&b| b).count() as u64,
                before.len() as u64,
                CONFIDENCE,
            )
        }),
        mean_reward: training.then(|| {
            mean_interval(&values(&|r| r.metrics.mean_reward), CONFIDENCE).within(-1.0, 1.0)
        }),
        converged: training.then(|| wilson(converge_times.len() as u64, n, CONFIDENCE)),
        episodes_to_converge: (training && !converge_times.is_empty())
            .then(|| mean_interval(&converge_times, CONFIDENCE).within(0.0, f64::INFINITY)),
        steady: steady_measured.then(|| wilson(steady_times.len() as u64, n, CONFIDENCE)),
        episodes_to_steady: (steady_measured && !steady_times.is_empty())
            .then(|| mean_interval(&steady_times, CONFIDENCE).within(0.0, f64::INFINITY)),
        faults_applied: mean_interval(&values(&|r| Some(r.faults_applied as f64)), CONFIDENCE)
            .within(0.0, f64::INFINITY),
        success_rate_mean: mean_interval(&values(&|r| Some(r.metrics.success_rate)), CONFIDENCE)
            .within(0.0, 1.0),
        zero_to_one_ratio: (!ratios.is_empty())
            .then(|| ratios.iter().sum::<f64>() / ratios.len() as f64),
        histogram,
        reward_curve,
        mean_exploration: training.then(|| {
            mean_interval(&values(&|r| r.metrics.mean_exploration), CONFIDENCE).within(0.0, 1.0)
        }),
        max_late_exploration: training.then(|| {
            mean_interval(&values(&|r| r.metrics.max_late_exploration), CONFIDENCE).within(0.0, 1.0)
        }),
        mean_distance: trials[0]
            .metrics
            .distance
            .map(|_| bootstrap_mean_interval(&values(&|r| r.metrics.distance), CONFIDENCE)),
        mean_return: trials[0]
            .metrics
            .mean_return
            .map(|_| bootstrap_mean_interval(&values(&|r| r.metrics.mean_return), CONFIDENCE)),
        info: {
            let mut keys: Vec<&String> =
                trials.iter().flat_map(|r| r.metrics.info.keys()).collect();
            keys.sort();
            keys.dedup();
            keys.into_iter()
                .map(|key| {
                    let at = values(&|r| r.metrics.info.get(key).copied());
                    (key.clone(), mean_interval(&at, CONFIDENCE))
                })
                .collect()
        },
        non_finite: non_finite_summary(trials),
        detections: trials[0].metrics.detections.map(|_| {
            mean_interval(
                &values(&|r| r.metrics.detections.map(f64::from)),
                CONFIDENCE,
            )
            .within(0.0, f64::INFINITY)
        }),
    }
}
