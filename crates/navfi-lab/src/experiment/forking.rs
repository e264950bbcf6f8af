//! Golden-prefix forking for paired Grid World DQN training campaigns.
//!
//! In a paired campaign (`[campaign] seeding = "paired"`) every point's repetition r trains
//! from one seed, so a point whose faults all come at the start of episode E runs, before
//! E, exactly the fault-free training of that seed (a fault's stream draws nothing before
//! it is due). [`Prefixes`] runs that fault-free training once a repetition, keeps a copy
//! of it at every episode some point of the campaign injects at (and at its end, for the
//! fault-free point itself and golden twins), and each such trial goes on from its copy:
//! [`navfi_rl::DqnTraining::fork`] checks that the copy is the trial's own run at that
//! episode and refuses otherwise (the trial then runs whole). Records are those of running
//! every trial whole; only the time changes.
//!
//! A group of trials that can share a prefix is one policy format and one mitigation
//! (adaptive exploration changes the fault-free run), and a repetition. Copies live in a
//! small cache that forgets the least recently used group: a paired campaign's trials run
//! repetition by repetition (see `runner`), so a group is used in one burst.

use crate::campaign::{Mitigation, Point};
use navfi_core::Timing;
use navfi_rl::{DqnTraining, Result};
use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

/// The episodes a group's trials fork at, planned from the campaign's points.
#[derive(Debug, Clone, Default)]
pub(super) struct ForkPlan {
    /// The planned groups: (slot, adaptive exploration) with their fork episodes, sorted
    /// and without repeats.
    groups: Vec<((usize, bool), Vec<u64>)>,
}

impl ForkPlan {
    /// The plan of a paired training campaign whose points map to slots by `slot_of`,
    /// each training `end` episodes in all (the settings' own and the extra ones): a group
    /// forks when at least two of its points could share its prefix (a point with its
    /// fault at one episode E, or the fault-free point, which forks at `end`); with
    /// `golden` twins, every group also keeps its run's end, which each twin is.
    pub(super) fn new(
        points: &[Point],
        slot_of: impl Fn(&Point) -> usize,
        end: u64,
        golden: bool,
    ) -> Self {
        let mut groups: Vec<((usize, bool), Vec<u64>, usize)> = Vec::new();
        for point in points {
            let Some(episode) = fork_episode(point, end) else {
                continue;
            };
            let key = group_of(slot_of(point), point);
            match groups.iter_mut().find(|(k, _, _)| *k == key) {
                Some((_, episodes, members)) => {
                    episodes.push(episode);
                    *members += 1;
                }
                None => groups.push((key, vec![episode], 1)),
            }
        }
        let groups = groups
            .into_iter()
            .filter(|(_, _, members)| *members >= 2)
            .map(|(key, mut episodes, _)| {
                if golden {
                    episodes.push(end);
                }
                episodes.sort_unstable();
                episodes.dedup();
                (key, episodes)
            })
            .collect();
        Self { groups }
    }

    /// The index of group `key` (slot, adaptive exploration) and its fork episodes, if
    /// it forks.
    fn group(&self, key: (usize, bool)) -> Option<(usize, &[u64])> {
        self.groups
            .iter()
            .position(|(k, _)| *k == key)
            .map(|index| (index, self.groups[index].1.as_slice()))
    }
}

/// The group of `point` on slot `slot`: (slot, whether it explores adaptively).
pub(super) fn group_of(slot: usize, point: &Point) -> (usize, bool) {
    (slot, adaptive(point))
}

/// The episode `point`'s trial forks from its group's prefix at: its fault's injection
/// episode, `end` for the fault-free point; `None` for a point whose fault comes
/// at another time (from the start, at a step).
pub(super) fn fork_episode(point: &Point, end: u64) -> Option<u64> {
    match point.fault.as_ref().map(|fault| fault.timing()) {
        None => Some(end),
        Some(Timing::AtEpisode(k)) => Some(k),
        Some(_) => None,
    }
}

