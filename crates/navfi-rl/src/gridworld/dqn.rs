//! DQN on Grid World: a one-hot state in, one hidden ReLU layer, 4 Q-values out, experience
//! replay and a target network; epsilon-greedy as the tabular agent.
//!
//! The online network's buffers are the fault sites (`fc1.weights`, `fc1.bias`,
//! `fc2.weights`, `fc2.bias`, `input`, `fc1.activation`, `output`; see `navfi_nn::mlp`).
//! Weights default to 8 bits (Q(1,0,7)) and are updated by LazyAdam (or Adam, as navfi did
//! before LazyAdam became the default: [`DqnSettings::optimizer`]) with stochastic rounding
//! (most updates are far below half a step); inference buffers default to Q(1,3,12), fine
//! enough that Q-values a few hundredths apart stay apart. The target network is a separate
//! memory and has no faults. Acting (in training and evaluation) goes through the fault
//! sites, batch 1; learning computes on batches in f32 from the weights' values.
//!
//! What makes the defaults meet the paper's premise on the shipped 5 x 5 maps (steady
//! exploitation by about episode 100: medians of 54, 104 and 110 on low, middle and high
//! over 200 seeds; campaigns/README.md):
//! - near ties: in training, actions within [`DqnSettings::tie_tolerance`] of the best are
//!   chosen among at random. The tabular agent explores through exact ties between
//!   unvisited actions (all 0); a network's values are never exactly equal, and without
//!   this the greedy choice loops. The tolerance follows epsilon, from 0.5 at its start to
//!   0.1 at its steady rate ([`DqnSettings::final_tie_tolerance`]). On middle a constant 0.5
//!   reached steady exploitation at about episode 95 but its training episodes then wander
//!   (a goal rate of 0.39 in the last 100, 18k steps in 400 episodes); 0.5 falling to 0.1
//!   at 102, with a goal rate of 0.90 and 5.9k steps; a constant 0 or 0.1 only at about 209
//!   or 134 (on an earlier candidate map; medians over 50 seeds, 400 episodes). Moves into
//!   hell (Q near -1) stay out.
//! - a constant step size (5e-4): the agent keeps learning to the end, so it can heal from a
//!   late fault. A larger one shakes the converged 8-bit policy more (stochastic rounding
//!   turns Adam's steps into whole 8-bit steps): 1e-3 left 47 of 50 final greedy policies
//!   succeeding, 5e-4 all 50.
//! - a learning step of 64 transitions every environment step: four times the learning of
//!   32 every other step, which reached steady exploitation only at about episode 140.
//!
//! The 10 x 10 maps (`middle10`) were learned with a step size falling from 2e-3 to 3e-5,
//! batch 32 every other step: [`DqnSettings::falling_step_size`].

use crate::error::{Error, Result, bad_setting};
use crate::exploration::{
    AdaptiveExploration, AdaptiveSettings, EpsilonSchedule, ExplorationEvent,
};
use crate::faults::Safeguard;
use crate::faults::TrainingFaults;
use crate::faults::{Clock, FaultSchedule, InjectionLog};
use crate::greedy::{Decision, decide, greedy_lowest_ties, greedy_near_ties, max_value};
use crate::gridworld::rollout::{
    Evaluation, NetworkPolicy, Rollout, end_training_episode, evaluate_network,
    greedy_rollout_network,
};
use crate::gridworld::{ACTIONS, GridWorld, Outcome, StepCaps};
use crate::learner::robust::{NoisyTwin, clip_parameters};
use crate::learner::{
    EPSILON_FORMAT, EPSILON_SITE, FIRST_MOMENT_PREFIX, MOMENT_FORMAT, MomentSites, ReplayFormats,
    ReplayMemory, SECOND_MOMENT_PREFIX, TARGET_PREFIX, epsilon_site,
};
use crate::metrics::BitStatistics;
use navfi_core::{Buffer, Format, TrialRng, TrialSeed};
use navfi_nn::guard::RangeProfile;
use navfi_nn::{Cache, Formats, Gradients, Mlp, Network, Optimizer, OptimizerState, Shape, loss};
use rand::RngExt;
use serde::{Deserialize, Serialize};

/// Settings of DQN on Grid World; [`Default`] learns the shipped maps.
/// Deserialized (a store's campaign) with missing keys at their defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DqnSettings {
    /// Training episodes.
    pub episodes: u32,
    /// Discount gamma, in [0, 1].
    pub discount: f32,
    /// Exploration schedule.
    pub epsilon: EpsilonSchedule,
    /// Hidden layer width.
    pub hidden: usize,
    /// Format of weights and biases.
    pub weight_format: Format,
    /// Format of the inference buffers (input, activations, output).
    pub activation_format: Format,
    /// The optimizer that updates the online network. The default, LazyAdam, moves only
    /// the first layer's columns of the states in a batch (a trial on `middle` about 1.4x
    /// faster than with Adam; see benches/README.md). It does not reproduce the results of
    /// navfi before this default, which used Adam: `optimizer = "adam"` in a campaign does.
    pub optimizer: OptimizerKind,
    /// The optimizer's step size.
    pub learning_rate: f32,
    /// The step size at the last episode: it falls linearly from `learning_rate` over the
    /// episodes after exploration reaches its steady rate (equal to `learning_rate`, the
    /// default: constant), so late updates, which stochastic rounding turns into whole steps
    /// of an 8-bit weight, shake a converged policy less; but a small one freezes it.
    pub final_learning_rate: f32,
    /// Transitions per learning step.
    pub batch: usize,
    /// Replay memory, in transitions.
    pub replay_capacity: usize,
    /// Format the replay memory stores rewards in (its `replay.rewards` site); `None`:
    /// fp32, as before the memory was a site. Rewards are rounded into it (nearest even),
    /// so a format that cannot hold +1 or -1 changes learning. Left out of the stored
    /// settings when `None`, so older campaigns' digests stand.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub replay_reward_format: Option<Format>,
    /// Transitions stored before learning starts.
    pub warmup: usize,
    /// Environment steps between learning steps.
    pub learn_every: u32,
    /// Learning steps between target network syncs.
    pub target_sync: u32,
    /// Step caps of training episodes and evaluation rollouts.
    pub caps: StepCaps,
    /// Evaluate the greedy policy after every episode.
    pub track_greedy: bool,
    /// In training, actions whose Q-value is within this of the largest count as tied and
    /// are chosen among at random (evaluation is strictly greedy); at least 0.
    pub tie_tolerance: f32,
    /// The tie tolerance at the schedule's steady exploration rate: between the two rates
    /// the tolerance follows epsilon linearly, from `tie_tolerance` at `epsilon.start` to
    /// this at `epsilon.end` (and up again when adaptive exploration raises epsilon); at
    /// least 0.
    pub final_tie_tolerance: f32,
    /// Adaptive exploration-rate adjustment around `epsilon` (the paper's training
    /// mitigation; its NN settings are [`AdaptiveSettings::neural`]); `None`: the schedule.
    pub adaptive: Option<AdaptiveSettings>,
    /// Bit-error-robust learning (random bit error training, Stutz et al., MLSys 2021):
    /// `None`, plain training. Left out of the stored settings when `None`, so every other
    /// campaign's digest and records stand.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub robust: Option<RobustTraining>,
}

