//! The report's heatmaps: success over BER x injection episode (training transients), and
//! Mean Safe Flight over BER x the drawn fine-tuning step (drone, random steps).

use super::*;

/// A heatmap over BER (rows) and a time axis (columns), with its CSV.
pub(super) struct HeatmapFigure {
    /// The file name of the SVG and CSV, without extension.
    stem: String,
    title: String,
    x_label: &'static str,
    columns: Vec<String>,
    rows: Vec<String>,
    values: Vec<Vec<Option<f64>>>,
    tips: Vec<Vec<Option<String>>>,
    csv: String,
    caption: String,
    /// What the colours span.
    domain: plot::ColourDomain,
}

impl HeatmapFigure {
    /// Draws the SVG, writes the CSV and adds the figure.
    fn write(self, directory: &Path, figures: &mut Vec<Figure>) -> Result<()> {
        let (svg, csv_name) = (format!("{}.svg", self.stem), format!("{}.csv", self.stem));
        draw(directory, &svg, |path| {
            plot::heatmap(
                path,
                &self.title,
                self.x_label,
                "bit error rate",
                &self.columns,
                &self.rows,
                &self.values,
                &self.tips,
                self.domain,
            )
        })?;
        write_file(&directory.join(&csv_name), self.csv.as_bytes())?;
        figures.push(Figure {
            title: self.title,
            svg,
            csv: csv_name,
            caption: self.caption,
        });
        Ok(())
    }
}

/// Steps of a random-step range are binned in this many bins of equal width.
pub(super) const STEP_BINS: u64 = 5;

/// For drone fine-tuning points whose transient strikes at a random step: Mean Safe Flight
/// over BER x the drawn step (binned, the paper's Fig. 9a: "a single random step"), each
/// cell the mean of the trials whose draw fell in it, with its BCa interval in the tooltip
/// and the CSV.
pub(super) fn random_step_heatmaps(
    campaign: &StoredCampaign,
    records: &[crate::TrialRecord],
    directory: &Path,
    figures: &mut Vec<Figure>,
) -> Result<()> {
    let StoredSystem::Drone(drone) = &campaign.system else {
        return Ok(());
    };
    let Some(iterations) = drone.fine_tuning.map(|f| f.iterations) else {
        return Ok(());
    };
    let mut groups: BTreeMap<String, Vec<&crate::campaign::StoredPoint>> = BTreeMap::new();
    for point in campaign
        .points
        .iter()
        .filter(|p| p.axes.random_step.is_some() && p.axes.ber.is_some())
    {
        groups
            .entry(series_name(&point.axes))
            .or_default()
            .push(point);
    }
    for (index, (name, group)) in groups.iter().enumerate() {
        let text = group[0].axes.random_step.as_deref().expect("filtered");
        let (from, to) = match navfi_core::Timing::parse_step(text) {
            Ok(navfi_core::Timing::AtRandomStep { from, to }) => (from, to.unwrap_or(iterations)),
            _ => continue,
        };
        let width = (to - from).div_ceil(STEP_BINS).max(1);
        let bins: Vec<(u64, u64)> = (0..STEP_BINS)
            .map(|k| (from + k * width, (from + (k + 1) * width).min(to)))
            .filter(|(a, b)| a < b)
            .collect();
        let mut bers: Vec<f64> = group.iter().filter_map(|p| p.axes.ber).collect();
        bers.sort_by(|a, b| b.partial_cmp(a).expect("finite"));
        bers.dedup();
        // Per cell: the distances of the trials whose drawn step fell in the bin.
        let cells: Vec<Vec<Vec<f64>>> = bers
            .iter()
            .map(|&ber| {
                bins.iter()
                    .map(|&(a, b)| {
                        records
                            .iter()
                            .filter(|r| {
                                group
                                    .iter()
                                    .any(|p| p.key == r.point && p.axes.ber == Some(ber))
                                    && r.metrics.injection_step.is_some_and(|s| a <= s && s < b)
                            })
                            .filter_map(|r| r.metrics.distance)
                            .collect()
                    })
                    .collect()
            })
            .collect();
        if cells.iter().flatten().all(Vec::is_empty) {
            continue;
        }
        let intervals: Vec<Vec<Option<Interval>>> = cells
            .iter()
            .map(|row| {
                row.iter()
                    .map(|d| {
                        (!d.is_empty())
                            .then(|| crate::stats::bootstrap_mean_interval(d, CONFIDENCE))
                    })
                    .collect()
            })
            .collect();
        let values: Vec<Vec<Option<f64>>> = intervals
            .iter()
            .map(|row| row.iter().map(|i| i.map(|i| i.estimate)).collect())
            .collect();
        let tips: Vec<Vec<Option<String>>> = bers
            .iter()
            .enumerate()
            .map(|(r, &ber)| {
                bins.iter()
                    .enumerate()
                    .map(|(c, &(a, b))| {
                        intervals[r][c].map(|i| {
                            format!(
                                "BER {}, step {a}-{}: Mean Safe Flight {:.2} m [{:.2}, {:.2}], {} trials",
                                plot::compact(ber),
                                b - 1,
                                i.estimate,
                                i.low,
                                i.high,
                                cells[r][c].len()
                            )
                        })
                    })
                    .collect()
            })
            .collect();
        let columns: Vec<String> = bins.iter().map(|(a, b)| format!("{a}-{}", b - 1)).collect();
        let rows: Vec<String> = plot::tick_labels(&bers);
        let mut csv = String::from("ber,first_step,last_step,trials,msf,low,high\n");
        for (r, &ber) in bers.iter().enumerate() {
            for (c, &(a, b)) in bins.iter().enumerate() {
                if let Some(i) = intervals[r][c] {
                    writeln!(
                        csv,
                        "{ber},{a},{},{},{},{},{}",
                        b - 1,
                        cells[r][c].len(),
                        i.estimate,
                        i.low,
                        i.high
                    )
                    .ok();
                }
            }
        }
        HeatmapFigure {
            stem: format!("random_step_{index}"),
            title: format!("Mean Safe Flight, {name} in fine-tuning"),
            domain: plot::ColourDomain::FromZero,
            x_label: "drawn injection step (binned)",
            columns,
            rows,
            values,
            tips,
            csv,
            caption: format!(
                "Each trial drew one fine-tuning step in {from}..{to} for its transient flips, uniformly; a cell is the mean Mean Safe Flight of the trials whose step fell in its bin ({STEP_BINS} bins; darker is worse). Intervals: BCa bootstrap, 95%, in the CSV and the tooltips."
            ),
        }
        .write(directory, figures)?;
    }
    Ok(())
}

