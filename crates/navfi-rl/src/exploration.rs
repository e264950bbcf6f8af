//! Exploration schedules. Convention: the exploration rate epsilon is the probability of
//! taking a uniformly random action instead of the greedy one.

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// Epsilon decaying linearly from `start` at episode 0 to `end` at episode `decay_episodes`,
/// then constant: the paper's steady exploitation state is reached after `decay_episodes`
/// (its T = 100).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpsilonSchedule {
    /// Rate at episode 0, in [0, 1].
    pub start: f64,
    /// Rate from episode `decay_episodes` on, in [0, 1].
    pub end: f64,
    /// Episodes the decay takes (0: `end` from the start).
    pub decay_episodes: u32,
}

impl Default for EpsilonSchedule {
    /// 1.0 down to 0.05 over 100 episodes.
    fn default() -> Self {
        Self {
            start: 1.0,
            end: 0.05,
            decay_episodes: 100,
        }
    }
}

impl EpsilonSchedule {
    /// The rate in `episode` (from 0).
    #[inline]
    pub fn rate(&self, episode: u64) -> f64 {
        if episode >= self.decay_episodes as u64 {
            return self.end;
        }
        let progress = episode as f64 / self.decay_episodes as f64;
        self.start + (self.end - self.start) * progress
    }

    /// [`Error::BadSetting`] unless both rates are in [0, 1].
    pub fn validate(&self) -> Result<()> {
        for (name, value) in [("epsilon.start", self.start), ("epsilon.end", self.end)] {
            if !(0.0..=1.0).contains(&value) {
                return Err(Error::BadSetting {
                    name,
                    value: value.to_string(),
                    reason: "must be in [0, 1]",
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_decay_then_steady() {
        let s = EpsilonSchedule::default();
        assert_eq!(s.rate(0), 1.0);
        assert!((s.rate(50) - 0.525).abs() < 1e-12);
        assert_eq!(s.rate(100), 0.05);
        assert_eq!(s.rate(5000), 0.05);
        let instant = EpsilonSchedule {
            decay_episodes: 0,
            ..s
        };
        assert_eq!(instant.rate(0), 0.05);
        assert!(EpsilonSchedule { start: 1.5, ..s }.validate().is_err());
    }
}

/// The settings of adaptive exploration-rate adjustment (the paper's Sec. 5.1); the
/// defaults are the paper's for the tabular agent: x = 25%, y = 50, alpha = 0.8, T = 100.
///
/// The paper's transient test, "the cumulative reward drop exceeds x% within y consecutive
/// episodes", is read as: training runs in blocks of y consecutive episodes, and a transient
/// is assumed when a block's cumulative reward falls below the mean of the blocks before it
/// since the last detection ([`AdaptiveSettings::reference_blocks`]) by more than x% of the
/// most a block can earn (y x the maximum reward); the block after a detection, whose
/// reward the raised exploration itself lowers, is the next reference, not a test. This is
/// the reading that keeps fault-free alarms near zero: a moving mean tested every episode
/// (10 episodes wide, over the peak of the last 50) raised about 10 false detections in a
/// fault-free tabular run on middle, 0.5 when 50 wide; blocks against the block before
/// 0.09, against every block since the last detection 0.007 (campaigns/README.md).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AdaptiveSettings {
    /// x: a transient is assumed when a block's mean reward falls by more than this fraction
    /// of the maximum reward below the previous block's.
    pub drop_fraction: f64,
    /// y: the block of consecutive episodes; also the episodes in the steady state, and the
    /// mean reward's, before a permanent fault can be assumed.
    pub window: u32,
    /// alpha: the adjustment coefficient.
    pub alpha: f64,
    /// T: episodes normal training takes to reach steady exploitation (measure it: the
    /// shipped campaigns say theirs).
    pub steady_episodes: u32,
    /// A permanent fault is assumed when the agent has been in its steady state for `window`
    /// episodes (the rate at its constant value, and at least `steady_episodes` episodes,
    /// times 2^n after n permanent detections, since the schedule last started) and the mean
    /// reward of the last `window` episodes (training or greedy: `permanent_reward`) is
    /// below this fraction of the maximum.
    pub permanent_fraction: f64,
    /// The maximum reward of an episode (Grid World: 1, the goal).
    pub max_reward: f64,
    /// The blocks a block's drop is measured from: the mean of up to this many blocks
    /// before it since the last detection, or with 0 (the default) of every block since
    /// then; 1 is the block just before (navfi's reading until December 2026). A longer
    /// reference averages out the binomial noise of two single blocks, which raised most of
    /// the fault-free false alarms: fault-free detections a trial on middle, 1 / 4 / 0
    /// blocks, tabular 0.086 / 0.044 / 0.007 (1000 seeds), DQN 0.38 / 0.22 / 0.17 (100
    /// seeds), with real faults still detected (campaigns/README.md).
    pub reference_blocks: u32,
    /// T of the permanent test alone: the episodes since the schedule (re)started before
    /// the agent counts as steady (times 2^n after n permanent detections); `None` is
    /// `steady_episodes`. T is a median, so with it about half the fault-free seeds are
    /// still learning when the test starts, and a slow one is taken for a permanent fault.
    /// The shipped campaigns give the slowest of the 200 fault-free seeds that measured T
    /// (measured, DQN on middle, fault-free detections a trial: 0.17 from the median and
    /// the training reward, 0.15 from the 90th percentile, 0.05 from it with
    /// [`PermanentReward::Greedy`], none in 100 from the slowest seed's;
    /// campaigns/README.md). f(t) keeps `steady_episodes`.
    pub permanent_steady_episodes: Option<u32>,
    /// Which episodes' reward the permanent test averages: the training episodes' (the
    /// default, navfi's reading until December 2026) or the greedy policy's, evaluated from
    /// the source after each episode. Left out of stored settings when `Training`.
    #[serde(default, skip_serializing_if = "PermanentReward::is_training")]
    pub permanent_reward: PermanentReward,
}

/// The reward the permanent test of adaptive exploration reads (the paper: "after the
/// exploration rate drops to a constant value and the agent goes into a stable greedy
/// exploitation state, if the reward is still lower than 50% of maximum value").
///
/// At the steady rate a training episode still takes random actions (epsilon, and the
/// DQN's near-tie picks), so a converged agent's training reward is a noisy estimate of its
/// policy: measured on middle, fault-free, most false permanent detections came from a
/// policy whose greedy rollout reached the goal in 49 or 50 of the last 50 evaluations
/// while 13 of its 50 training episodes ended in hell (campaigns/README.md). The greedy
/// reward is the exploitation state's own.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PermanentReward {
    /// The training episodes' rewards, exploration included.
    #[default]
    Training,
    /// The reward of the greedy policy's rollout from the source after each episode.
    Greedy,
}

impl PermanentReward {
    /// Whether this is the default, `Training` (serde's skip test).
    pub fn is_training(&self) -> bool {
        *self == Self::Training
    }
}

impl Default for AdaptiveSettings {
    fn default() -> Self {
        Self {
            drop_fraction: 0.25,
            window: 50,
            alpha: 0.8,
            steady_episodes: 100,
            permanent_fraction: 0.5,
            max_reward: 1.0,
            reference_blocks: 0,
            permanent_steady_episodes: None,
            permanent_reward: PermanentReward::Training,
        }
    }
}

impl AdaptiveSettings {
    /// The paper's settings for NN-based agents: the defaults with alpha = 0.4.
    pub fn neural() -> Self {
        Self {
            alpha: 0.4,
            ..Self::default()
        }
    }
}

/// Which kind of fault a detection assumed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DetectedFault {
    /// A sudden drop in reward.
    Transient,
    /// A reward that stays low at the steady exploration rate.
    Permanent,
}

/// One detection and the rate change it caused.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct ExplorationEvent {
    /// The episode at whose end it was detected.
    pub episode: u64,
    /// What was assumed.
    pub fault: DetectedFault,
    /// The normalised reward drop f(r) from the previous block (transient) or the mean
    /// reward of the last `window` episodes the permanent test read (permanent; training or
    /// greedy: [`AdaptiveSettings::permanent_reward`]).
    pub signal: f64,
    /// The rate before.
    pub rate_before: f64,
    /// The rate after.
    pub rate_after: f64,
}

/// Adaptive exploration: the base schedule's linear decay, raised on a detected transient
/// (a block of `window` episodes earning less than the one before by more than x of the
/// maximum; see [`AdaptiveSettings`]) by `alpha * min(f(r), f(r) f(t))` with
/// `f(r) = drop / max reward` and `f(t) = t / T`, and
/// on a detected permanent fault reset to the start rate with its decay slowed by `2^n`
/// (n: permanent detections so far). Epsilon is the probability of a random action.
#[derive(Debug, Clone, PartialEq)]
pub struct AdaptiveExploration {
    base: EpsilonSchedule,
    settings: AdaptiveSettings,
    rate: f64,
    decay: f64,
    permanent_detections: u32,
    recent: std::collections::VecDeque<f64>,
    block_sum: f64,
    block_episodes: u32,
    /// The blocks since the last detection a drop is measured from, oldest first (at most
    /// `reference_blocks` of them, but for 0).
    previous_blocks: std::collections::VecDeque<f64>,
    quiet_until: u64,
    steady_since: Option<u64>,
    schedule_start: u64,
    /// Every detection, in order.
    pub events: Vec<ExplorationEvent>,
}

impl AdaptiveExploration {
    /// Adaptive exploration around `base`.
    pub fn new(base: EpsilonSchedule, settings: AdaptiveSettings) -> Self {
        let decay = if base.decay_episodes == 0 {
            f64::INFINITY
        } else {
            (base.start - base.end) / base.decay_episodes as f64
        };
        Self {
            base,
            settings,
            rate: if base.decay_episodes == 0 {
                base.end
            } else {
                base.start
            },
            decay,
            permanent_detections: 0,
            recent: Default::default(),
            block_sum: 0.0,
            block_episodes: 0,
            previous_blocks: Default::default(),
            quiet_until: 0,
            steady_since: None,
            schedule_start: 0,
            events: Vec::new(),
        }
    }

