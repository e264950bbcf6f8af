//! `navfi reproduce`: every shipped campaign, run and reported on one page.

use crate::commands::campaign::{lab_error, run_campaign, write_report};
use crate::exit::input;
use crate::output;
use anyhow::Context;
use navfi_lab::Repetitions;
use navfi_lab::campaign::{GridAgent, System};
use std::fmt::Write as _;
use std::path::PathBuf;

/// The shipped campaign files, in figure order (compiled in, so this works from anywhere).
const CAMPAIGNS: [(&str, &str); 28] = [
    ("fig4a", include_str!("../../../../campaigns/fig4a.toml")),
    ("fig4b", include_str!("../../../../campaigns/fig4b.toml")),
    ("fig4c", include_str!("../../../../campaigns/fig4c.toml")),
    ("fig4d", include_str!("../../../../campaigns/fig4d.toml")),
    ("fig5a", include_str!("../../../../campaigns/fig5a.toml")),
    ("fig5b", include_str!("../../../../campaigns/fig5b.toml")),
    ("fig6a", include_str!("../../../../campaigns/fig6a.toml")),
    ("fig6b", include_str!("../../../../campaigns/fig6b.toml")),
    ("fig6c", include_str!("../../../../campaigns/fig6c.toml")),
    ("fig6d", include_str!("../../../../campaigns/fig6d.toml")),
    ("fig7a", include_str!("../../../../campaigns/fig7a.toml")),
    ("fig7b", include_str!("../../../../campaigns/fig7b.toml")),
    ("fig9a", include_str!("../../../../campaigns/fig9a.toml")),
    ("fig9b", include_str!("../../../../campaigns/fig9b.toml")),
    (
        "fig9b-vanleer",
        include_str!("../../../../campaigns/fig9b-vanleer.toml"),
    ),
    ("fig9c", include_str!("../../../../campaigns/fig9c.toml")),
    ("fig9d", include_str!("../../../../campaigns/fig9d.toml")),
    (
        "fig9e-q4-11",
        include_str!("../../../../campaigns/fig9e-q4-11.toml"),
    ),
    (
        "fig9e-q7-8",
        include_str!("../../../../campaigns/fig9e-q7-8.toml"),
    ),
    (
        "fig9e-q10-5",
        include_str!("../../../../campaigns/fig9e-q10-5.toml"),
    ),
    ("fig10a", include_str!("../../../../campaigns/fig10a.toml")),
    ("fig10b", include_str!("../../../../campaigns/fig10b.toml")),
    ("fig11", include_str!("../../../../campaigns/fig11.toml")),
    ("fig11b", include_str!("../../../../campaigns/fig11b.toml")),
    ("fig12a", include_str!("../../../../campaigns/fig12a.toml")),
    (
        "fig12a-dqn",
        include_str!("../../../../campaigns/fig12a-dqn.toml"),
    ),
    ("fig12b", include_str!("../../../../campaigns/fig12b.toml")),
    (
        "guard-profile",
        include_str!("../../../../campaigns/guard-profile.toml"),
    ),
];

/// The shipped policy files the drone campaigns name (relative to the campaign files), compiled
/// in too.
const POLICIES: [(&str, &[u8]); 4] = [
    (
        "../models/drone-long.navfi",
        include_bytes!("../../../../models/drone-long.navfi"),
    ),
    (
        "../models/drone-vanleer.navfi",
        include_bytes!("../../../../models/drone-vanleer.navfi"),
    ),
    (
        "../models/drone-long-q1.7.8.navfi",
        include_bytes!("../../../../models/drone-long-q1.7.8.navfi"),
    ),
    (
        "../models/drone-long-q1.10.5.navfi",
        include_bytes!("../../../../models/drone-long-q1.10.5.navfi"),
    ),
];

/// Repetitions per point with --quick.
const QUICK_REPETITIONS: u64 = 20;

/// Repetitions per point with --quick for DQN training campaigns, whose trials train a
/// network for 1000 or 2000 episodes (about 3 or 7 s a core).
const QUICK_DQN_TRAINING_REPETITIONS: u64 = 2;

/// Repetitions per point with --quick for drone campaigns (a flight of up to 500 steps
/// renders and runs C3F2 at every step: up to about 2 s).
const QUICK_DRONE_REPETITIONS: u64 = 4;

/// Repetitions per point with --quick for drone training campaigns, whose trials fine-tune
/// the policy for 2000 iterations before flying (about 25-45 s a core).
const QUICK_DRONE_TRAINING_REPETITIONS: u64 = 2;

/// A shipped campaign, its policy files read from the binary.
fn shipped_campaign(name: &str, text: &str) -> anyhow::Result<navfi_lab::Campaign> {
    let file = format!("campaigns/{name}.toml");
    navfi_lab::Campaign::parse(text, &file, |path| {
        match POLICIES.iter().find(|(name, _)| *name == path) {
            Some((_, bytes)) => Ok(bytes.to_vec()),
            None => std::fs::read(path).map_err(|e| format!("cannot read {path}: {e}")),
        }
    })
    .map_err(lab_error)
}