pub use crate::learner::robust::RobustTraining;

impl Default for DqnSettings {
    fn default() -> Self {
        Self {
            episodes: 1000,
            discount: 0.9,
            epsilon: EpsilonSchedule::default(),
            hidden: 64,
            weight_format: Format::DEFAULT_8_BIT,
            activation_format: Format::fixed(1, 3, 12),
            optimizer: OptimizerKind::LazyAdam,
            learning_rate: 5e-4,
            final_learning_rate: 5e-4,
            batch: 64,
            replay_capacity: 10_000,
            replay_reward_format: None,
            warmup: 200,
            learn_every: 1,
            target_sync: 100,
            caps: StepCaps::default(),
            track_greedy: false,
            tie_tolerance: 0.5,
            final_tie_tolerance: 0.1,
            adaptive: None,
            robust: None,
        }
    }
}

/// The widest hidden layer a DQN may have: a network's memory is checked before it is
/// allocated (a Grid World of 10,000 states at this width is 655 M weights, 2.6 GB).
pub const MAX_HIDDEN: usize = 65_536;

/// The largest learning batch.
pub const MAX_BATCH: usize = 65_536;

/// The largest replay memory, in transitions (16 bytes each).
pub const MAX_REPLAY: usize = 100_000_000;

impl DqnSettings {
    /// The settings that learned the 10 x 10 maps (navfi's defaults before the 5 x 5 maps):
    /// the defaults with a step size falling from 2e-3 to 3e-5 after exploration settles, a
    /// learning step of 32 transitions every other environment step, and a constant tie
    /// tolerance of 0.5. Its greedy policy settles only as the step size falls (on
    /// `middle10`, about episode 950).
    pub fn falling_step_size() -> Self {
        Self {
            learning_rate: 2e-3,
            final_learning_rate: 3e-5,
            batch: 32,
            learn_every: 2,
            final_tie_tolerance: 0.5,
            ..Self::default()
        }
    }

    /// [`crate::Error::BadSetting`] for a setting out of range (episodes past
    /// [`crate::limits::MAX_EPISODES`], sizes past [`MAX_HIDDEN`], [`MAX_BATCH`],
    /// [`MAX_REPLAY`] among them, so nothing huge is allocated). What the sizes need
    /// together on a map is [`check_memory`](Self::check_memory)'s.
    pub fn validate(&self) -> Result<()> {
        crate::limits::check_episodes(self.episodes)?;
        if !(0.0..=1.0).contains(&self.discount) {
            return bad_setting("discount", self.discount.to_string(), "must be in [0, 1]");
        }
        for (name, rate) in [
            ("learning_rate", self.learning_rate),
            ("final_learning_rate", self.final_learning_rate),
        ] {
            if !(rate.is_finite() && rate > 0.0) {
                return bad_setting(name, rate.to_string(), "must be positive");
            }
        }
        for (name, tolerance) in [
            ("tie_tolerance", self.tie_tolerance),
            ("final_tie_tolerance", self.final_tie_tolerance),
        ] {
            if !(tolerance.is_finite() && tolerance >= 0.0) {
                return bad_setting(name, tolerance.to_string(), "must be at least 0");
            }
        }
        if self.hidden == 0 || self.hidden > MAX_HIDDEN {
            return bad_setting(
                "hidden",
                self.hidden.to_string(),
                "must be 1 to 65536 (MAX_HIDDEN)",
            );
        }
        if self.batch == 0 || self.batch > MAX_BATCH || self.replay_capacity < self.batch {
            return bad_setting(
                "batch",
                self.batch.to_string(),
                "batch must be 1 to 65536 (MAX_BATCH), and replay_capacity at least batch",
            );
        }
        if self.replay_capacity > MAX_REPLAY {
            return bad_setting(
                "replay_capacity",
                self.replay_capacity.to_string(),
                "must be at most 100000000 (MAX_REPLAY)",
            );
        }
        if self.learn_every == 0 {
            return bad_setting("learn_every", "0".into(), "must be at least 1");
        }
        if self.target_sync == 0 {
            return bad_setting("target_sync", "0".into(), "must be at least 1");
        }
        if let Some(robust) = &self.robust {
            robust.validate(self.weight_format)?;
        }
        self.caps.validate()?;
        self.epsilon.validate()
    }

