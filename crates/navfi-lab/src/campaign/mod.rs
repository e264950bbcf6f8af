//! Campaign files (TOML): the system, the fault sweep, the repetitions, the seed.
//!
//! ```toml
//! [campaign]
//! name = "fig4a-transient"          # names the store's campaign and the report
//! seed = 2026                       # every trial's seed derives from it
//! repetitions = 1000                # per point; or target_margin (+ confidence, caps)
//! seeding = "paired"                # optional: every point's repetition r on one seed
//!
//! [system]
//! env = "gridworld"                 # or "drone" (below)
//! map = "middle"                    # a shipped map (low, middle, high) or a path
//! agent = "tabular"
//! episodes = 1000
//! format = "q1.0.7"
//!
//! [evaluation]
//! stage = "training"                # faults during training, or "inference"
//!
//! [[sweep]]                         # each sweep is the product of its axes
//! model = "flip"
//! ber = [0.001, 0.01]
//! episode = [100, 500, 900]         # training transients: the injection episode
//!                                   # (or step = [...]: the injection step)
//! ```
//!
//! DQN agents (`agent = "dqn"`) take `hidden`, `optimizer`, `learning_rate`,
//! `final_learning_rate`, `batch`, `learn_every`, `target_sync`, `tie_tolerance`,
//! `final_tie_tolerance` and `replay_reward_format` over their defaults (`navfi_rl::DqnSettings`). With
//! `mitigation = ["none", "adaptive-exploration"]`, `[evaluation] adaptive = {
//! steady_episodes = 100 }` (and `drop_fraction`, `window`, `alpha`, `permanent_fraction`,
//! `reference_blocks`, `permanent_steady_episodes`, `permanent_reward`)
//! sets adaptive exploration over the paper's values ([`AdaptiveOverrides`]).
//!
//! A Grid World `policy = "model.onnx"` (or a policy file of `navfi import`) is a user's own
//! network, `agent = "onnx"` ([`ImportedAgent`]): evaluated in inference (the default stage
//! then), never trained, so training keys are refused.
//!
//! Drone campaigns (`env = "drone"`) name a trained C3F2 `policy` file instead of training
//! one. In inference they fly it under the faults; with `stage = "training"` and
//! `fine_tune_iterations = N` (optional `warmup`, `ramp_end`) each trial fine-tunes fc1 and
//! fc2 under the faults first. Sites named `guard.<site>` are the range guard's stored
//! profile: a fault site only for patterns that name `guard.`, in guarded inference.
//!
//! Every key is checked: unknown keys, wrong types and values out of range are
//! [`crate::Error::Campaign`]s naming the file, line, column and key.

mod file;
pub mod gymnasium;
mod stored;
mod sweep;
mod system;
#[cfg(test)]
mod tests;

use crate::error::Result;
use file::{CampaignTable, EvaluationTable, File, Source, SweepTable};
use navfi_core::{FaultSpec, Format, ProtectedMemory, Protection, SitePattern};
use navfi_nn::Network;
use navfi_nn::c3f2::C3f2;
use navfi_nn::guard::{GuardComparison, RangeProfile};
use navfi_rl::drone::maps::DroneMap;
use navfi_rl::{DqnPolicy, DqnSettings, EpsilonSchedule, GridMap, TabularSettings};
use serde::ser::SerializeStruct;
use serde::{Deserialize, Serialize, Serializer};
use std::sync::Arc;
use toml::Spanned;

pub use stored::{StoredCampaign, StoredDrone, StoredPoint, StoredSystem};

/// The most trials a campaign may plan (points x repetitions): a runner keeps one entry a
/// trial in memory, and a day of the fastest trials on a large machine is far below it.
pub const MAX_TRIALS: u64 = 20_000_000;

/// The most points a campaign may have (all its sweeps' axes multiplied, under its
/// policies and mitigations): a sweep that would make more is refused before its points
/// are made.
pub const MAX_POINTS: usize = 100_000;

/// A parsed, checked campaign.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Campaign {
    /// The campaign's name.
    pub name: String,
    /// What it reproduces, for the report.
    pub description: String,
    /// The campaign seed.
    pub seed: u64,
    /// How many repetitions each point gets.
    pub repetitions: Repetitions,
    /// How trial seeds derive from the campaign seed (left out of the stored campaign, and
    /// so of its digest, when per point: stores made before the key read the same).
    #[serde(skip_serializing_if = "Seeding::is_per_point")]
    pub seeding: Seeding,
    /// The system under test.
    pub system: System,
    /// What a trial does and records.
    pub evaluation: Evaluation,
    /// The points, in file order, without repeats.
    pub points: Vec<Point>,
}

/// How a campaign's trial seeds derive from its seed (`[campaign] seeding`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Seeding {
    /// Each point its own seeds (from its seed key, the fault's text; mitigations of one
    /// fault share them): the seeding of every campaign made before the key.
    #[default]
    PerPoint,
    /// Repetition r of every point on one seed, the fault-free point's (common random
    /// numbers): the points become paired, every difference between them tighter, and a
    /// Grid World DQN training point whose fault comes at episode E shares its first E
    /// episodes with the fault-free run, which a campaign then runs once a repetition and
    /// forks (same records as running each trial whole).
    Paired,
}

impl Seeding {
    /// The key's values, as the file writes them.
    pub const NAMES: [&'static str; 2] = ["per-point", "paired"];

    /// Whether this is the default, [`Seeding::PerPoint`].
    pub fn is_per_point(&self) -> bool {
        *self == Self::PerPoint
    }
}

/// Repetitions per point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Repetitions {
    /// Exactly this many.
    Fixed(u64),
    /// Until the success rate's Wilson interval half-width is at most `margin` at
    /// `confidence`, from `min` repetitions in steps that double, and never past `max`.
    TargetMargin {
        /// The half-width wanted.
        margin: f64,
        /// The confidence level, e.g. 0.95.
        confidence: f64,
        /// Repetitions before the first check.
        min: u64,
        /// The cap.
        max: u64,
    },
}

impl Repetitions {
    /// The most repetitions a point gets: the fixed count, or the target-margin cap.
    pub const fn per_point(&self) -> u64 {
        match self {
            Self::Fixed(n) => *n,
            Self::TargetMargin { max, .. } => *max,
        }
    }
}

impl std::fmt::Display for Repetitions {
    /// `N repetitions a point`, or the target-margin rule in words.
    fn fmt(&self, out: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Fixed(n) => write!(out, "{n} repetitions a point"),
            Self::TargetMargin {
                margin,
                confidence,
                min,
                max,
            } => write!(
                out,
                "from {min} repetitions a point, doubling until the success rate's {confidence} interval is within +-{margin}, at most {max}"
            ),
        }
    }
}

/// The system under test: an environment with its agent. Serialized as stores have always
/// kept it (`env`, `map`, `map_text`, `agent`, then the agent's `settings`), so digests stay.
#[derive(Debug, Clone, PartialEq)]
pub enum System {
    /// Grid World with a tabular or DQN agent, trained by the trials (or once, for
    /// inference).
    GridWorld(GridWorldSystem),
    /// The drone in a 3D map, flying (and in training campaigns fine-tuning) a trained C3F2
    /// policy file.
    Drone(DroneSystem),
    /// A Gymnasium environment with a user's ONNX policy, evaluated in inference; its
    /// trials are stepped from Python (`python -m navfi run`).
    Gymnasium(gymnasium::GymnasiumSystem),
}

/// A Grid World campaign's map and agent.
#[derive(Debug, Clone, PartialEq)]
pub struct GridWorldSystem {
    /// The map as given (a shipped name or a path).
    pub map_name: String,
    /// The map's text, read when the campaign was loaded (so a store is self-contained).
    pub map_text: String,
    /// The map, parsed from that text.
    pub map: GridMap,
    /// The agent and its settings.
    pub agent: GridAgent,
}

/// A Grid World agent with its settings; serialized as its settings alone (what stores keep).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum GridAgent {
    /// Tabular Q-learning.
    Tabular(TabularSettings),
    /// DQN.
    Dqn(DqnSettings),
    /// A user's own network (an ONNX model or an imported policy file), evaluated only.
    Imported(ImportedAgent),
}

