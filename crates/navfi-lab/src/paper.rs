//! What the paper says each figure shows, by the shipped campaign that makes it, and the rule
//! by which navfi judges from the stores whether it holds: the "paper vs navfi" page of
//! `navfi reproduce`, whose other columns are what the campaign's store measured
//! ([`crate::report::ReportFiles::findings`]) and the verdict ([`verdict`]). The sentences
//! are the paper's words, cut, and paraphrased where one sentence of the paper covers two
//! figures (6c, 6d, 10b); campaigns/README.md has navfi's reading of the two.
//!
//! Each claim is split into checks, each a rule on the points' estimates (success rate, Mean
//! Safe Flight, episodes to steady, exploration rates, the 0:1 bit ratio) that reads the way
//! the paper's sentence does; the thresholds ("within 0.05", "at most half") are navfi's
//! reading of words like "negligible" and "severely", written in the rule. A check whose
//! points a store lacks (or whose other campaign was not run) is not measured. Point
//! estimates decide, not intervals: at `--quick` repetitions a verdict can change at the
//! campaign's own.

use crate::campaign::Axes;
use crate::summary::PointSummary;
use std::collections::BTreeMap;

/// A figure's claim: the campaign that makes it, the figure, the paper's words and the
/// checks that judge them.
#[derive(Debug, Clone, Copy)]
pub struct PaperClaim {
    /// The shipped campaign's name.
    pub campaign: &'static str,
    /// The figure, as the paper numbers it.
    pub figure: &'static str,
    /// What the paper says of it.
    pub says: &'static str,
    /// The rules that judge it, every part of the statement navfi measures.
    pub checks: &'static [Check],
}

/// One rule of a claim: its text, and its test on the stores (`None`: not measured).
#[derive(Debug, Clone, Copy)]
pub struct Check {
    /// The rule, as the page shows it.
    pub rule: &'static str,
    /// Whether it holds on the stores' estimates; `None` when the points it reads are not
    /// there.
    pub test: fn(&Measured) -> Option<bool>,
}

/// What the stores measured: every campaign's point summaries, by campaign name, and the
/// campaign a claim belongs to.
pub struct Measured<'a> {
    campaign: &'a str,
    stores: &'a BTreeMap<String, Vec<PointSummary>>,
}

impl<'a> Measured<'a> {
    /// The summaries of `campaign` among `stores` (other campaigns' for cross-figure rules).
    pub fn new(campaign: &'a str, stores: &'a BTreeMap<String, Vec<PointSummary>>) -> Self {
        Self { campaign, stores }
    }

    fn here(&self) -> Option<&'a [PointSummary]> {
        self.of(self.campaign)
    }

    fn of(&self, campaign: &str) -> Option<&'a [PointSummary]> {
        self.stores.get(campaign).map(Vec::as_slice)
    }
}

/// The verdict on a claim.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Every check holds.
    Holds,
    /// Some hold and some do not, or some are not measured.
    Partly,
    /// No measured check holds.
    Differs,
    /// No check could be measured.
    NotMeasured,
}

impl Verdict {
    /// The word the page shows.
    pub const fn word(self) -> &'static str {
        match self {
            Self::Holds => "holds",
            Self::Partly => "partly",
            Self::Differs => "differs",
            Self::NotMeasured => "not measured",
        }
    }
}