    /// The bytes one trial of these settings needs on a map of `states` states, counted
    /// from above: the online and target networks (words and decoded views), the
    /// optimizer's two moments and the gradients (28 bytes a parameter), the replay memory
    /// (32 bytes a transition with its buffers' views), and a batch's activations and
    /// gradients (24 bytes a unit and sample).
    pub fn trial_bytes(&self, states: usize) -> u64 {
        let (states, hidden) = (states as u64, self.hidden as u64);
        let parameters = states
            .saturating_mul(hidden)
            .saturating_add(hidden * (1 + ACTIONS as u64) + ACTIONS as u64);
        let batch = (self.batch as u64).saturating_mul(states.saturating_add(hidden) + 4);
        parameters
            .saturating_mul(28)
            .saturating_add((self.replay_capacity as u64).saturating_mul(32))
            .saturating_add(batch.saturating_mul(24))
    }

    /// [`crate::Error::BadSetting`] (naming `hidden`) when a trial on a map of `states`
    /// states would need more than [`crate::limits::MAX_TRIAL_BYTES`]
    /// ([`trial_bytes`](Self::trial_bytes)): checked before any network is allocated.
    pub fn check_memory(&self, states: usize) -> Result<()> {
        if self.trial_bytes(states) > crate::limits::MAX_TRIAL_BYTES {
            return bad_setting(
                "hidden",
                format!(
                    "{} on a map of {states} states ({:.1} GiB a trial)",
                    self.hidden,
                    self.trial_bytes(states) as f64 / (1u64 << 30) as f64
                ),
                "a trial may need at most 4 GiB (navfi_rl::limits::MAX_TRIAL_BYTES): give fewer hidden units, a smaller replay_capacity or batch, or a smaller map",
            );
        }
        Ok(())
    }

    /// The step size during `episode`.
    pub fn learning_rate_at(&self, episode: u64) -> f32 {
        let steady = self.epsilon.decay_episodes as u64;
        if episode <= steady || self.episodes as u64 <= steady + 1 {
            return self.learning_rate;
        }
        let progress = (episode - steady) as f32 / (self.episodes as u64 - 1 - steady) as f32;
        self.learning_rate + (self.final_learning_rate - self.learning_rate) * progress.min(1.0)
    }

    /// The tie tolerance at exploration rate `epsilon`: `tie_tolerance` at the schedule's
    /// start rate (and above it), `final_tie_tolerance` at its end rate, linear between.
    pub fn tie_tolerance_at(&self, epsilon: f64) -> f32 {
        let (start, end) = (self.epsilon.start, self.epsilon.end);
        if start <= end || self.tie_tolerance == self.final_tie_tolerance {
            return self.tie_tolerance;
        }
        let progress = ((epsilon - end) / (start - end)).clamp(0.0, 1.0) as f32;
        self.final_tie_tolerance + (self.tie_tolerance - self.final_tie_tolerance) * progress
    }

    /// The training step cap for `world`.
    pub fn train_cap(&self, world: &GridWorld) -> u32 {
        self.caps.train(world)
    }

    /// The evaluation step cap for `world`.
    pub fn eval_cap(&self, world: &GridWorld) -> u32 {
        self.caps.eval(world)
    }
}

/// Which optimizer updates the network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OptimizerKind {
    /// Plain stochastic gradient descent.
    Sgd,
    /// Adam with the usual constants, every parameter every step.
    Adam,
    /// Adam that moves only the first-layer columns of the states in the batch (LazyAdam;
    /// see [`navfi_nn::Optimizer::LazyAdam`]).
    LazyAdam,
}

impl std::str::FromStr for OptimizerKind {
    type Err = String;

    /// `sgd`, `adam` or `lazy-adam`; `Err` says which words there are.
    fn from_str(text: &str) -> std::result::Result<Self, String> {
        match text {
            "sgd" => Ok(Self::Sgd),
            "adam" => Ok(Self::Adam),
            "lazy-adam" => Ok(Self::LazyAdam),
            other => Err(format!(
                "`{other}` is not an optimizer navfi has (sgd, adam, lazy-adam)"
            )),
        }
    }
}

impl OptimizerKind {
    /// The word [`FromStr`](std::str::FromStr) reads.
    pub fn name(self) -> &'static str {
        match self {
            Self::Sgd => "sgd",
            Self::Adam => "adam",
            Self::LazyAdam => "lazy-adam",
        }
    }

    /// This optimizer with step size `learning_rate`.
    pub fn with_rate(self, learning_rate: f32) -> Optimizer {
        match self {
            Self::Sgd => Optimizer::Sgd { learning_rate },
            Self::Adam => Optimizer::adam(learning_rate),
            Self::LazyAdam => Optimizer::lazy_adam(learning_rate),
        }
    }
}

/// A DQN policy: the online network.
#[derive(Debug, Clone, PartialEq)]
pub struct DqnPolicy {
    network: Mlp,
    one_hot: Vec<f32>,
}

impl DqnPolicy {
    fn new(states: usize, settings: &DqnSettings, seed: TrialSeed) -> Result<Self> {
        let shape = Shape {
            inputs: states,
            hidden: vec![settings.hidden],
            outputs: ACTIONS,
        };
        let formats = Formats {
            weights: settings.weight_format,
            activations: settings.activation_format,
        };
        let network =
            Mlp::new(&shape, formats, &mut seed.stream("init")).map_err(|e| Error::BadSetting {
                name: "network",
                value: e.to_string(),
                reason: "cannot build the network",
            })?;
        let mut policy = Self {
            network,
            one_hot: vec![0.0; states],
        };
        // Zero output weights: every Q-value starts at 0, as in the tabular agent, so early
        // greedy choices are ties broken at random rather than the arbitrary preferences of
        // random weights.
        let output_layer = policy.network.layers().len() - 1;
        let zeros = vec![0.0; policy.network.layers()[output_layer].weights.len()];
        policy.network.parameters_mut()[2 * output_layer].write(0, &zeros);
        Ok(policy)
    }

    /// The Q-values of `state`, through the fault sites.
    fn q_values(&mut self, state: usize, hook: &mut dyn FnMut(&mut Buffer)) -> [f32; ACTIONS] {
        self.one_hot.iter_mut().for_each(|v| *v = 0.0);
        self.one_hot[state] = 1.0;
        let q = self.network.forward(&self.one_hot, hook);
        [q[0], q[1], q[2], q[3]]
    }

