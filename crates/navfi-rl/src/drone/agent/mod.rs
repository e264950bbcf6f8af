//! The drone's C3F2 Double DQN agent (../shared/spec/drone.md): experience replay, a target
//! network, the original's rising greedy probability, Huber loss on the TD error (clipped to
//! +-1 by the loss's linear part), trained offline end to end ([`Trainable::All`]) or
//! fine-tuned with conv1-conv3 frozen ([`Trainable::Head`]), where the conv features of
//! every stored state are cached so that a learning step costs two dense layers.
//!
//! A run is resumable exactly: every random draw of iteration `t` comes from the stream
//! `iteration/t` of the run's seed, the replay memory stores poses (frames and features are
//! pure functions of a pose and the frozen layers, rebuilt on restore), and a
//! [`Snapshot`] holds the rest. `train`ing to N iterations, or to K, snapshotting, restoring
//! and going on to N, give the same network bit for bit.
//!
//! Observations: the frame's colour quantised to 8 bits a channel (a camera's image), then
//! standardised per image (mean 0, standard deviation 1), as the original feeds its network.

use crate::drone::camera::{self, Frame};
use crate::drone::maps::DroneMap;
use crate::drone::world::VoxelWorld;
use crate::drone::{ACTIONS, Flight, Pose, fly, obstacle_measure, reward, step};
use crate::error::{Error, Result, bad_setting};
use crate::inference::InferenceFaults;
use crate::schedule::{Clock, FaultSchedule, InjectionLog, PreparedSchedule};
use navfi_core::{Format, Moment, TrialRng, TrialSeed};
use navfi_nn::c3f2::{C3f2, C3f2Cache, C3f2Gradients, INPUTS, OUTPUTS};
use navfi_nn::guard::RangeProfile;
use navfi_nn::{Formats, Optimizer, OptimizerState, PolicyFile, loss};
use rand::RngExt;
use serde::{Deserialize, Serialize};

/// Which layers learn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Trainable {
    /// Every layer (offline training; the replay holds 8-bit frames).
    All,
    /// fc1 and fc2, conv1-conv3 frozen (fine-tuning; the replay holds conv features).
    Head,
}

/// Settings of a drone training run; [`Default`] is what we train with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DroneSettings {
    /// The map: `long` or `vanleer`.
    pub map: String,
    /// Environment steps of the run.
    pub iterations: u64,
    /// Which layers learn.
    pub trainable: Trainable,
    /// Replay memory, in transitions.
    pub replay_capacity: usize,
    /// Transitions per learning step.
    pub batch: usize,
    /// Environment steps between learning steps.
    pub learn_every: u64,
    /// Steps before learning starts (and before the greedy probability rises).
    pub warmup: u64,
    /// The step by which the greedy probability reaches `1 - e^-2` (the original's b).
    pub ramp_end: u64,
    /// The greedy probability's cap (the random-action rate never falls below 1 - cap).
    pub greedy_cap: f64,
    /// Discount gamma.
    pub discount: f32,
    /// Adam's step size.
    pub learning_rate: f32,
    /// Learning steps between target network syncs.
    pub target_sync: u64,
    /// Steps of a training episode before it is cut (not a terminal state).
    pub episode_cap: u32,
    /// Formats of the weights and the inference buffers.
    pub weight_format: Format,
    /// Format of the inference buffers.
    pub activation_format: Format,
}

impl Default for DroneSettings {
    fn default() -> Self {
        Self {
            map: "long".into(),
            iterations: 20_000,
            trainable: Trainable::All,
            replay_capacity: 10_000,
            batch: 32,
            learn_every: 2,
            warmup: 1_000,
            ramp_end: 15_000,
            greedy_cap: 0.95,
            discount: 0.99,
            learning_rate: 1e-4,
            target_sync: 500,
            episode_cap: 500,
            weight_format: Format::fixed(1, 4, 11),
            activation_format: Format::fixed(1, 7, 8),
        }
    }
}