/// A Grid World campaign's own network (`policy = "model.onnx"` or an imported policy file,
/// `agent = "onnx"`): evaluated in inference, never trained. Its 4 outputs are the Q-values
/// of up, down, left, right; the state is fed as `input` says
/// ([`navfi_rl::gridworld::imported`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImportedAgent {
    /// The model or policy file as the campaign names it.
    pub policy: String,
    /// FNV-1a 64 of the file: a store refuses a campaign whose model changed.
    pub policy_checksum: String,
    /// Format of the weights and biases (a policy file's own).
    pub weight_format: Format,
    /// Format of the input and node outputs.
    pub activation_format: Format,
    /// How the state is fed.
    pub input: navfi_rl::GridInput,
    /// Steps of an evaluation rollout (default 2 x cells).
    pub caps: navfi_rl::StepCaps,
    /// The file's bytes (not stored: the checksum stands for them).
    #[serde(skip)]
    pub bytes: ModelBytes,
}

/// A model file's bytes, shared by the campaign's copies; `Debug` gives only their count.
#[derive(Clone, Default, PartialEq)]
pub struct ModelBytes(pub Arc<Vec<u8>>);

impl std::fmt::Debug for ModelBytes {
    fn fmt(&self, out: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(out, "<{} bytes>", self.0.len())
    }
}

impl ImportedAgent {
    /// The network in the agent's formats (a policy file: its own, which are the agent's).
    pub fn network(&self) -> navfi_nn::Result<navfi_nn::OnnxNetwork> {
        navfi_nn::onnx::imported::ImportedModel::read(&self.bytes.0, self.formats())
            .map(|m| m.network)
    }

    /// The formats of its buffers.
    pub fn formats(&self) -> navfi_nn::Formats {
        navfi_nn::Formats {
            weights: self.weight_format,
            activations: self.activation_format,
        }
    }

    /// The network as a policy of `world`, with the profile its file stores (if any).
    pub fn policy(
        &self,
        world: &navfi_rl::GridWorld,
    ) -> navfi_rl::Result<(navfi_rl::ImportedGridPolicy, Option<RangeProfile>)> {
        let model = navfi_nn::onnx::imported::ImportedModel::read(&self.bytes.0, self.formats())?;
        Ok((
            navfi_rl::ImportedGridPolicy::new(model.network, world)?,
            model.profile,
        ))
    }
}

/// A drone campaign's map and policy: a trained C3F2 file (loaded once, its checksum and
/// training settings in the digest) and the evaluation flights' step cap.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DroneSystem {
    /// The map (its name is the system's `map`).
    #[serde(skip)]
    pub map: DroneMap,
    /// The policy file as the campaign names it.
    pub policy: String,
    /// FNV-1a 64 of the file: a store refuses a campaign whose policy changed.
    pub policy_checksum: String,
    /// The settings the policy was trained with (its formats among them).
    pub training: navfi_rl::drone::agent::DroneSettings,
    /// The seed it was trained with.
    pub policy_seed: u64,
    /// Steps of an evaluation flight before it counts as safe for good.
    pub cap: u32,
    /// Training-stage campaigns: how each trial fine-tunes the policy (under the point's
    /// faults) before its flights. `None` for inference campaigns, and then not serialized,
    /// so their digests are what they were before training campaigns existed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fine_tuning: Option<FineTuning>,
    /// The policy is a user's ONNX model (flown in `training`'s formats, which are the
    /// campaign's `format` and `activation_format`; its other training settings do not
    /// apply). Left out of the JSON when false, so C3F2 campaigns' digests are as before.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub onnx: bool,
    /// The policy's network, read from the file (checked whole, its profile too).
    #[serde(skip)]
    pub network: DroneNetwork,
    /// The guard profile the file stores, if it stores one.
    #[serde(skip)]
    pub stored_profile: Option<Arc<RangeProfile>>,
    /// The `policies` axis past its first file (the one above): every point also runs on
    /// each, keyed `fault@name` (see [`DroneSystem::policy_name`]) and paired on seeds.
    /// Empty without the axis, and then not serialized, so digests stay what they were.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub compared: Vec<ComparedPolicy>,
}

/// One more policy file of a drone campaign's `policies` axis, read and checked whole.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ComparedPolicy {
    /// The policy file as the campaign names it.
    pub policy: String,
    /// FNV-1a 64 of the file.
    pub policy_checksum: String,
    /// The settings it was trained with (its formats among them).
    pub training: navfi_rl::drone::agent::DroneSettings,
    /// The seed it was trained with.
    pub policy_seed: u64,
    /// Its network.
    #[serde(skip)]
    pub network: DroneNetwork,
    /// The guard profile the file stores, if it stores one.
    #[serde(skip)]
    pub stored_profile: Option<Arc<RangeProfile>>,
}

/// The network a drone campaign flies: navfi's C3F2 from a policy file, or a user's ONNX
/// model of the same observation and actions.
#[derive(Debug, Clone, PartialEq)]
pub enum DroneNetwork {
    /// A C3F2 policy file's network.
    C3f2(Arc<C3f2>),
    /// An imported ONNX model.
    Onnx(Arc<navfi_nn::OnnxNetwork>),
}

impl DroneNetwork {
    /// The network, as the `Network` contract.
    pub fn as_network(&self) -> &dyn Network {
        match self {
            Self::C3f2(network) => network.as_ref(),
            Self::Onnx(network) => network.as_ref(),
        }
    }
}

/// How a drone training trial fine-tunes the campaign's policy: fc1 and fc2 learn online,
/// conv1-conv3 frozen, with the policy's own training settings otherwise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FineTuning {
    /// Iterations (environment steps) of the fine-tuning.
    pub iterations: u64,
    /// Iterations of random actions before learning starts.
    pub warmup: u64,
    /// The iteration by which the greedy probability reaches 1 - e^-2 (then capped).
    pub ramp_end: u64,
    /// The replay's feature format where faults reach it (`None`: fp32); see
    /// `navfi_rl::drone::agent::DroneSettings::replay_state_format`. Left out of stored
    /// campaigns when `None`, so older digests stand.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub replay_state_format: Option<Format>,
    /// The replay's reward format where faults reach it (`None`: fp32).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub replay_reward_format: Option<Format>,
    /// Robust learning (RandBET) in every trial's fine-tuning (`[system] robust`); `None`:
    /// as the policy file was trained (a robust policy's own setting carries over). Left
    /// out of stored campaigns when `None`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robust: Option<navfi_rl::learner::RobustTraining>,
}

impl FineTuning {
    /// The replay's formats where a campaign names them, for reports: `""` when it names
    /// none (fp32 features and rewards), else `; replay features in F, rewards in G`.
    pub fn replay_storage(&self) -> String {
        if self.replay_state_format.is_none() && self.replay_reward_format.is_none() {
            return String::new();
        }
        let fp32 = Format::Float(navfi_core::FloatFormat::Fp32);
        format!(
            "; replay features in {}, rewards in {}",
            self.replay_state_format.unwrap_or(fp32),
            self.replay_reward_format.unwrap_or(fp32)
        )
    }
}

impl DroneSystem {
    /// What a store keeps of this system (all but the network).
    pub fn stored(&self) -> StoredDrone {
        StoredDrone {
            map: self.map.name.to_string(),
            policy: self.policy.clone(),
            policy_checksum: self.policy_checksum.clone(),
            training: self.training.clone(),
            policy_seed: self.policy_seed,
            cap: self.cap,
            fine_tuning: self.fine_tuning,
            onnx: self.onnx,
            compared: self
                .compared
                .iter()
                .map(|c| stored::StoredPolicy {
                    policy: c.policy.clone(),
                    policy_checksum: c.policy_checksum.clone(),
                    training: c.training.clone(),
                    policy_seed: c.policy_seed,
                })
                .collect(),
        }
    }