    /// The fault sites of a DQN policy with `settings`, names and formats in injection order,
    /// asked of a network of the same layers (the widths do not change the names, so it is
    /// built one unit wide). Errors as building the policy does.
    pub fn site_formats(settings: &DqnSettings) -> Result<Vec<(String, Format)>> {
        let narrow = DqnSettings {
            hidden: 1,
            ..settings.clone()
        };
        let policy = Self::new(1, &narrow, TrialSeed::from_value(0))?;
        Ok(Network::site_formats(&policy.network))
    }

    /// The learner's own memory that training faults may strike beside the online network,
    /// with formats: the target network's parameters (`target.<site>`, in the weight format),
    /// the exploration rate (`epsilon`, one fp32 word written each episode), the replay
    /// memory (`replay.*`, [`crate::learner::replay`]) and, but for SGD, the optimizer's
    /// moments (`adam.m.*`, `adam.v.*`, [`crate::learner::moments`]). Apart sites: only a
    /// pattern that names them reaches them ([`Buffer::set_apart`]).
    pub fn learner_site_formats(settings: &DqnSettings) -> Result<Vec<(String, Format)>> {
        let narrow = DqnSettings {
            hidden: 1,
            ..settings.clone()
        };
        let policy = Self::new(1, &narrow, TrialSeed::from_value(0))?;
        let parameters: Vec<String> = policy
            .network
            .parameters()
            .iter()
            .map(|b| b.name().to_string())
            .collect();
        let target = TargetNetwork::new(policy.network, 1);
        let mut sites: Vec<(String, Format)> = target
            .network
            .parameters()
            .iter()
            .map(|b| (b.name().to_string(), b.format()))
            .collect();
        sites.push((EPSILON_SITE.to_string(), EPSILON_FORMAT));
        sites.extend(
            ReplayFormats::indices(settings.replay_reward_format)
                .sites()
                .map(|(name, format)| (name.to_string(), format)),
        );
        if settings.optimizer != OptimizerKind::Sgd {
            for prefix in [FIRST_MOMENT_PREFIX, SECOND_MOMENT_PREFIX] {
                sites.extend(
                    parameters
                        .iter()
                        .map(|name| (format!("{prefix}{name}"), MOMENT_FORMAT)),
                );
            }
        }
        Ok(sites)
    }

    /// The network.
    pub fn network(&self) -> &Mlp {
        &self.network
    }

    /// Every fault site of the policy.
    pub fn sites_mut(&mut self) -> Vec<&mut Buffer> {
        self.network.sites_mut()
    }

    /// The greedy action of `state` through the fault sites (largest Q-value, ties to the
    /// lowest index, NaN never preferred); `hook` sees each inference buffer after it is
    /// written (dynamic faults).
    pub fn greedy_with(&mut self, state: usize, hook: &mut dyn FnMut(&mut Buffer)) -> usize {
        greedy_lowest_ties(&self.q_values(state, hook))
    }

    /// [`greedy_with`](Self::greedy_with)'s decision, with its margin.
    pub fn decide_with(&mut self, state: usize, hook: &mut dyn FnMut(&mut Buffer)) -> Decision {
        decide(&self.q_values(state, hook))
    }

    /// The greedy action of `state`, no faults injected now.
    pub fn greedy(&mut self, state: usize) -> usize {
        self.greedy_with(state, &mut |_| {})
    }

    /// The fault-free value range of every site, for the range guard: the parameters as
    /// stored, and each inference buffer over a pass from every state.
    pub fn profile(&self) -> RangeProfile {
        let mut clean = self.clone();
        let mut profile = RangeProfile::default();
        for parameters in clean.network.parameters() {
            profile.observe(parameters);
        }
        for state in 0..clean.one_hot.len() {
            clean.q_values(state, &mut |buffer| profile.observe(buffer));
        }
        profile
    }

    /// Bit statistics of the stored weights and biases (Fig. 4d), `bins` histogram bins.
    pub fn bit_statistics(&self, bins: usize) -> BitStatistics {
        BitStatistics::of_all(&self.network.parameters(), bins)
    }
}

/// What DQN training produced.
#[derive(Debug, Clone)]
pub struct DqnRun {
    /// The trained online network.
    pub policy: DqnPolicy,
    /// Cumulative reward of each training episode.
    pub episode_rewards: Vec<f32>,
    /// Whether the greedy policy reached the goal after each episode (if tracked).
    pub greedy_success: Vec<bool>,
    /// Environment steps taken.
    pub steps: u64,
    /// What was injected, and when.
    pub injections: InjectionLog,
    /// The exploration rate of each episode.
    pub exploration_rates: Vec<f32>,
    /// Adaptive exploration's detections (empty without it).
    pub exploration_events: Vec<ExplorationEvent>,
    /// Samples the learning steps rejected because the replay memory read back no
    /// transition (faults in `replay.*`; see [`crate::learner::replay`]).
    pub replay_rejected: u64,
}

/// The target network with the largest of its Q-values for every state. It changes only
/// at a sync, so those values are computed once a sync for all states instead of for the
/// next states of every batch: the same numbers to the bit (a batch pass computes each
/// row on its own), with the default 100 learning steps a sync and batch 32 a thirty-second
/// of the rows on `middle` (100 states a sync instead of 3,200 next states); a trial 1.11x
/// faster (benches/README.md).
#[derive(Debug, Clone)]
struct TargetNetwork {
    network: Mlp,
    cache: Cache,
    states: Vec<u32>,
    best: Vec<f32>,
}

impl TargetNetwork {
    /// A target network from a copy of the online one: its parameters renamed
    /// `target.<site>` and apart (reached only by patterns that name them).
    fn new(mut network: Mlp, states: usize) -> Self {
        for buffer in network.parameters_mut() {
            let name = format!("{TARGET_PREFIX}{}", buffer.name());
            buffer.set_name(name);
            buffer.set_apart();
        }
        let mut target = Self {
            network,
            cache: Cache::default(),
            states: (0..states as u32).collect(),
            best: vec![0.0; states],
        };
        target.refresh();
        target
    }

