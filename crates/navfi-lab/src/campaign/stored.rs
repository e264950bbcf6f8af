//! A campaign as a store keeps it (its JSON), read back as a type for reports: everything a
//! [`Campaign`](super::Campaign) has but the drone policy's network, whose checksum stands
//! for it.

use super::{Axes, Evaluation, FineTuning, GridAgent, Repetitions, Seeding};
use navfi_core::Format;
use navfi_rl::drone::agent::{DroneSettings, Trainable};
use serde::Deserialize;

/// A stored campaign. Stores of older navfi versions read too: keys they lack take their
/// defaults.
#[derive(Debug, Clone, Deserialize)]
pub struct StoredCampaign {
    /// The campaign's name.
    pub name: String,
    /// What it reproduces.
    #[serde(default)]
    pub description: String,
    /// The campaign seed.
    pub seed: u64,
    /// The repetitions last asked for (the store may hold more or fewer trials).
    pub repetitions: Repetitions,
    /// How trial seeds derive from the campaign seed (per point in stores made before the
    /// key).
    #[serde(default)]
    pub seeding: Seeding,
    /// The system under test.
    pub system: StoredSystem,
    /// What a trial does.
    pub evaluation: Evaluation,
    /// The points, in campaign order.
    pub points: Vec<StoredPoint>,
}

/// A stored point: its key, the key its seeds derive from, its axes.
#[derive(Debug, Clone, Deserialize)]
pub struct StoredPoint {
    /// The point key.
    pub key: String,
    /// The seed key (the key itself in stores made before mitigations paired points).
    #[serde(default)]
    seed_key: Option<String>,
    /// The axis values.
    pub axes: Axes,
}

impl StoredPoint {
    /// The key trial seeds derive from.
    pub fn seed_key(&self) -> &str {
        self.seed_key.as_deref().unwrap_or(&self.key)
    }
}

/// A stored system: Grid World with its agent, or the drone with its policy's record.
#[derive(Debug, Clone, Deserialize)]
#[serde(try_from = "RawSystem")]
pub enum StoredSystem {
    /// Grid World.
    GridWorld {
        /// The map as given.
        map: String,
        /// The map's text.
        map_text: String,
        /// The agent and its settings.
        agent: GridAgent,
    },
    /// The drone.
    Drone(StoredDrone),
    /// A Gymnasium environment with a user's ONNX policy.
    Gymnasium(super::gymnasium::GymnasiumSettings),
}

/// What a store keeps of a drone campaign's policy.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct StoredDrone {
    /// The map's name (not part of the settings JSON: the system's `map`).
    #[serde(skip)]
    pub map: String,
    /// The policy file as the campaign named it.
    pub policy: String,
    /// FNV-1a 64 of the file.
    pub policy_checksum: String,
    /// The settings it was trained with.
    pub training: DroneSettings,
    /// The seed it was trained with.
    pub policy_seed: u64,
    /// Steps of an evaluation flight before it counts as safe for good.
    pub cap: u32,
    /// Training campaigns: how each trial fine-tunes the policy.
    #[serde(default)]
    pub fine_tuning: Option<FineTuning>,
    /// The policy is an ONNX model (only `training`'s formats apply).
    #[serde(default)]
    pub onnx: bool,
    /// The `policies` axis past `policy` (empty without one).
    #[serde(default)]
    pub compared: Vec<StoredPolicy>,
}

/// A policy file of a stored `policies` axis.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct StoredPolicy {
    /// The file as the campaign named it.
    pub policy: String,
    /// FNV-1a 64 of the file.
    pub policy_checksum: String,
    /// The settings it was trained with.
    pub training: DroneSettings,
    /// The seed it was trained with.
    pub policy_seed: u64,
}

/// The system's JSON as stores write it.
#[derive(Deserialize)]
struct RawSystem {
    env: String,
    map: String,
    #[serde(default)]
    map_text: String,
    agent: String,
    settings: serde_json::Value,
}

impl TryFrom<RawSystem> for StoredSystem {
    type Error = String;