    /// Policies the campaign flies: the system's, then the `policies` axis' others.
    pub fn policy_count(&self) -> usize {
        1 + self.compared.len()
    }

    /// The network of policy `index` (0: the system's; see [`Point::policy`]). Panics past
    /// [`policy_count`](Self::policy_count).
    pub fn network_of(&self, index: usize) -> &DroneNetwork {
        match index {
            0 => &self.network,
            k => &self.compared[k - 1].network,
        }
    }

    /// The guard profile policy `index`'s file stores, if any.
    pub fn stored_profile_of(&self, index: usize) -> Option<&Arc<RangeProfile>> {
        match index {
            0 => self.stored_profile.as_ref(),
            k => self.compared[k - 1].stored_profile.as_ref(),
        }
    }

    /// The settings policy `index` was trained with.
    pub fn training_of(&self, index: usize) -> &navfi_rl::drone::agent::DroneSettings {
        match index {
            0 => &self.training,
            k => &self.compared[k - 1].training,
        }
    }

    /// The name points of policy `index` are keyed by (`fault@name`): its file's stem.
    pub fn policy_name(&self, index: usize) -> String {
        let path = match index {
            0 => &self.policy,
            k => &self.compared[k - 1].policy,
        };
        std::path::Path::new(path)
            .file_stem()
            .map_or(path.clone(), |stem| stem.to_string_lossy().into_owned())
    }

    /// The settings a training trial of policy `index` fine-tunes with (`None` for
    /// inference campaigns).
    pub fn fine_tuning_settings(
        &self,
        index: usize,
    ) -> Option<navfi_rl::drone::agent::DroneSettings> {
        self.fine_tuning
            .map(|f| navfi_rl::drone::agent::DroneSettings {
                iterations: f.iterations,
                warmup: f.warmup,
                ramp_end: f.ramp_end,
                replay_state_format: f.replay_state_format,
                replay_reward_format: f.replay_reward_format,
                trainable: navfi_rl::drone::agent::Trainable::Head,
                robust: f.robust.or(self.training_of(index).robust),
                ..self.training_of(index).clone()
            })
    }
}

impl GridAgent {
    /// Adaptive exploration's settings for this agent: `overrides` (a campaign's
    /// `[evaluation] adaptive`) over the paper's defaults for it (alpha 0.8 tabular, 0.4 NN).
    pub fn adaptive_settings(&self, overrides: &AdaptiveOverrides) -> navfi_rl::AdaptiveSettings {
        overrides.over(match self {
            Self::Tabular(_) => navfi_rl::AdaptiveSettings::default(),
            Self::Dqn(_) | Self::Imported(_) => navfi_rl::AdaptiveSettings::neural(),
        })
    }

    /// `tabular`, `dqn` or `onnx`, as campaign files name it.
    pub const fn name(&self) -> &'static str {
        match self {
            Self::Tabular(_) => "tabular",
            Self::Dqn(_) => "dqn",
            Self::Imported(_) => "onnx",
        }
    }

    /// Whether the agent learns (a user's own network is only evaluated).
    pub const fn learns(&self) -> bool {
        !matches!(self, Self::Imported(_))
    }

    /// The agent with its policy in `format` (the Q-table's, or the DQN's weights'); itself
    /// where `format` is `None`.
    pub fn with_format(&self, format: Option<Format>) -> Self {
        let mut agent = self.clone();
        match (&mut agent, format) {
            (Self::Tabular(s), Some(format)) => s.format = format,
            (Self::Dqn(s), Some(format)) => s.weight_format = format,
            (Self::Imported(s), Some(format)) => s.weight_format = format,
            (_, None) => {}
        }
        agent
    }

    /// Training episodes (before any extra ones; 0 for a network that does not learn).
    pub fn episodes(&self) -> u32 {
        match self {
            Self::Tabular(s) => s.episodes,
            Self::Dqn(s) => s.episodes,
            Self::Imported(_) => 0,
        }
    }

    /// The exploration schedule (a network that does not learn: the default, unused).
    pub fn epsilon(&self) -> EpsilonSchedule {
        match self {
            Self::Tabular(s) => s.epsilon,
            Self::Dqn(s) => s.epsilon,
            Self::Imported(_) => EpsilonSchedule::default(),
        }
    }

    /// Step caps of a training episode and of an evaluation rollout on `world`.
    pub fn caps(&self, world: &navfi_rl::GridWorld) -> (u32, u32) {
        match self {
            Self::Tabular(s) => (s.train_cap(world), s.eval_cap(world)),
            Self::Dqn(s) => (s.train_cap(world), s.eval_cap(world)),
            Self::Imported(s) => (s.caps.train(world), s.caps.eval(world)),
        }
    }

    /// Learning rate (tabular alpha; DQN Adam's initial step size) and discount (`None` for
    /// a network that does not learn).
    pub fn learning_rate_and_discount(&self) -> Option<(f32, f32)> {
        match self {
            Self::Tabular(s) => Some((s.learning_rate, s.discount)),
            Self::Dqn(s) => Some((s.learning_rate, s.discount)),
            Self::Imported(_) => None,
        }
    }

    /// One line on how the policy is stored and learned.
    pub fn storage(&self) -> String {
        match self {
            Self::Tabular(s) => format!("table {}, {} rounding", s.format, s.rounding.name()),
            Self::Dqn(s) => format!(
                "DQN: one-hot state, {} hidden ReLU, 4 outputs; weights {} (stochastic rounding), \
                 activations {}; {} step size {} ({} at the last episode, falling after \
                 exploration settles); batch {}, replay {}, a learning step every {} steps, \
                 target sync every {}; ties within {} (at the start rate) to {} (at the steady \
                 rate) explored at random{}",
                s.hidden,
                s.weight_format,
                s.activation_format,
                s.optimizer.name(),
                s.learning_rate,
                s.final_learning_rate,
                s.batch,
                match s.replay_reward_format {
                    Some(format) => format!("{} (rewards in {format})", s.replay_capacity),
                    None => s.replay_capacity.to_string(),
                },
                s.learn_every,
                s.target_sync,
                s.tie_tolerance,
                s.final_tie_tolerance,
                match s.robust {
                    Some(r) => format!(
                        "; robust learning: every learning pass on the weights with fresh flips \
                         at BER {}{}",
                        r.ber,
                        r.clip
                            .map_or_else(String::new, |c| format!(", weights clipped to +-{c}"))
                    ),
                    None => String::new(),
                }
            ),
            Self::Imported(s) => format!(
                "a user's network {} (fnv1a64 {}), the state fed {}, 4 outputs as the Q-values \
                 of up, down, left, right; weights {}, activations {}; evaluated, not trained",
                s.policy,
                s.policy_checksum,
                match s.input {
                    navfi_rl::GridInput::OneHot => "one-hot (one input a cell)",
                    navfi_rl::GridInput::Coordinates => "as (row, col)",
                },
                s.weight_format,
                s.activation_format
            ),
        }
    }
}

