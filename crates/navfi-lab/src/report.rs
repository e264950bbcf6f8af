//! Reports: `DIR/index.html` with SVG figures and the CSV behind each, from a store alone.
//!
//! Figures come from what the points hold: a heatmap of success over BER x injection
//! episode for training transients (the paper's Fig. 4a), success against BER with
//! intervals for the other points (Figs. 4a permanent, 6b, 7a), episodes to converge
//! (Fig. 6a), reward curves with bands (Fig. 5a) and value histograms (Fig. 4b).

use crate::campaign::{Axes, Campaign, Repetitions, Stage, StoredCampaign, StoredSystem};
use crate::error::{Error, Result};
use crate::plot::{self, Series};
use crate::record::csv_quoted;
use crate::stats::Interval;
use crate::store::Store;
use crate::summary::{CONFIDENCE, PairedComparison, PointSummary, paired, summarize};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

mod flights;
mod outcomes;
mod sites;

/// What a report wrote.
#[derive(Debug, Clone)]
pub struct ReportFiles {
    /// The HTML page.
    pub index: PathBuf,
    /// Every figure: title, SVG, CSV.
    pub figures: Vec<(String, PathBuf, PathBuf)>,
    /// Every picture (a drone report given its campaign: flights from above), title and PNG.
    pub pictures: Vec<(String, PathBuf)>,
    /// What the store measured, a sentence each with intervals: the largest effects, the
    /// fault-free points (with their steady exploitation and detections, where measured)
    /// and the largest paired differences a mitigation made. The right column of the
    /// "paper vs navfi" page. Never empty for a store with trials: a campaign without a
    /// fault-free point or mitigations says so, with its extremes.
    pub findings: Vec<String>,
    /// Every point's summary, which the page's verdicts ([`crate::paper::verdict`]) read.
    pub summaries: Vec<crate::summary::PointSummary>,
}

struct Figure {
    title: String,
    svg: String,
    csv: String,
    caption: String,
}

/// Writes the report of the store at `store_path` into `directory`, which is created. Files
/// are written to temporary names and renamed, so a report is never half there.
pub fn write_report(store: &Store, directory: &Path) -> Result<ReportFiles> {
    write_report_with(store, directory, None)
}

/// [`write_report`], and given the store's `campaign` (with its policy), a drone report's
/// pictures too: one trial a fault location flown again from its seed beside its
/// fault-free twin, seen from above (costs two trials a location). [`Error::Usage`] if
/// `campaign` is not the store's.
pub fn write_report_with(
    store: &Store,
    directory: &Path,
    campaign_file: Option<&Campaign>,
) -> Result<ReportFiles> {
    if let Some(given) = campaign_file {
        flights::check_campaign(given, &store.meta("campaign_digest")?)?;
    }
    let store_files = crate::files::store_files(Path::new(store.path()));
    let inputs: Vec<(&str, &Path)> = store_files.iter().map(|p| ("store", p.as_path())).collect();
    crate::files::check_folder_holds_no_input("the report folder", directory, &inputs)?;
    std::fs::create_dir_all(directory).map_err(|source| Error::Io {
        path: directory.display().to_string(),
        source,
    })?;
    let campaign = store.campaign()?;
    let points: Vec<(String, String, Axes)> = campaign
        .points
        .iter()
        .map(|p| (p.key.clone(), p.seed_key().to_string(), p.axes.clone()))
        .collect();
    let records = store.records()?;
    let keyed: Vec<(String, Axes)> = points
        .iter()
        .map(|(key, _, axes)| (key.clone(), axes.clone()))
        .collect();
    let summaries = summarize(&keyed, &records);
    let seeds: Vec<(String, String, String)> = points
        .iter()
        .map(|(key, seed_key, axes)| (key.clone(), seed_key.clone(), axes.mitigation.clone()))
        .collect();
    let comparisons = paired(&seeds, &records);
    let mut figures = Vec::new();
    heatmaps(&summaries, directory, &mut figures)?;
    random_step_heatmaps(&campaign, &records, directory, &mut figures)?;
    let drone = matches!(campaign.system, StoredSystem::Drone(_));
    success_vs_ber(&summaries, drone, directory, &mut figures)?;
    msf_vs_ber(&summaries, directory, &mut figures)?;
    convergence(&summaries, directory, &mut figures)?;
    reward_curves(&summaries, directory, &mut figures)?;
    histograms(&summaries, &campaign, directory, &mut figures)?;
    exploration(&summaries, directory, &mut figures)?;
    let rows = settings_rows(&campaign, store, records.len())?;
    let mut settings = String::from("setting,value\n");
    for (key, value) in &rows {
        writeln!(settings, "{key},{}", csv_quoted(value)).ok();
    }
    write_file(&directory.join("settings.csv"), settings.as_bytes())?;
    let pictures = match campaign_file {
        Some(given) => flights::flight_pictures(given, &records, directory)?,
        None => Vec::new(),
    };
    let outcome_keys: Vec<String> = points.iter().map(|(key, _, _)| key.clone()).collect();
    let mitigation_of: BTreeMap<&str, &str> = points
        .iter()
        .map(|(key, _, axes)| (key.as_str(), axes.mitigation.as_str()))
        .collect();
    let sections = sites::site_section(&summaries, drone, directory)?
        + &outcomes::outcome_section(&outcomes::outcome_rows(&outcome_keys, &records), directory)?
        + &outcomes::vulnerability_section(&mitigation_of, &records, directory)?;
    let html = page(
        &campaign,
        drone,
        &rows,
        &summaries,
        &comparisons,
        &figures,
        &pictures,
        &sections,
    )?;
    let index = directory.join("index.html");
    write_file(&index, html.as_bytes())?;
    let mut findings = largest_effects(&summaries, drone);
    findings.extend(fault_free_findings(&summaries, drone));
    findings.extend(mitigation_findings(&comparisons, drone));
    if findings.is_empty() {
        findings = extremes(&summaries, drone);
    }
    Ok(ReportFiles {
        index,
        findings,
        summaries,
        pictures: pictures
            .iter()
            .map(|p| (p.title.clone(), directory.join(&p.png)))
            .collect(),
        figures: figures
            .iter()
            .map(|f| {
                (
                    f.title.clone(),
                    directory.join(&f.svg),
                    directory.join(&f.csv),
                )
            })
            .collect(),
    })
}

