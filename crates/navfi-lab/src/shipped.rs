//! The shipped campaigns (`campaigns/*.toml`, one a figure of the paper) and the policy files
//! they fly, compiled in so that `navfi reproduce` works from anywhere, and the repetitions
//! a quick look gives each kind of campaign.

use crate::campaign::{Campaign, GridAgent, Stage, System};
use crate::error::Result;

/// The shipped campaign files, in figure order (compiled in, so this works from anywhere).
pub const CAMPAIGNS: [(&str, &str); 61] = [
    ("fig4a", include_str!("../../../campaigns/fig4a.toml")),
    ("fig4b", include_str!("../../../campaigns/fig4b.toml")),
    (
        "fig4b-encodings",
        include_str!("../../../campaigns/fig4b-encodings.toml"),
    ),
    ("fig4c", include_str!("../../../campaigns/fig4c.toml")),
    ("fig4d", include_str!("../../../campaigns/fig4d.toml")),
    (
        "fig4d-encodings",
        include_str!("../../../campaigns/fig4d-encodings.toml"),
    ),
    ("fig5a", include_str!("../../../campaigns/fig5a.toml")),
    ("fig5b", include_str!("../../../campaigns/fig5b.toml")),
    ("fig6a", include_str!("../../../campaigns/fig6a.toml")),
    ("fig6b", include_str!("../../../campaigns/fig6b.toml")),
    ("fig6c", include_str!("../../../campaigns/fig6c.toml")),
    ("fig6d", include_str!("../../../campaigns/fig6d.toml")),
    ("fig7a", include_str!("../../../campaigns/fig7a.toml")),
    ("fig7b", include_str!("../../../campaigns/fig7b.toml")),
    ("fig9a", include_str!("../../../campaigns/fig9a.toml")),
    (
        "fig9a-encodings",
        include_str!("../../../campaigns/fig9a-encodings.toml"),
    ),
    ("fig9b", include_str!("../../../campaigns/fig9b.toml")),
    (
        "fig9b-vanleer",
        include_str!("../../../campaigns/fig9b-vanleer.toml"),
    ),
    ("fig9c", include_str!("../../../campaigns/fig9c.toml")),
    ("fig9d", include_str!("../../../campaigns/fig9d.toml")),
    ("fig9e", include_str!("../../../campaigns/fig9e.toml")),
    ("fig10a", include_str!("../../../campaigns/fig10a.toml")),
    ("fig10b", include_str!("../../../campaigns/fig10b.toml")),
    ("fig11", include_str!("../../../campaigns/fig11.toml")),
    ("fig11b", include_str!("../../../campaigns/fig11b.toml")),
    ("fig12a", include_str!("../../../campaigns/fig12a.toml")),
    (
        "fig12a-dqn",
        include_str!("../../../campaigns/fig12a-dqn.toml"),
    ),
    ("fig12b", include_str!("../../../campaigns/fig12b.toml")),
    (
        "fig12a-redundancy",
        include_str!("../../../campaigns/fig12a-redundancy.toml"),
    ),
    (
        "fig12b-redundancy",
        include_str!("../../../campaigns/fig12b-redundancy.toml"),
    ),
    (
        "learner-state",
        include_str!("../../../campaigns/learner-state.toml"),
    ),
    (
        "learner-state-drone",
        include_str!("../../../campaigns/learner-state-drone.toml"),
    ),
    (
        "vulnerability",
        include_str!("../../../campaigns/vulnerability.toml"),
    ),
    (
        "guard-profile",
        include_str!("../../../campaigns/guard-profile.toml"),
    ),
    (
        "robust-gridworld",
        include_str!("../../../campaigns/robust-gridworld.toml"),
    ),
    (
        "robust-gridworld-standard",
        include_str!("../../../campaigns/robust-gridworld-standard.toml"),
    ),
    (
        "robust-gridworld-fc2-code",
        include_str!("../../../campaigns/robust-gridworld-fc2-code.toml"),
    ),
    (
        "robust-gridworld-fc2-code-standard",
        include_str!("../../../campaigns/robust-gridworld-fc2-code-standard.toml"),
    ),
    (
        "robust-gridworld-value-guard",
        include_str!("../../../campaigns/robust-gridworld-value-guard.toml"),
    ),
    (
        "robust-gridworld-value-guard-standard",
        include_str!("../../../campaigns/robust-gridworld-value-guard-standard.toml"),
    ),
    (
        "robust-gridworld-guarded-code",
        include_str!("../../../campaigns/robust-gridworld-guarded-code.toml"),
    ),
    (
        "robust-gridworld-guarded-code-standard",
        include_str!("../../../campaigns/robust-gridworld-guarded-code-standard.toml"),
    ),
    (
        "range-gridworld",
        include_str!("../../../campaigns/range-gridworld.toml"),
    ),
    (
        "robust-gridworld-narrow",
        include_str!("../../../campaigns/robust-gridworld-narrow.toml"),
    ),
    (
        "robust-gridworld-narrow-standard",
        include_str!("../../../campaigns/robust-gridworld-narrow-standard.toml"),
    ),
    (
        "voltage-gridworld",
        include_str!("../../../campaigns/voltage-gridworld.toml"),
    ),
    (
        "voltage-gridworld-standard",
        include_str!("../../../campaigns/voltage-gridworld-standard.toml"),
    ),
    (
        "voltage-gridworld-value-guard",
        include_str!("../../../campaigns/voltage-gridworld-value-guard.toml"),
    ),
    (
        "voltage-gridworld-value-guard-standard",
        include_str!("../../../campaigns/voltage-gridworld-value-guard-standard.toml"),
    ),
    (
        "voltage-gridworld-narrow",
        include_str!("../../../campaigns/voltage-gridworld-narrow.toml"),
    ),
    (
        "voltage-gridworld-narrow-standard",
        include_str!("../../../campaigns/voltage-gridworld-narrow-standard.toml"),
    ),
    (
        "robust-drone",
        include_str!("../../../campaigns/robust-drone.toml"),
    ),
    (
        "robust-drone-value-guard",
        include_str!("../../../campaigns/robust-drone-value-guard.toml"),
    ),
    (
        "voltage-drone-value-guard",
        include_str!("../../../campaigns/voltage-drone-value-guard.toml"),
    ),
    (
        "voltage-drone",
        include_str!("../../../campaigns/voltage-drone.toml"),
    ),
    (
        "steady-tabular-low",
        include_str!("../../../campaigns/steady-tabular-low.toml"),
    ),
    (
        "steady-tabular-middle",
        include_str!("../../../campaigns/steady-tabular-middle.toml"),
    ),
    (
        "steady-tabular-high",
        include_str!("../../../campaigns/steady-tabular-high.toml"),
    ),
    (
        "steady-dqn-low",
        include_str!("../../../campaigns/steady-dqn-low.toml"),
    ),
    (
        "steady-dqn-middle",
        include_str!("../../../campaigns/steady-dqn-middle.toml"),
    ),
    (
        "steady-dqn-high",
        include_str!("../../../campaigns/steady-dqn-high.toml"),
    ),
];