fn adaptive(point: &Point) -> bool {
    point.mitigation == Mitigation::AdaptiveExploration
}

/// One group's fault-free run of one repetition, copied at each of its fork episodes.
type Prefix = std::result::Result<Vec<(u64, DqnTraining)>, String>;

/// A prefix's place in the cache: (group index, trial seed), and its cell (a thread asking
/// while another makes it waits for it).
type CachedPrefix = ((usize, u64), Arc<OnceLock<Prefix>>);

/// The prefixes made so far, the most recently used last.
pub(super) struct Prefixes {
    plan: ForkPlan,
    cache: Mutex<VecDeque<CachedPrefix>>,
    /// Runs forked so far.
    forks: AtomicU64,
}

impl Prefixes {
    /// An empty cache for `plan`.
    pub(super) fn new(plan: ForkPlan) -> Self {
        Self {
            plan,
            cache: Mutex::new(VecDeque::new()),
            forks: AtomicU64::new(0),
        }
    }

    /// How many runs went on from a prefix so far (a trial and its golden twin count one
    /// each).
    pub(super) fn forks(&self) -> u64 {
        self.forks.load(Ordering::Relaxed)
    }

    /// The run of group `group` at episode `at` with the trial's faults in (`fork` puts
    /// them in a copy of the fault-free run of the trial's seed `seed`, made by `start`, a
    /// run before its first episode); `None` where the group does not fork at `at` or
    /// `fork` refuses the copy (then the trial runs whole).
    pub(super) fn forked(
        &self,
        group: (usize, bool),
        at: u64,
        seed: u64,
        start: impl FnOnce() -> Result<DqnTraining>,
        fork: impl FnOnce(&DqnTraining) -> Result<Option<DqnTraining>>,
    ) -> Result<Option<DqnTraining>> {
        let Some((index, episodes)) = self.plan.group(group) else {
            return Ok(None);
        };
        if !episodes.contains(&at) {
            return Ok(None);
        }
        let cell = self.prefix(index, seed, episodes, start);
        // The fault-free run failing is the trial's own run failing: it runs whole and
        // reports its error itself.
        let Some(Ok(copies)) = cell.get() else {
            return Ok(None);
        };
        let Some((_, run)) = copies.iter().find(|(e, _)| *e == at) else {
            return Ok(None);
        };
        let forked = fork(run)?;
        if forked.is_some() {
            self.forks.fetch_add(1, Ordering::Relaxed);
        }
        Ok(forked)
    }

    /// The fault-free run of group `group` from `seed`, copied at `episodes` (made now if
    /// the cache does not hold it; a thread asking while another makes it waits for it).
    fn prefix(
        &self,
        group: usize,
        seed: u64,
        episodes: &[u64],
        start: impl FnOnce() -> Result<DqnTraining>,
    ) -> Arc<OnceLock<Prefix>> {
        let cell = {
            let mut cache = self.cache.lock().expect("no panics under the lock");
            let key = (group, seed);
            let cell = match cache.iter().position(|(k, _)| *k == key) {
                Some(index) => cache.remove(index).expect("found").1,
                None => Arc::new(OnceLock::new()),
            };
            cache.push_back((key, Arc::clone(&cell)));
            // Enough for every worker's group and the next one's; a group forgotten and
            // asked for again is made again (the same copies).
            let room = 2 * rayon::current_num_threads().max(1) + 2;
            while cache.len() > room {
                cache.pop_front();
            }
            cell
        };
        cell.get_or_init(|| {
            let mut run = start().map_err(|e| e.to_string())?;
            let mut copies = Vec::with_capacity(episodes.len());
            for &episode in episodes {
                run.run_until(episode).map_err(|e| e.to_string())?;
                copies.push((episode, run.clone()));
            }
            Ok(copies)
        });
        cell
    }
}