/// Writes through a new temporary file and a rename (see [`crate::files::write_atomically`]).
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<()> {
    crate::files::write_atomically(path, bytes).map_err(|source| Error::Io {
        path: path.display().to_string(),
        source,
    })
}

/// Draws into a new temporary SVG and renames it.
fn draw(directory: &Path, name: &str, render: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let final_path = directory.join(name);
    let io = |source| Error::Io {
        path: final_path.display().to_string(),
        source,
    };
    let (temporary, file) = crate::files::new_temporary(&final_path).map_err(io)?;
    drop(file);
    let drawn =
        render(&temporary).and_then(|()| std::fs::rename(&temporary, &final_path).map_err(io));
    if drawn.is_err() {
        let _ = std::fs::remove_file(&temporary);
    }
    drawn
}

/// A heatmap over BER (rows) and a time axis (columns), with its CSV.
struct HeatmapFigure {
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
const STEP_BINS: u64 = 5;

/// For drone fine-tuning points whose transient strikes at a random step: Mean Safe Flight
/// over BER x the drawn step (binned, the paper's Fig. 9a: "a single random step"), each
/// cell the mean of the trials whose draw fell in it, with its BCa interval in the tooltip
/// and the CSV.
fn random_step_heatmaps(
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
        let rows: Vec<String> = bers.iter().map(|&b| plot::compact(b)).collect();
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

/// The series a point belongs to on a BER axis: model, mode, bits, site.
/// The (up to) three points that differ most from the fault-free one, a sentence each with
/// intervals: success for Grid World, Mean Safe Flight for the drone. Empty without a
/// fault-free point to compare with.
fn largest_effects(summaries: &[PointSummary], drone: bool) -> Vec<String> {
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
fn extremes(summaries: &[PointSummary], drone: bool) -> Vec<String> {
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
fn fault_free_findings(summaries: &[PointSummary], drone: bool) -> Vec<String> {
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
fn mitigation_findings(comparisons: &[PairedComparison], drone: bool) -> Vec<String> {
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
                "{}: {what} {:+.3}{unit} [{:+.3}, {:+.3}] against no mitigation, McNemar p {:.2e} ({} pairs)",
                c.mitigated, d.estimate, d.low, d.high, c.mcnemar_p, c.pairs
            )
        })
        .collect()
}

fn series_name(axes: &Axes) -> String {
    let mut name = format!("{} {}", axes.model, axes.mode);
    if axes.bits != "all" {
        name.push_str(&format!(" bits={}", axes.bits));
    }
    if axes.site != "*" {
        name.push_str(&format!(" site={}", axes.site));
    }
    if let Some(step) = axes.step {
        name.push_str(&format!(" at step {step}"));
    }
    match axes.random_step.as_deref() {
        Some("random") => name.push_str(" at a random step"),
        Some(range) => name.push_str(&format!(" at a random step in {range}")),
        None => {}
    }
    if let Some(format) = &axes.format {
        name.push_str(&format!(" {format}"));
    }
    if let Some(policy) = &axes.policy {
        name.push_str(&format!(" @{policy}"));
    }
    if axes.mitigation != "none" {
        name.push_str(&format!(" + {}", axes.mitigation));
    }
    name
}

fn heatmaps(summaries: &[PointSummary], directory: &Path, figures: &mut Vec<Figure>) -> Result<()> {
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
        let rows: Vec<String> = bers.iter().map(|&b| plot::compact(b)).collect();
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

/// A line chart of some interval of the points against BER, one series per model/mode.
/// The words of a chart.
struct Labels<'a> {
    file: &'a str,
    title: &'a str,
    y_label: &'a str,
    caption: &'a str,
    /// A rate, drawn on a fixed [0, 1].
    rate: bool,
}

fn ber_chart(
    summaries: &[&PointSummary],
    directory: &Path,
    figures: &mut Vec<Figure>,
    labels: Labels,
    value: impl Fn(&PointSummary) -> Vec<(String, Interval)>,
) -> Result<()> {
    let Labels {
        file,
        title,
        y_label,
        caption,
        rate,
    } = labels;
    let mut series: BTreeMap<String, Vec<(f64, Interval, u64)>> = BTreeMap::new();
    for s in summaries {
        // Only rates a BER can be (a crafted store's 1e308 would stall a log axis).
        let Some(ber) = s.axes.ber.filter(|b| *b > 0.0 && *b <= 1.0) else {
            continue;
        };
        for (suffix, interval) in value(s) {
            series
                .entry(format!("{}{suffix}", series_name(&s.axes)))
                .or_default()
                .push((ber, interval, interval.n));
        }
    }
    if series.is_empty() {
        return Ok(());
    }
    // The fault-free points (BER 0 has no place on a log axis) as labelled reference lines
    // across the BERs drawn, with their intervals at both ends.
    let bers = series.values().flatten().map(|p| p.0);
    let (low_ber, high_ber) = bers.fold((f64::INFINITY, 0.0f64), |(lo, hi), b| {
        (lo.min(b), hi.max(b))
    });
    for s in summaries.iter().filter(|s| s.axes.model == "none") {
        let mitigation = match s.axes.mitigation.as_str() {
            "none" => String::new(),
            other => format!(" {other}"),
        };
        let format = s
            .axes
            .format
            .as_ref()
            .map_or_else(String::new, |f| format!(" {f}"));
        let policy = s
            .axes
            .policy
            .as_ref()
            .map_or_else(String::new, |p| format!(" @{p}"));
        for (suffix, interval) in value(s) {
            series.insert(
                format!("fault-free{format}{policy}{mitigation}{suffix}"),
                vec![
                    (low_ber, interval, interval.n),
                    (high_ber, interval, interval.n),
                ],
            );
        }
    }
    // `trials`: those behind the estimate (for convergence, the trials that converged).
    let mut csv = String::from("series,ber,trials,estimate,low,high\n");
    let lines: Vec<Series> = series
        .into_iter()
        .map(|(name, mut points)| {
            points.sort_by(|a, b| a.0.partial_cmp(&b.0).expect("finite"));
            for (ber, i, n) in &points {
                let name = csv_text(&name);
                writeln!(csv, "{name},{ber},{n},{},{},{}", i.estimate, i.low, i.high).ok();
            }
            Series {
                name,
                points: points
                    .iter()
                    .map(|(b, i, _)| (*b, i.estimate, i.low, i.high))
                    .collect(),
            }
        })
        .collect();
    let svg = format!("{file}.svg");
    let csv_name = format!("{file}.csv");
    // A tick at every BER drawn; rates on a fixed [0, 1].
    let mut ticks: Vec<f64> = lines
        .iter()
        .flat_map(|l| l.points.iter().map(|p| p.0))
        .collect();
    ticks.sort_by(f64::total_cmp);
    ticks.dedup();
    let axes = plot::Axes {
        log_x: true,
        x_ticks: Some(ticks),
        // A little above 1, so a line at 1 (the fault-free point, often) is not the frame.
        y_range: rate.then_some((0.0, 1.04)),
    };
    draw(directory, &svg, |path| {
        plot::line_chart(path, title, "bit error rate", y_label, &lines, &axes, false)
    })?;
    write_file(&directory.join(&csv_name), csv.as_bytes())?;
    figures.push(Figure {
        title: title.into(),
        svg,
        csv: csv_name,
        caption: caption.into(),
    });
    Ok(())
}

fn success_vs_ber(
    summaries: &[PointSummary],
    drone: bool,
    directory: &Path,
    figures: &mut Vec<Figure>,
) -> Result<()> {
    let points: Vec<&PointSummary> = summaries
        .iter()
        .filter(|s| s.axes.episode.is_none())
        .collect();
    // A flight has no goal: what its success counts is flying safely to the step cap.
    let labels = if drone {
        Labels {
            file: "capped_vs_ber",
            title: "Flights safe to the step cap against bit error rate",
            y_label: "fraction of flights capped",
            rate: true,
            caption: "Fraction of a trial's flights that reached the step cap without a collision (95% Wilson intervals over trials, a trial counting when all its flights did). The fault-free line is the point without faults.",
        }
    } else {
        Labels {
            file: "success_vs_ber",
            title: "Success rate against bit error rate",
            y_label: "success rate",
            rate: true,
            caption: "Greedy success (95% Wilson intervals). With extra training episodes, \"before\" is the success before them. The fault-free line is the point without faults.",
        }
    };
    ber_chart(&points, directory, figures, labels, |s| {
        let mut out = vec![(String::new(), s.success)];
        if let Some(before) = s.success_before_extra {
            out.push((" (before extra episodes)".into(), before));
        }
        out
    })
}

fn msf_vs_ber(
    summaries: &[PointSummary],
    directory: &Path,
    figures: &mut Vec<Figure>,
) -> Result<()> {
    let points: Vec<&PointSummary> = summaries
        .iter()
        .filter(|s| s.mean_distance.is_some())
        .collect();
    ber_chart(
        &points,
        directory,
        figures,
        Labels {
            file: "msf_vs_ber",
            title: "Mean Safe Flight against bit error rate",
            y_label: "Mean Safe Flight (m)",
            rate: false,
            caption: "Mean horizontal distance flown before a collision or the step cap (95% BCa bootstrap intervals over trials: a distance is never negative and its trials are skewed, most flights short and a few to the cap; with few trials any interval is rough). The fault-free line is the point without faults.",
        },
        |s| {
            s.mean_distance
                .map(|d| (String::new(), d))
                .into_iter()
                .collect()
        },
    )
}

fn convergence(
    summaries: &[PointSummary],
    directory: &Path,
    figures: &mut Vec<Figure>,
) -> Result<()> {
    // The paper's criterion (>95% success) where the records have it; a store made before
    // navfi measured it shows the older one (the goal reached for the rest of the run).
    let steady = summaries.iter().any(|s| s.steady.is_some());
    let measure = |s: &PointSummary| {
        if steady {
            s.episodes_to_steady
        } else {
            s.episodes_to_converge
        }
    };
    let points: Vec<&PointSummary> = summaries
        .iter()
        .filter(|s| measure(s).is_some() && s.axes.model != "none")
        .collect();
    let by_episode = points.iter().any(|s| s.axes.episode.is_some());
    let (title, caption) = if steady {
        (
            "Episodes to converge (>95% success) after the fault",
            "Mean episodes from the fault until the greedy policy (evaluated after every episode) succeeds in more than 95% of the next 50, over the trials that did (95% t intervals); the points table says how many did (steady).",
        )
    } else {
        (
            "Episodes to converge again after the fault",
            "Mean episodes from the fault until the greedy policy reaches the goal for the rest of the run, over the trials that did (95% t intervals); the points table says how many did.",
        )
    };
    ber_chart(
        &points,
        directory,
        figures,
        Labels {
            file: "convergence",
            title,
            y_label: "episodes",
            rate: false,
            caption,
        },
        |s| {
            let label = match (by_episode, s.axes.episode) {
                (true, Some(e)) => format!(" at episode {e}"),
                _ => String::new(),
            };
            measure(s).map(|i| (label, i)).into_iter().collect()
        },
    )
}

fn exploration(
    summaries: &[PointSummary],
    directory: &Path,
    figures: &mut Vec<Figure>,
) -> Result<()> {
    let mitigated: Vec<&PointSummary> = summaries
        .iter()
        .filter(|s| s.axes.mitigation != "none" && s.axes.episode.is_none())
        .collect();
    if mitigated.is_empty() {
        return Ok(());
    }
    ber_chart(
        &mitigated,
        directory,
        figures,
        Labels {
            file: "exploration",
            title: "Exploration rate the adaptive scheme raised to",
            y_label: "exploration rate",
            rate: false,
            caption: "Mean over trials of the largest exploration rate after the schedule's decay (adjustments), and of the mean rate over training (95% t intervals).",
        },
        |s| {
            let mut out = Vec::new();
            if let Some(i) = s.max_late_exploration {
                out.push((" (largest after decay)".to_string(), i));
            }
            if let Some(i) = s.mean_exploration {
                out.push((" (mean)".to_string(), i));
            }
            out
        },
    )
}

fn reward_curves(
    summaries: &[PointSummary],
    directory: &Path,
    figures: &mut Vec<Figure>,
) -> Result<()> {
    let with_curves: Vec<&PointSummary> = summaries
        .iter()
        .filter(|s| s.reward_curve.is_some())
        .collect();
    if with_curves.is_empty() {
        return Ok(());
    }
    let mut csv = String::from("point,episode,trials,mean_reward,low,high\n");
    let series: Vec<Series> = with_curves
        .iter()
        .map(|s| {
            let curve = s.reward_curve.as_ref().expect("filtered");
            for (episode, i) in curve.iter().enumerate() {
                writeln!(
                    csv,
                    "{},{episode},{},{},{},{}",
                    csv_text(&s.key),
                    i.n,
                    i.estimate,
                    i.low,
                    i.high
                )
                .ok();
            }
            // 10-episode means keep the lines readable; the CSV has every episode.
            let points = curve
                .chunks(10)
                .enumerate()
                .map(|(chunk, c)| {
                    let mean =
                        |f: fn(&Interval) -> f64| c.iter().map(f).sum::<f64>() / c.len() as f64;
                    (
                        (chunk * 10) as f64,
                        mean(|i| i.estimate),
                        mean(|i| i.low),
                        mean(|i| i.high),
                    )
                })
                .collect();
            Series {
                name: s.key.clone(),
                points,
            }
        })
        .collect();
    let svg = "reward_curves.svg".to_string();
    let title = "Cumulative reward per training episode";
    draw(directory, &svg, |path| {
        plot::line_chart(
            path,
            title,
            "episode",
            "cumulative reward",
            &series,
            &plot::Axes::default(),
            true,
        )
    })?;
    write_file(&directory.join("reward_curves.csv"), csv.as_bytes())?;
    figures.push(Figure {
        title: title.into(),
        svg,
        csv: "reward_curves.csv".into(),
        caption: "Mean over trials of each episode's cumulative reward, in 10-episode means, with 95% t bands.".into(),
    });
    Ok(())
}

fn histograms(
    summaries: &[PointSummary],
    campaign: &StoredCampaign,
    directory: &Path,
    figures: &mut Vec<Figure>,
) -> Result<()> {
    let with: Vec<&PointSummary> = summaries.iter().filter(|s| s.histogram.is_some()).collect();
    if with.is_empty() {
        return Ok(());
    }
    // The format of the stored policy's words: the table's, or the weights' (a point of a
    // format axis: its own).
    let system_format = campaign.system.word_formats()[0];
    let format_of = |s: &PointSummary| {
        s.axes
            .format
            .as_ref()
            .and_then(|f| f.parse::<navfi_core::Format>().ok())
            .unwrap_or(system_format)
    };
    let mut formats: Vec<navfi_core::Format> = Vec::new();
    for format in with.iter().map(|s| format_of(s)) {
        if !formats.contains(&format) {
            formats.push(format);
        }
    }
    // The chart spans every format's range; each point's CSV rows are its own format's bins.
    let (low, high) = formats
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), f| {
            (l.min(f.min_value()), h.max(f.max_value()))
        });
    let series: Vec<(String, Vec<u64>)> = with
        .iter()
        .take(6)
        .map(|s| (s.key.clone(), s.histogram.clone().expect("filtered")))
        .collect();
    let mut csv = String::from("point,bin_low,bin_high,count,zero_to_one_ratio\n");
    for s in &with {
        let counts = s.histogram.as_ref().expect("filtered");
        let format = format_of(s);
        let (low, high) = (format.min_value(), format.max_value());
        let width = (high - low) / counts.len() as f64;
        for (i, c) in counts.iter().enumerate() {
            writeln!(
                csv,
                "{},{},{},{c},{}",
                csv_text(&s.key),
                low + width * i as f64,
                low + width * (i + 1) as f64,
                s.zero_to_one_ratio.unwrap_or(f64::NAN)
            )
            .ok();
        }
    }
    let svg = "histogram.svg".to_string();
    let names: Vec<String> = formats.iter().map(ToString::to_string).collect();
    let title = format!("Stored values ({})", names.join(", "));
    draw(directory, &svg, |path| {
        plot::histogram(path, &title, "value", low, high, &series)
    })?;
    write_file(&directory.join("histogram.csv"), csv.as_bytes())?;
    let ratios: Vec<String> = with
        .iter()
        .map(|s| format!("{}: {:.2}", s.key, s.zero_to_one_ratio.unwrap_or(f64::NAN)))
        .collect();
    figures.push(Figure {
        title,
        svg,
        csv: "histogram.csv".into(),
        caption: format!(
            "Value histogram of the stored policy, summed over trials. Zero-to-one bit ratio: {}.",
            ratios.join("; ")
        ),
    });
    Ok(())
}

