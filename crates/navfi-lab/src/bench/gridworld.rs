//! Tabular Grid World training trials a second, as a campaign runs them, and the range
//! guard's cost on a trained table's rollouts.

use super::{failed, median};
use crate::error::Result;
use crate::runner::thread_pool;
use navfi_core::seed::fnv1a;
use navfi_core::{FaultSpec, TrialSeed};
use navfi_nn::guard::{GuardMode, RangeGuard};
use navfi_rl::gridworld::shipped_map;
use navfi_rl::{
    FaultSchedule, GridWorld, QTable, Safeguard, TabularSettings, evaluate_guarded, greedy_rollout,
    train,
};
use rayon::prelude::*;
use serde::Serialize;
use std::time::Instant;

/// What `navfi bench gridworld` measured.
#[derive(Debug, Clone, Serialize)]
pub struct GridworldReport {
    /// `gridworld`.
    pub benchmark: &'static str,
    /// The map trained on.
    pub map: &'static str,
    /// The agent.
    pub agent: &'static str,
    /// Training episodes a trial.
    pub episodes: u32,
    /// Each trial's fault.
    pub fault: &'static str,
    /// Trials run.
    pub trials: u64,
    /// Worker threads.
    pub threads: usize,
    /// Wall seconds.
    pub seconds: f64,
    /// Trials a second over all threads.
    pub trials_per_second: f64,
    /// Environment steps a second over all threads.
    pub environment_steps_per_second: f64,
    /// Nanoseconds an environment step on one thread.
    pub nanoseconds_per_step_per_thread: f64,
    /// Fraction of trials whose greedy rollout reached the goal.
    pub success_rate: f64,
    /// FNV-1a of every trial's outcome in trial order: the same on any thread count.
    pub results_digest: String,
    /// Rollouts a side of each round of the guard's timing (0: not timed).
    pub guard_rollouts: u32,
    /// The guard's relative cost a rollout, fault-free (median of 7 rounds).
    pub guard_overhead_fault_free: Option<f64>,
    /// The 7 rounds.
    pub guard_overhead_fault_free_rounds: Option<Vec<f64>>,
    /// The guard's relative cost a rollout under BER 0.5% flips (median of 7 rounds).
    pub guard_overhead_flips: Option<f64>,
    /// The 7 rounds.
    pub guard_overhead_flips_rounds: Option<Vec<f64>>,
}

/// Runs `trials` independent 1000-episode tabular training trials on the middle map, each
/// with one transient flip (BER 1e-2 at an episode that varies by trial) and then a greedy
/// rollout, on `threads` threads; then, unless `guard_rollouts` is 0, times the range guard
/// on one trained table (fault-free and under BER 0.5% flips, one thread).
pub fn bench_gridworld(
    trials: u64,
    threads: usize,
    guard_rollouts: u32,
) -> Result<GridworldReport> {
    let world = GridWorld::new(shipped_map("middle").expect("shipped"));
    let settings = TabularSettings::default();
    let pool = thread_pool(threads)?;
    let trial = |index: u64| -> Result<(bool, u32, u64)> {
        let episode = 100 + (index * 7919) % 900;
        let fault: FaultSpec = format!("flip:ber=0.01:episode={episode}")
            .parse()
            .expect("a valid spec");
        let seed = TrialSeed::derive(0, "bench/gridworld", index);
        let run = train(&world, &settings, &FaultSchedule::new(vec![fault]), seed)
            .map_err(|e| failed("gridworld", e))?;
        let rollout = greedy_rollout(&world, &run.table, settings.eval_cap(&world));
        Ok((rollout.success, rollout.steps, run.steps))
    };
    let start = Instant::now();
    let outcomes: Vec<(bool, u32, u64)> = pool.install(|| {
        (0..trials)
            .into_par_iter()
            .map(trial)
            .collect::<Result<_>>()
    })?;
    let seconds = start.elapsed().as_secs_f64();
    let steps: u64 = outcomes.iter().map(|o| o.2).sum();
    let successes = outcomes.iter().filter(|o| o.0).count();
    // Independent of threads and order: the outcomes in trial order.
    let digest = outcomes
        .iter()
        .fold(String::new(), |mut text, (ok, steps, train_steps)| {
            text.push_str(&format!("{ok}:{steps}:{train_steps};"));
            text
        });
    // The guard on one trained table: fault-free, and under BER 0.5% flips.
    let guard = if guard_rollouts == 0 {
        None
    } else {
        let seed = TrialSeed::derive(0, "bench/guard", 0);
        let table = train(&world, &settings, &FaultSchedule::default(), seed)
            .map_err(|e| failed("gridworld", e))?
            .table;
        let flips = FaultSchedule::new(vec!["flip:ber=0.005".parse().expect("a valid spec")]);
        Some((
            guard_overhead(
                &world,
                &settings,
                &table,
                &FaultSchedule::default(),
                guard_rollouts,
            )?,
            guard_overhead(&world, &settings, &table, &flips, guard_rollouts)?,
        ))
    };
    Ok(GridworldReport {
        benchmark: "gridworld",
        map: "maps/middle.txt",
        agent: "tabular",
        episodes: settings.episodes,
        fault: "flip:ber=0.01:episode=100+(7919*trial mod 900)",
        trials,
        threads: pool.current_num_threads(),
        seconds,
        trials_per_second: trials as f64 / seconds,
        environment_steps_per_second: steps as f64 / seconds,
        nanoseconds_per_step_per_thread: seconds * 1e9 * pool.current_num_threads() as f64
            / steps.max(1) as f64,
        success_rate: successes as f64 / trials.max(1) as f64,
        results_digest: format!("{:016x}", fnv1a(&digest)),
        guard_rollouts,
        guard_overhead_fault_free: guard.as_ref().map(|g| g.0.0),
        guard_overhead_fault_free_rounds: guard.as_ref().map(|g| g.0.1.clone()),
        guard_overhead_flips: guard.as_ref().map(|g| g.1.0),
        guard_overhead_flips_rounds: guard.as_ref().map(|g| g.1.1.clone()),
    })
}

/// The range guard's cost on tabular inference under `faults`: the median over 7 rounds of
/// (guarded time / unguarded time - 1), each side `rollouts` greedy rollouts of the same
/// trained table under the same faults, the two sides' order alternating by round, after
/// one warm-up round. Returns the median and the rounds.
fn guard_overhead(
    world: &GridWorld,
    settings: &TabularSettings,
    table: &QTable,
    faults: &FaultSchedule,
    rollouts: u32,
) -> Result<(f64, Vec<f64>)> {
    let seed = TrialSeed::derive(0, "bench/guard", 1);
    let profile = table.profile();
    let time = |guarded: bool| -> Result<f64> {
        let guard =
            guarded.then(|| Safeguard::Guard(RangeGuard::new(profile.clone(), GuardMode::Zero)));
        let start = Instant::now();
        let evaluation = evaluate_guarded(world, table, settings, faults, seed, rollouts, guard)
            .map_err(|e| failed("gridworld", e))?;
        std::hint::black_box(evaluation.success_rate());
        Ok(start.elapsed().as_secs_f64())
    };
    time(false)?;
    time(true)?;
    let mut rounds = Vec::new();
    for round in 0..7 {
        let (plain, guarded) = if round % 2 == 0 {
            let plain = time(false)?;
            (plain, time(true)?)
        } else {
            let guarded = time(true)?;
            (time(false)?, guarded)
        };
        rounds.push(guarded / plain - 1.0);
    }
    Ok((median(&rounds), rounds))
}
