//! `navfi reproduce`: every shipped campaign, run and reported on one page.

use crate::commands::campaign::{lab_error, run_campaign, write_report};
use crate::exit::input;
use crate::output;
use anyhow::Context;
use navfi_lab::Repetitions;
use navfi_lab::report::escape;
use navfi_lab::shipped::{
    CAMPAIGNS, QUICK_DQN_TRAINING_REPETITIONS, QUICK_DRONE_REPETITIONS,
    QUICK_DRONE_TRAINING_REPETITIONS, QUICK_REPETITIONS, quick_repetitions, shipped_campaign,
};
use std::fmt::Write as _;
use std::path::PathBuf;

/// `--quick`'s help: the repetitions of [`quick_repetitions`] (a test checks they agree).
const QUICK_HELP: &str = "Few repetitions per point (20; 2 for DQN training campaigns, 4 for drone \
                          flights, 2 for drone fine-tuning), to see every figure in minutes rather \
                          than the days the DQN campaigns take on two cores";

/// Arguments of `navfi reproduce`.
#[derive(clap::Args)]
pub struct Args {
    #[arg(long, help = QUICK_HELP)]
    quick: bool,
    /// Only these campaigns (comma-separated names, e.g. fig4a,fig7b).
    #[arg(long, value_delimiter = ',')]
    only: Vec<String>,
    /// The directory for stores and reports.
    #[arg(short, long, default_value = "navfi-reproduce")]
    output: PathBuf,
    /// Worker threads (default: one per core).
    #[arg(long)]
    threads: Option<usize>,
    /// Progress lines on stderr even when it is not a terminal.
    #[arg(long)]
    progress: bool,
}