    /// The rate for the coming episode.
    pub fn rate(&self) -> f64 {
        self.rate
    }

    /// Whether [`end_episode`](Self::end_episode) needs the greedy policy's reward (the
    /// permanent test reads it: [`PermanentReward::Greedy`]).
    pub fn wants_greedy_reward(&self) -> bool {
        self.settings.permanent_reward == PermanentReward::Greedy
    }

    /// Takes the reward of training episode `episode` and, where
    /// [`wants_greedy_reward`](Self::wants_greedy_reward), `greedy_reward`, the reward of
    /// the greedy policy's rollout after it; detects, and sets the rate of the next episode.
    /// Panics if a greedy reward is wanted and `None`.
    pub fn end_episode(&mut self, episode: u64, reward: f64, greedy_reward: Option<f64>) {
        let s = self.settings;
        let window = s.window.max(1);
        let tested = match s.permanent_reward {
            PermanentReward::Training => reward,
            PermanentReward::Greedy => {
                greedy_reward.expect("the permanent test reads the greedy policy's reward")
            }
        };
        self.recent.push_back(tested);
        if self.recent.len() > window as usize {
            self.recent.pop_front();
        }
        let mean = self.recent.iter().sum::<f64>() / self.recent.len() as f64;
        self.block_sum += reward;
        self.block_episodes += 1;
        let block_mean = (self.block_episodes == window).then(|| {
            let block = self.block_sum / window as f64;
            (self.block_sum, self.block_episodes) = (0.0, 0);
            block
        });
        // Decay towards the steady rate first; detections then set the next episode's rate.
        self.rate = (self.rate - self.decay).max(self.base.end);
        if self.rate - self.base.end < 1e-12 {
            self.rate = self.base.end; // not a hair above it after many subtractions
        }
        // The steady state: the constant rate, and the episodes fault-free training takes to
        // reach steady exploitation (T, or the permanent test's own, as long again for each
        // slowing) since the schedule (re)started.
        let steady_episodes = s.permanent_steady_episodes.unwrap_or(s.steady_episodes);
        let settle = steady_episodes as u64 * (1u64 << self.permanent_detections.min(32));
        let steady =
            self.rate <= self.base.end && episode + 1 >= self.schedule_start.saturating_add(settle);
        match (steady, self.steady_since) {
            (true, None) => self.steady_since = Some(episode),
            (false, _) => self.steady_since = None,
            _ => {}
        }
        if let Some(block) = block_mean {
            let reference = (!self.previous_blocks.is_empty()).then(|| {
                self.previous_blocks.iter().sum::<f64>() / self.previous_blocks.len() as f64
            });
            self.previous_blocks.push_back(block);
            if s.reference_blocks > 0 && self.previous_blocks.len() > s.reference_blocks as usize {
                self.previous_blocks.pop_front();
            }
            let drop = reference.map_or(0.0, |p| (p - block) / s.max_reward);
            if drop > s.drop_fraction {
                let f_t = episode as f64 / s.steady_episodes.max(1) as f64;
                let before = self.rate;
                self.rate = (self.rate + s.alpha * drop.min(drop * f_t)).min(1.0);
                self.events.push(ExplorationEvent {
                    episode,
                    fault: DetectedFault::Transient,
                    signal: drop,
                    rate_before: before,
                    rate_after: self.rate,
                });
                self.steady_since = None;
                // The raised rate itself lowers the next block's reward: that block is
                // the new reference, not a test.
                self.previous_blocks.clear();
                return;
            }
        }
        if episode < self.quiet_until {
            return;
        }
        let steady_long = self
            .steady_since
            .is_some_and(|since| episode >= since + window as u64);
        if steady_long && mean < s.permanent_fraction * s.max_reward {
            self.permanent_detections += 1;
            let before = self.rate;
            self.rate = self.base.start;
            self.decay = (self.base.start - self.base.end)
                / (self.base.decay_episodes.max(1) as f64
                    * 2f64.powi(self.permanent_detections as i32));
            self.schedule_start = episode + 1;
            self.events.push(ExplorationEvent {
                episode,
                fault: DetectedFault::Permanent,
                signal: mean,
                rate_before: before,
                rate_after: self.rate,
            });
            self.steady_since = None;
            self.quiet_until = episode + window as u64;
            // As after a transient: the reset rate's block is a reference, not a test.
            self.previous_blocks.clear();
            self.block_sum = 0.0;
            self.block_episodes = 0;
        }
    }
}

#[cfg(test)]
mod adaptive_tests {
    use super::*;

