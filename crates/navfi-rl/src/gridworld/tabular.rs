//! Tabular Q-learning whose Q-table is a fault site.
//!
//! The table is one [`Buffer`] named `qtable` of `states x 4` words in the chosen format
//! (default Q(1,0,7), 8 bits over [-1, 1)); its words are the only copy of the values. Each
//! update `Q(s,a) += alpha (r + gamma max Q(s',.) - Q(s,a))` is written back rounded to the
//! format: stochastically by default, because with 8 bits most updates are smaller than half
//! a step and nearest rounding would drop them (learning stalls); [`Rounding::Nearest`] is
//! there to show it.
//!
//! Training acts epsilon-greedily ([`EpsilonSchedule`]), breaking ties between equal
//! Q-values at random; evaluation acts greedily and breaks ties towards the lowest action
//! index, so that with no per-step faults one rollout decides success. NaN Q-values (possible
//! in float formats under faults) are never preferred.

use crate::error::{Result, bad_setting};
use crate::exploration::{
    AdaptiveExploration, AdaptiveSettings, EpsilonSchedule, ExplorationEvent,
};
use crate::faults::Safeguard;
use crate::faults::TrainingFaults;
use crate::faults::{Clock, FaultSchedule, InferenceFaults, InjectionLog};
use crate::greedy::{Decision, decide, greedy_lowest_ties, greedy_random_ties, max_value};
use crate::gridworld::rollout::{Evaluation, Rollout, end_training_episode, rollout};
use crate::gridworld::{ACTIONS, GridWorld, Outcome, StepCaps};
use navfi_core::{Buffer, Format, TrialSeed};
use navfi_nn::guard::RangeProfile;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// The site name of every Q-table.
pub const QTABLE_SITE: &str = "qtable";

/// How writes to the table round.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Rounding {
    /// Round to nearest, ties to even.
    Nearest,
    /// Stochastic rounding from the trial's agent stream (unbiased).
    Stochastic,
}

impl Rounding {
    /// `nearest` or `stochastic`, as campaign files and stores write it.
    pub const fn name(&self) -> &'static str {
        match self {
            Self::Nearest => "nearest",
            Self::Stochastic => "stochastic",
        }
    }
}

/// Settings of tabular Q-learning on Grid World; [`Default`] gives the defaults that learn
/// the shipped maps.
/// Deserialized (a store's campaign) with missing keys at their defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TabularSettings {
    /// Training episodes.
    pub episodes: u32,
    /// Learning rate alpha, in (0, 1].
    pub learning_rate: f32,
    /// Discount gamma, in [0, 1].
    pub discount: f32,
    /// Exploration schedule.
    pub epsilon: EpsilonSchedule,
    /// Format of the table's words.
    pub format: Format,
    /// How writes round.
    pub rounding: Rounding,
    /// Step caps of training episodes and evaluation rollouts.
    pub caps: StepCaps,
    /// Evaluate the greedy policy after every episode (needed for convergence metrics; costs
    /// one greedy rollout an episode).
    pub track_greedy: bool,
    /// Adaptive exploration-rate adjustment (the paper's training mitigation) around
    /// `epsilon`; `None`: the plain schedule.
    pub adaptive: Option<AdaptiveSettings>,
}

impl Default for TabularSettings {
    fn default() -> Self {
        Self {
            episodes: 1000,
            learning_rate: 0.3,
            discount: 0.9,
            epsilon: EpsilonSchedule::default(),
            format: Format::DEFAULT_8_BIT,
            rounding: Rounding::Stochastic,
            caps: StepCaps::default(),
            track_greedy: false,
            adaptive: None,
        }
    }
}