/// Every check of `claim` on `stores`, with the verdict they make together.
pub fn verdict(
    claim: &PaperClaim,
    stores: &BTreeMap<String, Vec<PointSummary>>,
) -> (Verdict, Vec<(&'static str, Option<bool>)>) {
    let measured = Measured::new(claim.campaign, stores);
    let results: Vec<(&'static str, Option<bool>)> = claim
        .checks
        .iter()
        .map(|check| (check.rule, (check.test)(&measured)))
        .collect();
    (combine(results.iter().map(|(_, r)| *r)), results)
}

/// The verdict of checks' results.
fn combine(results: impl Iterator<Item = Option<bool>>) -> Verdict {
    let (mut held, mut failed, mut missing) = (0, 0, 0);
    for result in results {
        match result {
            Some(true) => held += 1,
            Some(false) => failed += 1,
            None => missing += 1,
        }
    }
    match (held, failed, missing) {
        (0, 0, _) => Verdict::NotMeasured,
        (_, 0, 0) => Verdict::Holds,
        (0, _, _) => Verdict::Differs,
        _ => Verdict::Partly,
    }
}

// The words the rules are written in.

fn flip(a: &Axes) -> bool {
    a.model == "flip" && a.mitigation == "none"
}

fn stuck(a: &Axes) -> bool {
    (a.model == "stuck0" || a.model == "stuck1") && a.mitigation == "none"
}

fn fault_free(a: &Axes) -> bool {
    a.model == "none" && a.mitigation == "none"
}

fn adaptive(a: &Axes) -> bool {
    a.mitigation == "adaptive-exploration"
}

fn ber(a: &Axes) -> f64 {
    a.ber.unwrap_or(0.0)
}

fn same_ber(a: &Axes, b: f64) -> bool {
    (ber(a) - b).abs() <= b * 1e-9
}

fn episode(a: &Axes) -> u64 {
    a.episode.unwrap_or(0)
}

fn success(s: &PointSummary) -> Option<f64> {
    Some(s.success.estimate)
}

fn msf(s: &PointSummary) -> Option<f64> {
    s.mean_distance.map(|i| i.estimate)
}

fn reward(s: &PointSummary) -> Option<f64> {
    s.mean_reward.map(|i| i.estimate)
}

fn exploration(s: &PointSummary) -> Option<f64> {
    s.mean_exploration.map(|i| i.estimate)
}

fn late_exploration(s: &PointSummary) -> Option<f64> {
    s.max_late_exploration.map(|i| i.estimate)
}

/// The mean of `metric` over the points `pick` chooses; `None` without any.
fn mean_of(
    points: &[PointSummary],
    pick: impl Fn(&Axes) -> bool,
    metric: fn(&PointSummary) -> Option<f64>,
) -> Option<f64> {
    let values: Vec<f64> = points
        .iter()
        .filter(|s| s.trials > 0 && pick(&s.axes))
        .filter_map(metric)
        .filter(|v| v.is_finite())
        .collect();
    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
}

/// The lowest `metric` of the points `pick` chooses.
fn lowest(
    points: &[PointSummary],
    pick: impl Fn(&Axes) -> bool,
    metric: fn(&PointSummary) -> Option<f64>,
) -> Option<f64> {
    points
        .iter()
        .filter(|s| s.trials > 0 && pick(&s.axes))
        .filter_map(metric)
        .min_by(f64::total_cmp)
}

fn bers(points: &[PointSummary], pick: impl Fn(&Axes) -> bool) -> Vec<f64> {
    points
        .iter()
        .filter(|s| s.trials > 0 && pick(&s.axes))
        .filter_map(|s| s.axes.ber)
        .collect()
}

fn max_ber(points: &[PointSummary], pick: impl Fn(&Axes) -> bool) -> Option<f64> {
    bers(points, pick).into_iter().max_by(f64::total_cmp)
}

fn min_ber(points: &[PointSummary], pick: impl Fn(&Axes) -> bool) -> Option<f64> {
    bers(points, pick).into_iter().min_by(f64::total_cmp)
}

/// The store's 0:1 ratio of stored bits (its fault-free point's).
fn zero_to_one(points: &[PointSummary]) -> Option<f64> {
    points.iter().find_map(|s| s.zero_to_one_ratio)
}

fn within_factor(value: f64, paper: f64, factor: f64) -> Option<bool> {
    Some(value >= paper / factor && value <= paper * factor)
}

/// Stuck-at-1's mean `metric` at least `gap` below stuck-at-0's over the BERs and sites
/// both have.
fn stuck_one_below_zero(
    points: &[PointSummary],
    gap: f64,
    metric: fn(&PointSummary) -> Option<f64>,
) -> Option<bool> {
    let both = |a: &Axes| {
        points.iter().any(|s| {
            s.axes.model != a.model
                && stuck(&s.axes)
                && s.axes.ber == a.ber
                && s.axes.site == a.site
        })
    };
    let zero = mean_of(
        points,
        |a| stuck(a) && a.model == "stuck0" && both(a),
        metric,
    )?;
    let one = mean_of(
        points,
        |a| stuck(a) && a.model == "stuck1" && both(a),
        metric,
    )?;
    Some(one <= zero - gap)
}

/// Transient-1 flips at least 0.1 above transient-M's mean success at the BERs (and sites)
/// both have, and above 0.9.
fn transient_one_negligible(points: &[PointSummary]) -> Option<bool> {
    let one = |a: &Axes| flip(a) && a.mode == "transient-1";
    let many = |a: &Axes| flip(a) && a.mode == "transient-m";
    let paired = |a: &Axes, other: &dyn Fn(&Axes) -> bool| {
        points
            .iter()
            .any(|s| other(&s.axes) && s.axes.ber == a.ber && s.axes.site == a.site)
    };
    let one_mean = mean_of(points, |a| one(a) && paired(a, &many), success)?;
    let many_mean = mean_of(points, |a| many(a) && paired(a, &one), success)?;
    Some(one_mean >= many_mean + 0.1 && one_mean > 0.9)
}

/// The tabular agent's mean episodes to steady after the fault over the NN agent's, at
/// the BERs both have.
fn steady_ratio(tabular: &[PointSummary], nn: &[PointSummary]) -> Option<f64> {
    let steady = |s: &PointSummary| s.episodes_to_steady.map(|i| i.estimate);
    let common = |a: &Axes, other: &[PointSummary]| {
        other.iter().any(|s| flip(&s.axes) && s.axes.ber == a.ber)
    };
    let slow = mean_of(tabular, |a| flip(a) && common(a, nn), steady)?;
    let fast = mean_of(nn, |a| flip(a) && common(a, tabular), steady)?;
    (fast > 0.0).then(|| slow / fast)
}

/// The mean gain in success that the extra episodes brought at BERs of at least `from`.
fn extra_training_gain(points: &[PointSummary], from: f64) -> Option<f64> {
    let before = |s: &PointSummary| s.success_before_extra.map(|i| i.estimate);
    let after = mean_of(points, |a| stuck(a) && ber(a) >= from, success)?;
    Some(after - mean_of(points, |a| stuck(a) && ber(a) >= from, before)?)
}

/// Mean Safe Flight under flips lower at the highest BER than at the lowest.
fn falls_with_ber(points: &[PointSummary]) -> Option<bool> {
    let (low, high) = (min_ber(points, flip)?, max_ber(points, flip)?);
    let at = |b: f64| mean_of(points, |a| flip(a) && ber(a) == b, msf);
    Some(low < high && at(high)? < at(low)?)
}

/// `metric` of the points `pick` chooses higher at their highest BER than at their lowest.
fn rises_with_ber(
    points: &[PointSummary],
    pick: impl Fn(&Axes) -> bool + Copy,
    metric: fn(&PointSummary) -> Option<f64>,
) -> Option<bool> {
    let (low, high) = (min_ber(points, pick)?, max_ber(points, pick)?);
    let at = |b: f64| mean_of(points, |a| pick(a) && ber(a) == b, metric);
    Some(low < high && at(high)? > at(low)?)
}

/// Adaptive exploration's three effects (Fig. 10, tabular and NN alike).
const ADAPTIVE: &[Check] = &[
    Check {
        rule: "with adaptive exploration, success under flips before episode 800 is within 0.05 of fault-free",
        test: |m| {
            let p = m.here()?;
            let early = mean_of(
                p,
                |a| a.model == "flip" && adaptive(a) && episode(a) < 800,
                success,
            )?;
            Some(early >= mean_of(p, fault_free, success)? - 0.05)
        },
    },
    Check {
        rule: "adaptive exploration raises mean success under flips from episode 800 on by at least 0.1",
        test: |m| {
            let p = m.here()?;
            let with = mean_of(
                p,
                |a| a.model == "flip" && adaptive(a) && episode(a) >= 800,
                success,
            )?;
            Some(with >= mean_of(p, |a| flip(a) && episode(a) >= 800, success)? + 0.1)
        },
    },
    Check {
        rule: "adaptive exploration raises mean success under stuck-at faults by at least 0.05 (the paper: 10%)",
        test: |m| {
            let p = m.here()?;
            let stuck_adaptive =
                |a: &Axes| (a.model == "stuck0" || a.model == "stuck1") && adaptive(a);
            Some(mean_of(p, stuck_adaptive, success)? >= mean_of(p, stuck, success)? + 0.05)
        },
    },
];

/// The range guard's gain in Grid World (Fig. 12).
const GUARD_SUCCESS: &[Check] = &[Check {
    rule: "mean success under the range guard is at least 1.5x that without mitigation, over the points where the unguarded success is below 0.5 (the paper: 2x)",
    test: |m| {
        let p = m.here()?;
        let weak = |a: &Axes| {
            p.iter().any(|s| {
                flip(&s.axes)
                    && s.axes.ber == a.ber
                    && s.axes.site == a.site
                    && s.success.estimate < 0.5
            })
        };
        let guarded = mean_of(
            p,
            |a| a.model == "flip" && a.mitigation == "range-guard" && weak(a),
            success,
        )?;
        Some(guarded >= 1.5 * mean_of(p, |a| flip(a) && weak(a), success)?)
    },
}];

/// Mean Safe Flight falls with the BER of weight flips (Fig. 9b, both maps).
const MSF_FALLS: &[Check] = &[
    Check {
        rule: "Mean Safe Flight under weight flips at the highest BER is below that at the lowest",
        test: |m| falls_with_ber(m.here()?),
    },
    Check {
        rule: "Mean Safe Flight under weight flips at the highest BER is below fault-free",
        test: |m| {
            let p = m.here()?;
            let top = max_ber(p, flip)?;
            Some(mean_of(p, |a| flip(a) && ber(a) == top, msf)? < mean_of(p, fault_free, msf)?)
        },
    },
];

/// The Grid World and drone figures' claims, in the paper's order.
pub const CLAIMS: &[PaperClaim] = &[
    PaperClaim {
        campaign: "fig4a",
        figure: "Fig. 4a",
        says: "Transient faults occurred in earlier episodes with low BERs have a negligible impact on the agent's final success rate. However, when the BER and fault injection episode are introduced beyond a certain threshold, the performance degrades quickly. Stuck-at-1 has a slightly higher impact than stuck-at-0 for the tabular approach; permanent faults have comparable impact as transient faults.",
        checks: &[
            Check {
                rule: "success under flips at BER <= 1% in episodes <= 300 is within 0.05 of fault-free",
                test: |m| {
                    let p = m.here()?;
                    let early = mean_of(
                        p,
                        |a| flip(a) && ber(a) <= 0.01 && episode(a) <= 300,
                        success,
                    )?;
                    Some(early >= mean_of(p, fault_free, success)? - 0.05)
                },
            },
            Check {
                rule: "success under flips at the highest BER in episode 900 is at least 0.3 below fault-free",
                test: |m| {
                    let p = m.here()?;
                    let top = max_ber(p, flip)?;
                    let late = mean_of(
                        p,
                        |a| flip(a) && episode(a) == 900 && ber(a) == top,
                        success,
                    )?;
                    Some(late <= mean_of(p, fault_free, success)? - 0.3)
                },
            },
            Check {
                rule: "mean success under stuck-at-1 is at most that under stuck-at-0 (the same BERs)",
                test: |m| stuck_one_below_zero(m.here()?, 0.0, success),
            },
        ],
    },
    PaperClaim {
        campaign: "fig4b",
        figure: "Fig. 4b",
        says: "Tabular values contain more 0 bits than 1 bits: the ratio is 3.18x for tabular values.",
        checks: &[
            Check {
                rule: "the trained table stores more 0 bits than 1 bits",
                test: |m| Some(zero_to_one(m.here()?)? > 1.0),
            },
            Check {
                rule: "its 0:1 ratio is within a factor of 2 of the paper's 3.18",
                test: |m| within_factor(zero_to_one(m.here()?)?, 3.18, 2.0),
            },
        ],
    },
    PaperClaim {
        campaign: "fig4c",
        figure: "Fig. 4c",
        says: "The NN-based approach exhibits higher resilience to transient faults than the tabular approach. Stuck-at-0 has a negligible impact within 0.7% BER, while stuck-at-1 noticeably fails the training even with 0.2% BER.",
        checks: &[
            Check {
                rule: "mean success under flips is at least the tabular agent's (fig4a) at the same BERs and episodes",
                test: |m| {
                    let (nn, tabular) = (m.here()?, m.of("fig4a")?);
                    Some(mean_of(nn, flip, success)? >= mean_of(tabular, flip, success)?)
                },
            },
            Check {
                rule: "success under stuck-at-0 at BER <= 0.7% is within 0.05 of fault-free",
                test: |m| {
                    let p = m.here()?;
                    let low = mean_of(p, |a| a.model == "stuck0" && ber(a) <= 0.007, success)?;
                    Some(low >= mean_of(p, fault_free, success)? - 0.05)
                },
            },
            Check {
                rule: "success under stuck-at-1 at BER 0.2% is at most half of fault-free",
                test: |m| {
                    let p = m.here()?;
                    let stuck = mean_of(p, |a| a.model == "stuck1" && same_ber(a, 0.002), success)?;
                    Some(stuck <= 0.5 * mean_of(p, fault_free, success)?)
                },
            },
        ],
    },
    PaperClaim {
        campaign: "fig4d",
        figure: "Fig. 4d",
        says: "At a bit level, there are more 0s than 1 bits in the weights by 7.17x; most NN model data is centered around 0 and has a much narrower range than tabular values.",
        checks: &[
            Check {
                rule: "the trained weights store more 0 bits than 1 bits",
                test: |m| Some(zero_to_one(m.here()?)? > 1.0),
            },
            Check {
                rule: "their 0:1 ratio is within a factor of 2 of the paper's 7.17",
                test: |m| within_factor(zero_to_one(m.here()?)?, 7.17, 2.0),
            },
        ],
    },
    PaperClaim {
        campaign: "fig5a",
        figure: "Fig. 5 (tabular)",
        says: "After bit-flips get injected, the cumulative rewards drop quickly; the tabular approach takes a longer time to recover or even fails to converge at the end of the training. Under stuck-at faults the agent learns across them and finally converges, although it takes longer in the beginning phase.",
        checks: &[
            Check {
                rule: "mean reward an episode under flips is below fault-free",
                test: |m| {
                    let p = m.here()?;
                    Some(mean_of(p, flip, reward)? < mean_of(p, fault_free, reward)?)
                },
            },
            Check {
                rule: "success under stuck-at faults is within 0.1 of fault-free (it converges at the end)",
                test: |m| {
                    let p = m.here()?;
                    Some(mean_of(p, stuck, success)? >= mean_of(p, fault_free, success)? - 0.1)
                },
            },
        ],
    },
    PaperClaim {
        campaign: "fig5b",
        figure: "Fig. 5 (NN)",
        says: "The NN-based approach recovers from faults quickly after training several episodes; stuck-at-1 in the NN-based method destroys the convergence of the system.",
        checks: &[
            Check {
                rule: "success under flips is within 0.1 of fault-free (it recovers)",
                test: |m| {
                    let p = m.here()?;
                    Some(mean_of(p, flip, success)? >= mean_of(p, fault_free, success)? - 0.1)
                },
            },
            Check {
                rule: "success under stuck-at-1 is at most half of fault-free",
                test: |m| {
                    let p = m.here()?;
                    let stuck = mean_of(p, |a| a.model == "stuck1", success)?;
                    Some(stuck <= 0.5 * mean_of(p, fault_free, success)?)
                },
            },
        ],
    },
    PaperClaim {
        campaign: "fig6a",
        figure: "Fig. 6a",
        says: "Both tabular and NN-based approach can finally achieve convergence (>95% success rate) after transient faults injected in the 900th episode, although the tabular method needs 2x episodes than the NN method.",
        checks: &[
            Check {
                rule: "every point's success after transients in episode 900 is above 0.95",
                test: |m| Some(lowest(m.here()?, flip, success)? > 0.95),
            },
            Check {
                rule: "mean episodes to steady after the fault are 1.5x to 3x the NN agent's (fig6c)",
                test: |m| steady_ratio(m.here()?, m.of("fig6c")?).map(|r| (1.5..=3.0).contains(&r)),
            },
        ],
    },
    PaperClaim {
        campaign: "fig6b",
        figure: "Fig. 6b",
        says: "Extra training (1000 more episodes) doesn't bring obvious improvements for both stuck-at-0 and stuck-at-1 when BER surpasses a threshold, and may even degrade the performance.",
        checks: &[Check {
            rule: "at BER >= 0.5%, 1000 extra episodes raise success by at most 0.05",
            test: |m| Some(extra_training_gain(m.here()?, 0.005)? <= 0.05),
        }],
    },
    PaperClaim {
        campaign: "fig6c",
        figure: "Fig. 6c",
        says: "The NN-based approach converges again after transient faults at episode 900 in about half the episodes the tabular one needs.",
        checks: &[
            Check {
                rule: "every point's success after transients in episode 900 is above 0.95",
                test: |m| Some(lowest(m.here()?, flip, success)? > 0.95),
            },
            Check {
                rule: "mean episodes to steady after the fault are at most 2/3 of the tabular agent's (fig6a)",
                test: |m| steady_ratio(m.of("fig6a")?, m.here()?).map(|r| r >= 1.5),
            },
        ],
    },
    PaperClaim {
        campaign: "fig6d",
        figure: "Fig. 6d",
        says: "Extra training doesn't bring obvious improvements under permanent faults past a threshold BER (NN-based).",
        checks: &[Check {
            rule: "at BER >= 0.5%, 1000 extra episodes raise success by at most 0.05",
            test: |m| Some(extra_training_gain(m.here()?, 0.005)? <= 0.05),
        }],
    },
    PaperClaim {
        campaign: "fig7a",
        figure: "Fig. 7 (tabular)",
        says: "Transient-1 has a negligible effect on navigation success rate compared to Transient-M; for tabular-based inference, stuck-at-0 and stuck-at-1 have similar impacts.",
        checks: &[
            Check {
                rule: "mean success under transient-1 is at least 0.1 above transient-M (the same BERs) and above 0.9",
                test: |m| transient_one_negligible(m.here()?),
            },
            Check {
                rule: "mean success under stuck-at-0 and stuck-at-1 differ by at most 0.1",
                test: |m| {
                    let p = m.here()?;
                    let zero = mean_of(p, |a| a.model == "stuck0", success)?;
                    let one = mean_of(p, |a| a.model == "stuck1", success)?;
                    Some((zero - one).abs() <= 0.1)
                },
            },
        ],
    },
    PaperClaim {
        campaign: "fig7b",
        figure: "Fig. 7 (NN)",
        says: "Transient-1 has a negligible effect compared to Transient-M; for NN-based inference, stuck-at-1 has a much more severe impact than stuck-at-0.",
        checks: &[
            Check {
                rule: "mean success under transient-1 is at least 0.1 above transient-M (weights, the same BERs) and above 0.9",
                test: |m| transient_one_negligible(m.here()?),
            },
            Check {
                rule: "mean success under stuck-at-1 is at least 0.2 below stuck-at-0 (the same sites and BERs)",
                test: |m| stuck_one_below_zero(m.here()?, 0.2, success),
            },
        ],
    },
    PaperClaim {
        campaign: "fig10a",
        figure: "Fig. 10 (tabular)",
        says: "With adaptive exploration, almost all transient faults that happened before 800 episodes become benign, the impact of faults in the last 200 episodes is greatly mitigated, and the negative impact of permanent faults is relieved by 10%.",
        checks: ADAPTIVE,
    },
    PaperClaim {
        campaign: "fig10b",
        figure: "Fig. 10 (NN)",
        says: "As for the tabular agent: transient faults before episode 800 become benign, later ones are greatly mitigated, permanent faults relieved by 10%.",
        checks: ADAPTIVE,
    },
    PaperClaim {
        campaign: "fig11",
        figure: "Fig. 11 (tabular)",
        says: "The agent adjusts to a higher exploration rate when more transient faults are detected, and adopts a lower exploration decreasing speed when more permanent faults exist; it usually needs more episodes to converge back if adjusting to a higher exploration rate.",
        checks: &[
            Check {
                rule: "with adaptive exploration, the late exploration rate under flips at the highest BER exceeds that at the lowest",
                test: |m| rises_with_ber(m.here()?, |a| flip(a) && adaptive(a), late_exploration),
            },
            Check {
                rule: "with adaptive exploration, the mean exploration rate under stuck-at faults at the highest BER exceeds that at the lowest",
                test: |m| rises_with_ber(m.here()?, |a| stuck(a) && adaptive(a), exploration),
            },
        ],
    },
    PaperClaim {
        campaign: "fig11b",
        figure: "Fig. 11 (NN)",
        says: "If stuck-at-1 exists in the NN-based system, the agent tends to conduct much more exploration.",
        checks: &[Check {
            rule: "with adaptive exploration, the mean exploration rate under stuck-at-1 is at least 1.5x the fault-free run's",
            test: |m| {
                let p = m.here()?;
                let one = mean_of(p, |a| a.model == "stuck1" && adaptive(a), exploration)?;
                let clean = mean_of(p, |a| a.model == "none" && adaptive(a), exploration)?;
                Some(one >= 1.5 * clean)
            },
        }],
    },
    PaperClaim {
        campaign: "fig12a",
        figure: "Fig. 12 (Grid World, tabular)",
        says: "Range-based anomaly detection: compared to no mitigation, the agent's success rate increases by 2x in Grid World.",
        checks: GUARD_SUCCESS,
    },
    PaperClaim {
        campaign: "fig12a-dqn",
        figure: "Fig. 12 (Grid World, NN)",
        says: "Transient faults are injected in NN weights; compared to no mitigation, the agent's success rate increases by 2x in Grid World.",
        checks: GUARD_SUCCESS,
    },
    PaperClaim {
        campaign: "fig9a",
        figure: "Fig. 9a",
        says: "Drone training: with a transient fault injected in a single random step of online training, the flight quality degrades with higher BER and later fault occurrence; stuck-at-1 faults (BER 1e-3) severely affect the drone's safe flight distance, while stuck-at-0's impact is moderate.",
        checks: &[
            Check {
                rule: "Mean Safe Flight under flips at the highest BER is below that at the lowest",
                test: |m| falls_with_ber(m.here()?),
            },
            Check {
                rule: "Mean Safe Flight under stuck-at-1 is below stuck-at-0's and at most half of fault-free",
                test: |m| {
                    let p = m.here()?;
                    let zero = mean_of(p, |a| a.model == "stuck0", msf)?;
                    let one = mean_of(p, |a| a.model == "stuck1", msf)?;
                    Some(one < zero && one <= 0.5 * mean_of(p, fault_free, msf)?)
                },
            },
        ],
    },
    PaperClaim {
        campaign: "fig9b",
        figure: "Fig. 9b (indoor-long)",
        says: "Transient faults injected in the trained policy's weights (100 repetitions a case) have similar impact trends on indoor-long and indoor-vanleer: more flight quality degradation with higher BER.",
        checks: MSF_FALLS,
    },
    PaperClaim {
        campaign: "fig9b-vanleer",
        figure: "Fig. 9b (indoor-vanleer)",
        says: "Faults have similar impact trends on both indoor-long and indoor-vanleer, which brings more flight quality degradation with higher BER.",
        checks: MSF_FALLS,
    },
    PaperClaim {
        campaign: "fig9c",
        figure: "Fig. 9c",
        says: "The input buffer is relatively immune to transient faults; transient faults in ReLU activations bring more flight distance drop than inputs; permanent faults in activations destroy the task; weights are more sensitive to transient faults than activations, a fault in a filter being multiplied across the whole feature map.",
        checks: &[
            Check {
                rule: "Mean Safe Flight under transient faults in the input is at least 0.8x fault-free",
                test: |m| {
                    let p = m.here()?;
                    let input = mean_of(p, |a| flip(a) && a.site == "input", msf)?;
                    Some(input >= 0.8 * mean_of(p, fault_free, msf)?)
                },
            },
            Check {
                rule: "Mean Safe Flight under transient faults in the activations is below that in the input",
                test: |m| {
                    let p = m.here()?;
                    let activations =
                        mean_of(p, |a| flip(a) && a.site.contains("activation"), msf)?;
                    Some(activations < mean_of(p, |a| flip(a) && a.site == "input", msf)?)
                },
            },
            Check {
                rule: "Mean Safe Flight under stuck-at faults in the activations at the highest BER is at most 0.3x fault-free",
                test: |m| {
                    let p = m.here()?;
                    let top = max_ber(p, stuck)?;
                    let stuck_top = mean_of(p, |a| stuck(a) && ber(a) == top, msf)?;
                    Some(stuck_top <= 0.3 * mean_of(p, fault_free, msf)?)
                },
            },
            Check {
                rule: "Mean Safe Flight under flips in the weights is below that under flips in the activations",
                test: |m| {
                    let p = m.here()?;
                    let weights = mean_of(p, |a| flip(a) && a.site.contains("weights"), msf)?;
                    Some(weights < mean_of(p, |a| flip(a) && a.site.contains("activation"), msf)?)
                },
            },
        ],
    },
    PaperClaim {
        campaign: "fig9d",
        figure: "Fig. 9d",
        says: "The first two convolutional layers exhibit higher resiliency to transient faults (max-pooling and ReLU discard faulty values); later layers are generally more vulnerable, and the second fully-connected layer is the most vulnerable.",
        checks: &[
            Check {
                rule: "mean Mean Safe Flight with flips in conv1 or conv2 exceeds that with flips in conv3, fc1 or fc2",
                test: |m| {
                    let p = m.here()?;
                    let early =
                        |a: &Axes| a.site.starts_with("conv1") || a.site.starts_with("conv2");
                    let late = mean_of(p, |a| flip(a) && !early(a), msf)?;
                    Some(mean_of(p, |a| flip(a) && early(a), msf)? > late)
                },
            },
            Check {
                rule: "fc2 has the lowest mean Mean Safe Flight of the five layers",
                test: |m| {
                    let p = m.here()?;
                    let layer =
                        |name: &str| mean_of(p, |a| flip(a) && a.site.starts_with(name), msf);
                    let fc2 = layer("fc2")?;
                    let others = [
                        layer("conv1")?,
                        layer("conv2")?,
                        layer("conv3")?,
                        layer("fc1")?,
                    ];
                    Some(others.iter().all(|&o| fc2 < o))
                },
            },
        ],
    },
    PaperClaim {
        campaign: "fig9e",
        figure: "Fig. 9e",
        says: "With the same flight quality baseline, Q(1,4,11) consistently exhibits higher resilience than Q(1,7,8) and Q(1,10,5): its narrower range already captures the weights, while a flip in an MSB of Q(1,10,5) deviates further from zero.",
        checks: &[Check {
            rule: "at every BER, Mean Safe Flight of the Q(1,4,11) policy is the highest of the three formats",
            test: |m| {
                let p = m.here()?;
                let at = |policy: &str, b: f64| {
                    mean_of(
                        p,
                        |a| flip(a) && ber(a) == b && a.policy.as_deref() == Some(policy),
                        msf,
                    )
                };
                let mut bers: Vec<f64> = p
                    .iter()
                    .filter(|s| flip(&s.axes))
                    .map(|s| ber(&s.axes))
                    .collect();
                bers.sort_by(f64::total_cmp);
                bers.dedup();
                if bers.is_empty() {
                    return None;
                }
                let mut holds = true;
                for b in bers {
                    let q4 = at("drone-long", b)?;
                    holds &=
                        q4 >= at("drone-long-q1.7.8", b)? && q4 >= at("drone-long-q1.10.5", b)?;
                }
                Some(holds)
            },
        }],
    },
    PaperClaim {
        campaign: "fig12b",
        figure: "Fig. 12 (drone)",
        says: "The drone's flight quality increases by 39% after the fault mitigation is applied, with a runtime overhead of less than 3%.",
        checks: &[Check {
            rule: "mean Mean Safe Flight under the range guard is at least 1.2x that without mitigation (the paper: 1.39x)",
            test: |m| {
                let p = m.here()?;
                let guarded = mean_of(
                    p,
                    |a| a.model != "none" && a.mitigation == "range-guard",
                    msf,
                )?;
                let plain = mean_of(p, |a| a.model != "none" && a.mitigation == "none", msf)?;
                Some(guarded >= 1.2 * plain)
            },
        }],
    },
];

/// The claim of `campaign`'s figure, if the paper makes one.
pub fn claim(campaign: &str) -> Option<&'static PaperClaim> {
    CLAIMS.iter().find(|c| c.campaign == campaign)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::Interval;

    #[test]
    fn every_claim_names_a_shipped_campaign_once_and_has_checks() {
        for (i, c) in CLAIMS.iter().enumerate() {
            assert!(
                crate::shipped::CAMPAIGNS
                    .iter()
                    .any(|(name, _)| *name == c.campaign),
                "{}",
                c.campaign
            );
            assert!(CLAIMS[..i].iter().all(|d| d.campaign != c.campaign));
            assert!(!c.checks.is_empty(), "{} has no rule", c.campaign);
            // Without stores nothing is measured (and no rule panics on missing points).
            let (verdict, results) = super::verdict(c, &BTreeMap::new());
            assert_eq!(verdict, Verdict::NotMeasured, "{}", c.campaign);
            assert!(results.iter().all(|(_, r)| r.is_none()));
        }
        assert_eq!(claim("fig6a").unwrap().figure, "Fig. 6a");
        assert!(claim("quickstart").is_none());
    }

    #[test]
    fn checks_combine_into_a_verdict() {
        assert_eq!(
            combine([Some(true), Some(true)].into_iter()),
            Verdict::Holds
        );
        assert_eq!(combine([Some(true), None].into_iter()), Verdict::Partly);
        assert_eq!(
            combine([Some(true), Some(false)].into_iter()),
            Verdict::Partly
        );
        assert_eq!(combine([Some(false), None].into_iter()), Verdict::Differs);
        assert_eq!(combine([None, None].into_iter()), Verdict::NotMeasured);
    }

    fn rate(estimate: f64) -> Interval {
        Interval {
            estimate,
            low: estimate,
            high: estimate,
            n: 100,
        }
    }

    /// A Grid World inference point: `model` at `ber` in `mode`, with this success.
    fn point(model: &str, ber: Option<f64>, mode: &str, success: f64) -> PointSummary {
        let axes: Axes = serde_json::from_value(serde_json::json!({
            "model": model, "ber": ber, "count": null, "episode": null, "mode": mode,
            "bits": "all", "site": "*", "mitigation": "none",
        }))
        .unwrap();
        PointSummary {
            key: format!("{model}:{ber:?}:{mode}"),
            axes,
            trials: 100,
            success: rate(success),
            success_before_extra: None,
            mean_reward: None,
            converged: None,
            episodes_to_converge: None,
            steady: None,
            episodes_to_steady: None,
            faults_applied: rate(1.0),
            success_rate_mean: rate(success),
            zero_to_one_ratio: None,
            histogram: None,
            reward_curve: None,
            mean_exploration: None,
            max_late_exploration: None,
            detections: None,
            mean_distance: None,
            mean_return: None,
            info: BTreeMap::new(),
            non_finite: None,
        }
    }

    /// Fig. 7 (tabular) judged on made-up stores: the rule reads the estimates as written.
    #[test]
    fn a_claim_holds_partly_or_differs_by_its_points() {
        let claim = claim("fig7a").unwrap();
        let store = |one: f64, many: f64, zero: f64, stuck_one: f64| {
            let mut points = Vec::new();
            for ber in [0.01, 0.1] {
                points.push(point("flip", Some(ber), "transient-1", one));
                points.push(point("flip", Some(ber), "transient-m", many));
                points.push(point("stuck0", Some(ber), "permanent", zero));
                points.push(point("stuck1", Some(ber), "permanent", stuck_one));
            }
            BTreeMap::from([("fig7a".to_string(), points)])
        };
        assert_eq!(
            verdict(claim, &store(0.99, 0.5, 0.6, 0.62)).0,
            Verdict::Holds
        );
        // Transient-1 as harmful as transient-M: the first rule fails, the second holds.
        let (partly, results) = verdict(claim, &store(0.5, 0.5, 0.6, 0.62));
        assert_eq!(partly, Verdict::Partly);
        assert_eq!(results[0].1, Some(false));
        assert_eq!(results[1].1, Some(true));
        assert_eq!(
            verdict(claim, &store(0.5, 0.5, 0.9, 0.2)).0,
            Verdict::Differs
        );
        // Without stuck-at points the second rule is not measured.
        let mut no_stuck = store(0.99, 0.5, 0.6, 0.62);
        no_stuck
            .get_mut("fig7a")
            .unwrap()
            .retain(|p| p.axes.model == "flip");
        let (verdict, results) = verdict(claim, &no_stuck);
        assert_eq!((verdict, results[1].1), (Verdict::Partly, None));
    }
}