    fn run(rewards: impl Iterator<Item = f64>) -> AdaptiveExploration {
        let mut a =
            AdaptiveExploration::new(EpsilonSchedule::default(), AdaptiveSettings::default());
        for (e, r) in rewards.enumerate() {
            a.end_episode(e as u64, r, None);
        }
        a
    }

    /// Steady success until `from`, then one failure (-1) in every `every` episodes.
    fn failing(from: u64, every: u64, episodes: u64) -> impl Iterator<Item = f64> {
        (0..episodes).map(move |e| {
            if e >= from && (e - from).is_multiple_of(every) {
                -1.0
            } else {
                1.0
            }
        })
    }

    /// Episodes of reward 0 from the start until the first detection; the detector and the
    /// next episode.
    fn zero_rewards_until_a_detection(settings: AdaptiveSettings) -> (AdaptiveExploration, u64) {
        let mut a = AdaptiveExploration::new(EpsilonSchedule::default(), settings);
        let mut e = 0;
        while a.events.is_empty() {
            a.end_episode(e, 0.0, None);
            e += 1;
        }
        (a, e)
    }

    #[test]
    fn without_detections_it_is_the_base_schedule() {
        let mut a =
            AdaptiveExploration::new(EpsilonSchedule::default(), AdaptiveSettings::default());
        for e in 0..300 {
            assert!(
                (a.rate() - EpsilonSchedule::default().rate(e)).abs() < 1e-9,
                "episode {e}"
            );
            a.end_episode(e, 1.0, None);
        }
        assert!(a.events.is_empty());
    }