pub(super) fn heatmaps(
    summaries: &[PointSummary],
    directory: &Path,
    figures: &mut Vec<Figure>,
) -> Result<()> {
    let mut groups: BTreeMap<String, Vec<&PointSummary>> = BTreeMap::new();
    for s in summaries
        .iter()
        .filter(|s| s.axes.episode.is_some() && s.axes.ber.is_some())
    {
        groups.entry(series_name(&s.axes)).or_default().push(s);
    }
    for (index, (name, group)) in groups.iter().enumerate() {
        let mut bers: Vec<f64> = group.iter().filter_map(|s| s.axes.ber).collect();
        bers.sort_by(|a, b| b.partial_cmp(a).expect("finite"));
        bers.dedup();
        let mut episodes: Vec<u64> = group.iter().filter_map(|s| s.axes.episode).collect();
        episodes.sort_unstable();
        episodes.dedup();
        if bers.len() < 2 && episodes.len() < 2 {
            continue;
        }
        let cell = |ber: f64, episode: u64| {
            group
                .iter()
                .find(|s| s.axes.ber == Some(ber) && s.axes.episode == Some(episode))
        };
        let values: Vec<Vec<Option<f64>>> = bers
            .iter()
            .map(|&b| {
                episodes
                    .iter()
                    .map(|&e| cell(b, e).map(|s| s.success.estimate))
                    .collect()
            })
            .collect();
        // Each cell's tooltip: the success rate with its interval and trials.
        let tips: Vec<Vec<Option<String>>> = bers
            .iter()
            .map(|&b| {
                episodes
                    .iter()
                    .map(|&e| {
                        cell(b, e).map(|s| {
                            format!(
                                "BER {}, episode {e}: success {:.3} [{:.3}, {:.3}], {} trials",
                                plot::compact(b),
                                s.success.estimate,
                                s.success.low,
                                s.success.high,
                                s.trials
                            )
                        })
                    })
                    .collect()
            })
            .collect();
        let columns: Vec<String> = episodes.iter().map(u64::to_string).collect();
        let rows: Vec<String> = plot::tick_labels(&bers);
        let mut csv = String::from("ber,episode,trials,success,low,high\n");
        for &b in &bers {
            for &e in &episodes {
                if let Some(s) = cell(b, e) {
                    writeln!(
                        csv,
                        "{b},{e},{},{},{},{}",
                        s.trials, s.success.estimate, s.success.low, s.success.high
                    )
                    .ok();
                }
            }
        }
        HeatmapFigure {
            stem: format!("heatmap_{index}"),
            title: format!("Success rate, {name} in training"),
            domain: plot::ColourDomain::Rate,
            x_label: "injection episode",
            columns,
            rows,
            values,
            tips,
            csv,
            caption: "Greedy success after training with bit flips injected at one episode (colour: success rate; darker is worse). Intervals in the CSV.".into(),
        }
        .write(directory, figures)?;
    }
    Ok(())
}
