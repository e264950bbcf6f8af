//! Exploration schedules. Convention: the exploration rate epsilon is the probability of
//! taking a uniformly random action instead of the greedy one.

use crate::error::{Error, Result};
use serde::Serialize;

/// Epsilon decaying linearly from `start` at episode 0 to `end` at episode `decay_episodes`,
/// then constant: the paper's steady exploitation state is reached after `decay_episodes`
/// (its T = 100).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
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