/// The shipped policy files the drone campaigns name (relative to the campaign files), compiled
/// in too.
pub const POLICIES: [(&str, &[u8]); 7] = [
    (
        "../models/drone-long.navfi",
        include_bytes!("../../../models/drone-long.navfi"),
    ),
    (
        "../models/drone-vanleer.navfi",
        include_bytes!("../../../models/drone-vanleer.navfi"),
    ),
    (
        "../models/drone-long-q1.7.8.navfi",
        include_bytes!("../../../models/drone-long-q1.7.8.navfi"),
    ),
    (
        "../models/drone-long-q1.10.5.navfi",
        include_bytes!("../../../models/drone-long-q1.10.5.navfi"),
    ),
    (
        "../models/drone-long-sm1.4.11.navfi",
        include_bytes!("../../../models/drone-long-sm1.4.11.navfi"),
    ),
    (
        "../models/drone-long-ft-q1.0.15.navfi",
        include_bytes!("../../../models/drone-long-ft-q1.0.15.navfi"),
    ),
    (
        "../models/drone-long-robust.navfi",
        include_bytes!("../../../models/drone-long-robust.navfi"),
    ),
];

/// Repetitions per point with --quick.
pub const QUICK_REPETITIONS: u64 = 20;

/// Repetitions per point with --quick for DQN training campaigns, whose trials train a
/// network for 1000 or 2000 episodes (about 3 or 7 s a core).
pub const QUICK_DQN_TRAINING_REPETITIONS: u64 = 2;