impl DroneSettings {
    /// [`Error::BadSetting`] for a setting out of range.
    pub fn validate(&self) -> Result<()> {
        if DroneMap::named(&self.map).is_none() {
            return bad_setting("map", self.map.clone(), "is not long or vanleer");
        }
        if self.batch == 0 || self.replay_capacity < self.batch {
            return bad_setting(
                "batch",
                self.batch.to_string(),
                "must be at least 1 and at most replay_capacity",
            );
        }
        if self.learn_every == 0 || self.target_sync == 0 || self.episode_cap == 0 {
            return bad_setting(
                "learn_every",
                self.learn_every.to_string(),
                "learn_every, target_sync and episode_cap must be at least 1",
            );
        }
        if self.ramp_end <= self.warmup {
            return bad_setting(
                "ramp_end",
                self.ramp_end.to_string(),
                "must be after warmup",
            );
        }
        if !(0.0..=1.0).contains(&self.greedy_cap) || !(0.0..=1.0).contains(&self.discount) {
            return bad_setting(
                "greedy_cap",
                self.greedy_cap.to_string(),
                "greedy_cap and discount must be in [0, 1]",
            );
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return bad_setting(
                "learning_rate",
                self.learning_rate.to_string(),
                "must be positive",
            );
        }
        Ok(())
    }

    /// The probability of acting greedily at step `t`: 0 before the warm-up, then
    /// `1 - exp(-2 (t - w) / (b - w))`, capped.
    pub fn greedy_probability(&self, t: u64) -> f64 {
        if t < self.warmup {
            return 0.0;
        }
        let progress = (t - self.warmup) as f64 / (self.ramp_end - self.warmup) as f64;
        (1.0 - (-2.0 * progress).exp()).min(self.greedy_cap)
    }

    fn formats(&self) -> Formats {
        Formats {
            weights: self.weight_format,
            activations: self.activation_format,
        }
    }
}

/// The network input of `frame`: colour quantised to 8 bits, standardised per image.
pub fn observe(frame: &Frame, out: &mut [f32]) {
    let quantised = frame
        .rgb
        .iter()
        .map(|&v| (v.clamp(0.0, 1.0) * 255.0).round());
    for (o, q) in out.iter_mut().zip(quantised) {
        *o = q / 255.0;
    }
    standardise(out);
}

fn standardise(values: &mut [f32]) {
    let n = values.len() as f64;
    let mean = values.iter().map(|&v| v as f64).sum::<f64>() / n;
    let variance = values
        .iter()
        .map(|&v| (v as f64 - mean).powi(2))
        .sum::<f64>()
        / n;
    let scale = 1.0 / variance.sqrt().max(1e-6);
    for v in values {
        *v = ((*v as f64 - mean) * scale) as f32;
    }
}

/// One stored transition; its frames (or features) are rebuilt from the poses.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Transition {
    /// Where the drone was.
    pub pose: Pose,
    /// What it did.
    pub action: u8,
    /// What it got.
    pub reward: f32,
    /// Where it went.
    pub next: Pose,
    /// The episode ended there (crash or collision; not the step cap).
    pub terminal: bool,
}

/// One finished training episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    /// The iteration it ended at.
    pub iteration: u64,
    /// Horizontal distance flown, metres.
    pub distance: f32,
    /// Steps.
    pub steps: u32,
    /// Sum of rewards.
    pub reward: f32,
}

/// Everything of a run but its network and optimizer state (which travel as buffers).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    /// The run's settings.
    pub settings: DroneSettings,
    /// The run's seed.
    pub seed: u64,
    /// Iterations done.
    pub iteration: u64,
    /// Learning steps done.
    pub learn_steps: u64,
    /// Episodes started.
    pub episodes_started: u64,
    /// The current pose (`None` between episodes).
    pub pose: Option<Pose>,
    /// Steps of the current episode.
    pub episode_steps: u32,
    /// Distance of the current episode.
    pub episode_distance: f32,
    /// Reward of the current episode.
    pub episode_reward: f32,
    /// The replay memory in ring order and the ring's next slot.
    pub replay: Vec<Transition>,
    /// The next slot to overwrite once the replay is full.
    pub replay_next: usize,
    /// Finished episodes.
    pub episodes: Vec<Episode>,
    /// The optimizer's step count.
    pub optimizer_step: i32,
}

/// What the replay keeps of each transition's two states: 8-bit frames (offline) or conv
/// features (fine-tuning).
enum Payload {
    Frames(Vec<[Vec<u8>; 2]>),
    Features(Vec<[Vec<f32>; 2]>),
}

/// What [`DroneTrainer::stored`] gives: frames (offline) or features (fine-tuning).
type Stored = (Option<[Vec<u8>; 2]>, Option<[Vec<f32>; 2]>);