    /// Copies the online network's parameters (as a sync does) and recomputes the values.
    fn sync(&mut self, online: &Mlp) {
        self.network.copy_parameters_from(online);
        self.refresh();
    }

    fn refresh(&mut self) {
        self.network
            .forward_batch_one_hot(&self.states, &mut self.cache);
        for (best, row) in self
            .best
            .iter_mut()
            .zip(self.cache.output().as_chunks::<ACTIONS>().0)
        {
            *best = max_value(row);
        }
    }

    /// The largest target Q-value of `state`.
    #[inline]
    fn best(&self, state: u32) -> f32 {
        self.best[state as usize]
    }
}

/// The DQN learner's own memory beside the online network, as apart fault sites (see
/// [`crate::learner`]): the target network, the exploration rate, the replay memory and
/// the optimizer's moments, with which of them a run's faults reach: only those are
/// brought back into the learner after an injection.
#[derive(Debug, Clone)]
struct LearnerMemory {
    target: TargetNetwork,
    epsilon: Buffer,
    replay: ReplayMemory,
    moments: MomentSites,
    target_struck: bool,
    epsilon_struck: bool,
    moments_struck: bool,
}

impl LearnerMemory {
    fn new(
        policy: &DqnPolicy,
        states: usize,
        settings: &DqnSettings,
        schedule: &FaultSchedule,
    ) -> Self {
        let struck = |buffer: &Buffer| schedule.plan().iter().any(|f| f.sites().reaches(buffer));
        let target = TargetNetwork::new(policy.network.clone(), states);
        let epsilon = epsilon_site();
        let replay = ReplayMemory::new(
            settings.replay_capacity,
            ReplayFormats::indices(settings.replay_reward_format),
        )
        .expect("the settings bound the replay capacity");
        let moments = moment_sites(policy, settings.optimizer);
        let moments_struck = moments.sites().any(struck);
        Self {
            target_struck: target.network.parameters().into_iter().any(struck),
            epsilon_struck: struck(&epsilon),
            moments_struck,
            target,
            epsilon,
            replay,
            moments,
        }
    }

    /// The sites training faults may strike, in slot order: the online network's, then the
    /// target network's parameters, the exploration rate, the replay memory and the moments.
    fn sites<'a>(&'a self, policy: &'a DqnPolicy) -> Vec<&'a Buffer> {
        let mut sites = policy.network.sites();
        sites.extend(self.target.network.parameters());
        sites.push(&self.epsilon);
        sites.extend(self.replay.sites());
        sites.extend(self.moments.sites());
        sites
    }

    /// [`sites`](Self::sites), to write.
    fn sites_mut<'a>(&'a mut self, policy: &'a mut DqnPolicy) -> Vec<&'a mut Buffer> {
        let mut sites = policy.network.sites_mut();
        sites.extend(self.target.network.parameters_mut());
        sites.push(&mut self.epsilon);
        sites.extend(self.replay.sites_mut());
        sites.extend(self.moments.sites_mut());
        sites
    }

    /// After faults changed the sites: the target values recomputed from the struck target
    /// network, the struck moments copied into `optimizer` (both exact no-ops where nothing
    /// changed them).
    fn refresh(&mut self, optimizer: &mut OptimizerState) {
        if self.target_struck {
            self.target.refresh();
        }
        if self.moments_struck {
            self.moments.load_into(optimizer);
        }
    }

    /// The exploration rate a step acts with: the stored word where faults reach it, else
    /// `rate` itself (fp32 would round the f64 rate every other run keeps).
    fn epsilon(&self, rate: f64) -> f64 {
        if self.epsilon_struck {
            f64::from(self.epsilon.values()[0])
        } else {
            rate
        }
    }
}

/// A transition as the replay memory reads it back, states as indices.
#[derive(Debug, Clone, Copy)]
struct Sampled {
    state: u32,
    action: u8,
    reward: f32,
    next: u32,
    terminal: bool,
}

/// The optimizer's moments as sites, named after the online network's parameters (none for
/// SGD, which keeps no moments).
fn moment_sites(policy: &DqnPolicy, optimizer: OptimizerKind) -> MomentSites {
    if optimizer == OptimizerKind::Sgd {
        return MomentSites::none();
    }
    MomentSites::new(
        policy
            .network
            .parameters()
            .into_iter()
            .map(|b| (b.name(), b.len())),
    )
}

/// Trains DQN on `world`, injecting `schedule`'s faults into the online network when due
/// (as the tabular agent does). A pure function of its arguments; `seed` gives the
/// `"init"`, `"exploration"` and `"faults"` streams.
pub fn train_dqn(
    world: &GridWorld,
    settings: &DqnSettings,
    schedule: &FaultSchedule,
    seed: TrialSeed,
) -> Result<DqnRun> {
    DqnTraining::new(world, settings, schedule, seed)?.finish()
}

/// A DQN training run in progress (what [`train_dqn`] runs from start to end): it can stop
/// at the start of an episode ([`run_until`](Self::run_until)), be copied there, and a
/// fault-free run's copy can take a fault that is due no earlier
/// ([`fork`](Self::fork)). A run stopped, copied or forked on the way ends with the
/// records of the run made in one go with the same arguments, to the bit: every random
/// number comes from the seed's streams, and a fault's stream draws nothing before the
/// fault is due.
#[derive(Debug, Clone)]
pub struct DqnTraining {
    world: GridWorld,
    settings: DqnSettings,
    seed: TrialSeed,
    policy: DqnPolicy,
    optimizer: OptimizerState,
    agent_rng: TrialRng,
    clock: Clock,
    memory: LearnerMemory,
    /// Whether the schedule has one-read faults (only their end changes the learner's
    /// sites after a step).
    one_read: bool,
    faults: TrainingFaults,
    /// Whether the schedule has no faults at all (the run [`fork`](Self::fork) copies).
    fault_free: bool,
    /// The next episode to run.
    episode: u64,
    episode_rewards: Vec<f32>,
    greedy_success: Vec<bool>,
    adaptive: Option<AdaptiveExploration>,
    exploration_rates: Vec<f32>,
    learn_steps: u32,
    /// Robust learning: the noisy copy every learning step computes on, and its stream.
    robust: Option<(NoisyTwin<Mlp>, TrialRng)>,
    scratch: LearningScratch,
}