/// A CSV field: as it is, or quoted (quotes doubled) where it holds a comma, a quote or a
/// line break (a key of a format axis does: `none@Q(1,0,7,sm)`).
fn csv_text(text: &str) -> std::borrow::Cow<'_, str> {
    if text.contains([',', '"', '\n', '\r']) {
        csv_quoted(text).into()
    } else {
        text.into()
    }
}

/// `text` with HTML's special characters (`&`, `<`, `>`, `"`) escaped.
pub fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn interval_cell(i: Option<Interval>, digits: usize) -> String {
    match i {
        Some(i) if i.estimate.is_finite() => interval_text(i, digits),
        _ => "&ndash;".into(),
    }
}

/// `estimate [low, high]` with `digits` decimals.
fn interval_text(i: Interval, digits: usize) -> String {
    format!(
        "{:.digits$} [{:.digits$}, {:.digits$}]",
        i.estimate, i.low, i.high
    )
}

/// The settings table: each system's own settings, with units, as plain text (the page
/// escapes them; `settings.csv` has them as they are).
fn settings_rows(
    campaign: &StoredCampaign,
    store: &Store,
    trials: usize,
) -> Result<Vec<(&'static str, String)>> {
    let name = campaign.name.as_str();
    // The row says "per point": a fixed count alone, else the rule.
    let repetitions = match campaign.repetitions {
        Repetitions::Fixed(n) => n.to_string(),
        rule => rule.to_string(),
    };
    let evaluation = &campaign.evaluation;
    let stage = match evaluation.stage {
        Stage::Training => "training (faults while the policy learns)",
        Stage::Inference => "inference (faults while the trained policy acts)",
    };
    let mut rows: Vec<(&'static str, String)> = vec![
        ("campaign", name.to_string()),
        ("description", campaign.description.clone()),
    ];
    // Each system's own settings, with units.
    match &campaign.system {
        StoredSystem::GridWorld { map, agent, .. } => {
            let epsilon = agent.epsilon();
            rows.extend([
                ("environment", format!("Grid World, map {map}")),
                ("agent", agent.name().to_string()),
                ("stage", stage.to_string()),
            ]);
            // A user's own network is evaluated only: no training rows.
            if let Some((learning_rate, discount)) = agent.learning_rate_and_discount() {
                rows.extend([
                    (
                        "training episodes",
                        format!(
                            "{} (+{} extra)",
                            agent.episodes(),
                            evaluation.extra_episodes
                        ),
                    ),
                    (
                        "learning rate, discount",
                        format!("{learning_rate}, {discount}"),
                    ),
                    (
                        "epsilon",
                        format!(
                            "{} to {} over {} episodes (probability of a random action)",
                            epsilon.start, epsilon.end, epsilon.decay_episodes
                        ),
                    ),
                ]);
            }
            rows.push(("policy storage", campaign.system.storage()));
            if evaluation
                .mitigations
                .contains(&crate::campaign::Mitigation::AdaptiveExploration)
            {
                let a = agent.adaptive_settings(&evaluation.adaptive);
                rows.push((
                    "adaptive exploration",
                    format!(
                        "x = {}% (drop of a block's mean reward from {}, of the maximum {}), \
                         y = {} episodes a block, alpha = {}, T = {} episodes; permanent below {}% \
                         of the maximum over the last y {}, y episodes into the steady state{}",
                        a.drop_fraction * 100.0,
                        match a.reference_blocks {
                            0 => "the mean of every block since the last detection".to_string(),
                            1 => "the block before".to_string(),
                            k => format!(
                                "the mean of up to {k} blocks before since the last detection"
                            ),
                        },
                        a.max_reward,
                        a.window,
                        a.alpha,
                        a.steady_episodes,
                        a.permanent_fraction * 100.0,
                        match a.permanent_reward {
                            navfi_rl::PermanentReward::Training => "training episodes",
                            navfi_rl::PermanentReward::Greedy => {
                                "greedy rollouts (one after each training episode)"
                            }
                        },
                        match a.permanent_steady_episodes {
                            Some(t) => format!(
                                " (the constant rate and {t} episodes: T of the permanent test)"
                            ),
                            None => String::new(),
                        }
                    ),
                ));
            }
            if evaluation.stage == Stage::Inference {
                rows.push(("rollouts a trial", evaluation.rollouts.to_string()));
            }
        }
        StoredSystem::Gymnasium(gym) => {
            rows.extend([
                (
                    "environment",
                    format!(
                        "Gymnasium {}{}{}",
                        gym.id,
                        gym.module
                            .as_ref()
                            .map_or(String::new(), |m| format!(" (module {m})")),
                        if gym.wrappers.is_empty() {
                            String::new()
                        } else {
                            format!(", wrapped in {}", gym.wrappers.join(", "))
                        }
                    ),
                ),
                ("agent", "an ONNX model (evaluated, not trained)".to_string()),
                ("stage", stage.to_string()),
                ("policy storage", campaign.system.storage()),
                (
                    "episodes a trial",
                    format!(
                        "{}, each reset with its own seed (the same episodes for every point of a repetition), at most {} steps",
                        gym.episodes, gym.step_cap
                    ),
                ),
                ("success", gym.success.to_string()),
            ]);
            if !gym.metrics.is_empty() {
                rows.push((
                    "info metrics",
                    gym.metrics
                        .iter()
                        .map(|k| format!("info:{k}"))
                        .collect::<Vec<_>>()
                        .join(", "),
                ));
            }
        }
        StoredSystem::Drone(drone) => {
            rows.extend([
                ("environment", format!("drone, map {}", drone.map)),
                (
                    "agent",
                    if drone.onnx {
                        "an ONNX model (flown, not trained by navfi)".to_string()
                    } else {
                        "c3f2 (Double DQN)".to_string()
                    },
                ),
                ("stage", stage.to_string()),
                (
                    if drone.compared.is_empty() {
                        "policy"
                    } else {
                        "policies (an axis: every point on each)"
                    },
                    std::iter::once((&drone.policy, &drone.policy_checksum, &drone.training))
                        .chain(
                            drone
                                .compared
                                .iter()
                                .map(|c| (&c.policy, &c.policy_checksum, &c.training)),
                        )
                        // One policy: its formats have their own row, as before the axis.
                        .map(
                            |(path, checksum, training)| match drone.compared.is_empty() {
                                true => format!("{path} (fnv1a64 {checksum})"),
                                false => format!(
                                    "{path} (fnv1a64 {checksum}; weights {}, activations {})",
                                    training.weight_format, training.activation_format
                                ),
                            },
                        )
                        .collect::<Vec<_>>()
                        .join("; "),
                ),
                (
                    "formats",
                    format!(
                        "weights {}, activations {}",
                        drone.training.weight_format, drone.training.activation_format
                    ),
                ),
                ("flights a trial", evaluation.rollouts.to_string()),
                ("flight step cap", format!("{} steps", drone.cap)),
            ]);
            if let Some(fine_tuning) = drone.fine_tuning {
                rows.push((
                    "fine-tuning a trial",
                    format!(
                        "{} iterations (warm-up {}, ramp end {}){}",
                        fine_tuning.iterations,
                        fine_tuning.warmup,
                        fine_tuning.ramp_end,
                        fine_tuning.replay_storage()
                    ),
                ));
            }
            rows.push(("policy storage", campaign.system.storage()));
        }
    }
    let codes: Vec<_> = evaluation
        .mitigations
        .iter()
        .filter_map(|m| m.code())
        .collect();
    if !codes.is_empty() {
        rows.push((
            "redundancy codes (cost)",
            code_costs(&codes, &campaign.system),
        ));
    }
    rows.extend([
        ("seed", campaign.seed.to_string()),
        ("repetitions per point", repetitions),
        ("trials in store", trials.to_string()),
        (
            "confidence",
            format!("{CONFIDENCE} (Wilson intervals for rates, BCa bootstrap for Mean Safe Flight, Student t for other means and paired differences)"),
        ),
        ("campaign digest", store.meta("campaign_digest")?),
        ("navfi version", store.meta("navfi_version")?),
    ]);
    Ok(rows)
}