/// The last step's next state, which is the next step's state unless the episode ended:
/// frames are pure functions of a pose and conv features of frozen layers, so reusing them
/// changes nothing but the time.
struct Carried {
    pose: Pose,
    frame: Frame,
    features: Option<Vec<f32>>,
}

/// Faults a run injects into its online network as it trains (see
/// [`train_under_faults`]); not part of snapshots.
struct TrainingFaults {
    schedule: PreparedSchedule,
    rng: TrialRng,
    log: InjectionLog,
}

/// A drone training run in progress.
pub struct DroneTrainer {
    carried: Option<Carried>,
    faults: Option<TrainingFaults>,
    settings: DroneSettings,
    seed: TrialSeed,
    world: VoxelWorld,
    spawns: Vec<Pose>,
    online: C3f2,
    target: C3f2,
    optimizer: OptimizerState,
    state: Snapshot,
    payload: Payload,
    // Scratch, reused every step.
    observation: Vec<f32>,
    inputs: Vec<f32>,
    next_inputs: Vec<f32>,
    cache: C3f2Cache,
    next_cache: C3f2Cache,
    target_cache: C3f2Cache,
    gradients: C3f2Gradients,
    grad: Vec<f32>,
    targets: Vec<f32>,
    picked: Vec<usize>,
}

impl DroneTrainer {
    /// A fresh run: the network initialised from `seed`'s `"init"` stream (or `start`'s
    /// parameters, e.g. an offline policy to fine-tune, copied into the run's formats).
    pub fn new(settings: DroneSettings, seed: TrialSeed, start: Option<&C3f2>) -> Result<Self> {
        settings.validate()?;
        let map = DroneMap::named(&settings.map).expect("validated");
        let mut online = C3f2::new(settings.formats(), &mut seed.stream("init"))?;
        if let Some(start) = start {
            online.copy_parameters_from(start, false);
        }
        let target = online.clone();
        let optimizer = match settings.trainable {
            Trainable::All => online.optimizer(Optimizer::adam(settings.learning_rate)),
            Trainable::Head => online.head_optimizer(Optimizer::adam(settings.learning_rate)),
        };
        let payload = match settings.trainable {
            Trainable::All => Payload::Frames(Vec::new()),
            Trainable::Head => Payload::Features(Vec::new()),
        };
        let state = Snapshot {
            settings: settings.clone(),
            seed: seed.value(),
            iteration: 0,
            learn_steps: 0,
            episodes_started: 0,
            pose: None,
            episode_steps: 0,
            episode_distance: 0.0,
            episode_reward: 0.0,
            replay: Vec::new(),
            replay_next: 0,
            episodes: Vec::new(),
            optimizer_step: 0,
        };
        Ok(Self {
            carried: None,
            faults: None,
            world: map.world(),
            spawns: map.spawns,
            settings,
            seed,
            online,
            target,
            optimizer,
            state,
            payload,
            observation: vec![0.0; INPUTS],
            inputs: Vec::new(),
            next_inputs: Vec::new(),
            cache: C3f2Cache::default(),
            next_cache: C3f2Cache::default(),
            target_cache: C3f2Cache::default(),
            gradients: C3f2Gradients::default(),
            grad: Vec::new(),
            targets: Vec::new(),
            picked: Vec::new(),
        })
    }

    /// The online network (the policy).
    pub fn network(&self) -> &C3f2 {
        &self.online
    }

    /// The target network.
    pub fn target(&self) -> &C3f2 {
        &self.target
    }

    /// The optimizer's state.
    pub fn optimizer(&self) -> &OptimizerState {
        &self.optimizer
    }

    /// The run's settings.
    pub fn settings(&self) -> &DroneSettings {
        &self.settings
    }

    /// Iterations done.
    pub fn iteration(&self) -> u64 {
        self.state.iteration
    }

    /// Finished training episodes.
    pub fn episodes(&self) -> &[Episode] {
        &self.state.episodes
    }

    /// Everything but the networks and the optimizer moments (see [`restore`](Self::restore)).
    pub fn snapshot(&self) -> Snapshot {
        let mut snapshot = self.state.clone();
        snapshot.optimizer_step = self.optimizer.moments().0;
        snapshot
    }