    #[test]
    fn a_block_earning_x_less_than_the_one_before_is_a_transient_raised_by_the_formula() {
        // From episode 500, one failure in five: the block 500-549 earns (40 - 10) / 50 = 0.6
        // a episode against 1.0, a drop of 0.4 of the maximum, seen at the block's end.
        let a = run(failing(500, 5, 600));
        let first = a.events[0];
        assert_eq!(first.fault, DetectedFault::Transient);
        assert_eq!(first.episode, 549);
        assert!((first.signal - 0.4).abs() < 1e-9, "{first:?}");
        // f(t) = 549 / 100 > 1, so the raise is alpha * f(r) = 0.32 on top of 0.05.
        assert!(
            (first.rate_after - (0.05 + 0.8 * 0.4)).abs() < 1e-9,
            "{first:?}"
        );
        // The next block is as poor as this one: no second detection.
        assert_eq!(a.events.len(), 1, "{:?}", a.events);
        // Nor after a raise that costs the next block more than x: it is the reference (the
        // low reward that stays is then a permanent fault's).
        let worse = run((0..700).map(|e| match e {
            0..500 => 1.0,
            500..550 => {
                if (e - 500) % 5 == 0 {
                    -1.0
                } else {
                    1.0
                }
            }
            _ => -0.2,
        }));
        let transients = worse
            .events
            .iter()
            .filter(|e| e.fault == DetectedFault::Transient)
            .count();
        assert_eq!(transients, 1, "{:?}", worse.events);
        // Early in training f(t) < 1 damps the raise: the same drop in the block 50-99
        // gives alpha * f(r) * 99/100.
        let early = run(failing(50, 5, 100));
        let e = early.events[0];
        assert_eq!(e.episode, 99);
        assert!(
            (e.rate_after - e.rate_before - 0.8 * 0.4 * 0.99).abs() < 1e-9,
            "{e:?}"
        );
    }