    fn try_from(raw: RawSystem) -> Result<Self, String> {
        let settings = |what: &str| format!("system.settings of a {what}");
        match (raw.env.as_str(), raw.agent.as_str()) {
            ("gridworld", "tabular") => Ok(Self::GridWorld {
                agent: GridAgent::Tabular(
                    serde_json::from_value(raw.settings)
                        .map_err(|e| format!("{}: {e}", settings("tabular agent")))?,
                ),
                map: raw.map,
                map_text: raw.map_text,
            }),
            ("gridworld", "dqn") => Ok(Self::GridWorld {
                agent: GridAgent::Dqn(
                    serde_json::from_value(raw.settings)
                        .map_err(|e| format!("{}: {e}", settings("DQN agent")))?,
                ),
                map: raw.map,
                map_text: raw.map_text,
            }),
            ("gridworld", "onnx") => Ok(Self::GridWorld {
                agent: GridAgent::Imported(
                    serde_json::from_value(raw.settings)
                        .map_err(|e| format!("{}: {e}", settings("user's network")))?,
                ),
                map: raw.map,
                map_text: raw.map_text,
            }),
            ("drone", _) => {
                let mut drone: StoredDrone = serde_json::from_value(raw.settings)
                    .map_err(|e| format!("{}: {e}", settings("drone")))?;
                drone.map = raw.map;
                Ok(Self::Drone(drone))
            }
            ("gymnasium", "onnx") => Ok(Self::Gymnasium(
                serde_json::from_value(raw.settings)
                    .map_err(|e| format!("{}: {e}", settings("Gymnasium system")))?,
            )),
            (env, agent) => Err(format!(
                "system: env `{env}` with agent `{agent}` is no system this navfi knows"
            )),
        }
    }
}

impl StoredSystem {
    /// One line on how the policy is stored and learned (or flown), for reports.
    pub fn storage(&self) -> String {
        match self {
            Self::GridWorld { agent, .. } => agent.storage(),
            Self::Drone(drone) => drone.storage(),
            Self::Gymnasium(gym) => gym.storage(),
        }
    }

    /// The formats the policy's memory stores its words in (weights or table first), each
    /// once.
    pub fn word_formats(&self) -> Vec<Format> {
        let (weights, activations) = match self {
            Self::GridWorld {
                agent: GridAgent::Tabular(s),
                ..
            } => return vec![s.format],
            Self::GridWorld {
                agent: GridAgent::Dqn(s),
                ..
            } => (s.weight_format, s.activation_format),
            Self::GridWorld {
                agent: GridAgent::Imported(s),
                ..
            } => (s.weight_format, s.activation_format),
            Self::Drone(drone) => (
                drone.training.weight_format,
                drone.training.activation_format,
            ),
            Self::Gymnasium(gym) => (gym.weight_format, gym.activation_format),
        };
        let mut formats = vec![weights];
        if activations != weights {
            formats.push(activations);
        }
        formats
    }
}

impl StoredDrone {
    /// One line on the policy, its formats and the trials' flights (and fine-tuning).
    pub fn storage(&self) -> String {
        let training = &self.training;
        if self.onnx {
            return format!(
                "ONNX policy {} (fnv1a64 {}); weights {}, activations {}; evaluation flights of at most {} steps, stopping only on a collision",
                self.policy,
                self.policy_checksum,
                training.weight_format,
                training.activation_format,
                self.cap
            );
        }
        let trial = self.fine_tuning.map_or(String::new(), |f| {
            format!(
                "; each trial fine-tunes fc1 and fc2 (conv1-conv3 frozen) for {} iterations under the point's faults (warm-up {}, greedy probability 1 - e^-2 at iteration {}, capped at {}), then flies",
                f.iterations, f.warmup, f.ramp_end, training.greedy_cap
            )
        });
        let policy = |path: &str, checksum: &str, training: &DroneSettings, seed: u64| {
            format!(
                "C3F2 Double DQN policy {path} (fnv1a64 {checksum}), {} trained on map {} for {} iterations with seed {seed}; weights {}, activations {}",
                match training.trainable {
                    Trainable::All => "every layer",
                    Trainable::Head => "fc1 and fc2",
                },
                training.map,
                training.iterations,
                training.weight_format,
                training.activation_format,
            )
        };
        let mut text = policy(
            &self.policy,
            &self.policy_checksum,
            training,
            self.policy_seed,
        );
        for other in &self.compared {
            text.push_str("; and on every point (the policies axis, keyed @name) ");
            text.push_str(&policy(
                &other.policy,
                &other.policy_checksum,
                &other.training,
                other.policy_seed,
            ));
        }
        format!(
            "{text}; evaluation flights of at most {} steps, stopping only on a collision{trial}",
            self.cap
        )
    }
}