impl TabularSettings {
    /// [`crate::Error::BadSetting`] for a setting out of range (episodes 1 to
    /// [`crate::limits::MAX_EPISODES`] among them).
    pub fn validate(&self) -> Result<()> {
        crate::limits::check_episodes(self.episodes)?;
        if !(self.learning_rate > 0.0 && self.learning_rate <= 1.0) {
            return bad_setting(
                "learning_rate",
                self.learning_rate.to_string(),
                "must be in (0, 1]",
            );
        }
        if !(0.0..=1.0).contains(&self.discount) {
            return bad_setting("discount", self.discount.to_string(), "must be in [0, 1]");
        }
        self.caps.validate()?;
        self.epsilon.validate()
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

/// A Q-table: `states x ACTIONS` values in one buffer, row `s` holding the values of state
/// `s`'s actions in [`crate::gridworld::Action`] order.
#[derive(Debug, Clone, PartialEq)]
pub struct QTable {
    buffer: Buffer,
}

impl QTable {
    /// The range guard's profile of the table: the range its values span now (take it after
    /// training, fault-free, and keep it with the table).
    pub fn profile(&self) -> RangeProfile {
        let mut profile = RangeProfile::default();
        profile.observe(&self.buffer);
        profile
    }

    /// A table of zeros.
    pub fn new(states: usize, format: Format) -> Self {
        let buffer = Buffer::new(QTABLE_SITE, format, states * ACTIONS)
            .expect("a grid's table is far below the buffer limit");
        Self { buffer }
    }

    /// The buffer (the fault site).
    pub fn buffer(&self) -> &Buffer {
        &self.buffer
    }

    /// The buffer, to inject into or write.
    pub fn buffer_mut(&mut self) -> &mut Buffer {
        &mut self.buffer
    }

    /// Number of states.
    pub fn states(&self) -> usize {
        self.buffer.len() / ACTIONS
    }

    /// The values a read of state `s`'s row sees.
    #[inline]
    pub fn row(&self, state: usize) -> &[f32; ACTIONS] {
        &self.buffer.values().as_chunks::<ACTIONS>().0[state]
    }

    /// The greedy action of `state`: the largest value, ties to the lowest index, NaN never
    /// preferred (a row of NaN gives action 0).
    #[inline]
    pub fn greedy(&self, state: usize) -> usize {
        greedy_lowest_ties(self.row(state))
    }

    /// [`greedy`](Self::greedy)'s decision, with its margin.
    #[inline]
    pub fn decide(&self, state: usize) -> Decision {
        decide(self.row(state))
    }
}

/// What training produced.
#[derive(Debug, Clone)]
pub struct TrainingRun {
    /// The trained table (with whatever faults it holds).
    pub table: QTable,
    /// Cumulative reward of each training episode (+1 goal, -1 hell, 0 cap).
    pub episode_rewards: Vec<f32>,
    /// Whether the greedy policy reached the goal after each episode (empty unless
    /// [`TabularSettings::track_greedy`]).
    pub greedy_success: Vec<bool>,
    /// Environment steps taken in training.
    pub steps: u64,
    /// What was injected, and when.
    pub injections: InjectionLog,
    /// The exploration rate of each episode.
    pub exploration_rates: Vec<f32>,
    /// Adaptive exploration's detections (empty without it).
    pub exploration_events: Vec<ExplorationEvent>,
}

/// Trains a tabular agent on `world` from a zero table, injecting the faults of `schedule`
/// when due: `Static` ones (transient or stuck-at) before the first episode, `AtEpisode(k)`
/// at the start of episode k, `AtStep(k)`/`EveryStep` before the step (one-read faults end
/// with it). A pure function of its arguments: `seed` gives the agent stream
/// (`"exploration"`: actions, ties, rounding) and the fault stream (`"faults"`) apart.
pub fn train(
    world: &GridWorld,
    settings: &TabularSettings,
    schedule: &FaultSchedule,
    seed: TrialSeed,
) -> Result<TrainingRun> {
    settings.validate()?;
    let mut agent_rng = seed.stream("exploration");
    let mut table = QTable::new(world.states(), settings.format);
    let episodes = settings.episodes as u64;
    schedule.check_within(
        Some(episodes),
        Some(episodes * settings.train_cap(world) as u64),
    )?;
    let mut faults = TrainingFaults::new(schedule, &[&table.buffer], seed)?;
    let mut clock = Clock::default();
    faults.start(&mut [&mut table.buffer])?;
    let cap = settings.train_cap(world);
    let eval_cap = settings.eval_cap(world);
    let (alpha, gamma) = (settings.learning_rate, settings.discount);
    let stochastic = settings.rounding == Rounding::Stochastic;
    let mut episode_rewards = Vec::with_capacity(settings.episodes as usize);
    let mut greedy_success = Vec::new();
    let mut adaptive = settings
        .adaptive
        .map(|a| AdaptiveExploration::new(settings.epsilon, a));
    let mut exploration_rates = Vec::with_capacity(settings.episodes as usize);
    for episode in 0..settings.episodes as u64 {
        clock.episode = episode;
        faults.episode_start(clock, &mut [&mut table.buffer])?;
        let epsilon = adaptive
            .as_ref()
            .map_or_else(|| settings.epsilon.rate(episode), |a| a.rate());
        exploration_rates.push(epsilon as f32);
        // P(30 uniform bits < explore_below) = epsilon, to 2^-30.
        let explore_below = (epsilon * (1u64 << 30) as f64) as u32;
        let mut state = world.start();
        let mut reward = 0.0;
        for _ in 0..cap {
            faults.before_step(clock, || [&mut table.buffer])?;
            // One 64-bit draw a step: its low 2 bits name the random action, the next 30
            // decide exploration against epsilon, the top 32 are the uniform of stochastic
            // rounding (bias at most 2^-32). Ties draw again, rarely.
            let draw = agent_rng.next_u64();
            let action = if (draw >> 2) as u32 & EXPLORE_MASK < explore_below {
                (draw & (ACTIONS as u64 - 1)) as usize
            } else {
                greedy_random_ties(table.row(state), &mut agent_rng)
            };
            let step = world.step(state, action);
            let next = step.next as usize;
            let future = match step.outcome {
                Outcome::Continue => gamma * max_value(table.row(next)),
                Outcome::Goal | Outcome::Hell => 0.0,
            };
            let index = state * ACTIONS + action;
            let old = table.buffer.get(index);
            let new = old + alpha * (step.reward + future - old);
            if stochastic {
                let uniform = (draw >> 32) as f64 * (1.0 / (1u64 << 32) as f64);
                table.buffer.set_stochastic_with(index, new, uniform);
            } else {
                table.buffer.set(index, new);
            }
            faults.after_step(|| [&mut table.buffer]);
            clock.step += 1;
            reward += step.reward;
            state = next;
            if step.outcome != Outcome::Continue {
                break;
            }
        }
        episode_rewards.push(reward);
        // The greedy rollout reads the table and changes nothing.
        end_training_episode(
            episode,
            reward,
            settings.track_greedy,
            adaptive.as_mut(),
            &mut greedy_success,
            || greedy_rollout(world, &table, eval_cap),
        );
    }
    Ok(TrainingRun {
        table,
        episode_rewards,
        greedy_success,
        steps: clock.step,
        injections: faults.finish(),
        exploration_rates,
        exploration_events: adaptive.map(|a| a.events).unwrap_or_default(),
    })
}

/// The 30 bits of a step's draw that decide exploration.
const EXPLORE_MASK: u32 = (1 << 30) - 1;

/// The greedy rollout of `table` from the source, at most `cap` steps, no faults.
pub fn greedy_rollout(world: &GridWorld, table: &QTable, cap: u32) -> Rollout {
    rollout(world, cap, |state, _| Ok(table.decide(state))).expect("no faults, no errors")
}

/// Evaluates `table` greedily in `rollouts` independent rollouts, each on a fresh copy of the
/// table into which `schedule`'s `Static` faults (transient-M flips, stuck-at bits) are
/// injected before it starts, and whose `AtStep`/`EveryStep` faults (typically transient-1)
/// are injected before each step of it, step numbers counting from 0 in each rollout. The
/// faults come from `seed`'s `"faults"` stream; `table` itself is left as it was.
pub fn evaluate(
    world: &GridWorld,
    table: &QTable,
    settings: &TabularSettings,
    schedule: &FaultSchedule,
    seed: TrialSeed,
    rollouts: u32,
) -> Result<Evaluation> {
    evaluate_guarded(world, table, settings, schedule, seed, rollouts, None)
}

/// [`evaluate`] with a safeguard: the range guard of the paper's Sec. 5.2 (or the
/// Ranger-style clip) on the table, e.g. `RangeGuard::new(table.profile(), mode)` made once
/// after training: after every injection the values reads would see outside its profile
/// (widened by 1.1; for fixed point, sign and integer bits only) are read as zero or the
/// bound; or the table in a memory under a redundancy code (see [`Safeguard`]). Alarms are
/// counted.
pub fn evaluate_guarded(
    world: &GridWorld,
    table: &QTable,
    settings: &TabularSettings,
    schedule: &FaultSchedule,
    seed: TrialSeed,
    rollouts: u32,
    safeguard: Option<Safeguard>,
) -> Result<Evaluation> {
    crate::limits::check_rollouts("rollouts", rollouts.into())?;
    let cap = settings.eval_cap(world);
    schedule.check_inference(cap)?;
    let mut faults = InferenceFaults::safeguarded(schedule, &[&table.buffer], 1, safeguard, seed)?;
    let mut results = Vec::with_capacity(rollouts as usize);
    for episode in 0..rollouts as u64 {
        let mut copy = table.clone();
        faults.start_episode(&mut [&mut copy.buffer], episode)?;
        let result = rollout(world, cap, |state, step| {
            if faults.has_step_faults() {
                faults.before_step(&mut [&mut copy.buffer], Clock { episode, step })?;
            }
            Ok(copy.decide(state))
        })?;
        results.push(result);
    }
    let (injections, alarms) = faults.finish();
    Ok(Evaluation {
        rollouts: results,
        injections,
        alarms,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gridworld::GridMap;

    fn small() -> GridWorld {
        GridWorld::new(GridMap::parse("S..\n.H.\n..G\n", "small").unwrap())
    }

    #[test]
    fn greedy_breaks_ties_low_and_skips_nan() {
        let mut table = QTable::new(2, Format::Float(navfi_core::FloatFormat::Fp32));
        table.buffer_mut().write(0, &[0.5, 0.5, 0.1, 0.5]);
        assert_eq!(table.greedy(0), 0);
        table.buffer_mut().write(4, &[f32::NAN, 0.2, 0.7, 0.1]);
        assert_eq!(table.greedy(1), 2);
    }

    #[test]
    fn random_ties_pick_each_maximum_about_equally() {
        let mut rng = TrialSeed::from_value(9).stream("t");
        let mut counts = [0u32; 4];
        for _ in 0..30_000 {
            counts[greedy_random_ties(&[0.5, 0.1, 0.5, 0.5], &mut rng)] += 1;
        }
        assert_eq!(counts[1], 0);
        for &c in &[counts[0], counts[2], counts[3]] {
            assert!((c as i64 - 10_000).abs() < 500, "{counts:?}");
        }
    }

    #[test]
    fn a_small_world_is_learned_and_the_path_is_shortest() {
        let world = small();
        let settings = TabularSettings {
            episodes: 300,
            ..TabularSettings::default()
        };
        let run = train(
            &world,
            &settings,
            &FaultSchedule::default(),
            TrialSeed::from_value(1),
        )
        .unwrap();
        let rollout = greedy_rollout(&world, &run.table, settings.eval_cap(&world));
        assert!(rollout.success, "{rollout:?}");
        assert_eq!(
            rollout.steps as usize,
            world.map().shortest_path_length().unwrap()
        );
        assert_eq!(rollout.path.first(), Some(&[0, 0]));
        assert_eq!(rollout.path.last(), Some(&[2, 2]));
        assert_eq!(run.episode_rewards.len(), 300);
    }

    #[test]
    fn bad_settings_are_refused() {
        let world = small();
        let settings = TabularSettings {
            learning_rate: 0.0,
            ..TabularSettings::default()
        };
        let error = train(
            &world,
            &settings,
            &FaultSchedule::default(),
            TrialSeed::from_value(1),
        )
        .unwrap_err();
        assert!(error.to_string().contains("learning_rate"), "{error}");
    }
}