    #[test]
    fn a_smaller_drop_is_not_a_transient() {
        // One failure in ten: a block earns 0.8, a drop of 0.2 only.
        let a = run(failing(200, 10, 400));
        assert!(a.events.is_empty(), "{:?}", a.events);
    }

    #[test]
    fn a_healthy_agent_raises_no_detection() {
        // Learning (success rising from 0 to 1 over 100 episodes), then the goal in 95% of
        // episodes (the paper's converged agent) and hell in the rest, at random.
        for seed in 0..20 {
            let mut rng = navfi_core::TrialSeed::from_value(seed).stream("rewards");
            let rewards = (0..1000u64).map(|e| {
                let success = if e < 100 { e as f64 / 100.0 } else { 0.95 };
                if rand::RngExt::random::<f64>(&mut rng) < success {
                    1.0
                } else {
                    -1.0
                }
            });
            let a = run(rewards.collect::<Vec<_>>().into_iter());
            assert!(a.events.is_empty(), "seed {seed}: {:?}", a.events);
        }
    }

    #[test]
    fn a_low_reward_at_the_steady_rate_is_a_permanent_fault_and_slows_the_decay() {
        let (mut a, e) = zero_rewards_until_a_detection(AdaptiveSettings::default());
        let first = a.events[0];
        assert_eq!(first.fault, DetectedFault::Permanent);
        assert_eq!(first.episode, 149); // episodes 100 to 149 at the steady rate: a window of 50
        assert_eq!(a.rate(), 1.0);
        // The decay now takes 2^1 x 100 episodes.
        for k in 0..100 {
            a.end_episode(e + k, 1.0, None);
        }
        assert!((a.rate() - (1.0 - 0.95 / 2.0)).abs() < 1e-9, "{}", a.rate());
    }

    #[test]
    fn a_permanent_fault_waits_for_the_measured_steady_state() {
        // T = 150: a schedule at its steady rate from episode 100 is not yet the steady
        // state; the first check is 50 episodes after episode 149.
        let settings = AdaptiveSettings {
            steady_episodes: 150,
            ..AdaptiveSettings::default()
        };
        let (a, _) = zero_rewards_until_a_detection(settings);
        assert_eq!(a.events[0].episode, 199);
        // The permanent test's own T moves the check and leaves the transient raise's f(t)
        // (steady_episodes) alone.
        let settings = AdaptiveSettings {
            permanent_steady_episodes: Some(137),
            ..AdaptiveSettings::default()
        };
        let (a, _) = zero_rewards_until_a_detection(settings);
        assert_eq!(a.events[0].episode, 136 + 50);
        let late = AdaptiveSettings {
            permanent_steady_episodes: Some(1000),
            ..AdaptiveSettings::default()
        };
        let mut a = AdaptiveExploration::new(EpsilonSchedule::default(), late);
        for (e, r) in failing(500, 5, 600).enumerate() {
            a.end_episode(e as u64, r, None);
        }
        let first = a.events[0];
        assert_eq!(
            (first.fault, first.episode),
            (DetectedFault::Transient, 549)
        );
        assert!(
            (first.rate_after - (0.05 + 0.8 * 0.4)).abs() < 1e-9,
            "{first:?}"
        );
    }