/// A learning step's working memory, kept between steps so the loop allocates nothing.
#[derive(Debug, Clone, Default)]
struct LearningScratch {
    hot: Vec<u32>,
    cache: Cache,
    gradients: Gradients,
    grad: Vec<f32>,
    targets: Vec<f32>,
    picked: Vec<Option<Sampled>>,
}

impl DqnTraining {
    /// A run of `settings` on `world` under `schedule`'s faults from `seed`, before its
    /// first episode (static faults already in). Errors as [`train_dqn`]'s: bad settings,
    /// a memory too large, a fault outside the run or matching no site.
    pub fn new(
        world: &GridWorld,
        settings: &DqnSettings,
        schedule: &FaultSchedule,
        seed: TrialSeed,
    ) -> Result<Self> {
        settings.validate()?;
        let states = world.states();
        settings.check_memory(states)?;
        let mut policy = DqnPolicy::new(states, settings, seed)?;
        let mut optimizer = policy
            .network
            .optimizer(settings.optimizer.with_rate(settings.learning_rate));
        let agent_rng = seed.stream("exploration");
        Self::check_schedule(world, settings, schedule)?;
        // The learner's own memory beside the online network (apart sites: only patterns
        // that name them reach them, so every other fault draws as before they existed).
        let mut memory = LearnerMemory::new(&policy, states, settings, schedule);
        let mut faults = TrainingFaults::new(schedule, &memory.sites(&policy), seed)?;
        let applied = faults.log().applied;
        faults.start(&mut memory.sites_mut(&mut policy))?;
        if faults.log().applied != applied {
            memory.refresh(&mut optimizer);
        }
        let robust = settings
            .robust
            .map(|r| {
                NoisyTwin::new(r, &policy.network, "*").map(|twin| (twin, seed.stream("robust")))
            })
            .transpose()?;
        let batch = settings.batch;
        Ok(Self {
            world: world.clone(),
            settings: settings.clone(),
            seed,
            policy,
            optimizer,
            agent_rng,
            clock: Clock::default(),
            memory,
            one_read: schedule.has_one_read_faults(),
            faults,
            fault_free: schedule.plan().is_empty(),
            episode: 0,
            episode_rewards: Vec::with_capacity(settings.episodes as usize),
            greedy_success: Vec::new(),
            adaptive: settings
                .adaptive
                .map(|a| AdaptiveExploration::new(settings.epsilon, a)),
            exploration_rates: Vec::with_capacity(settings.episodes as usize),
            learn_steps: 0,
            robust,
            scratch: LearningScratch {
                hot: Vec::with_capacity(batch),
                grad: vec![0.0; batch * ACTIONS],
                targets: vec![0.0; batch * ACTIONS],
                picked: Vec::with_capacity(batch),
                ..LearningScratch::default()
            },
        })
    }

    /// [`Error`] for a fault timed past the run's episodes or steps.
    fn check_schedule(
        world: &GridWorld,
        settings: &DqnSettings,
        schedule: &FaultSchedule,
    ) -> Result<()> {
        let episodes = settings.episodes as u64;
        schedule.check_within(
            Some(episodes),
            Some(episodes * settings.train_cap(world) as u64),
        )?;
        Ok(())
    }

    /// The next episode to run (the episodes run so far); the settings' `episodes` at the
    /// end.
    pub fn episode(&self) -> u64 {
        self.episode
    }

    /// A copy of this fault-free run from here on under `schedule`'s faults, the seed the
    /// same: the run [`DqnTraining::new`] with `schedule` would be at this episode, to the
    /// bit, so finishing it gives that run's records. `Ok(None)` where that does not hold:
    /// this run has faults, or `schedule` has a fault not timed to an episode from here on,
    /// a one-read fault, or a fault in the learner's own memory (target network,
    /// exploration rate, replay, moments), whose upkeep a fault-free run skips. Errors as
    /// [`DqnTraining::new`]'s for a fault outside the run or matching no site.
    pub fn fork(&self, schedule: &FaultSchedule) -> Result<Option<Self>> {
        Self::check_schedule(&self.world, &self.settings, schedule)?;
        let later = |spec: &navfi_core::FaultSpec| matches!(spec.timing(), navfi_core::Timing::AtEpisode(k) if k >= self.episode);
        let states = self.world.states();
        let memory = LearnerMemory::new(&self.policy, states, &self.settings, schedule);
        if !self.fault_free
            || !schedule.plan().iter().all(later)
            || schedule.has_one_read_faults()
            || memory.target_struck
            || memory.epsilon_struck
            || memory.moments_struck
        {
            return Ok(None);
        }
        let mut fork = self.clone();
        fork.faults = TrainingFaults::new(schedule, &fork.memory.sites(&fork.policy), self.seed)?;
        // Static faults: none here (every fault is timed to an episode), as the whole run
        // would have found at its start.
        fork.faults
            .start(&mut fork.memory.sites_mut(&mut fork.policy))?;
        fork.fault_free = schedule.plan().is_empty();
        Ok(Some(fork))
    }

    /// Runs the episodes before `episode` (none if the run is there or past it; at most
    /// to the settings' `episodes`).
    pub fn run_until(&mut self, episode: u64) -> Result<()> {
        let end = episode.min(self.settings.episodes as u64);
        while self.episode < end {
            self.run_episode()?;
        }
        Ok(())
    }