/// Repetitions per point with --quick for drone campaigns (a flight of up to 500 steps
/// renders and runs C3F2 at every step: up to about 2 s).
pub const QUICK_DRONE_REPETITIONS: u64 = 4;

/// Repetitions per point with --quick for drone training campaigns, whose trials fine-tune
/// the policy for 2000 iterations before flying (about 25-45 s a core).
pub const QUICK_DRONE_TRAINING_REPETITIONS: u64 = 2;

/// A shipped campaign by its text, its policy files read from [`POLICIES`] (others from
/// disk, relative to the working directory).
pub fn shipped_campaign(name: &str, text: &str) -> Result<Campaign> {
    let file = format!("campaigns/{name}.toml");
    Campaign::parse(text, &file, |path| {
        match POLICIES.iter().find(|(name, _)| *name == path) {
            Some((_, bytes)) => Ok(bytes.to_vec()),
            None => std::fs::read(path).map_err(|e| format!("cannot read {path}: {e}")),
        }
    })
}

/// The repetitions a quick look gives `campaign`: [`QUICK_REPETITIONS`], fewer for
/// campaigns whose trials train a network or fly the drone.
pub fn quick_repetitions(campaign: &Campaign) -> u64 {
    let training = campaign.evaluation.stage == Stage::Training;
    match &campaign.system {
        System::Drone(_) if training => QUICK_DRONE_TRAINING_REPETITIONS,
        System::Drone(_) => QUICK_DRONE_REPETITIONS,
        System::GridWorld(grid) if training && matches!(grid.agent, GridAgent::Dqn(_)) => {
            QUICK_DQN_TRAINING_REPETITIONS
        }
        System::GridWorld(_) | System::Gymnasium(_) => QUICK_REPETITIONS,
    }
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
            if path.extension().is_none_or(|e| e != "toml") {
                continue; // campaigns/README.md
            }
            let stem = path.file_stem().unwrap().to_str().unwrap().to_string();
            if stem.starts_with("gym-") {
                // Stepped from Python (python -m navfi run), so not in reproduce; the Rust
                // half still parses and checks it.
                let campaign = Campaign::load(&path).unwrap();
                assert!(matches!(campaign.system, System::Gymnasium(_)), "{stem}");
                assert_eq!(campaign.name, stem);
            } else if stem != "quickstart" {
                assert!(
                    CAMPAIGNS.iter().any(|(name, _)| *name == stem),
                    "{stem} is not in reproduce"
                );
            }
        }
    }

    #[test]
    fn every_shipped_campaign_reads_back_from_its_stored_json_as_it_was() {
        use crate::campaign::{StoredCampaign, StoredSystem};
        for (name, text) in CAMPAIGNS {
            let campaign = shipped_campaign(name, text).unwrap();
            let json = serde_json::to_string(&campaign).unwrap();
            let stored: StoredCampaign = serde_json::from_str(&json).unwrap();
            assert_eq!(stored.name, campaign.name);
            assert_eq!(
                (stored.seed, stored.repetitions, stored.seeding),
                (campaign.seed, campaign.repetitions, campaign.seeding)
            );
            assert_eq!(stored.evaluation, campaign.evaluation, "{name}");
            let keys: Vec<(&str, &str)> = stored
                .points
                .iter()
                .map(|p| (p.key.as_str(), p.seed_key()))
                .collect();
            let expected: Vec<(&str, &str)> = campaign
                .points
                .iter()
                .map(|p| (p.key.as_str(), p.seed_key.as_str()))
                .collect();
            assert_eq!(keys, expected, "{name}");
            assert_eq!(stored.system.storage(), campaign.system.storage(), "{name}");
            match (&stored.system, &campaign.system) {
                (StoredSystem::GridWorld { map, agent, .. }, System::GridWorld(grid)) => {
                    assert_eq!((map, agent), (&grid.map_name, &grid.agent), "{name}");
                }
                (StoredSystem::Drone(stored), System::Drone(drone)) => {
                    assert_eq!(stored, &drone.stored(), "{name}");
                }
                _ => panic!("{name}: another system read back"),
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
