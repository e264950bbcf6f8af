//! The outcome classes of trials against their golden runs (`[evaluation] golden = true`):
//! a table of each point's masked, degraded, detected, failed and crashed fractions with
//! Wilson intervals, and how early and how often its trials' actions left the fault-free
//! policy's, as `outcomes.csv` and a section of the page; and the vulnerability of each
//! site and bit field (`vulnerability.csv`).

use super::{escape, interval_text, write_file};
use crate::error::Result;
use crate::record::{OutcomeClass, TrialRecord};
use crate::stats::wilson;
use crate::summary::CONFIDENCE;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// One point's outcome classes.
pub(super) struct OutcomeRow {
    key: String,
    trials: u64,
    /// Trials of each class, in [`OutcomeClass::ALL`]'s order.
    counts: [u64; 5],
    /// Median first divergence step of the trials that diverged.
    median_first_divergence: Option<u32>,
    mean_differing_fraction: f64,
    min_margin: Option<f64>,
}

/// The rows of the points (`keys`, in campaign order) whose trials carry a golden-run
/// comparison; empty when none do.
pub(super) fn outcome_rows(keys: &[String], records: &[TrialRecord]) -> Vec<OutcomeRow> {
    keys.iter()
        .filter_map(|key| {
            let compared: Vec<_> = records
                .iter()
                .filter(|r| &r.point == key)
                .filter_map(|r| r.metrics.golden.as_ref())
                .collect();
            if compared.is_empty() {
                return None;
            }
            let mut counts = [0u64; 5];
            for c in &compared {
                let index = OutcomeClass::ALL.iter().position(|&k| k == c.class);
                counts[index.expect("every class is in ALL")] += 1;
            }
            let mut first: Vec<u32> = compared.iter().filter_map(|c| c.first_divergence).collect();
            first.sort_unstable();
            Some(OutcomeRow {
                key: key.clone(),
                trials: compared.len() as u64,
                counts,
                median_first_divergence: first.get(first.len() / 2).copied(),
                mean_differing_fraction: compared.iter().map(|c| c.differing_fraction).sum::<f64>()
                    / compared.len() as f64,
                min_margin: compared
                    .iter()
                    .filter_map(|c| c.min_margin)
                    .reduce(f64::min),
            })
        })
        .collect()
}

/// Writes `outcomes.csv` into `directory` and returns the page's section (empty without
/// rows).
pub(super) fn outcome_section(rows: &[OutcomeRow], directory: &Path) -> Result<String> {
    if rows.is_empty() {
        return Ok(String::new());
    }
    let mut csv = String::from("point,trials");
    for class in OutcomeClass::ALL {
        let name = class.name();
        write!(csv, ",{name},{name}_low,{name}_high").ok();
    }
    csv.push_str(",median_first_divergence,mean_differing_fraction,min_margin\n");
    let mut html = String::from(
        "<h2>Outcomes against the golden run</h2>\n<p>Each trial against its fault-free twin \
         (the fault-free policy's greedy rollouts): <em>crashed</em>, a NaN or infinite Q-value \
         reached a decision; <em>failed</em>, a rollout ended in hell or at the step cap on \
         another path than the golden run's; <em>detected</em>, the guard or a code raised an \
         alarm and no rollout failed; <em>masked</em>, every rollout took the golden path \
         without alarms; <em>degraded</em>, the rest (the goal reached on another path). The \
         first class that applies, in that order. Fractions of trials with 95% Wilson \
         intervals; divergence is against the fault-free policy's action in the state the \
         trial was in.</p>\n<table>\n<tr><th>point</th><th>trials</th>",
    );
    for class in OutcomeClass::ALL {
        write!(html, "<th>{} [95%]</th>", class.name()).ok();
    }
    html.push_str("<th>first divergence, median step</th><th>actions off the fault-free policy's</th><th>smallest margin</th></tr>\n");
    for row in rows {
        write!(
            csv,
            "{},{}",
            crate::record::csv_quoted(&row.key),
            row.trials
        )
        .ok();
        write!(
            html,
            "<tr><td><code>{}</code></td><td>{}</td>",
            escape(&row.key),
            row.trials
        )
        .ok();
        for &count in &row.counts {
            let interval = wilson(count, row.trials, CONFIDENCE);
            write!(
                csv,
                ",{},{},{}",
                interval.estimate, interval.low, interval.high
            )
            .ok();
            write!(html, "<td>{}</td>", interval_text(interval, 3)).ok();
        }
        let optional = |v: Option<String>| v.unwrap_or_default();
        writeln!(
            csv,
            ",{},{},{}",
            optional(row.median_first_divergence.map(|v| v.to_string())),
            row.mean_differing_fraction,
            optional(row.min_margin.map(|v| v.to_string()))
        )
        .ok();
        writeln!(
            html,
            "<td>{}</td><td>{:.4}</td><td>{}</td></tr>",
            row.median_first_divergence
                .map_or("&ndash;".to_string(), |v| v.to_string()),
            row.mean_differing_fraction,
            row.min_margin
                .map_or("&ndash;".to_string(), |v| format!("{v:.4}"))
        )
        .ok();
    }
    html.push_str("</table>\n<p>Data: <a href=\"outcomes.csv\">outcomes.csv</a>.</p>\n");
    write_file(&directory.join("outcomes.csv"), csv.as_bytes())?;
    Ok(html)
}