    /// A run resumed from `snapshot`, the online and target networks' parameters and the
    /// optimizer moments it was taken with. Rebuilds the replay's frames or features from
    /// its poses. Errors on shapes that do not fit.
    pub fn restore(
        snapshot: Snapshot,
        online: &C3f2,
        target: &C3f2,
        first: Vec<Vec<f32>>,
        second: Vec<Vec<f32>>,
    ) -> Result<Self> {
        let seed = TrialSeed::from_value(snapshot.seed);
        let mut run = Self::new(snapshot.settings.clone(), seed, Some(online))?;
        run.target.copy_parameters_from(target, false);
        run.optimizer
            .restore_moments(snapshot.optimizer_step, first, second)
            .map_err(|reason| Error::Checkpoint { reason })?;
        if snapshot.replay.len() > run.settings.replay_capacity {
            return Err(Error::Checkpoint {
                reason: format!(
                    "{} stored transitions for a replay of {}",
                    snapshot.replay.len(),
                    run.settings.replay_capacity
                ),
            });
        }
        for transition in &snapshot.replay {
            let frames = [transition.pose, transition.next].map(|p| camera::render(&run.world, &p));
            let stored = run.stored(&frames, None);
            match &mut run.payload {
                Payload::Frames(frames) => frames.push(stored.0.expect("frames")),
                Payload::Features(features) => features.push(stored.1.expect("features")),
            }
        }
        run.state = snapshot;
        Ok(run)
    }