/// Runs `navfi reproduce`.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let stores = args.output.join("stores");
    std::fs::create_dir_all(&stores).with_context(|| format!("creating {}", stores.display()))?;
    let mut page = String::from(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>navfi: the paper's figures</title>\
         <style>body{font-family:sans-serif;margin:2em auto;max-width:1100px;color:#222}img{border:1px solid #ddd;margin:0.5em 0}</style></head><body>\n\
         <h1>navfi: the paper's figures</h1>\n",
    );
    if let Some(unknown) = args
        .only
        .iter()
        .find(|name| !CAMPAIGNS.iter().any(|(known, _)| known == name))
    {
        let names: Vec<&str> = CAMPAIGNS.iter().map(|(name, _)| *name).collect();
        return Err(input(format!(
            "--only {unknown}: not a shipped campaign ({})",
            names.join(", ")
        )));
    }
    // The paper's claim and what navfi measured, side by side, above the figures; the
    // verdicts once every store is in (some rules compare two figures).
    let mut measured_rows: Vec<(&'static navfi_lab::paper::PaperClaim, String, String)> =
        Vec::new();
    let mut summaries = std::collections::BTreeMap::new();
    let mut asked: std::collections::BTreeMap<u64, Vec<&str>> = std::collections::BTreeMap::new();
    let mut figures_html = String::new();
    let selected = CAMPAIGNS
        .iter()
        .filter(|(name, _)| args.only.is_empty() || args.only.iter().any(|o| o == name));
    for &(name, text) in selected {
        let mut campaign = shipped_campaign(name, text).map_err(lab_error)?;
        asked
            .entry(campaign.repetitions.per_point())
            .or_default()
            .push(name);
        if args.quick {
            campaign.repetitions = Repetitions::Fixed(quick_repetitions(&campaign));
        }
        let suffix = if args.quick { "-quick" } else { "" };
        let store = stores.join(format!("{name}{suffix}.sqlite"));
        let options = navfi_lab::RunOptions {
            threads: args
                .threads
                .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())),
            ..navfi_lab::RunOptions::default()
        };
        run_campaign(&campaign, &store, options, false, args.progress)?;
        let report_dir = args.output.join(format!("{name}{suffix}"));
        let files = write_report(&store, &report_dir, Some(&campaign), None)?;
        if let Some(claim) = navfi_lab::paper::claim(name) {
            let measured: String = files
                .findings
                .iter()
                .map(|f| format!("<li>{}</li>", escape(f)))
                .collect();
            measured_rows.push((claim, format!("{name}{suffix}"), measured));
        }
        summaries.insert(name.to_string(), files.summaries);
        writeln!(
            figures_html,
            "<h2>{name}: {}</h2>\n<p><a href=\"{name}{suffix}/index.html\">Full report with settings and every point</a></p>",
            campaign.description
        )
        .ok();
        for (title, svg, _) in &files.figures {
            let file = svg.file_name().and_then(|f| f.to_str()).unwrap_or_default();
            writeln!(
                figures_html,
                "<h3>{title}</h3><img src=\"{name}{suffix}/{file}\" width=\"760\" alt=\"{title}\">"
            )
            .ok();
        }
    }
    page.push_str(&banner(args.quick, &asked));
    if !measured_rows.is_empty() {
        page.push_str(
            "<h2>Paper vs navfi</h2>\n<p>What the paper says of each figure, what navfi measured \
             (95% intervals; the largest effects, the fault-free points and the largest paired \
             differences a mitigation made) and the verdict: each statement is split into rules on \
             the points' estimates, written beside it (navfi's reading of words like \
             \"negligible\"; crates/navfi-lab/src/paper.rs), each judged on the stores: \
             <b>holds</b> when every rule does, <b>partly</b> when some do or some could not be \
             measured, <b>differs</b> when none does, <b>not measured</b> when no rule could be. \
             Estimates decide, not intervals, so at few repetitions a verdict can change. \
             navfi's reading of agreements and differences, and the settings the paper leaves \
             open: campaigns/README.md.</p>\n\
             <table style=\"border-collapse:collapse\"><tr><th>figure</th><th>the paper</th><th>navfi measured</th><th>verdict, by rule</th></tr>\n",
        );
        for (claim, report, measured) in &measured_rows {
            let (verdict, results) = navfi_lab::paper::verdict(claim, &summaries);
            let rules: String = results
                .iter()
                .map(|(rule, result)| {
                    let mark = match result {
                        Some(true) => "holds",
                        Some(false) => "fails",
                        None => "not measured",
                    };
                    format!("<li>{}: {mark}</li>", escape(rule))
                })
                .collect();
            writeln!(
                page,
                "<tr><td><a href=\"{report}/index.html\">{}</a> ({})</td><td>{}</td><td><ul>{measured}</ul></td><td><b>{}</b><ul>{rules}</ul></td></tr>",
                claim.figure,
                claim.campaign,
                escape(claim.says),
                verdict.word()
            )
            .ok();
        }
        page.push_str("</table>\n");
    }
    page.push_str(&figures_html);
    page.push_str("</body></html>\n");
    let index = args.output.join("index.html");
    output::write_atomically(&index, page.as_bytes())
        .with_context(|| format!("writing {}", index.display()))?;
    eprintln!("all figures: {}", index.display());
    Ok(())
}

/// The page's opening line on repetitions: what the campaign files ask for, by campaign,
/// and what a quick run gave instead.
fn banner(quick: bool, asked: &std::collections::BTreeMap<u64, Vec<&str>>) -> String {
    let files: Vec<String> = asked
        .iter()
        .rev()
        .map(|(repetitions, names)| {
            format!(
                "{repetitions} a point for {}",
                if names.len() > 3 {
                    format!("{} campaigns", names.len())
                } else {
                    names.join(", ")
                }
            )
        })
        .collect();
    let files = files.join("; ");
    if quick {
        format!(
            "<p><strong>Quick run: {QUICK_REPETITIONS} repetitions per point, \
             {QUICK_DQN_TRAINING_REPETITIONS} for DQN training campaigns, \
             {QUICK_DRONE_REPETITIONS} for drone flights, {QUICK_DRONE_TRAINING_REPETITIONS} for \
             drone fine-tuning</strong> (the campaign files ask for {files}); intervals are \
             wide.</p>\n"
        )
    } else {
        format!("<p>Repetitions as the campaign files ask: {files}.</p>\n")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_quick_help_gives_the_repetitions_a_quick_run_uses() {
        let said = format!(
            "({QUICK_REPETITIONS}; {QUICK_DQN_TRAINING_REPETITIONS} for DQN training campaigns, \
             {QUICK_DRONE_REPETITIONS} for drone flights, {QUICK_DRONE_TRAINING_REPETITIONS} for \
             drone fine-tuning)"
        );
        assert!(QUICK_HELP.contains(&said), "{QUICK_HELP}");
    }
}