/// One row of the vulnerability table: the trials of one mitigation whose changed bits all
/// lie in one site's field.
struct VulnerabilityRow {
    mitigation: String,
    location: String,
    trials: u64,
    not_masked: u64,
    failed: u64,
    bits: u64,
}

/// The vulnerability table of `records` (`mitigations` gives each point key's mitigation):
/// for each mitigation and `site:field`, the trials whose changed bits all lie there (with
/// a complete fault list), how many were not masked, and the bits they changed.
fn vulnerability_rows(
    mitigations: &BTreeMap<&str, &str>,
    records: &[TrialRecord],
) -> Vec<VulnerabilityRow> {
    let mut rows: BTreeMap<(String, String), VulnerabilityRow> = BTreeMap::new();
    for record in records {
        let Some(golden) = record.metrics.golden.as_ref() else {
            continue;
        };
        if golden.truncated || golden.struck.len() != 1 {
            continue;
        }
        let (location, &bits) = golden.struck.iter().next().expect("one location");
        let mitigation = mitigations
            .get(record.point.as_str())
            .copied()
            .unwrap_or("none");
        let row = rows
            .entry((mitigation.to_string(), location.clone()))
            .or_insert_with(|| VulnerabilityRow {
                mitigation: mitigation.to_string(),
                location: location.clone(),
                trials: 0,
                not_masked: 0,
                failed: 0,
                bits: 0,
            });
        row.trials += 1;
        row.not_masked += u64::from(golden.class != OutcomeClass::Masked);
        row.failed += u64::from(matches!(
            golden.class,
            OutcomeClass::Failed | OutcomeClass::Crashed
        ));
        row.bits += bits;
    }
    rows.into_values().collect()
}

/// Writes `vulnerability.csv` into `directory` and returns the page's section (empty when no
/// trial changed bits in one location only).
pub(super) fn vulnerability_section(
    mitigations: &BTreeMap<&str, &str>,
    records: &[TrialRecord],
    directory: &Path,
) -> Result<String> {
    let rows = vulnerability_rows(mitigations, records);
    if rows.is_empty() {
        return Ok(String::new());
    }
    let mut csv = String::from(
        "mitigation,location,trials,not_masked,not_masked_low,not_masked_high,failed,failed_low,failed_high,bits,not_masked_per_bit\n",
    );
    let mut html = String::from(
        "<h2>Vulnerability by site and bit field</h2>\n<p>The trials whose changed bits all lie \
         in one field of one site (every trial of a single-bit sweep; at a BER, those whose \
         faults happened to), by mitigation: the fraction not masked with a 95% Wilson \
         interval (a guard's or a code's alarm counts: it is not masked), the fraction failed or \
         crashed, and not-masked trials per changed bit (the fault-injection literature's \
         vulnerability factor, where trials change one bit each).</p>\n<table>\n<tr><th>mitigation</th>\
         <th>site:field</th><th>trials</th><th>not masked [95%]</th><th>failed or crashed [95%]</th><th>bits changed</th>\
         <th>not masked per bit</th></tr>\n",
    );
    for row in &rows {
        let interval = wilson(row.not_masked, row.trials, CONFIDENCE);
        let failed = wilson(row.failed, row.trials, CONFIDENCE);
        let per_bit = row.not_masked as f64 / row.bits.max(1) as f64;
        writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},{},{}",
            row.mitigation,
            crate::record::csv_quoted(&row.location),
            row.trials,
            interval.estimate,
            interval.low,
            interval.high,
            failed.estimate,
            failed.low,
            failed.high,
            row.bits,
            per_bit
        )
        .ok();
        writeln!(
            html,
            "<tr><td>{}</td><td><code>{}</code></td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{:.4}</td></tr>",
            escape(&row.mitigation),
            escape(&row.location),
            row.trials,
            interval_text(interval, 3),
            interval_text(failed, 3),
            row.bits,
            per_bit
        )
        .ok();
    }
    html.push_str("</table>\n<p>Data: <a href=\"vulnerability.csv\">vulnerability.csv</a>.</p>\n");
    write_file(&directory.join("vulnerability.csv"), csv.as_bytes())?;
    Ok(html)
}