impl System {
    /// `gridworld` or `drone`, as campaign files name it.
    pub const fn env_name(&self) -> &'static str {
        match self {
            Self::GridWorld(_) => "gridworld",
            Self::Drone(_) => "drone",
            Self::Gymnasium(_) => "gymnasium",
        }
    }

    /// The agent as campaign files name it: `tabular`, `dqn` or `c3f2`.
    pub const fn agent_name(&self) -> &'static str {
        match self {
            Self::GridWorld(grid) => grid.agent.name(),
            Self::Drone(_) => "c3f2",
            Self::Gymnasium(_) => "onnx",
        }
    }

    /// The map: as given for Grid World (a shipped name or a path), the map's name for the
    /// drone.
    pub fn map_name(&self) -> &str {
        match self {
            Self::GridWorld(grid) => &grid.map_name,
            Self::Drone(drone) => drone.map.name,
            Self::Gymnasium(gym) => &gym.settings.id,
        }
    }

    /// The fault sites of the system's policy with their formats, in injection order, as
    /// the policy itself names them (the Q-table; the DQN's or C3F2's buffers); a drone's
    /// `policies` axis adds its other policies' formats of the same sites.
    pub fn sites(&self) -> Vec<(String, Format)> {
        match self {
            Self::GridWorld(GridWorldSystem {
                agent: GridAgent::Tabular(s),
                ..
            }) => vec![(navfi_rl::QTABLE_SITE.to_string(), s.format)],
            Self::GridWorld(GridWorldSystem {
                agent: GridAgent::Dqn(s),
                ..
            }) => DqnPolicy::site_formats(s).expect("settings checked when parsed"),
            Self::GridWorld(GridWorldSystem {
                agent: GridAgent::Imported(s),
                ..
            }) => s
                .network()
                .expect("the model was checked when parsed")
                .site_formats(),
            // Every policy of a `policies` axis: the same sites, perhaps in other formats.
            Self::Drone(drone) => {
                let mut sites: Vec<(String, Format)> = Vec::new();
                for k in 0..drone.policy_count() {
                    for site in drone.network_of(k).as_network().site_formats() {
                        if !sites.contains(&site) {
                            sites.push(site);
                        }
                    }
                }
                sites
            }
            Self::Gymnasium(gym) => gym.network.site_formats(),
        }
    }

    /// The policy's fault sites (those of [`sites`](Self::sites)) with their formats and
    /// lengths in words, without training anything: what an exact `count` is checked
    /// against when the campaign is parsed. One list a policy (a drone's `policies` axis
    /// has several; every other system one).
    pub fn site_words(&self) -> Vec<Vec<(String, Format, usize)>> {
        match self {
            Self::GridWorld(GridWorldSystem {
                agent: GridAgent::Tabular(s),
                map,
                ..
            }) => vec![vec![(
                navfi_rl::QTABLE_SITE.to_string(),
                s.format,
                map.len() * navfi_rl::gridworld::ACTIONS,
            )]],
            Self::GridWorld(GridWorldSystem {
                agent: GridAgent::Dqn(s),
                map,
                ..
            }) => {
                let shape = navfi_nn::Shape {
                    inputs: map.len(),
                    hidden: vec![s.hidden],
                    outputs: navfi_rl::gridworld::ACTIONS,
                };
                let words: std::collections::HashMap<String, usize> =
                    shape.site_words().into_iter().collect();
                vec![
                    self.sites()
                        .into_iter()
                        .filter_map(|(name, format)| {
                            words.get(&name).map(|&n| (name.clone(), format, n))
                        })
                        .collect(),
                ]
            }
            Self::GridWorld(GridWorldSystem {
                agent: GridAgent::Imported(s),
                ..
            }) => {
                let network = s.network().expect("the model was checked when parsed");
                vec![words_of(&network.sites())]
            }
            Self::Drone(drone) => (0..drone.policy_count())
                .map(|k| words_of(&drone.network_of(k).as_network().sites()))
                .collect(),
            Self::Gymnasium(gym) => vec![words_of(&gym.network.sites())],
        }
    }

    /// The learner's own memory that `stage`'s faults may strike beside the policy's sites,
    /// reached only by patterns that name it, in training: a DQN's target network
    /// (`target.*`), exploration rate (`epsilon`), replay memory (`replay.*`) and optimizer
    /// moments (`adam.*`); the drone fine-tuning's, the same (every policy of a `policies`
    /// axis: the same names). None in inference.
    pub fn learner_sites(&self, stage: Stage) -> Vec<(String, Format)> {
        match (self, stage) {
            (
                Self::GridWorld(GridWorldSystem {
                    agent: GridAgent::Dqn(s),
                    ..
                }),
                Stage::Training,
            ) => DqnPolicy::learner_site_formats(s).expect("settings checked when parsed"),
            (Self::Drone(drone), Stage::Training) => {
                let mut sites: Vec<(String, Format)> = Vec::new();
                for k in 0..drone.policy_count() {
                    let Some(settings) = drone.fine_tuning_settings(k) else {
                        continue;
                    };
                    let formats = navfi_rl::drone::agent::learner_site_formats(&settings)
                        .expect("settings checked when parsed");
                    for site in formats {
                        if !sites.contains(&site) {
                            sites.push(site);
                        }
                    }
                }
                sites
            }
            _ => Vec::new(),
        }
    }

    /// One line on how the policy is stored and learned (or flown), for plans and reports.
    pub fn storage(&self) -> String {
        match self {
            Self::GridWorld(grid) => grid.agent.storage(),
            Self::Drone(drone) => drone.stored().storage(),
            Self::Gymnasium(gym) => gym.settings.storage(),
        }
    }
}

impl Serialize for System {
    fn serialize<S: Serializer>(&self, serializer: S) -> std::result::Result<S::Ok, S::Error> {
        let mut out = serializer.serialize_struct("System", 5)?;
        out.serialize_field("env", self.env_name())?;
        out.serialize_field("map", self.map_name())?;
        match self {
            Self::GridWorld(grid) => {
                out.serialize_field("map_text", &grid.map_text)?;
                out.serialize_field("agent", grid.agent.name())?;
                out.serialize_field("settings", &grid.agent)?;
            }
            Self::Drone(drone) => {
                out.serialize_field("map_text", "")?;
                out.serialize_field("agent", "c3f2")?;
                out.serialize_field("settings", drone)?;
            }
            Self::Gymnasium(gym) => {
                out.serialize_field("map_text", "")?;
                out.serialize_field("agent", "onnx")?;
                out.serialize_field("settings", &gym.settings)?;
            }
        }
        out.end()
    }
}

/// What one trial does.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// Where the faults strike.
    pub stage: Stage,
    /// Training episodes after the first `system.episodes` (Fig. 6b: success after 1000 more
    /// episodes under stuck-at faults); success is recorded at both ends.
    pub extra_episodes: u32,
    /// Greedy rollouts per inference trial.
    pub rollouts: u32,
    /// Record the cumulative reward of every training episode (Fig. 5a).
    pub reward_curve: bool,
    /// Record the stored policy's bit statistics and value histogram (Fig. 4b).
    pub bit_statistics: bool,
    /// The mitigation axis: every point is run under each, on identical seeds (stores made
    /// before mitigations existed have none, read as `[none]`).
    #[serde(default = "no_mitigations")]
    pub mitigations: Vec<Mitigation>,
    /// The campaign's settings of adaptive exploration (`[evaluation] adaptive = {...}`),
    /// over the paper's defaults for the agent; empty in stores made before they could be
    /// set, and left out of the stored campaign when empty.
    #[serde(default, skip_serializing_if = "AdaptiveOverrides::is_empty")]
    pub adaptive: AdaptiveOverrides,
    /// Compare every trial with its golden run (the fault-free twin: the same inference,
    /// or the same training, without faults) and record its outcome class and divergence
    /// ([`crate::record::GoldenComparison`]); a training trial then costs two trainings.
    /// Left out of the stored campaign when off, so older stores' digests stand.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub golden: bool,
    /// Grid World inference (a tabular or DQN agent): how many fault-free policies the
    /// repetitions evaluate, 1 to [`MAX_TRAINED_POLICIES`]: repetition r evaluates the one
    /// trained from the campaign seed's `"policy"` point number `r mod N`, so a point's
    /// interval covers training seeds as well as faults. 1 (the default, and every store
    /// made before the key): the one policy of number 0, as before; left out of the stored
    /// campaign then, so older digests stand.
    #[serde(default = "one_policy", skip_serializing_if = "is_one_policy")]
    pub trained_policies: u32,
    /// The sites a redundancy-code mitigation (secded, parity, tmr) covers, as a site
    /// pattern (`fc2.weights`): the policy's other sites are plain memory, struck as the
    /// `none` arm's are. `None` (the default, and every store made before the key): the code
    /// covers every site; left out of the stored campaign then, so older digests stand.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub code_sites: Option<String>,
    /// Which bits of a fixed-point value the range guard and clip compare with their bounds
    /// (`[evaluation] guard_compares`): the sign and integer bits (the paper's, the default,
    /// and every store made before the key; left out of the stored campaign then) or the
    /// whole value.
    #[serde(default, skip_serializing_if = "GuardComparison::is_integer_bits")]
    pub guard_compares: GuardComparison,
}