/// Each code's memory overhead on the policy's word formats and what it adds to a write and
/// a read: the cost column a reader weighs the codes' coverage against.
fn code_costs(codes: &[navfi_core::Protection], system: &StoredSystem) -> String {
    let formats = system.word_formats();
    codes
        .iter()
        .map(|code| {
            let memory = formats
                .iter()
                .map(|format| {
                    let overhead = code.overhead(format.bits());
                    format!(
                        "{:.2}% more memory on {format} words ({} extra bit{} a {})",
                        100.0 * overhead.fraction(),
                        overhead.extra_bits,
                        if overhead.extra_bits == 1 { "" } else { "s" },
                        match overhead.data_bits {
                            64 => "64-bit group".to_string(),
                            bits => format!("{bits}-bit word"),
                        }
                    )
                })
                .collect::<Vec<_>>()
                .join(", ");
            let (write, read) = code.operations();
            format!(
                "{}: {memory}; a write adds {write}, a read {read}",
                code.name()
            )
        })
        .chain(std::iter::once(
            "decode times: benches/README.md (cargo bench -p navfi-bench --bench protection); \
             for code points, faults / trial counts the bits reads see changed after decoding"
                .to_string(),
        ))
        .collect::<Vec<_>>()
        .join("; ")
}

/// The page; `sections` are the sites side by side and the outcome classes (each empty
/// where the campaign has none).
#[allow(clippy::too_many_arguments)]
fn page(
    campaign: &StoredCampaign,
    drone: bool,
    rows: &[(&str, String)],
    summaries: &[PointSummary],
    comparisons: &[PairedComparison],
    figures: &[Figure],
    pictures: &[flights::Picture],
    sections: &str,
) -> Result<String> {
    let name = campaign.name.as_str();
    let mut html = String::new();
    write!(
        html,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>navfi report: {title}</title>\n<style>\
         body{{font-family:sans-serif;margin:2em auto;max-width:1100px;color:#222}}\
         table{{border-collapse:collapse;margin:1em 0}}td,th{{border:1px solid #ccc;padding:4px 8px;text-align:left;font-size:14px}}\
         th{{background:#f3f3f3}}figure{{margin:2em 0}}figcaption{{font-size:14px;color:#444;max-width:760px}}img{{border:1px solid #ddd}}\
         </style></head><body>\n<h1>navfi report: {title}</h1>\n",
        title = escape(name)
    )
    .ok();
    let findings = largest_effects(summaries, drone);
    if !findings.is_empty() {
        html.push_str("<h2>Largest effects</h2>\n<ul>\n");
        for finding in findings {
            writeln!(html, "<li>{}</li>", escape(&finding)).ok();
        }
        html.push_str("</ul>\n");
    }
    html.push_str("<h2>Settings</h2>\n<table>\n");
    for (key, value) in rows {
        writeln!(html, "<tr><th>{key}</th><td>{}</td></tr>", escape(value)).ok();
    }
    html.push_str("</table>\n<h2>Figures</h2>\n");
    if figures.is_empty() {
        html.push_str(if summaries.iter().all(|s| s.trials == 0) {
            "<p>No figure: the store holds no trials yet (run the campaign into it).</p>\n"
        } else {
            "<p>No figure: the points have no BER or episode axis to plot against.</p>\n"
        });
    }
    for f in figures {
        writeln!(
            html,
            "<figure><h3>{}</h3><img src=\"{}\" alt=\"{}\" width=\"760\"><figcaption>{} <a href=\"{}\">Data (CSV)</a></figcaption></figure>",
            escape(&f.title), f.svg, escape(&f.title), escape(&f.caption), f.csv
        )
        .ok();
    }
    flights::section(pictures, &mut html);
    // Only the columns that apply: a column some point has a value in.
    type Cell<'a> = (&'a str, Box<dyn Fn(&PointSummary) -> Option<String>>);
    let mut info_keys: Vec<&String> = summaries.iter().flat_map(|s| s.info.keys()).collect();
    info_keys.sort();
    info_keys.dedup();
    let info_titles: Vec<String> = info_keys
        .iter()
        .map(|key| format!("info:{key} / episode [95%]"))
        .collect();
    let mut columns: Vec<Cell> = vec![
        (
            "trials",
            Box::new(|s: &PointSummary| Some(s.trials.to_string())),
        ),
        (
            if drone {
                "flights capped, all of a trial [95%]"
            } else {
                "success rate [95%]"
            },
            Box::new(|s: &PointSummary| Some(interval_cell(Some(s.success), 3))),
        ),
        (
            "Mean Safe Flight, m [95%]",
            Box::new(|s: &PointSummary| s.mean_distance.map(|i| interval_cell(Some(i), 2))),
        ),
        (
            "mean return / episode [95%, bootstrap]",
            Box::new(|s: &PointSummary| s.mean_return.map(|i| interval_cell(Some(i), 3))),
        ),
        (
            "mean reward / episode [95%]",
            Box::new(|s: &PointSummary| s.mean_reward.map(|i| interval_cell(Some(i), 3))),
        ),
        (
            "converged [95%]",
            Box::new(|s: &PointSummary| s.converged.map(|i| interval_cell(Some(i), 3))),
        ),
        (
            "episodes to converge [95%]",
            Box::new(|s: &PointSummary| s.episodes_to_converge.map(|i| interval_cell(Some(i), 1))),
        ),
        (
            "steady [95%]",
            Box::new(|s: &PointSummary| s.steady.map(|i| interval_cell(Some(i), 3))),
        ),
        (
            "episodes to steady [95%]",
            Box::new(|s: &PointSummary| s.episodes_to_steady.map(|i| interval_cell(Some(i), 1))),
        ),
        (
            "adaptive exploration's detections / trial [95%]",
            Box::new(|s: &PointSummary| s.detections.map(|i| interval_cell(Some(i), 3))),
        ),
        (
            "faults / trial",
            Box::new(|s: &PointSummary| Some(format!("{:.1}", s.faults_applied.estimate))),
        ),
        (
            "faults making NaN/inf words: trials with any, faults (sites)",
            Box::new(|s: &PointSummary| {
                s.non_finite.as_ref().map(|n| {
                    let sites: Vec<String> = n
                        .sites
                        .iter()
                        .map(|(site, count)| format!("{} {count}", escape(site)))
                        .collect();
                    format!(
                        "{} of {}, {} ({})",
                        n.trials,
                        s.trials,
                        n.faults,
                        sites.join(", ")
                    )
                })
            }),
        ),
    ];
    for (key, title) in info_keys.into_iter().zip(&info_titles) {
        let key = key.clone();
        columns.push((
            title.as_str(),
            Box::new(move |s: &PointSummary| s.info.get(&key).map(|i| interval_cell(Some(*i), 3))),
        ));
    }
    let shown: Vec<&Cell> = columns
        .iter()
        .filter(|(_, cell)| summaries.iter().any(|s| cell(s).is_some()))
        .collect();
    html.push_str("<h2>Points</h2>\n<table>\n<tr><th>point</th>");
    for (title, _) in &shown {
        write!(html, "<th>{title}</th>").ok();
    }
    html.push_str("</tr>\n");
    for s in summaries {
        write!(html, "<tr><td><code>{}</code></td>", escape(&s.key)).ok();
        for (_, cell) in &shown {
            let value = cell(s).unwrap_or_else(|| "&ndash;".into());
            write!(html, "<td>{value}</td>").ok();
        }
        html.push_str("</tr>\n");
    }
    html.push_str("</table>\n");
    html.push_str(sections);
    if !comparisons.is_empty() {
        html.push_str("<h2>Mitigation against none, paired on seeds</h2>\n<table>\n<tr><th>mitigated point</th><th>pairs</th><th>only baseline succeeded</th><th>only mitigated succeeded</th><th>success difference [95%]</th><th>McNemar p</th><th>mean reward difference [95%]</th><th>MSF difference, m [95%]</th></tr>\n");
        for c in comparisons {
            writeln!(
                html,
                "<tr><td><code>{}</code></td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{:.3e}</td><td>{}</td><td>{}</td></tr>",
                escape(&c.mitigated),
                c.pairs,
                c.only_baseline,
                c.only_mitigated,
                interval_cell(Some(c.success_difference), 3),
                c.mcnemar_p,
                interval_cell(c.reward_difference, 3),
                interval_cell(c.distance_difference, 2)
            )
            .ok();
        }
        html.push_str("</table>\n");
    }
    html.push_str("<p>Every number above is measured from the trials in the store; rerun with the same campaign file to reproduce it.</p>\n</body></html>\n");
    Ok(html)
}