    /// Runs the remaining episodes; the run's policy and records.
    pub fn finish(mut self) -> Result<DqnRun> {
        self.run_until(self.settings.episodes as u64)?;
        Ok(DqnRun {
            policy: self.policy,
            episode_rewards: self.episode_rewards,
            greedy_success: self.greedy_success,
            steps: self.clock.step,
            injections: self.faults.finish(),
            exploration_rates: self.exploration_rates,
            exploration_events: self.adaptive.map(|a| a.events).unwrap_or_default(),
            replay_rejected: self.memory.replay.rejected(),
        })
    }

    fn run_episode(&mut self) -> Result<()> {
        let Self {
            world,
            settings,
            policy,
            optimizer,
            agent_rng,
            clock,
            memory,
            one_read,
            faults,
            episode_rewards,
            greedy_success,
            adaptive,
            exploration_rates,
            learn_steps,
            robust,
            scratch,
            ..
        } = self;
        let LearningScratch {
            hot,
            cache,
            gradients,
            grad,
            targets,
            picked,
        } = scratch;
        let (episode, one_read) = (self.episode, *one_read);
        let states = world.states();
        let (batch, gamma) = (settings.batch, settings.discount);
        let cap = settings.train_cap(world);
        let eval_cap = settings.eval_cap(world);
        let is_state = |s: &[f32]| s[0] >= 0.0 && s[0] < states as f32;
        clock.episode = episode;
        let rate = adaptive
            .as_ref()
            .map_or_else(|| settings.epsilon.rate(episode), |a| a.rate());
        memory.epsilon.write(0, &[rate as f32]);
        let applied = faults.log().applied;
        faults.episode_start(*clock, &mut memory.sites_mut(policy))?;
        if faults.log().applied != applied {
            memory.refresh(optimizer);
        }
        let mut epsilon = memory.epsilon(rate);
        exploration_rates.push(epsilon as f32);
        optimizer.set_learning_rate(settings.learning_rate_at(episode));
        let mut tie_tolerance = settings.tie_tolerance_at(epsilon);
        let mut state = world.start();
        let mut reward = 0.0;
        for _ in 0..cap {
            let applied = faults.log().applied;
            faults.before_step(*clock, || memory.sites_mut(policy))?;
            if faults.log().applied != applied {
                memory.refresh(optimizer);
                epsilon = memory.epsilon(rate);
                tie_tolerance = settings.tie_tolerance_at(epsilon);
            }
            let action = if agent_rng.random::<f64>() < epsilon {
                agent_rng.random_range(0..ACTIONS)
            } else {
                let q = policy.q_values(state, &mut |_| {});
                greedy_near_ties(&q, tie_tolerance, agent_rng)
            };
            let step = world.step(state, action);
            memory.replay.push(
                &[state as f32],
                action as u8,
                step.reward,
                &[step.next as f32],
                step.outcome != Outcome::Continue,
            );
            clock.step += 1;
            reward += step.reward;
            state = step.next as usize;
            if memory.replay.len() >= settings.warmup.max(batch)
                && clock.step.is_multiple_of(settings.learn_every as u64)
            {
                // A batch of transitions; the states are one-hot inputs, passed as indices. A
                // rejected read keeps its row's outputs as targets: no gradient from it.
                picked.clear();
                for _ in 0..batch {
                    let slot = agent_rng.random_range(0..memory.replay.len());
                    picked.push(
                        memory
                            .replay
                            .read(slot, ACTIONS, is_state)
                            .map(|t| Sampled {
                                state: t.state[0] as u32,
                                action: t.action,
                                reward: t.reward,
                                next: t.next[0] as u32,
                                terminal: t.terminal,
                            }),
                    );
                }
                hot.clear();
                hot.extend(picked.iter().map(|t| t.map_or(0, |t| t.state)));
                // The network this step's passes run on: the online one, or (robust
                // learning) a copy of it with fresh flips in its parameters.
                let learner = match robust {
                    Some((twin, stream)) => {
                        twin.network_mut().copy_parameters_from(&policy.network);
                        twin.perturb(stream)
                    }
                    None => &mut policy.network,
                };
                learner.forward_batch_one_hot(hot, cache);
                targets.copy_from_slice(cache.output());
                for (b, t) in picked.iter().enumerate() {
                    let Some(t) = t else { continue };
                    let future = if t.terminal {
                        0.0
                    } else {
                        gamma * memory.target.best(t.next)
                    };
                    targets[b * ACTIONS + t.action as usize] = t.reward + future;
                }
                loss::huber(cache.output(), targets, 1.0, grad);
                learner.backward(cache, grad, gradients);
                policy.network.apply(optimizer, gradients, agent_rng);
                if let Some(bound) = robust.as_ref().and_then(|(twin, _)| twin.clip) {
                    clip_parameters(policy.network.parameters_mut(), bound);
                }
                if memory.moments_struck {
                    memory.moments.store_from(optimizer);
                }
                *learn_steps += 1;
                if learn_steps.is_multiple_of(settings.target_sync) {
                    memory.target.sync(&policy.network);
                }
            }
            faults.after_step(|| memory.sites_mut(policy));
            if one_read {
                memory.refresh(optimizer);
                epsilon = memory.epsilon(rate);
                tie_tolerance = settings.tie_tolerance_at(epsilon);
            }
            if step.outcome != Outcome::Continue {
                break;
            }
        }
        episode_rewards.push(reward);
        // The greedy rollout writes only the inference buffers and draws nothing.
        end_training_episode(
            episode,
            reward,
            settings.track_greedy,
            adaptive.as_mut(),
            greedy_success,
            || greedy_rollout_dqn(world, policy, eval_cap),
        );
        self.episode += 1;
        Ok(())
    }
}

/// The greedy rollout of `policy` from the source, at most `cap` steps, no faults injected.
pub fn greedy_rollout_dqn(world: &GridWorld, policy: &mut DqnPolicy, cap: u32) -> Rollout {
    greedy_rollout_network(world, policy, cap)
}

