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
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AdaptiveSettings {
    /// x: a transient is assumed when the smoothed reward falls by more than this fraction of
    /// the maximum reward below its peak of the last `window` episodes.
    pub drop_fraction: f64,
    /// y: the window of episodes, in which a drop counts and after which detection re-arms.
    pub window: u32,
    /// alpha: the adjustment coefficient.
    pub alpha: f64,
    /// T: episodes normal training takes to reach the steady rate.
    pub steady_episodes: u32,
    /// A permanent fault is assumed when, at the steady rate, the mean reward of the last
    /// `window` episodes is below this fraction of the maximum.
    pub permanent_fraction: f64,
    /// The maximum reward of an episode (Grid World: 1, the goal).
    pub max_reward: f64,
    /// Episodes in the moving mean that smooths episode rewards (which are -1, 0 or 1).
    pub smoothing: u32,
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
            smoothing: 10,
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
    /// The normalised reward drop f(r) (transient) or the mean reward (permanent).
    pub signal: f64,
    /// The rate before.
    pub rate_before: f64,
    /// The rate after.
    pub rate_after: f64,
}

/// Adaptive exploration: the base schedule's linear decay, raised on a detected transient
/// by `alpha * min(f(r), f(r) f(t))` with `f(r) = drop / max reward` and `f(t) = t / T`, and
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
    smoothed: std::collections::VecDeque<f64>,
    quiet_until: u64,
    steady_since: Option<u64>,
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
            smoothed: Default::default(),
            quiet_until: 0,
            steady_since: None,
            events: Vec::new(),
        }
    }

    /// The rate for the coming episode.
    pub fn rate(&self) -> f64 {
        self.rate
    }

    /// Takes the reward of `episode`, detects, and sets the rate of the next episode.
    pub fn end_episode(&mut self, episode: u64, reward: f64) {
        let s = self.settings;
        self.recent.push_back(reward);
        if self.recent.len() > s.smoothing.max(1) as usize {
            self.recent.pop_front();
        }
        let mean = self.recent.iter().sum::<f64>() / self.recent.len() as f64;
        self.smoothed.push_back(mean);
        if self.smoothed.len() > s.window.max(1) as usize {
            self.smoothed.pop_front();
        }
        // Decay towards the steady rate first; detections then set the next episode's rate.
        self.rate = (self.rate - self.decay).max(self.base.end);
        if self.rate - self.base.end < 1e-12 {
            self.rate = self.base.end; // not a hair above it after many subtractions
        }
        let steady = self.rate <= self.base.end;
        match (steady, self.steady_since) {
            (true, None) => self.steady_since = Some(episode),
            (false, _) => self.steady_since = None,
            _ => {}
        }
        if episode < self.quiet_until {
            return;
        }
        let peak = self
            .smoothed
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        let drop = (peak - mean) / s.max_reward;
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
            self.quiet_until = episode + s.window as u64;
            self.steady_since = None;
            return;
        }
        let steady_long = self
            .steady_since
            .is_some_and(|since| episode >= since + s.window as u64);
        let window_mean = self.smoothed.iter().sum::<f64>() / self.smoothed.len() as f64;
        if steady_long && window_mean < s.permanent_fraction * s.max_reward {
            self.permanent_detections += 1;
            let before = self.rate;
            self.rate = self.base.start;
            self.decay = (self.base.start - self.base.end)
                / (self.base.decay_episodes.max(1) as f64
                    * 2f64.powi(self.permanent_detections as i32));
            self.events.push(ExplorationEvent {
                episode,
                fault: DetectedFault::Permanent,
                signal: window_mean,
                rate_before: before,
                rate_after: self.rate,
            });
            self.steady_since = None;
            self.quiet_until = episode + s.window as u64;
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
            a.end_episode(e as u64, r);
        }
        a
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
            a.end_episode(e, 1.0);
        }
        assert!(a.events.is_empty());
    }

    #[test]
    fn a_drop_of_more_than_x_within_y_is_a_transient_and_raises_the_rate_by_the_formula() {
        // Steady success, then from episode 500 every episode fails: the 10-episode mean falls
        // by 0.2 per failing episode, so the drop passes 0.25 at the second failure (0.4).
        let a = run((0..600).map(|e| if e < 500 { 1.0 } else { -1.0 }));
        let first = a.events[0];
        assert_eq!(first.fault, DetectedFault::Transient);
        assert_eq!(first.episode, 501);
        assert!((first.signal - 0.4).abs() < 1e-9, "{first:?}");
        // f(t) = 501 / 100 > 1, so the raise is alpha * f(r) = 0.32 on top of 0.05.
        assert!(
            (first.rate_after - (0.05 + 0.8 * 0.4)).abs() < 1e-9,
            "{first:?}"
        );
        // Early in training f(t) < 1 damps the raise: the same drop at episode 50 gives
        // alpha * f(r) * 50/100.
        let early = run((0..60).map(|e| if e < 50 { 1.0 } else { -1.0 }));
        let e = early.events[0];
        assert_eq!(e.episode, 51);
        assert!(
            (e.rate_after - e.rate_before - 0.8 * 0.4 * 0.51).abs() < 1e-9,
            "{e:?}"
        );
    }

    #[test]
    fn a_smaller_drop_is_not_a_transient() {
        // One failure in ten: the mean dips by 0.2 only.
        let a = run((0..400).map(|e| if e % 10 == 0 && e > 200 { -1.0 } else { 1.0 }));
        assert!(
            a.events.iter().all(|e| e.fault != DetectedFault::Transient),
            "{:?}",
            a.events
        );
    }

    #[test]
    fn a_low_reward_at_the_steady_rate_is_a_permanent_fault_and_slows_the_decay() {
        let mut a =
            AdaptiveExploration::new(EpsilonSchedule::default(), AdaptiveSettings::default());
        let mut e = 0;
        while a.events.is_empty() {
            a.end_episode(e, 0.0);
            e += 1;
        }
        let first = a.events[0];
        assert_eq!(first.fault, DetectedFault::Permanent);
        assert_eq!(first.episode, 149); // episodes 100 to 149 at the steady rate: a window of 50
        assert_eq!(a.rate(), 1.0);
        // The decay now takes 2^1 x 100 episodes.
        for k in 0..100 {
            a.end_episode(e + k, 1.0);
        }
        assert!((a.rate() - (1.0 - 0.95 / 2.0)).abs() < 1e-9, "{}", a.rate());
    }
}