/// The most policies `[evaluation] trained_policies` may train (each is a whole training).
pub const MAX_TRAINED_POLICIES: u32 = 1000;

fn one_policy() -> u32 {
    1
}

fn is_one_policy(n: &u32) -> bool {
    *n == 1
}

/// Settings of adaptive exploration a campaign gives, each over the agent's default (the
/// paper's: x = 25%, y = 50, alpha 0.8 tabular and 0.4 DQN, T = 100;
/// [`navfi_rl::AdaptiveSettings`]). Campaign files set them as `[evaluation] adaptive = {
/// steady_episodes = 105 }`; the measured T belongs in `steady_episodes`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaptiveOverrides {
    /// x: the reward drop, as a fraction of the maximum reward, that signals a transient.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drop_fraction: Option<f64>,
    /// y: the block of consecutive episodes a drop is measured over.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window: Option<u32>,
    /// alpha: the adjustment coefficient.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha: Option<f64>,
    /// T: episodes fault-free training takes to reach steady exploitation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub steady_episodes: Option<u32>,
    /// The fraction of the maximum reward below which, in the steady state, a permanent
    /// fault is assumed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub permanent_fraction: Option<f64>,
    /// The blocks a drop is measured from (0: every block since the last detection; 1: the
    /// block before); see `navfi_rl::AdaptiveSettings::reference_blocks`. A parsed campaign
    /// with adaptive exploration always carries it (its digest then says the reading);
    /// `None` is a campaign stored before the key existed, which ran with 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_blocks: Option<u32>,
    /// T of the permanent test alone (the shipped campaigns give the slowest of the 200
    /// fault-free seeds that measured T); left out, `steady_episodes`. See
    /// `navfi_rl::AdaptiveSettings::permanent_steady_episodes`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub permanent_steady_episodes: Option<u32>,
    /// The reward the permanent test averages, `"training"` (left out: the training
    /// episodes') or `"greedy"` (the greedy policy's rollout after each episode; the
    /// shipped campaigns'). See `navfi_rl::PermanentReward`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub permanent_reward: Option<navfi_rl::PermanentReward>,
}

impl AdaptiveOverrides {
    /// No setting given.
    pub fn is_empty(&self) -> bool {
        *self == Self::default()
    }

    /// `base` with the given settings in place of its own.
    pub fn over(&self, base: navfi_rl::AdaptiveSettings) -> navfi_rl::AdaptiveSettings {
        navfi_rl::AdaptiveSettings {
            drop_fraction: self.drop_fraction.unwrap_or(base.drop_fraction),
            window: self.window.unwrap_or(base.window),
            alpha: self.alpha.unwrap_or(base.alpha),
            steady_episodes: self.steady_episodes.unwrap_or(base.steady_episodes),
            permanent_fraction: self.permanent_fraction.unwrap_or(base.permanent_fraction),
            reference_blocks: self.reference_blocks.unwrap_or(1),
            permanent_steady_episodes: self
                .permanent_steady_episodes
                .or(base.permanent_steady_episodes),
            permanent_reward: self.permanent_reward.unwrap_or(base.permanent_reward),
            ..base
        }
    }

    /// A reason for the first setting out of range, naming it.
    fn invalid(&self) -> Option<String> {
        for (name, value) in [
            ("drop_fraction", self.drop_fraction),
            ("alpha", self.alpha),
            ("permanent_fraction", self.permanent_fraction),
        ] {
            if let Some(v) = value
                && !(v.is_finite() && v > 0.0 && v <= 1.0)
            {
                return Some(format!("{name} = {v} must be in (0, 1]"));
            }
        }
        for (name, value) in [
            ("window", self.window),
            ("steady_episodes", self.steady_episodes),
            ("permanent_steady_episodes", self.permanent_steady_episodes),
        ] {
            if value == Some(0) {
                return Some(format!("{name} must be at least 1"));
            }
        }
        None
    }
}

/// A fault mitigation a campaign can switch on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mitigation {
    /// None: the baseline.
    None,
    /// Adaptive exploration-rate adjustment in training (the paper's Sec. 5.1): its values
    /// (x = 25%, y = 50, alpha = 0.8 tabular and 0.4 DQN, T = 100) under the campaign's
    /// `adaptive` table ([`GridAgent::adaptive_settings`]).
    AdaptiveExploration,
    /// Range-based anomaly detection in inference (the paper's Sec. 5.2): flagged values are
    /// read as zero.
    RangeGuard,
    /// The Ranger-style baseline: flagged values are read as the nearest bound.
    RangeClip,
    /// Every site in a SEC-DED (72, 64) coded memory, its check bits struck too (not in the
    /// paper: a redundancy baseline for the range guard; see `navfi_core::ProtectedMemory`).
    Secded,
    /// Every word with an even-parity bit; a detected word reads as zero.
    Parity,
    /// Every word in three copies, voted bit by bit.
    Tmr,
    /// The range guard (flagged values read as zero) over a memory under SEC-DED: the code
    /// corrects single errors of a group, the guard catches what gets past it.
    #[serde(rename = "range-guard+secded")]
    RangeGuardSecded,
    /// The range guard over a memory under even parity.
    #[serde(rename = "range-guard+parity")]
    RangeGuardParity,
    /// The range guard over a memory in three copies.
    #[serde(rename = "range-guard+tmr")]
    RangeGuardTmr,
}

impl Mitigation {
    /// The name in campaign files and point keys.
    pub const fn name(&self) -> &'static str {
        match self {
            Self::None => "none",
            Self::AdaptiveExploration => "adaptive-exploration",
            Self::RangeGuard => "range-guard",
            Self::RangeClip => "range-clip",
            Self::Secded => "secded",
            Self::Parity => "parity",
            Self::Tmr => "tmr",
            Self::RangeGuardSecded => "range-guard+secded",
            Self::RangeGuardParity => "range-guard+parity",
            Self::RangeGuardTmr => "range-guard+tmr",
        }
    }

    /// The redundancy code this mitigation puts the policy's memory under, if it is one.
    pub const fn code(&self) -> Option<Protection> {
        match self {
            Self::Secded | Self::RangeGuardSecded => Some(Protection::Secded),
            Self::Parity | Self::RangeGuardParity => Some(Protection::Parity),
            Self::Tmr | Self::RangeGuardTmr => Some(Protection::Tmr),
            Self::None | Self::AdaptiveExploration | Self::RangeGuard | Self::RangeClip => None,
        }
    }

    /// Whether it is the range guard or its clip (what `[evaluation] guard_compares` and a
    /// fault on the guard's profile need).
    pub const fn is_range_guard(&self) -> bool {
        matches!(
            self,
            Self::RangeGuard
                | Self::RangeClip
                | Self::RangeGuardSecded
                | Self::RangeGuardParity
                | Self::RangeGuardTmr
        )
    }

    /// Whether the mitigation raises alarms in inference (the guard's flagged values, the
    /// code's detected reads), so that trials record them.
    pub const fn raises_alarms(&self) -> bool {
        !matches!(self, Self::None | Self::AdaptiveExploration)
    }
}

/// Where the faults strike.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Stage {
    /// During training: the trial trains with the faults and evaluates fault-free.
    Training,
    /// During inference: one fault-free policy (trained once, from the campaign seed) is
    /// evaluated under the faults.
    Inference,
}