/// Evaluates `policy` greedily in `rollouts` independent rollouts, each on a fresh copy of
/// the network, under `schedule`'s inference faults from `seed`'s `"faults"` stream:
/// - `Static` ones (transient-M flips, stuck-at bits; in any site) hit the copy before the
///   rollout starts. Stuck bits in an inference buffer survive every pass's writes.
/// - step-timed ones in the parameters are injected before each step (one-read faults end
///   with it); step-timed ones in an inference buffer (input, activations, output) are
///   injected right after the pass writes it and before the next layer reads it (dynamic
///   injection). An exact count is drawn within the parameters, or within one buffer.
///
/// With `safeguard` a guard, the range guard of the paper's Sec. 5.2 (or the Ranger-style clip) checks
/// every parameter after injection and every inference buffer after each pass writes it,
/// against its profile (e.g. [`DqnPolicy::profile`], made once after training) widened by
/// 1.1 (fixed point: sign and integer bits only); with a code, every site sits in a memory
/// under it (see [`Safeguard`]). `policy` itself is left as it was.
pub fn evaluate_dqn(
    world: &GridWorld,
    policy: &DqnPolicy,
    settings: &DqnSettings,
    schedule: &FaultSchedule,
    seed: TrialSeed,
    rollouts: u32,
    safeguard: Option<Safeguard>,
) -> Result<Evaluation> {
    evaluate_network(
        world,
        policy,
        settings.eval_cap(world),
        schedule,
        seed,
        rollouts,
        safeguard,
    )
}

impl NetworkPolicy for DqnPolicy {
    fn sites(&self) -> Vec<&Buffer> {
        self.network.sites()
    }
    fn sites_mut(&mut self) -> Vec<&mut Buffer> {
        DqnPolicy::sites_mut(self)
    }
    fn parameter_count(&self) -> usize {
        self.network.parameters().len()
    }
    fn decide_with(&mut self, state: usize, hook: &mut dyn FnMut(&mut Buffer)) -> Decision {
        DqnPolicy::decide_with(self, state, hook)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gridworld::GridMap;

    #[test]
    fn faults_land_in_the_online_network() {
        let world = GridWorld::new(GridMap::parse("S..\n.H.\n..G\n", "tiny").unwrap());
        let settings = DqnSettings {
            episodes: 20,
            hidden: 8,
            warmup: 32,
            ..DqnSettings::default()
        };
        let schedule = FaultSchedule::new(vec!["stuck1:count=5:site=fc1.weights".parse().unwrap()]);
        let run = train_dqn(&world, &settings, &schedule, TrialSeed::from_value(2)).unwrap();
        assert_eq!(run.injections.applied, 5);
        assert_eq!(
            run.policy.network().layers()[0].weights.stuck_bit_count(),
            5
        );
        let words = run.policy.network().layers()[0].weights.words();
        for fault in &run.injections.faults.faults {
            assert_eq!(words[fault.index as usize] >> fault.bit & 1, 1);
        }
    }

    #[test]
    fn a_fault_free_run_forked_at_an_episode_ends_as_the_faulty_run_made_whole() {
        let world = GridWorld::new(GridMap::parse("S.H\n...\nH.G\n", "small").unwrap());
        let settings = DqnSettings {
            episodes: 40,
            hidden: 8,
            warmup: 32,
            track_greedy: true,
            ..DqnSettings::default()
        };
        let seed = TrialSeed::from_value(5);
        let none = FaultSchedule::default();
        let whole =
            |schedule: &FaultSchedule| train_dqn(&world, &settings, schedule, seed).unwrap();
        let same = |a: &DqnRun, b: &DqnRun| {
            assert_eq!(a.policy, b.policy);
            assert_eq!(a.episode_rewards, b.episode_rewards);
            assert_eq!(a.greedy_success, b.greedy_success);
            assert_eq!(a.exploration_rates, b.exploration_rates);
            assert_eq!((a.steps, a.replay_rejected), (b.steps, b.replay_rejected));
            assert_eq!(a.injections.faults.faults, b.injections.faults.faults);
        };
        let mut prefix = DqnTraining::new(&world, &settings, &none, seed).unwrap();
        prefix.run_until(25).unwrap();
        assert_eq!(prefix.episode(), 25);
        for text in [
            "flip:ber=0.05:episode=25:site=fc*",
            "flip:ber=0.2:episode=30:site=fc1.weights",
            "flip:count=3:episode=25:site=replay.*",
        ] {
            let schedule = FaultSchedule::new(vec![text.parse().unwrap()]);
            let forked = prefix
                .fork(&schedule)
                .unwrap()
                .expect(text)
                .finish()
                .unwrap();
            assert!(forked.injections.applied > 0, "{text}");
            same(&forked, &whole(&schedule));
        }
        // The fault-free run itself, stopped and copied on the way.
        same(&prefix.clone().finish().unwrap(), &whole(&none));
        // Refused: a fault due before the copy's episode, from the start, or in a site a
        // fault-free run does not keep up (the stored exploration rate); a faulty copy.
        for text in [
            "flip:ber=0.05:episode=10:site=fc*",
            "stuck1:ber=0.01:site=fc*",
            "flip:count=1:episode=30:site=epsilon",
        ] {
            let schedule = FaultSchedule::new(vec![text.parse().unwrap()]);
            assert!(prefix.fork(&schedule).unwrap().is_none(), "{text}");
        }
        let late = FaultSchedule::new(vec!["flip:ber=0.05:episode=30:site=fc*".parse().unwrap()]);
        let faulty = prefix.fork(&late).unwrap().unwrap();
        assert!(faulty.fork(&late).unwrap().is_none());
        // A fault past the run is the error the whole run gives.
        let past = FaultSchedule::new(vec!["flip:ber=0.05:episode=40:site=fc*".parse().unwrap()]);
        assert!(prefix.fork(&past).is_err());
        assert!(train_dqn(&world, &settings, &past, seed).is_err());
    }
}
