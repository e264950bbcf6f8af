//! DQN on Grid World: a one-hot state in, one hidden ReLU layer, 4 Q-values out, experience
//! replay and a target network; epsilon-greedy as the tabular agent.
//!
//! **Experimental:** with these defaults it learns small maps and, over 3 seeds (measured),
//! 2 of 3 on `low` and 1 to 3 of 3 on `middle`, but none on `high`, where it never finds the
//! goal after exploration decays (fp32 weights do no better). It is not yet wired into the
//! command line or campaigns; the NN issue has the numbers.
//!
//! The online network's buffers are the fault sites (`fc1.weights`, `fc1.bias`,
//! `fc2.weights`, `fc2.bias`, `input`, `fc1.activation`, `output`; see `navfi_nn::mlp`).
//! Weights default to 8 bits (Q(1,0,7)) and are updated by Adam with stochastic rounding
//! (most updates are far below half a step); inference buffers default to Q(1,3,12), fine
//! enough that Q-values a few hundredths apart stay apart. The target network is a separate
//! memory and has no faults. Acting (in training and evaluation) goes through the fault
//! sites, batch 1; learning computes on batches in f32 from the weights' values.

use crate::error::{Error, Result};
use crate::exploration::EpsilonSchedule;
use crate::gridworld::{ACTIONS, GridWorld, Outcome, StepCaps};
use crate::schedule::{Clock, FaultSchedule, InjectionLog};
use crate::tabular::{
    FAULT_LIST_CAP, Rollout, greedy_lowest_ties, greedy_random_ties, max_value, rollout,
};
use navfi_core::{Buffer, Format, Moment, TrialSeed};
use navfi_nn::{Cache, Formats, Gradients, Mlp, Optimizer, Shape, loss};
use rand::RngExt;
use serde::Serialize;

/// Settings of DQN on Grid World; [`Default`] learns the shipped maps.
#[derive(Debug, Clone, PartialEq, Serialize)]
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
    /// Adam's step size.
    pub learning_rate: f32,
    /// Transitions per learning step.
    pub batch: usize,
    /// Replay memory, in transitions.
    pub replay_capacity: usize,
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
}

impl Default for DqnSettings {
    fn default() -> Self {
        Self {
            episodes: 1000,
            discount: 0.9,
            epsilon: EpsilonSchedule::default(),
            hidden: 64,
            weight_format: Format::DEFAULT_8_BIT,
            activation_format: Format::fixed(1, 3, 12),
            learning_rate: 1e-3,
            batch: 32,
            replay_capacity: 10_000,
            warmup: 200,
            learn_every: 2,
            target_sync: 100,
            caps: StepCaps::default(),
            track_greedy: false,
        }
    }
}

impl DqnSettings {
    /// [`Error::BadSetting`] for a setting out of range.
    pub fn validate(&self) -> Result<()> {
        let bad = |name, value: String, reason| {
            Err(Error::BadSetting {
                name,
                value,
                reason,
            })
        };
        if !(0.0..=1.0).contains(&self.discount) {
            return bad("discount", self.discount.to_string(), "must be in [0, 1]");
        }
        if self.learning_rate.is_nan() || self.learning_rate <= 0.0 {
            return bad(
                "learning_rate",
                self.learning_rate.to_string(),
                "must be positive",
            );
        }
        if self.batch == 0 || self.hidden == 0 || self.replay_capacity < self.batch {
            return bad(
                "batch",
                self.batch.to_string(),
                "batch and hidden must be at least 1, and replay_capacity at least batch",
            );
        }
        if self.learn_every == 0 || self.target_sync == 0 {
            return bad(
                "learn_every",
                self.learn_every.to_string(),
                "learn_every and target_sync must be at least 1",
            );
        }
        self.caps.validate()?;
        self.epsilon.validate()
    }