/// One point of the sweep: a fault (or none) under a mitigation, with the axis values that
/// made it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Point {
    /// The canonical key: the fault in its text form (or `none`), then `@format` where a
    /// sweep's format axis gave one, then `|mitigation` unless the mitigation is none.
    pub key: String,
    /// The key trial seeds derive from: the fault's alone, so that the points of one fault
    /// under different mitigations or formats are paired (identical seeds, identical fault
    /// lists).
    pub seed_key: String,
    /// The mitigation.
    pub mitigation: Mitigation,
    /// The fault, if any.
    pub fault: Option<FaultSpec>,
    /// The axis values, for grouping in reports.
    pub axes: Axes,
    /// The policy's format at this point (a sweep's `format` axis: the Q-table's, or a
    /// DQN's weights'), in place of the system's; `None`: the system's. Not serialized:
    /// the axes hold it as text (and stores read it back from there).
    #[serde(skip)]
    pub format: Option<Format>,
    /// The drone policy this point flies (an index: 0 is `system.policy`, then the
    /// `policies` axis' others; see [`DroneSystem::network_of`]). Not serialized: the axes
    /// hold its name.
    #[serde(skip)]
    pub policy: usize,
}

/// The axis values of a point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Axes {
    /// `none`, `flip`, `stuck0` or `stuck1`.
    pub model: String,
    /// The bit error rate, if the amount is a rate.
    pub ber: Option<f64>,
    /// The exact count, if the amount is a count.
    pub count: Option<u64>,
    /// The injection episode (training transients).
    pub episode: Option<u64>,
    /// The injection step (training transients timed by steps; a drone's iterations). Not
    /// serialized when absent, so older campaigns keep their digests.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub step: Option<u64>,
    /// `transient-1`, `transient-m` or `permanent`.
    pub mode: String,
    /// The bit selector, as text.
    pub bits: String,
    /// The site pattern.
    pub site: String,
    /// The mitigation's name.
    #[serde(default = "no_mitigation")]
    pub mitigation: String,
    /// A random injection step's range as the fault's text gives it (`random`, `A..B`,
    /// `A..`): each trial draws its step (recorded as `injection_step`). Not serialized
    /// when absent, so older campaigns keep their digests.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub random_step: Option<String>,
    /// The drone policy's name where a `policies` axis set it (not serialized otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub policy: Option<String>,
    /// The policy's format, where a sweep's format axis set it (not serialized otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub format: Option<String>,
    /// The supply voltage (V) of a chip's weak cells, where a sweep's voltage axis set it
    /// (`ber` is then the voltage model's rate there; not serialized otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub voltage: Option<f64>,
    /// The chip whose weak cells a voltage point strikes, where the sweep named chips (a
    /// sweep without names gives each repetition its own chip; not serialized otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chip: Option<u64>,
}

fn no_mitigations() -> Vec<Mitigation> {
    vec![Mitigation::None]
}

fn no_mitigation() -> String {
    "none".into()
}

impl Campaign {
    /// Reads and parses the campaign file at `path`: maps and policies it names by relative
    /// paths are read relative to the file's folder (or the current one, where they exist
    /// there). A file that cannot be read is [`crate::Error::Usage`] naming it.
    pub fn load(path: &std::path::Path) -> crate::Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| crate::Error::Usage(format!("{}: cannot read it: {e}", path.display())))?;
        Self::parse_at(&text, &path.display().to_string(), path.parent())
    }

    /// Parses campaign text named `name` in errors; `base` resolves relative paths of maps
    /// and policies (as [`load`](Self::load) does).
    pub fn parse_at(text: &str, name: &str, base: Option<&std::path::Path>) -> crate::Result<Self> {
        Self::parse(text, name, |file| {
            let path = resolve(file, base);
            std::fs::read(&path).map_err(|e| format!("cannot read {}: {e}", path.display()))
        })
    }

    /// The files the campaign read besides its own (a map file, policy files), resolved as
    /// [`parse_at`](Self::parse_at) with `base` read them: the inputs no output may replace.
    pub fn input_files(&self, base: Option<&std::path::Path>) -> Vec<std::path::PathBuf> {
        let mut named: Vec<&str> = Vec::new();
        match &self.system {
            System::GridWorld(grid) => {
                let shipped = navfi_rl::gridworld::SHIPPED_MAPS
                    .iter()
                    .any(|(name, _)| *name == grid.map_name);
                if !shipped {
                    named.push(&grid.map_name);
                }
                if let GridAgent::Imported(imported) = &grid.agent {
                    named.push(&imported.policy);
                }
            }
            System::Drone(drone) => {
                named.push(&drone.policy);
                named.extend(drone.compared.iter().map(|c| c.policy.as_str()));
            }
            System::Gymnasium(gym) => named.push(&gym.settings.policy),
        }
        named.into_iter().map(|file| resolve(file, base)).collect()
    }

    /// Parses and checks a campaign; `file` is what errors name. `read_file` reads a map or
    /// policy path
    /// (relative paths are the caller's to resolve), so this module does no I/O itself.
    pub fn parse(
        text: &str,
        file: &str,
        read_file: impl Fn(&str) -> std::result::Result<Vec<u8>, String>,
    ) -> Result<Self> {
        let source = Source { file, text };
        let parsed: File = toml::from_str(text).map_err(|e| {
            let span = e.span().unwrap_or(0..0);
            let message = e.message().trim();
            match source.key_at(span.start) {
                Some(key) if !message.contains(&key) => {
                    source.error(span, format!("{key}: {message}"))
                }
                _ => source.error(span, message.to_string()),
            }
        })?;
        let campaign = &parsed.campaign;
        if campaign.name.get_ref().trim().is_empty() {
            return Err(source.error(campaign.name.span(), "campaign.name: must not be empty"));
        }
        let repetitions = repetitions(campaign, &source)?;
        let system = system::system(&parsed.system, &source, read_file)?;
        let evaluation_table = parsed.evaluation.as_ref().map(|e| e.get_ref());
        let default_stage = match &system {
            System::GridWorld(grid) if !grid.agent.learns() => Stage::Inference,
            System::Gymnasium(_) => Stage::Inference,
            _ => Stage::Training,
        };
        let evaluation = evaluation(evaluation_table, default_stage, &source)?;
        if let System::Gymnasium(_) = &system {
            gymnasium::check_evaluation(&evaluation, evaluation_table, &source)?;
        }
        if let System::GridWorld(GridWorldSystem {
            agent: GridAgent::Imported(_),
            ..
        }) = &system
            && evaluation.stage == Stage::Training
        {
            let span = evaluation_table
                .and_then(|e| e.stage.as_ref())
                .map_or(0..0, |s| s.span());
            return Err(source.error(
                span,
                "evaluation.stage: a user's network (agent onnx) is evaluated, not trained: give stage = \"inference\"",
            ));
        }
        if evaluation.trained_policies > 1 {
            let trains = matches!(&system, System::GridWorld(grid) if grid.agent.learns());
            if !trains || evaluation.stage != Stage::Inference {
                let span = evaluation_table
                    .and_then(|e| e.trained_policies.as_ref())
                    .map_or(0..0, |n| n.span());
                return Err(source.error(
                    span,
                    "evaluation.trained_policies: only a Grid World inference campaign of a tabular or DQN agent trains its policies (a training campaign trains one a trial; a policy file or ONNX model is one policy)",
                ));
            }
        }
        if let Some(pattern) = &evaluation.code_sites {
            let sites = system.sites();
            let covered = SitePattern::new(pattern.clone());
            if !sites.iter().any(|(name, _)| covered.matches(name)) {
                let span = evaluation_table
                    .and_then(|e| e.code_sites.as_ref())
                    .map_or(0..0, |p| p.span());
                return Err(source.error(
                    span,
                    format!(
                        "evaluation.code_sites: `{pattern}` matches no site of this policy ({})",
                        sweep::names(&sites)
                    ),
                ));
            }
        }
        if let System::Drone(drone) = &system {
            system::check_drone_evaluation(
                drone,
                &evaluation,
                evaluation_table,
                &parsed.system,
                &source,
            )?;
        }
        if let System::GridWorld(grid) = &system
            && grid.agent.learns()
            && grid.agent.episodes() as u64 + evaluation.extra_episodes as u64
                > navfi_rl::limits::MAX_EPISODES as u64
        {
            let span = evaluation_table
                .and_then(|e| e.extra_episodes.as_ref())
                .map_or(0..0, |e| e.span());
            return Err(source.error(
                span,
                format!(
                    "evaluation.extra_episodes = {}: with system.episodes = {} a trial would train more than {} episodes (navfi_rl::limits::MAX_EPISODES)",
                    evaluation.extra_episodes,
                    grid.agent.episodes(),
                    navfi_rl::limits::MAX_EPISODES
                ),
            ));
        }
        if parsed.sweeps.is_empty() {
            return Err(source.error(0..0, "no [[sweep]]: a campaign needs at least one point (model = \"none\" for a fault-free baseline)"));
        }
        let guarded = evaluation
            .mitigations
            .iter()
            .any(Mitigation::is_range_guard);
        let run = run_length(&system, &evaluation);
        let mut points: Vec<Point> = Vec::new();
        // Keys seen, so that a point two sweeps make is kept once, in linear time.
        let mut keys: std::collections::HashSet<String> = std::collections::HashSet::new();
        let copies = evaluation.mitigations.len()
            * match &system {
                System::Drone(drone) if !drone.compared.is_empty() => drone.policy_count(),
                _ => 1,
            };
        for sweep in &parsed.sweeps {
            let room = (MAX_POINTS - points.len()) / copies.max(1);
            let made = sweep::points(
                sweep,
                evaluation.stage,
                guarded,
                &system,
                run,
                room,
                &source,
            )?;
            for point in made {
                for point in under_policies(&point, &system) {
                    for point in under_mitigations(&point, &evaluation.mitigations) {
                        check_coded(&point, sweep, &source)?;
                        if keys.insert(point.key.clone()) {
                            points.push(point);
                        }
                    }
                }
            }
        }
        let campaign = Self {
            name: campaign.name.get_ref().clone(),
            description: campaign.description.clone(),
            seed: campaign.seed,
            repetitions,
            seeding: seeding(campaign, &source)?,
            system,
            evaluation,
            points,
        };
        campaign
            .check_size()
            .map_err(|e| source.error(0..0, format!("campaign: {e}")))?;
        Ok(campaign)
    }

    /// A digest of everything that decides the trials' results (not comments or layout,
    /// nor the repetitions: a trial is a function of its point and repetition alone, so a
    /// store can take more of them later): stores refuse a campaign with another digest.
    pub fn digest(&self) -> String {
        let mut canonical = serde_json::to_value(self).expect("campaigns serialize");
        if let Some(fields) = canonical.as_object_mut() {
            fields.remove("repetitions");
        }
        format!("{:016x}", navfi_core::seed::fnv1a(&canonical.to_string()))
    }

    /// The campaign with `repetitions` a point instead of its file's (a cheap look at a long
    /// campaign, or a sharding's count): [`crate::Error::Usage`] for 0 or past
    /// [`MAX_TRIALS`].
    pub fn with_repetitions(mut self, repetitions: u64) -> Result<Self> {
        if repetitions == 0 {
            return Err(crate::Error::Usage(
                "--repetitions: must be at least 1".into(),
            ));
        }
        self.repetitions = Repetitions::Fixed(repetitions);
        self.check_size()?;
        Ok(self)
    }

    /// Checks the campaign's size against [`MAX_TRIALS`] ([`crate::Error::Usage`] past it),
    /// before any work or memory is spent on it.
    pub fn check_size(&self) -> Result<()> {
        if self.max_trials() <= MAX_TRIALS {
            return Ok(());
        }
        Err(crate::Error::Usage(format!(
            "{} points x {} repetitions is more than the {MAX_TRIALS} trials a campaign may plan (navfi_lab::campaign::MAX_TRIALS): give fewer repetitions or points, or split the campaign",
            self.points.len(),
            self.repetitions.per_point()
        )))
    }

    /// Total trials when repetitions are fixed (the cap in target-margin mode); `u64::MAX`
    /// where that would overflow.
    pub fn max_trials(&self) -> u64 {
        self.repetitions
            .per_point()
            .saturating_mul(self.points.len() as u64)
    }
}

