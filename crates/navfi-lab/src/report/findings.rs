//! The sentences a report opens with, and the "paper vs navfi" page's middle column: the
//! largest effects, the fault-free points, the largest paired differences a mitigation made,
//! and a campaign's extremes where it has nothing to compare with.

use super::*;

/// The (up to) three points that differ most from the fault-free one, a sentence each with
/// intervals: success for Grid World, Mean Safe Flight for the drone. Empty without a
/// fault-free point to compare with.
pub(super) fn largest_effects(summaries: &[PointSummary], drone: bool) -> Vec<String> {
    // Each point against the fault-free point of its own policy (format, or policy file).
    let baseline_of = |s: &PointSummary| {
        summaries.iter().find(|b| {
            b.axes.model == "none"
                && b.axes.mitigation == "none"
                && b.axes.format == s.axes.format
                && b.axes.policy == s.axes.policy
        })
    };
    let measure = |s: &PointSummary| {
        if drone {
            s.mean_distance
        } else {
            Some(s.success)
        }
    };
    let mut effects: Vec<(f64, &PointSummary, Interval, &PointSummary, Interval)> = summaries
        .iter()
        .filter(|s| s.axes.model != "none")
        .filter_map(|s| {
            let baseline = baseline_of(s)?;
            let (m, base) = (measure(s)?, measure(baseline)?);
            Some(((m.estimate - base.estimate).abs(), s, m, baseline, base))
        })
        .filter(|(effect, ..)| effect.is_finite())
        .collect();
    effects.sort_by(|a, b| b.0.total_cmp(&a.0));
    let (what, digits) = if drone {
        ("Mean Safe Flight", 2)
    } else {
        ("success", 2)
    };
    effects
        .iter()
        .take(3)
        .map(|(_, s, m, baseline, base)| {
            let ber = s
                .axes
                .ber
                .map_or_else(|| format!("{} faults", s.axes.count.unwrap_or(0)), |b| {
                    format!("BER {}", plot::compact(b))
                });
            let ber = match s.axes.episode {
                Some(episode) => format!("{ber} in episode {episode}"),
                None => ber,
            };
            let unit = if drone { " m" } else { "" };
            format!(
                "{} at {ber}: {what} {:.digits$}{unit} [{:.digits$}, {:.digits$}] against {:.digits$}{unit} [{:.digits$}, {:.digits$}] fault-free ({} and {} trials)",
                series_name(&s.axes),
                m.estimate,
                m.low,
                m.high,
                base.estimate,
                base.low,
                base.high,
                s.trials,
                baseline.trials
            )
        })
        .collect()
}

/// For a campaign with no fault-free point and no mitigation to compare against: that it
/// has none, and its points of lowest and highest success (or Mean Safe Flight).
pub(super) fn extremes(summaries: &[PointSummary], drone: bool) -> Vec<String> {
    let measure = |s: &PointSummary| match (drone, s.mean_distance) {
        (true, Some(msf)) => msf,
        _ => s.success,
    };
    let (what, unit, digits) = if drone {
        ("Mean Safe Flight", " m", 2)
    } else {
        ("success", "", 2)
    };
    let mut measured: Vec<(&PointSummary, Interval)> = summaries
        .iter()
        .filter(|s| s.trials > 0)
        .map(|s| (s, measure(s)))
        .collect();
    measured.sort_by(|a, b| a.1.estimate.total_cmp(&b.1.estimate));
    let (Some(lowest), Some(highest)) = (measured.first(), measured.last()) else {
        return Vec::new();
    };
    let sentence = |label: &str, (s, m): &(&PointSummary, Interval)| {
        format!(
            "{label} {what}: {} at {:.digits$}{unit} [{:.digits$}, {:.digits$}] ({} trials)",
            s.key, m.estimate, m.low, m.high, s.trials
        )
    };
    vec![
        format!(
            "no fault-free point in this campaign: its {} points compare with each other",
            measured.len()
        ),
        sentence("lowest", lowest),
        sentence("highest", highest),
    ]
}

/// A sentence on each fault-free point: its success (or Mean Safe Flight), and in training
/// its steady exploitation (the paper's T) and adaptive exploration's detections.
pub(super) fn fault_free_findings(summaries: &[PointSummary], drone: bool) -> Vec<String> {
    let interval = interval_text;
    summaries
        .iter()
        .filter(|s| s.axes.model == "none")
        .map(|s| {
            let mut name = String::from("fault-free");
            if let Some(format) = &s.axes.format {
                name.push_str(&format!(" {format}"));
            }
            if let Some(policy) = &s.axes.policy {
                name.push_str(&format!(" @{policy}"));
            }
            if s.axes.mitigation != "none" {
                name.push_str(&format!(" + {}", s.axes.mitigation));
            }
            let mut text = match (drone, s.mean_distance) {
                (true, Some(msf)) => format!("{name}: Mean Safe Flight {} m", interval(msf, 2)),
                _ => format!("{name}: success {}", interval(s.success, 3)),
            };
            if let Some(steady) = s.episodes_to_steady {
                text.push_str(&format!(
                    ", steady exploitation from episode {}",
                    interval(steady, 1)
                ));
            }
            if let Some(detections) = s.detections {
                text.push_str(&format!(", {} detections a trial", interval(detections, 2)));
            }
            if let Some(ratio) = s.zero_to_one_ratio {
                text.push_str(&format!(", stored bits 0:1 = {ratio:.2}"));
            }
            format!("{text} ({} trials)", s.trials)
        })
        .collect()
}

/// The (up to) three mitigated points whose paired difference from their baseline is
/// largest, a sentence each with its interval and McNemar p.
pub(super) fn mitigation_findings(comparisons: &[PairedComparison], drone: bool) -> Vec<String> {
    let difference = |c: &PairedComparison| {
        if drone {
            c.distance_difference.unwrap_or(c.success_difference)
        } else {
            c.success_difference
        }
    };
    let mut sorted: Vec<&PairedComparison> = comparisons.iter().collect();
    sorted.sort_by(|a, b| {
        difference(b)
            .estimate
            .abs()
            .total_cmp(&difference(a).estimate.abs())
    });
    let (what, unit) = if drone && sorted.iter().any(|c| c.distance_difference.is_some()) {
        ("Mean Safe Flight", " m")
    } else {
        ("success", "")
    };
    sorted
        .iter()
        .take(3)
        .map(|c| {
            let d = difference(c);
            format!(
                "{}: {what} {:+.3}{unit} [{:+.3}, {:+.3}] against no mitigation, McNemar p {} ({} pairs)",
                c.mitigated,
                d.estimate,
                d.low,
                d.high,
                crate::stats::p_value_text(c.mcnemar_p),
                c.pairs
            )
        })
        .collect()
}
