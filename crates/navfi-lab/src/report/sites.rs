//! Fault sites side by side: where a campaign strikes several sites with the same fault (the
//! learner's own memory beside the policy's, layers, buffers), one table with a row a fault
//! and a column a site. Each cell is the point's headline measure (success, or Mean Safe
//! Flight) with its interval, the faults applied a trial and, in training, the mean reward
//! an episode, so equal BER (flips in proportion to each site's bits) and equal counts read
//! across a row (`sites.csv`).

use super::{escape, interval_text, series_name, write_file};
use crate::campaign::Axes;
use crate::error::Result;
use crate::plot;
use crate::record::csv_quoted;
use crate::stats::Interval;
use crate::summary::PointSummary;
use std::fmt::Write as _;
use std::path::Path;

/// A fault without its site, as a row's label: model, mode, bits, amount, timing, policy,
/// mitigation.
fn fault_label(axes: &Axes) -> String {
    let anywhere = Axes {
        site: "*".into(),
        ..axes.clone()
    };
    let amount = match (axes.ber, axes.count) {
        (Some(ber), _) => format!(", BER {}", plot::compact(ber)),
        (None, Some(count)) => format!(", {}", fault_count(count as f64)),
        (None, None) => String::new(),
    };
    let episode = axes
        .episode
        .map_or_else(String::new, |e| format!(" in episode {e}"));
    format!("{}{amount}{episode}", series_name(&anywhere))
}

/// `1 fault`, `768 faults`, `2.2e6 faults`.
fn fault_count(count: f64) -> String {
    let noun = if count == 1.0 { "fault" } else { "faults" };
    format!("{} {noun}", plot::compact(count))
}

/// The measure a cell shows: Mean Safe Flight for the drone, success for Grid World.
fn measure(summary: &PointSummary, drone: bool) -> Option<Interval> {
    if drone {
        summary.mean_distance
    } else {
        Some(summary.success)
    }
}

/// Writes `sites.csv` into `directory` and returns the page's section: empty unless some
/// fault strikes at least two sites.
pub(super) fn site_section(
    summaries: &[PointSummary],
    drone: bool,
    directory: &Path,
) -> Result<String> {
    let faulty: Vec<&PointSummary> = summaries
        .iter()
        .filter(|s| s.axes.model != "none")
        .collect();
    let mut sites: Vec<&str> = Vec::new();
    let mut faults: Vec<String> = Vec::new();
    for s in &faulty {
        if !sites.contains(&s.axes.site.as_str()) {
            sites.push(&s.axes.site);
        }
        let label = fault_label(&s.axes);
        if !faults.contains(&label) {
            faults.push(label);
        }
    }
    let cell_of = |fault: &str, site: &str| {
        faulty
            .iter()
            .find(|s| s.axes.site == site && fault_label(&s.axes) == fault)
    };
    let compared = faults
        .iter()
        .any(|f| sites.iter().filter(|s| cell_of(f, s).is_some()).count() >= 2);
    if !compared {
        return Ok(String::new());
    }
    let (what, digits, unit) = if drone {
        ("Mean Safe Flight", 2, " m")
    } else {
        ("success", 3, "")
    };
    let mut csv =
        String::from("fault,site,point,trials,measure,low,high,faults_applied,mean_reward\n");
    let mut html = format!(
        "<h2>Fault sites side by side</h2>\n<p>The same fault in each site it strikes: {what} \
         [95%], faults applied a trial (equal BER puts flips in proportion to a site's bits; a \
         count is exact) and, in training, the mean reward an episode.</p>\n"
    );
    let baselines: Vec<String> = summaries
        .iter()
        .filter(|s| s.axes.model == "none")
        .filter_map(|s| {
            let m = measure(s, drone)?;
            Some(format!(
                "<code>{}</code> {}{unit} ({} trials)",
                escape(&s.key),
                interval_text(m, digits),
                s.trials
            ))
        })
        .collect();
    if !baselines.is_empty() {
        writeln!(html, "<p>Fault-free: {}.</p>", baselines.join("; ")).ok();
    }
    html.push_str("<table>\n<tr><th>fault</th>");
    for site in &sites {
        write!(html, "<th><code>{}</code></th>", escape(site)).ok();
    }
    html.push_str("</tr>\n");
    for fault in &faults {
        write!(html, "<tr><td>{}</td>", escape(fault)).ok();
        for site in &sites {
            let Some(s) = cell_of(fault, site) else {
                html.push_str("<td>&ndash;</td>");
                continue;
            };
            let Some(m) = measure(s, drone) else {
                html.push_str("<td>&ndash;</td>");
                continue;
            };
            let reward = s
                .mean_reward
                .map_or_else(String::new, |r| format!("; reward {:.3}", r.estimate));
            writeln!(
                csv,
                "{},{},{},{},{},{},{},{},{}",
                csv_quoted(fault),
                csv_quoted(site),
                csv_quoted(&s.key),
                s.trials,
                m.estimate,
                m.low,
                m.high,
                s.faults_applied.estimate,
                s.mean_reward
                    .map_or_else(String::new, |r| r.estimate.to_string())
            )
            .ok();
            write!(
                html,
                "<td>{}{unit}<br><small>{}{reward}</small></td>",
                interval_text(m, digits),
                fault_count(s.faults_applied.estimate)
            )
            .ok();
        }
        html.push_str("</tr>\n");
    }
    html.push_str("</table>\n<p>Data: <a href=\"sites.csv\">sites.csv</a>.</p>\n");
    write_file(&directory.join("sites.csv"), csv.as_bytes())?;
    Ok(html)
}