/// How long a training trial runs: (episodes, at most these steps) for Grid World,
/// (unknown, iterations) for drone fine-tuning; nothing known for inference.
fn run_length(system: &System, evaluation: &Evaluation) -> (Option<u64>, Option<u64>) {
    if evaluation.stage != Stage::Training {
        return (None, None);
    }
    match system {
        System::GridWorld(grid) => {
            let world = navfi_rl::GridWorld::new(grid.map.clone());
            let episodes = grid.agent.episodes() as u64 + evaluation.extra_episodes as u64;
            let (cap, _) = grid.agent.caps(&world);
            (Some(episodes), Some(episodes * cap as u64))
        }
        System::Drone(drone) => (None, drone.fine_tuning.map(|f| f.iterations)),
        System::Gymnasium(_) => (None, None),
    }
}

/// Where a file a campaign names is read from: as given when it is absolute or exists from
/// here, else beside the campaign file (`base`).
fn resolve(file: &str, base: Option<&std::path::Path>) -> std::path::PathBuf {
    let candidate = std::path::Path::new(file);
    match base {
        Some(dir) if candidate.is_relative() && !candidate.exists() => dir.join(candidate),
        _ => candidate.to_path_buf(),
    }
}

/// Each buffer's name, format and length in words.
fn words_of(buffers: &[&navfi_core::Buffer]) -> Vec<(String, Format, usize)> {
    buffers
        .iter()
        .map(|b| (b.name().to_string(), b.format(), b.len()))
        .collect()
}

/// A point on each policy of a drone campaign's `policies` axis (the point itself
/// without one): the same fault and seed key, so the policies meet the same faults on the
/// same seeds, the key suffixed `@name`.
fn under_policies(point: &Point, system: &System) -> Vec<Point> {
    let System::Drone(drone) = system else {
        return vec![point.clone()];
    };
    if drone.compared.is_empty() {
        return vec![point.clone()];
    }
    (0..drone.policy_count())
        .map(|index| {
            let mut point = point.clone();
            let name = drone.policy_name(index);
            point.key = format!("{}@{name}", point.key);
            point.policy = index;
            point.axes.policy = Some(name);
            point
        })
        .collect()
}

/// A point under each mitigation: the same fault and seed key (so the points are paired),
/// its key suffixed `|mitigation` unless the mitigation is none.
fn under_mitigations(point: &Point, mitigations: &[Mitigation]) -> Vec<Point> {
    mitigations
        .iter()
        .map(|&mitigation| {
            let mut point = point.clone();
            point.mitigation = mitigation;
            point.axes.mitigation = mitigation.name().to_string();
            if mitigation != Mitigation::None {
                point.key = format!("{}|{}", point.key, mitigation.name());
            }
            point
        })
        .collect()
}

/// Refuses a point whose fault a redundancy code's model does not cover (stuck-at, exact
/// counts), naming its sweep: a code's trials would otherwise fail at their first injection.
fn check_coded(point: &Point, sweep: &Spanned<SweepTable>, source: &Source) -> Result<()> {
    if point.mitigation.code().is_none() {
        return Ok(());
    }
    match point
        .fault
        .as_ref()
        .and_then(|fault| Some((fault, ProtectedMemory::uncovered(fault)?)))
    {
        Some((fault, reason)) => Err(source.error(
            sweep.span(),
            format!(
                "sweep: `{fault}` under evaluation.mitigation {}: {reason}",
                point.mitigation.name()
            ),
        )),
        None => Ok(()),
    }
}

fn seeding(campaign: &CampaignTable, source: &Source) -> Result<Seeding> {
    let Some(given) = &campaign.seeding else {
        return Ok(Seeding::PerPoint);
    };
    match given.get_ref().as_str() {
        "per-point" => Ok(Seeding::PerPoint),
        "paired" => Ok(Seeding::Paired),
        other => Err(source.error(
            given.span(),
            format!(
                "campaign.seeding: `{other}` is not one of {}",
                Seeding::NAMES.join(", ")
            ),
        )),
    }
}