    #[test]
    fn the_greedy_reading_tests_the_policy_not_the_exploration() {
        // A converged policy whose training episodes end in hell 13 times in 50 (random
        // actions at the steady rate): a training mean of 0.48, below half the maximum,
        // while its greedy rollout reaches the goal after every episode.
        let noisy = |e: u64| if e % 50 < 13 { -1.0 } else { 1.0 };
        let detections = |permanent_reward, greedy: &dyn Fn(u64) -> f64| {
            let settings = AdaptiveSettings {
                permanent_reward,
                ..AdaptiveSettings::default()
            };
            let mut a = AdaptiveExploration::new(EpsilonSchedule::default(), settings);
            assert_eq!(
                a.wants_greedy_reward(),
                permanent_reward == PermanentReward::Greedy
            );
            for e in 0..400 {
                a.end_episode(e, noisy(e), Some(greedy(e)));
            }
            a.events
                .iter()
                .filter(|e| e.fault == DetectedFault::Permanent)
                .map(|e| e.episode)
                .collect::<Vec<_>>()
        };
        // Training rewards: taken for a permanent fault once the window of 50 is steady.
        assert_eq!(detections(PermanentReward::Training, &|_| 1.0)[0], 149);
        assert!(detections(PermanentReward::Greedy, &|_| 1.0).is_empty());
        // A greedy policy that never reaches the goal is one (the same training rewards).
        assert_eq!(detections(PermanentReward::Greedy, &|_| 0.0)[0], 149);
        // The greedy reading's window is the greedy rewards': 25 goals and 25 hells of the
        // last 50 (mean 0) are below half the maximum, 40 goals and 10 caps (0.8) are not.
        let half = detections(PermanentReward::Greedy, &|e| {
            if e % 2 == 0 { 1.0 } else { -1.0 }
        });
        assert_eq!(half[0], 149);
        assert!(
            detections(PermanentReward::Greedy, &|e| if e % 5 == 0 {
                0.0
            } else {
                1.0
            })
            .is_empty()
        );
    }

    #[test]
    #[should_panic(expected = "greedy policy's reward")]
    fn the_greedy_reading_needs_the_greedy_reward() {
        let settings = AdaptiveSettings {
            permanent_reward: PermanentReward::Greedy,
            ..AdaptiveSettings::default()
        };
        AdaptiveExploration::new(EpsilonSchedule::default(), settings).end_episode(0, 1.0, None);
    }

    /// Blocks of 50 episodes with these mean rewards (successes 1, the rest 0).
    fn blocks(means: &[f64]) -> impl Iterator<Item = f64> + '_ {
        means.iter().flat_map(|&m| {
            let wins = (m * 50.0).round() as usize;
            (0..50).map(move |k| if k < wins { 1.0 } else { 0.0 })
        })
    }

    fn transients(reference_blocks: u32, means: &[f64]) -> Vec<u64> {
        // T past the run: no steady state, so no permanent test.
        let settings = AdaptiveSettings {
            reference_blocks,
            steady_episodes: 1000,
            ..AdaptiveSettings::default()
        };
        let mut a = AdaptiveExploration::new(EpsilonSchedule::default(), settings);
        for (e, r) in blocks(means).enumerate() {
            a.end_episode(e as u64, r, None);
        }
        a.events
            .iter()
            .filter(|e| e.fault == DetectedFault::Transient)
            .map(|e| e.episode)
            .collect()
    }

    #[test]
    fn a_longer_reference_sees_a_lucky_block_as_noise_and_a_real_drop_as_a_drop() {
        // 0.96 then 0.68: 0.28 below the block before, 0.24 below the three blocks' mean.
        let lucky = [0.9, 0.9, 0.96, 0.68];
        assert_eq!(transients(1, &lucky), [199]);
        assert!(transients(3, &lucky).is_empty());
        assert!(transients(0, &lucky).is_empty());
        let real = [0.9, 0.9, 0.96, 0.3];
        for reference in [0, 1, 3] {
            assert_eq!(transients(reference, &real), [199], "{reference}");
        }
        // After a detection the reference starts again: the next block (0.3 below) is not
        // tested, the one after is measured from it alone.
        assert_eq!(transients(3, &[0.9, 0.9, 0.96, 0.3, 0.0, 0.0]), [199]);
        assert_eq!(transients(3, &[0.9, 0.9, 0.96, 0.3, 0.6, 0.3]), [199, 299]);
    }
}