    /// What the replay keeps of a transition's two frames (`known`: the first frame's
    /// features, when already computed).
    fn stored(&mut self, frames: &[Frame; 2], known: Option<Vec<f32>>) -> Stored {
        match self.settings.trainable {
            Trainable::All => (
                Some(frames.each_ref().map(|f| {
                    f.rgb
                        .iter()
                        .map(|&v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
                        .collect()
                })),
                None,
            ),
            Trainable::Head => {
                let mut features_of = |frame: &Frame| {
                    observe(frame, &mut self.observation);
                    self.online.forward(&self.observation, &mut |_| {});
                    self.online.features().to_vec()
                };
                let first = known.unwrap_or_else(|| features_of(&frames[0]));
                (None, Some([first, features_of(&frames[1])]))
            }
        }
    }

    /// Runs iterations until `iterations` are done (at most the settings' count).
    pub fn train_until(&mut self, iterations: u64) -> Result<()> {
        let end = iterations.min(self.settings.iterations);
        while self.state.iteration < end {
            self.iterate()?;
        }
        Ok(())
    }

    /// Injects the faults due at `moment` into the online network (none without faults).
    fn inject(&mut self, moment: Moment) -> Result<()> {
        let Some(faults) = self.faults.as_mut() else {
            return Ok(());
        };
        let clock = Clock {
            episode: self.state.episodes_started.saturating_sub(1),
            step: self.state.iteration,
        };
        // Most plans have no step faults: no gathering of sites every iteration then.
        if matches!(moment, Moment::Step(_)) && !faults.schedule.has_step_faults() {
            return Ok(());
        }
        let sites = &mut self.online.sites_mut();
        if matches!(moment, Moment::Step(_)) && faults.schedule.has_one_read_faults() {
            faults.schedule.end_step(sites);
        }
        faults
            .schedule
            .inject_due(moment, clock, sites, &mut faults.rng, &mut faults.log)?;
        Ok(())
    }

    /// One environment step, and a learning step when due.
    fn iterate(&mut self) -> Result<()> {
        let t = self.state.iteration;
        let mut rng = self.seed.stream(&format!("iteration/{t}"));
        let pose = match self.state.pose {
            Some(pose) => pose,
            None => {
                let spawn = self.spawns[self.state.episodes_started as usize % self.spawns.len()];
                self.state.episodes_started += 1;
                self.inject(Moment::EpisodeStart(self.state.episodes_started - 1))?;
                self.state.episode_steps = 0;
                self.state.episode_distance = 0.0;
                self.state.episode_reward = 0.0;
                spawn
            }
        };
        self.inject(Moment::Step(t))?;
        // The last step's next frame (and features) are this step's: reuse them.
        let (frame, known) = match self.carried.take().filter(|c| c.pose == pose) {
            Some(carried) => (carried.frame, carried.features),
            None => (camera::render(&self.world, &pose), None),
        };
        let greedy = rng.random::<f64>() < self.settings.greedy_probability(t);
        let action = if greedy {
            observe(&frame, &mut self.observation);
            let q = self.online.forward(&self.observation, &mut |_| {});
            greedy_action(q)
        } else {
            rng.random_range(0..ACTIONS)
        };
        let moved = step(&self.world, &pose, action, &mut rng);
        let next_frame = camera::render(&self.world, &moved.pose);
        let (r, crashed) = reward(moved.collided, obstacle_measure(&next_frame.depth));
        let terminal = moved.collided || crashed;
        self.state.episode_steps += 1;
        self.state.episode_distance += moved.distance;
        self.state.episode_reward += r;
        let transition = Transition {
            pose,
            action: action as u8,
            reward: r,
            next: moved.pose,
            terminal,
        };
        let frames = [frame, next_frame];
        let stored = self.stored(&frames, known);
        let [_, next_frame] = frames;
        self.carried = Some(Carried {
            pose: moved.pose,
            frame: next_frame,
            features: stored.1.as_ref().map(|f| f[1].clone()),
        });
        self.remember(transition, stored);
        let cut = self.state.episode_steps >= self.settings.episode_cap;
        if terminal || cut {
            self.state.episodes.push(Episode {
                iteration: t,
                distance: self.state.episode_distance,
                steps: self.state.episode_steps,
                reward: self.state.episode_reward,
            });
            self.state.pose = None;
        } else {
            self.state.pose = Some(moved.pose);
        }
        self.state.iteration += 1;
        if t + 1 >= self.settings.warmup
            && self.state.replay.len() >= self.settings.batch
            && (t + 1).is_multiple_of(self.settings.learn_every)
        {
            self.learn(&mut rng);
        }
        Ok(())
    }

    fn remember(&mut self, transition: Transition, stored: Stored) {
        let capacity = self.settings.replay_capacity;
        let slot = self.state.replay_next;
        if self.state.replay.len() < capacity {
            self.state.replay.push(transition);
        } else {
            self.state.replay[slot] = transition;
        }
        match &mut self.payload {
            Payload::Frames(frames) => {
                let value = stored.0.expect("frames");
                if frames.len() < capacity {
                    frames.push(value);
                } else {
                    frames[slot] = value;
                }
            }
            Payload::Features(features) => {
                let value = stored.1.expect("features");
                if features.len() < capacity {
                    features.push(value);
                } else {
                    features[slot] = value;
                }
            }
        }
        self.state.replay_next = (slot + 1) % capacity;
    }

    /// A Double DQN step: actions of the next states by the online network, their values by
    /// the target network.
    fn learn(&mut self, rng: &mut TrialRng) {
        let batch = self.settings.batch;
        let mut picked = std::mem::take(&mut self.picked);
        picked.clear();
        picked.extend((0..batch).map(|_| rng.random_range(0..self.state.replay.len())));
        match &self.payload {
            Payload::Frames(frames) => {
                self.inputs.resize(batch * INPUTS, 0.0);
                self.next_inputs.resize(batch * INPUTS, 0.0);
                for (b, &i) in picked.iter().enumerate() {
                    for (which, out) in [&mut self.inputs, &mut self.next_inputs]
                        .into_iter()
                        .enumerate()
                    {
                        let slot = &mut out[b * INPUTS..(b + 1) * INPUTS];
                        for (o, &v) in slot.iter_mut().zip(&frames[i][which]) {
                            *o = v as f32 / 255.0;
                        }
                        standardise(slot);
                    }
                }
                self.online
                    .forward_batch(&self.inputs, batch, &mut self.cache);
                self.online
                    .forward_batch(&self.next_inputs, batch, &mut self.next_cache);
                self.target
                    .forward_batch(&self.next_inputs, batch, &mut self.target_cache);
            }
            Payload::Features(features) => {
                let width = features.first().map_or(0, |f| f[0].len());
                self.inputs.resize(batch * width, 0.0);
                self.next_inputs.resize(batch * width, 0.0);
                for (b, &i) in picked.iter().enumerate() {
                    self.inputs[b * width..(b + 1) * width].copy_from_slice(&features[i][0]);
                    self.next_inputs[b * width..(b + 1) * width].copy_from_slice(&features[i][1]);
                }
                self.online.head_batch(&self.inputs, batch, &mut self.cache);
                self.online
                    .head_batch(&self.next_inputs, batch, &mut self.next_cache);
                self.target
                    .head_batch(&self.next_inputs, batch, &mut self.target_cache);
            }
        }
        self.targets.clear();
        self.targets.extend_from_slice(self.cache.output());
        let gamma = self.settings.discount;
        for (b, &i) in picked.iter().enumerate() {
            let t = self.state.replay[i];
            let row = |values: &[f32]| -> [f32; OUTPUTS] {
                values[b * OUTPUTS..(b + 1) * OUTPUTS]
                    .try_into()
                    .expect("25")
            };
            let best = greedy_action(&row(self.next_cache.output()));
            let future = if t.terminal {
                0.0
            } else {
                gamma * row(self.target_cache.output())[best]
            };
            self.targets[b * OUTPUTS + t.action as usize] = t.reward + future;
        }
        self.grad.resize(batch * OUTPUTS, 0.0);
        loss::huber(self.cache.output(), &self.targets, 1.0, &mut self.grad);
        match self.settings.trainable {
            Trainable::All => {
                self.online
                    .backward(&self.cache, &self.grad, &mut self.gradients);
                self.online.apply(&mut self.optimizer, &self.gradients, rng);
            }
            Trainable::Head => {
                self.online
                    .head_backward(&self.cache, &self.grad, &mut self.gradients);
                self.online
                    .apply_head(&mut self.optimizer, &self.gradients, rng);
            }
        }
        self.picked = picked;
        self.state.learn_steps += 1;
        if self
            .state
            .learn_steps
            .is_multiple_of(self.settings.target_sync)
        {
            let head_only = self.settings.trainable == Trainable::Head;
            self.target.copy_parameters_from(&self.online, head_only);
        }
    }
}

/// What [`train_under_faults`] produced.
pub struct FaultyTraining {
    /// The online network at the end, faults and stuck bits included.
    pub network: C3f2,
    /// The training episodes.
    pub episodes: Vec<Episode>,
    /// Iterations run.
    pub iterations: u64,
    /// What was injected.
    pub injections: InjectionLog,
}

/// A whole training run (from `start`'s parameters, if given) with `schedule`'s faults
/// injected into the online network when due, drawn from `seed`'s `"faults"` stream:
/// static ones before the first iteration, `episode=K` ones when episode K starts,
/// `step=K` ones before iteration K (one-read ones last that iteration). Target networks
/// copy what the online one holds. A pure function of its arguments; not resumable
/// (snapshots do not hold faults), which a campaign trial does not need.
pub fn train_under_faults(
    settings: DroneSettings,
    seed: TrialSeed,
    start: Option<&C3f2>,
    schedule: &FaultSchedule,
) -> Result<FaultyTraining> {
    let mut run = DroneTrainer::new(settings, seed, start)?;
    run.faults = Some(TrainingFaults {
        schedule: schedule.prepare(&run.online.sites())?,
        rng: seed.stream("faults"),
        log: InjectionLog::new(crate::tabular::FAULT_LIST_CAP),
    });
    run.inject(Moment::Start)?;
    run.train_until(run.settings.iterations)?;
    let faults = run.faults.take().expect("set above");
    if faults.schedule.has_one_read_faults() {
        faults.schedule.end_step(&mut run.online.sites_mut());
    }
    Ok(FaultyTraining {
        network: run.online,
        episodes: run.state.episodes,
        iterations: run.state.iteration,
        injections: faults.log,
    })
}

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
pub fn stored_profile(network: &C3f2, map: &DroneMap, seed: u64) -> RangeProfile {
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

/// The fault-free value range of every site of `network`: the parameters as stored, and each
/// inference buffer over passes on the frames seen from `poses`.
pub fn profile(network: &C3f2, world: &VoxelWorld, poses: &[Pose]) -> RangeProfile {
    let mut clean = network.clone();
    let mut profile = RangeProfile::default();
    for parameters in clean.parameters() {
        profile.observe(parameters);
    }
    let mut observation = vec![0.0; INPUTS];
    for pose in poses {
        observe(&camera::render(world, pose), &mut observation);
        clean.forward(&observation, &mut |buffer| profile.observe(buffer));
    }
    profile
}

/// Poses for a profile: `count` steps of a seeded random flight from each spawn (restarting
/// at the spawn after a collision), so the profile sees the views a policy meets.
pub fn profile_poses(
    world: &VoxelWorld,
    spawns: &[Pose],
    count: usize,
    seed: TrialSeed,
) -> Vec<Pose> {
    let mut rng = seed.stream("profile");
    let mut poses = Vec::new();
    for &spawn in spawns {
        let mut pose = spawn;
        for _ in 0..count {
            poses.push(pose);
            let moved = step(world, &pose, rng.random_range(0..ACTIONS), &mut rng);
            pose = if moved.collided { spawn } else { moved.pose };
        }
    }
    poses
}

/// One evaluation flight of `network` from `spawn` (stopping only on a collision, or at
/// `cap` steps) under `faults` (see [`crate::inference`]): a fresh copy of the network takes
/// the episode's static faults, every step its step faults, every pass its dynamic ones.
/// `noise` is the action noise's stream.
pub fn fly_under_faults(
    world: &VoxelWorld,
    network: &C3f2,
    spawn: Pose,
    cap: u32,
    faults: &mut InferenceFaults,
    episode: u64,
    noise: &mut TrialRng,
) -> Result<Flight> {
    let mut copy = network.clone();
    faults.start_episode(&mut copy.sites_mut(), episode)?;
    let mut observation = vec![0.0; INPUTS];
    let mut step = 0u64;
    let mut failure = Ok(());
    let flight = fly(world, spawn, cap, false, noise, |frame| {
        let clock = Clock { episode, step };
        step += 1;
        if faults.has_step_faults()
            && let Err(error) = faults.before_step(&mut copy.sites_mut(), clock)
        {
            failure = Err(error);
        }
        observe(frame, &mut observation);
        let action = greedy_action(copy.forward(&observation, &mut |b| faults.on_write(b, clock)));
        if let Err(error) = faults.take_failure() {
            failure = Err(error);
        }
        action
    });
    failure.map(|()| flight)
}

/// The largest Q-value's action (ties to the lowest, NaN never preferred).
pub fn greedy_action(q: &[f32]) -> usize {
    let mut best = 0;
    for (action, &value) in q.iter().enumerate().skip(1) {
        if value > q[best] || q[best].is_nan() {
            best = action;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny(trainable: Trainable) -> DroneSettings {
        DroneSettings {
            iterations: 24,
            trainable,
            replay_capacity: 16,
            batch: 4,
            learn_every: 2,
            warmup: 8,
            ramp_end: 16,
            target_sync: 3,
            episode_cap: 10,
            ..DroneSettings::default()
        }
    }

    fn words(network: &C3f2) -> Vec<Vec<u32>> {
        network
            .parameters()
            .iter()
            .map(|b| b.words().to_vec())
            .collect()
    }

    #[test]
    fn the_greedy_probability_rises_as_the_original_and_is_capped() {
        let s = DroneSettings {
            warmup: 5_000,
            ramp_end: 100_000,
            ..DroneSettings::default()
        };
        assert_eq!(s.greedy_probability(4_999), 0.0);
        assert_eq!(s.greedy_probability(5_000), 0.0);
        let mid = s.greedy_probability(52_500);
        assert!((mid - (1.0 - (-1.0f64).exp())).abs() < 1e-12, "{mid}");
        assert_eq!(s.greedy_probability(1_000_000), 0.95);
    }

    #[test]
    fn observations_are_standardised() {
        let frame = camera::render(
            &DroneMap::named("long").unwrap().world(),
            &DroneMap::named("long").unwrap().spawns[0],
        );
        let mut out = vec![0.0; INPUTS];
        observe(&frame, &mut out);
        let mean = out.iter().map(|&v| v as f64).sum::<f64>() / INPUTS as f64;
        let var = out.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / INPUTS as f64;
        assert!(
            mean.abs() < 1e-4 && (var - 1.0).abs() < 1e-3,
            "{mean} {var}"
        );
    }

    #[test]
    fn a_run_resumed_from_its_snapshot_equals_the_uninterrupted_run() {
        for trainable in [Trainable::Head, Trainable::All] {
            let settings = tiny(trainable);
            let seed = TrialSeed::from_value(4);
            let mut whole = DroneTrainer::new(settings.clone(), seed, None).unwrap();
            whole.train_until(24).unwrap();
            let mut first = DroneTrainer::new(settings.clone(), seed, None).unwrap();
            first.train_until(13).unwrap();
            let (_, m, v) = first.optimizer().moments();
            let mut resumed = DroneTrainer::restore(
                first.snapshot(),
                first.network(),
                first.target(),
                m.to_vec(),
                v.to_vec(),
            )
            .unwrap();
            resumed.train_until(24).unwrap();
            assert!(whole.state.learn_steps > 3, "{trainable:?}");
            assert_eq!(whole.snapshot(), resumed.snapshot(), "{trainable:?}");
            assert_eq!(
                words(whole.network()),
                words(resumed.network()),
                "{trainable:?}"
            );
            assert_eq!(
                words(whole.target()),
                words(resumed.target()),
                "{trainable:?}"
            );
        }
    }

    #[test]
    fn a_checkpoint_file_resumes_the_run_and_a_policy_file_restores_the_network() {
        let settings = tiny(Trainable::Head);
        let seed = TrialSeed::from_value(6);
        let mut whole = DroneTrainer::new(settings.clone(), seed, None).unwrap();
        whole.train_until(24).unwrap();
        let mut first = DroneTrainer::new(settings, seed, None).unwrap();
        first.train_until(11).unwrap();
        let mut resumed = DroneTrainer::from_checkpoint(&first.checkpoint_bytes()).unwrap();
        resumed.train_until(24).unwrap();
        assert_eq!(words(whole.network()), words(resumed.network()));
        let config = PolicyConfig {
            settings: whole.settings().clone(),
            seed: 6,
            iterations: 24,
            navfi_version: "test".into(),
        };
        let bytes = policy_bytes(whole.network(), &config, None);
        let (network, read) = load_policy(&bytes).unwrap();
        assert_eq!(read, config);
        assert_eq!(words(&network), words(whole.network()));
        // A checkpoint is not a policy, and a cut file is refused.
        assert!(load_policy(&first.checkpoint_bytes()).is_err());
        assert!(load_policy(&bytes[..bytes.len() - 1]).is_err());
    }

    #[test]
    fn fine_tuning_leaves_the_convolutions_alone() {
        let mut run =
            DroneTrainer::new(tiny(Trainable::Head), TrialSeed::from_value(5), None).unwrap();
        let before = words(run.network());
        run.train_until(24).unwrap();
        let after = words(run.network());
        assert_eq!(before[..6], after[..6], "conv1-conv3 frozen");
        assert_ne!(before[6..], after[6..], "fc1 and fc2 learn");
    }

    #[test]
    fn training_under_no_faults_is_the_plain_run() {
        let settings = tiny(Trainable::Head);
        let seed = TrialSeed::from_value(7);
        let mut plain = DroneTrainer::new(settings.clone(), seed, None).unwrap();
        plain.train_until(24).unwrap();
        let faulty = train_under_faults(settings, seed, None, &FaultSchedule::default()).unwrap();
        assert_eq!(words(&faulty.network), words(plain.network()));
        assert_eq!(faulty.episodes, plain.episodes());
        assert_eq!((faulty.iterations, faulty.injections.applied), (24, 0));
    }

    #[test]
    fn stuck_bits_survive_fine_tuning_and_a_timed_flip_lands_at_its_step() {
        let settings = tiny(Trainable::Head);
        let seed = TrialSeed::from_value(8);
        let schedule = FaultSchedule::new(vec![
            "stuck1:count=40:site=fc2.weights".parse().unwrap(),
            "flip:count=3:site=fc1.bias:step=13".parse().unwrap(),
        ]);
        let run = train_under_faults(settings.clone(), seed, None, &schedule).unwrap();
        assert_eq!(run.injections.applied, 43);
        let events: Vec<(u32, u64)> = run
            .injections
            .events
            .iter()
            .map(|e| (e.spec, e.clock.step))
            .collect();
        assert_eq!(events, [(0, 0), (1, 13)]);
        let fc2 = &run.network.parameters()[8];
        assert_eq!(fc2.name(), "fc2.weights");
        assert_eq!(fc2.stuck_bit_count(), 40);
        for stuck in fc2.stuck_words() {
            assert_eq!(
                fc2.word(stuck.index as usize) & stuck.mask,
                stuck.mask,
                "a stuck-at-1 bit reads 1 after every update"
            );
        }
        // fc2 learned around its stuck bits: its other words moved.
        let mut plain = DroneTrainer::new(settings, seed, None).unwrap();
        let before = words(plain.network());
        plain.train_until(24).unwrap();
        assert_ne!(fc2.words(), &before[8][..]);
    }
}