fn repetitions(campaign: &CampaignTable, source: &Source) -> Result<Repetitions> {
    match (&campaign.repetitions, &campaign.target_margin) {
        (Some(_), Some(margin)) => Err(source.error(
            margin.span(),
            "campaign.target_margin: give either repetitions or target_margin, not both",
        )),
        (None, None) => {
            Err(source.error(0..0, "campaign: give repetitions = N or target_margin = E"))
        }
        (Some(n), None) => {
            if *n.get_ref() == 0 {
                return Err(source.error(n.span(), "campaign.repetitions: must be at least 1"));
            }
            Ok(Repetitions::Fixed(*n.get_ref()))
        }
        (None, Some(margin)) => {
            let m = *margin.get_ref();
            if !(m > 0.0 && m < 0.5) {
                return Err(
                    source.error(margin.span(), "campaign.target_margin: must be in (0, 0.5)")
                );
            }
            let confidence = campaign.confidence.as_ref().map_or(Ok(0.95), |c| {
                let v = *c.get_ref();
                if v > 0.0 && v < 1.0 {
                    Ok(v)
                } else {
                    Err(source.error(c.span(), "campaign.confidence: must be in (0, 1)"))
                }
            })?;
            let min = campaign
                .min_repetitions
                .as_ref()
                .map_or(100, |m| *m.get_ref());
            let max = campaign
                .max_repetitions
                .as_ref()
                .map_or(10_000, |m| *m.get_ref());
            if min == 0 || max < min {
                let span = campaign
                    .max_repetitions
                    .as_ref()
                    .or(campaign.min_repetitions.as_ref())
                    .map_or(0..0, |s| s.span());
                return Err(source.error(
                    span,
                    "campaign.min_repetitions / max_repetitions: need 1 <= min <= max",
                ));
            }
            Ok(Repetitions::TargetMargin {
                margin: m,
                confidence,
                min,
                max,
            })
        }
    }
}

/// The `[evaluation]` table; `default_stage` where it names none (training, but inference
/// for a system that only acts: a user's own network).
fn evaluation(
    table: Option<&EvaluationTable>,
    default_stage: Stage,
    source: &Source,
) -> Result<Evaluation> {
    let default = EvaluationTable::default();
    let table = table.unwrap_or(&default);
    let stage = match &table.stage {
        None => default_stage,
        Some(stage) => match stage.get_ref().as_str() {
            "training" => Stage::Training,
            "inference" => Stage::Inference,
            other => {
                return Err(source.error(
                    stage.span(),
                    format!("evaluation.stage: `{other}` is not training or inference"),
                ));
            }
        },
    };
    let rollouts = match &table.rollouts {
        Some(r) if *r.get_ref() == 0 || *r.get_ref() > navfi_rl::limits::MAX_ROLLOUTS => {
            return Err(source.error(
                r.span(),
                format!(
                    "evaluation.rollouts = {}: give 1 to {} (navfi_rl::limits::MAX_ROLLOUTS)",
                    r.get_ref(),
                    navfi_rl::limits::MAX_ROLLOUTS
                ),
            ));
        }
        Some(r) => *r.get_ref(),
        None => 1,
    };
    let mitigations = match &table.mitigation {
        None => vec![Mitigation::None],
        Some(list) => {
            let mut out = Vec::new();
            for name in list.get_ref().to_vec() {
                let mitigation = match name.as_str() {
                    "none" => Mitigation::None,
                    "adaptive-exploration" if stage == Stage::Training => Mitigation::AdaptiveExploration,
                    "adaptive-exploration" => return Err(source.error(list.span(), "evaluation.mitigation: adaptive-exploration acts in training; this campaign's stage is inference")),
                    "range-guard" if stage == Stage::Inference => Mitigation::RangeGuard,
                    "range-clip" if stage == Stage::Inference => Mitigation::RangeClip,
                    "secded" if stage == Stage::Inference => Mitigation::Secded,
                    "parity" if stage == Stage::Inference => Mitigation::Parity,
                    "tmr" if stage == Stage::Inference => Mitigation::Tmr,
                    "range-guard+secded" if stage == Stage::Inference => Mitigation::RangeGuardSecded,
                    "range-guard+parity" if stage == Stage::Inference => Mitigation::RangeGuardParity,
                    "range-guard+tmr" if stage == Stage::Inference => Mitigation::RangeGuardTmr,
                    "range-guard" | "range-clip" | "secded" | "parity" | "tmr" | "range-guard+secded" | "range-guard+parity" | "range-guard+tmr" => return Err(source.error(list.span(), format!("evaluation.mitigation: {name} acts in inference; this campaign's stage is training"))),
                    other => return Err(source.error(list.span(), format!("evaluation.mitigation: `{other}` is not none, adaptive-exploration, range-guard, range-clip, secded, parity, tmr, or the guard over a code (range-guard+secded, range-guard+parity, range-guard+tmr)"))),
                };
                if !out.contains(&mitigation) {
                    out.push(mitigation);
                }
            }
            out
        }
    };
    let adaptive = match &table.adaptive {
        None => AdaptiveOverrides::default(),
        Some(adaptive) => {
            if let Some(reason) = adaptive.get_ref().invalid() {
                return Err(source.error(adaptive.span(), format!("evaluation.adaptive: {reason}")));
            }
            if !mitigations.contains(&Mitigation::AdaptiveExploration) {
                return Err(source.error(
                    adaptive.span(),
                    "evaluation.adaptive: settings of adaptive exploration, but the mitigation axis does not have it",
                ));
            }
            *adaptive.get_ref()
        }
    };
    // The reading in the stored campaign, so a change of the default changes the digest.
    let adaptive = if mitigations.contains(&Mitigation::AdaptiveExploration) {
        AdaptiveOverrides {
            reference_blocks: Some(
                adaptive
                    .reference_blocks
                    .unwrap_or(navfi_rl::AdaptiveSettings::default().reference_blocks),
            ),
            ..adaptive
        }
    } else {
        adaptive
    };
    let golden = table.golden.as_ref().is_some_and(|g| *g.get_ref());
    let trained_policies = match &table.trained_policies {
        None => 1,
        Some(n) if (1..=MAX_TRAINED_POLICIES).contains(n.get_ref()) => *n.get_ref(),
        Some(n) => {
            return Err(source.error(
                n.span(),
                format!(
                    "evaluation.trained_policies = {}: must be 1 to {MAX_TRAINED_POLICIES}",
                    n.get_ref()
                ),
            ));
        }
    };
    let code_sites = match &table.code_sites {
        None => None,
        Some(pattern) => {
            if !mitigations.iter().any(|m| m.code().is_some()) {
                return Err(source.error(
                    pattern.span(),
                    "evaluation.code_sites: the sites a code covers, but the mitigation axis has no code (secded, parity or tmr)",
                ));
            }
            if pattern.get_ref().trim().is_empty() {
                return Err(source.error(
                    pattern.span(),
                    "evaluation.code_sites: an empty pattern covers nothing; give site names (`fc2.weights|fc2.bias`) or leave the key out for every site",
                ));
            }
            Some(pattern.get_ref().clone())
        }
    };
    let guard_compares = match &table.guard_compares {
        None => GuardComparison::IntegerBits,
        Some(name) => {
            let Some(comparison) = [GuardComparison::IntegerBits, GuardComparison::WholeValue]
                .into_iter()
                .find(|c| c.name() == name.get_ref())
            else {
                return Err(source.error(
                    name.span(),
                    format!("evaluation.guard_compares: `{}` is not integer-bits (the paper's guard: sign and integer bits) or whole-value (every bit)", name.get_ref()),
                ));
            };
            if !mitigations.iter().any(Mitigation::is_range_guard) {
                return Err(source.error(
                    name.span(),
                    "evaluation.guard_compares: what the range guard compares, but the mitigation axis has no range-guard or range-clip",
                ));
            }
            comparison
        }
    };
    Ok(Evaluation {
        stage,
        extra_episodes: table.extra_episodes.as_ref().map_or(0, |e| *e.get_ref()),
        rollouts,
        reward_curve: table.reward_curve,
        bit_statistics: table.bit_statistics,
        mitigations,
        adaptive,
        golden,
        trained_policies,
        code_sites,
        guard_compares,
    })
}