/// Arguments of `navfi reproduce`.
#[derive(clap::Args)]
pub struct Args {
    /// Few repetitions per point (20; 2 for DQN training campaigns), to see every figure in
    /// minutes rather than the days the DQN campaigns take on two cores.
    #[arg(long)]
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
    if args.quick {
        writeln!(page, "<p><strong>Quick run: {QUICK_REPETITIONS} repetitions per point, {QUICK_DQN_TRAINING_REPETITIONS} for DQN training campaigns, {QUICK_DRONE_REPETITIONS} for drone flights, {QUICK_DRONE_TRAINING_REPETITIONS} for drone fine-tuning</strong> (the campaign files ask for 1000); intervals are wide.</p>").ok();
    }
    let selected = CAMPAIGNS
        .iter()
        .filter(|(name, _)| args.only.is_empty() || args.only.iter().any(|o| o == name));
    for &(name, text) in selected {
        let mut campaign = shipped_campaign(name, text)?;
        if args.quick {
            let training = campaign.evaluation.stage == navfi_lab::Stage::Training;
            let drone = matches!(campaign.system, System::Drone(_));
            let dqn = matches!(&campaign.system, System::GridWorld(grid) if matches!(grid.agent, GridAgent::Dqn(_)));
            let dqn_training = dqn && training;
            campaign.repetitions = Repetitions::Fixed(if drone && training {
                QUICK_DRONE_TRAINING_REPETITIONS
            } else if drone {
                QUICK_DRONE_REPETITIONS
            } else if dqn_training {
                QUICK_DQN_TRAINING_REPETITIONS
            } else {
                QUICK_REPETITIONS
            });
        }
        let suffix = if args.quick { "-quick" } else { "" };
        let store = stores.join(format!("{name}{suffix}.sqlite"));
        let options = navfi_lab::RunOptions {
            threads: args
                .threads
                .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())),
            ..navfi_lab::RunOptions::default()
        };
        run_campaign(&campaign, &store, options, false)?;
        let report_dir = args.output.join(format!("{name}{suffix}"));
        let files = write_report(&store, &report_dir)?;
        writeln!(
            page,
            "<h2>{name}: {}</h2>\n<p><a href=\"{name}{suffix}/index.html\">Full report with settings and every point</a></p>",
            campaign.description
        )
        .ok();
        for (title, svg, _) in &files.figures {
            let file = svg.file_name().and_then(|f| f.to_str()).unwrap_or_default();
            writeln!(
                page,
                "<h3>{title}</h3><img src=\"{name}{suffix}/{file}\" width=\"760\" alt=\"{title}\">"
            )
            .ok();
        }
    }
    page.push_str("</body></html>\n");
    let index = args.output.join("index.html");
    output::write_atomically(&index, page.as_bytes())
        .with_context(|| format!("writing {}", index.display()))?;
    eprintln!("all figures: {}", index.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_shipped_campaign_parses_and_is_listed() {
        for (name, text) in CAMPAIGNS {
            let campaign = shipped_campaign(name, text).unwrap();
            assert_eq!(campaign.name, name);
        }
        let directory = concat!(env!("CARGO_MANIFEST_DIR"), "/../../campaigns");
        for entry in std::fs::read_dir(directory).unwrap() {
            let path = entry.unwrap().path();
            let stem = path.file_stem().unwrap().to_str().unwrap().to_string();
            if stem != "quickstart" {
                assert!(
                    CAMPAIGNS.iter().any(|(name, _)| *name == stem),
                    "{stem} is not in reproduce"
                );
            }
        }
    }

    #[test]
    fn the_shipped_drone_policies_are_the_files_in_models() {
        for (path, bytes) in POLICIES {
            let file = format!("{}/../../campaigns/{path}", env!("CARGO_MANIFEST_DIR"));
            assert_eq!(std::fs::read(&file).unwrap(), bytes, "{path}");
            let (network, config, profile) =
                navfi_rl::drone::agent::load_policy_and_profile(bytes).unwrap();
            assert_eq!(network.parameter_count(), 1_280_025);
            let map = config.settings.map.clone();
            assert!(path.contains(&format!("drone-{map}")), "{path}");
            // Each stores the guard profile `navfi drone convert --seed 2026` makes (what the
            // campaigns, seed 2026, computed before profiles were stored).
            let map = navfi_rl::drone::maps::DroneMap::named(&map).unwrap();
            assert_eq!(
                profile,
                Some(navfi_rl::drone::agent::stored_profile(&network, &map, 2026)),
                "{path}"
            );
        }
    }
}
