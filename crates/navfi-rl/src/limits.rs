//! The sizes navfi refuses before any work: what a small file or one number could otherwise
//! make unbounded (memory allocated up front, loops that run for as long as one waits).
//! Each is far above what the paper's campaigns or a researcher's use; a refusal names the
//! setting, its value and the limit (with the constant's path, so it can be looked up).

use crate::error::{Error, Result};

/// The most training episodes of one run (the paper trains 1000).
pub const MAX_EPISODES: u32 = 1_000_000;

/// The most evaluation rollouts (Grid World) or flights (drone) of one run.
pub const MAX_ROLLOUTS: u32 = 1_000_000;

/// The most cells a Grid World map may have (1024 x 1024).
pub const MAX_CELLS: usize = 1 << 20;

/// The most memory one trial may need, in bytes (4 GiB; a DQN's networks, optimizer moments
/// and replay memory, as [`crate::DqnSettings::trial_bytes`] counts them). Two trials a
/// core run at once, so a campaign on a 2-core machine needs at most twice this.
pub const MAX_TRIAL_BYTES: u64 = 4 << 30;

/// [`Error::BadSetting`] unless `1 <= value <= max`; `reason` says the range and names the
/// limit (e.g. "must be 1 to 1000000 (navfi_rl::limits::MAX_EPISODES)").
pub fn check_count(name: &'static str, value: u64, max: u64, reason: &'static str) -> Result<()> {
    if value == 0 || value > max {
        return Err(Error::BadSetting {
            name,
            value: value.to_string(),
            reason,
        });
    }
    Ok(())
}

/// Training episodes: 1 to [`MAX_EPISODES`].
pub fn check_episodes(episodes: u32) -> Result<()> {
    check_count(
        "episodes",
        episodes.into(),
        MAX_EPISODES.into(),
        "must be 1 to 1000000 (navfi_rl::limits::MAX_EPISODES)",
    )
}

/// Evaluation rollouts or flights (`name`): 1 to [`MAX_ROLLOUTS`].
pub fn check_rollouts(name: &'static str, rollouts: u64) -> Result<()> {
    check_count(
        name,
        rollouts,
        MAX_ROLLOUTS.into(),
        "must be 1 to 1000000 (navfi_rl::limits::MAX_ROLLOUTS)",
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_count_is_refused_at_zero_and_past_its_limit_naming_both() {
        assert!(check_episodes(1).is_ok() && check_episodes(MAX_EPISODES).is_ok());
        for bad in [0, MAX_EPISODES + 1, u32::MAX] {
            let error = check_episodes(bad).unwrap_err().to_string();
            assert!(
                error.contains(&bad.to_string()) && error.contains("MAX_EPISODES"),
                "{error}"
            );
        }
        assert!(check_rollouts("rollouts", u64::from(u32::MAX)).is_err());
    }
}