    /// The evaluation step cap for `world`.
    pub fn eval_cap(&self, world: &GridWorld) -> u32 {
        self.caps.eval(world)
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

    /// The greedy action of `state`, no faults injected now.
    pub fn greedy(&mut self, state: usize) -> usize {
        self.greedy_with(state, &mut |_| {})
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
}

/// One stored transition.
#[derive(Debug, Clone, Copy)]
struct Transition {
    state: u32,
    action: u8,
    reward: f32,
    next: u32,
    terminal: bool,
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
    settings.validate()?;
    let states = world.states();
    let mut policy = DqnPolicy::new(states, settings, seed)?;
    let mut target = policy.network.clone();
    let mut optimizer = policy
        .network
        .optimizer(Optimizer::adam(settings.learning_rate));
    let mut agent_rng = seed.stream("exploration");
    let mut fault_rng = seed.stream("faults");
    let mut injections = InjectionLog::new(FAULT_LIST_CAP);
    let mut clock = Clock::default();
    let schedule = schedule.prepare(&policy.network.sites())?;
    schedule.inject_due(
        Moment::Start,
        clock,
        &mut policy.sites_mut(),
        &mut fault_rng,
        &mut injections,
    )?;
    let mut replay: Vec<Transition> = Vec::with_capacity(settings.replay_capacity);
    let mut replay_next = 0;
    let (batch, gamma) = (settings.batch, settings.discount);
    let mut inputs = vec![0.0f32; batch * states];
    let mut next_inputs = vec![0.0f32; batch * states];
    let (mut cache, mut target_cache, mut gradients) =
        (Cache::default(), Cache::default(), Gradients::default());
    let mut grad = vec![0.0f32; batch * ACTIONS];
    let mut targets = vec![0.0f32; batch * ACTIONS];
    let mut learn_steps = 0u32;
    let mut picked: Vec<Transition> = Vec::with_capacity(batch);
    let cap = settings.caps.train(world);
    let eval_cap = settings.eval_cap(world);
    let mut episode_rewards = Vec::with_capacity(settings.episodes as usize);
    let mut greedy_success = Vec::new();
    for episode in 0..settings.episodes as u64 {
        clock.episode = episode;
        schedule.inject_due(
            Moment::EpisodeStart(episode),
            clock,
            &mut policy.sites_mut(),
            &mut fault_rng,
            &mut injections,
        )?;
        let epsilon = settings.epsilon.rate(episode);
        let mut state = world.start();
        let mut reward = 0.0;
        for _ in 0..cap {
            if schedule.has_step_faults() {
                if schedule.has_one_read_faults() {
                    schedule.end_step(&mut policy.sites_mut());
                }
                schedule.inject_due(
                    Moment::Step(clock.step),
                    clock,
                    &mut policy.sites_mut(),
                    &mut fault_rng,
                    &mut injections,
                )?;
            }
            let action = if agent_rng.random::<f64>() < epsilon {
                agent_rng.random_range(0..ACTIONS)
            } else {
                let q = policy.q_values(state, &mut |_| {});
                greedy_random_ties(&q, &mut agent_rng)
            };
            let step = world.step(state, action);
            let transition = Transition {
                state: state as u32,
                action: action as u8,
                reward: step.reward,
                next: step.next,
                terminal: step.outcome != Outcome::Continue,
            };
            if replay.len() < settings.replay_capacity {
                replay.push(transition);
            } else {
                replay[replay_next] = transition;
            }
            replay_next = (replay_next + 1) % settings.replay_capacity;
            clock.step += 1;
            reward += step.reward;
            state = step.next as usize;
            if replay.len() >= settings.warmup.max(batch)
                && clock.step.is_multiple_of(settings.learn_every as u64)
            {
                // A batch of transitions, one-hot encoded.
                inputs.fill(0.0);
                next_inputs.fill(0.0);
                picked.clear();
                picked.extend((0..batch).map(|_| replay[agent_rng.random_range(0..replay.len())]));
                for (b, t) in picked.iter().enumerate() {
                    inputs[b * states + t.state as usize] = 1.0;
                    next_inputs[b * states + t.next as usize] = 1.0;
                }
                target.forward_batch(&next_inputs, batch, &mut target_cache);
                policy.network.forward_batch(&inputs, batch, &mut cache);
                targets.copy_from_slice(cache.output());
                for (b, t) in picked.iter().enumerate() {
                    let next_q = target_cache.output().as_chunks::<ACTIONS>().0[b];
                    let future = if t.terminal {
                        0.0
                    } else {
                        gamma * max_value(&next_q)
                    };
                    targets[b * ACTIONS + t.action as usize] = t.reward + future;
                }
                loss::huber(cache.output(), &targets, 1.0, &mut grad);
                policy.network.backward(&cache, &grad, &mut gradients);
                policy
                    .network
                    .apply(&mut optimizer, &gradients, &mut agent_rng);
                learn_steps += 1;
                if learn_steps.is_multiple_of(settings.target_sync) {
                    target.copy_parameters_from(&policy.network);
                }
            }
            if step.outcome != Outcome::Continue {
                break;
            }
        }
        episode_rewards.push(reward);
        if settings.track_greedy {
            greedy_success.push(greedy_rollout_dqn(world, &mut policy, eval_cap).success);
        }
    }
    if schedule.has_one_read_faults() {
        schedule.end_step(&mut policy.sites_mut());
    }
    Ok(DqnRun {
        policy,
        episode_rewards,
        greedy_success,
        steps: clock.step,
        injections,
    })
}

/// The greedy rollout of `policy` from the source, at most `cap` steps, no faults injected.
pub fn greedy_rollout_dqn(world: &GridWorld, policy: &mut DqnPolicy, cap: u32) -> Rollout {
    rollout(world, cap, |state, _| Ok(policy.greedy(state))).expect("no faults, no errors")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gridworld::GridMap;

    #[test]
    fn dqn_learns_a_small_map_with_8_bit_weights() {
        let world = GridWorld::new(GridMap::parse("S...\n.H..\n...H\nH..G\n", "small").unwrap());
        let settings = DqnSettings {
            episodes: 300,
            hidden: 16,
            warmup: 64,
            ..DqnSettings::default()
        };
        let mut run = train_dqn(
            &world,
            &settings,
            &FaultSchedule::default(),
            TrialSeed::from_value(1),
        )
        .unwrap();
        let rollout = greedy_rollout_dqn(&world, &mut run.policy, settings.eval_cap(&world));
        assert!(rollout.success, "{rollout:?}");
        assert_eq!(
            rollout.steps as usize,
            world.map().shortest_path_length().unwrap()
        );
        // The weights are on the 8-bit grid.
        let weights = &run.policy.network().layers()[0].weights;
        assert!(
            weights
                .words()
                .iter()
                .zip(weights.values())
                .all(|(&w, &v)| Format::DEFAULT_8_BIT.decode(w) == v)
        );
    }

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
}
