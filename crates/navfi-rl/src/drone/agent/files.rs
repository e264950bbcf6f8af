//! Policy files and checkpoints of the drone agent: a network's words with what produced
//! it and its guard profile; a run's online and target networks, moments and snapshot.

use super::{DroneSettings, DroneTrainer, Snapshot, profile, profile_poses};
use crate::drone::maps::DroneMap;
use crate::error::{Error, Result};
use navfi_core::{Format, TrialSeed};
use navfi_nn::Network;
use navfi_nn::PolicyFile;
use navfi_nn::c3f2::C3f2;
use navfi_nn::guard::RangeProfile;
use serde::{Deserialize, Serialize};

/// The network kind policy files of the drone agent name.
pub const NETWORK: &str = "c3f2";
const CHECKPOINT: &str = "c3f2-checkpoint";

/// What a policy file says produced it (its `config` line).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyConfig {
    /// The training settings.
    pub settings: DroneSettings,
    /// The run's seed.
    pub seed: u64,
    /// Iterations trained.
    pub iterations: u64,
    /// The navfi that wrote it.
    pub navfi_version: String,
}

/// The bytes of a policy file of `network` (see [`navfi_nn::policy_file`]), with the range
/// guard's `profile` stored after it if given (version 2).
pub fn policy_bytes(
    network: &C3f2,
    config: &PolicyConfig,
    profile: Option<&RangeProfile>,
) -> Vec<u8> {
    let line = serde_json::to_string(config).expect("settings serialize");
    let file = PolicyFile::of(NETWORK, &line, &network.parameters());
    match profile {
        Some(profile) => file.with_profile(profile),
        None => file,
    }
    .to_bytes()
}

/// [`load_policy`] and the range guard's profile the file stores (`None` for a file without
/// one), from one reading of the file. Errors as [`load_policy`], and on profile buffers that
/// are not two words named `guard.<site>`.
pub fn load_policy_and_profile(bytes: &[u8]) -> Result<(C3f2, PolicyConfig, Option<RangeProfile>)> {
    let file = PolicyFile::from_bytes(bytes)?;
    let (network, config) = network_of(&file)?;
    Ok((network, config, file.profile()?))
}

/// The profile a policy file stores: [`profile`] over [`profile_poses`] (50 steps from each
/// of `map`'s spawns, from `seed`'s `"profile"` point), the way `navfi drone train` makes it.
pub fn stored_profile<N: Network + Clone>(network: &N, map: &DroneMap, seed: u64) -> RangeProfile {
    let world = map.world();
    let poses = profile_poses(
        &world,
        &map.spawns,
        50,
        TrialSeed::derive(seed, "profile", 0),
    );
    profile(network, &world, &poses)
}

/// A C3F2 policy from a policy file's bytes, with what produced it. Errors: not a policy
/// file, corrupt, of another version or shape.
pub fn load_policy(bytes: &[u8]) -> Result<(C3f2, PolicyConfig)> {
    network_of(&PolicyFile::from_bytes(bytes)?)
}

/// The network and config of a read policy file.
fn network_of(file: &PolicyFile) -> Result<(C3f2, PolicyConfig)> {
    let config: PolicyConfig =
        serde_json::from_str(&file.config).map_err(|e| Error::Checkpoint {
            reason: format!("the policy's config line does not parse: {e}"),
        })?;
    let mut network = C3f2::new(
        config.settings.formats(),
        &mut TrialSeed::from_value(0).stream("init"),
    )?;
    file.load_into(NETWORK, &mut network.parameters_mut())?;
    Ok((network, config))
}

impl DroneTrainer {
    /// The bytes of a checkpoint: the online and target networks, the optimizer's moments
    /// (as fp32 words) and the [`Snapshot`] as the config line.
    pub fn checkpoint_bytes(&self) -> Vec<u8> {
        let fp32 = Format::Float(navfi_core::FloatFormat::Fp32);
        let (_, first, second) = self.optimizer.moments();
        let moments: Vec<navfi_core::Buffer> = first
            .iter()
            .enumerate()
            .map(|(k, m)| (format!("adam.first.{k}"), m))
            .chain(
                second
                    .iter()
                    .enumerate()
                    .map(|(k, v)| (format!("adam.second.{k}"), v)),
            )
            .map(|(name, values)| {
                navfi_core::Buffer::from_values(name, fp32, values).expect("moments fit")
            })
            .collect();
        let mut sites = self.online.parameters();
        sites.extend(self.target.parameters());
        sites.extend(moments.iter());
        let line = serde_json::to_string(&self.snapshot()).expect("snapshots serialize");
        PolicyFile::of(CHECKPOINT, &line, &sites).to_bytes()
    }

    /// A run resumed from [`checkpoint_bytes`](Self::checkpoint_bytes).
    pub fn from_checkpoint(bytes: &[u8]) -> Result<Self> {
        let file = PolicyFile::from_bytes(bytes)?;
        if file.network != CHECKPOINT {
            return Err(Error::Checkpoint {
                reason: format!("a {} file, not a drone training checkpoint", file.network),
            });
        }
        let snapshot: Snapshot =
            serde_json::from_str(&file.config).map_err(|e| Error::Checkpoint {
                reason: format!("the snapshot line does not parse: {e}"),
            })?;
        let formats = snapshot.settings.formats();
        let blank = || C3f2::new(formats, &mut TrialSeed::from_value(0).stream("init"));
        let (mut online, mut target) = (blank()?, blank()?);
        let count = online.parameters().len();
        if file.sites.len() < 2 * count {
            return Err(Error::Checkpoint {
                reason: format!("{} sites, fewer than two networks'", file.sites.len()),
            });
        }
        let part = |range: std::ops::Range<usize>| PolicyFile {
            network: NETWORK.into(),
            config: String::new(),
            sites: file.sites[range].to_vec(),
            graph: None,
        };
        part(0..count).load_into(NETWORK, &mut online.parameters_mut())?;
        part(count..2 * count).load_into(NETWORK, &mut target.parameters_mut())?;
        let moments: Vec<Vec<f32>> = file.sites[2 * count..]
            .iter()
            .map(|(_, _, words)| words.iter().map(|&w| f32::from_bits(w)).collect())
            .collect();
        let half = moments.len() / 2;
        let (first, second) = (moments[..half].to_vec(), moments[half..].to_vec());
        Self::restore(snapshot, &online, &target, first, second)
    }
}
