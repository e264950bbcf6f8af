//! Seconds a DQN Grid World training trial takes on one thread, as a campaign runs it, with
//! each optimizer (LazyAdam, the default, beside Adam, the path before it), and with robust
//! learning (LazyAdam, fresh flips at BER 1e-2 in every learning pass) beside it.

use super::{failed, median};
use crate::error::Result;
use navfi_core::TrialSeed;
use navfi_rl::gridworld::shipped_map;
use navfi_rl::{
    DqnSettings, FaultSchedule, GridWorld, OptimizerKind, greedy_rollout_dqn, train_dqn,
};
use serde::Serialize;
use std::time::Instant;

/// One optimizer's rounds in `navfi bench dqn`.
#[derive(Debug, Clone, Serialize)]
pub struct DqnTiming {
    /// `lazy-adam` or `adam`.
    pub optimizer: &'static str,
    /// The training BER of robust learning; `None`: plain training.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub robust_ber: Option<f64>,
    /// Median seconds a trial (1000 episodes and the greedy evaluation), one thread.
    pub dqn_trial_seconds: f64,
    /// Every round's seconds.
    pub rounds: Vec<f64>,
    /// Learning steps a second at the median (batch forward of the online and target
    /// networks, backward, optimizer step).
    pub learning_steps_per_second: f64,
    /// Environment steps of the trial.
    pub environment_steps: u64,
    /// Whether the trained greedy policy reached the goal.
    pub success: bool,
}

/// What `navfi bench dqn` measured.
#[derive(Debug, Clone, Serialize)]
pub struct DqnReport {
    /// `dqn`.
    pub benchmark: &'static str,
    /// The map trained on.
    pub map: &'static str,
    /// Training episodes a trial.
    pub episodes: u32,
    /// The trial's seed value.
    pub seed: u64,
    /// LazyAdam, then Adam, then LazyAdam with robust learning.
    pub timings: Vec<DqnTiming>,
    /// Adam's median over LazyAdam's: how much faster the default is.
    pub speedup: f64,
    /// Robust learning's median over plain LazyAdam's: what the fresh flips cost a trial.
    pub robust_overhead: f64,
}

/// The training BER robust learning is timed at (issue 39's goal: within 1.3x of plain).
pub const ROBUST_BENCH_BER: f64 = 0.01;

/// Times `rounds` (at least 1) fault-free default DQN trials on the middle map (seed 1) with
/// each optimizer, alternating which goes first by round, after one untimed warm-up each.
pub fn bench_dqn(rounds: u32) -> Result<DqnReport> {
    let world = GridWorld::new(shipped_map("middle").expect("shipped"));
    let seed = TrialSeed::from_value(1);
    let robust = Some(navfi_rl::gridworld::dqn::RobustTraining {
        ber: ROBUST_BENCH_BER,
        clip: None,
    });
    let optimizers = [
        (OptimizerKind::LazyAdam, None),
        (OptimizerKind::Adam, None),
        (OptimizerKind::LazyAdam, robust),
    ];
    let trial = |(optimizer, robust)| -> Result<(f64, u64, bool)> {
        let settings = DqnSettings {
            optimizer,
            robust,
            ..DqnSettings::default()
        };
        let start = Instant::now();
        let mut run = train_dqn(&world, &settings, &FaultSchedule::default(), seed)
            .map_err(|e| failed("dqn", e))?;
        let rollout = greedy_rollout_dqn(&world, &mut run.policy, settings.eval_cap(&world));
        Ok((start.elapsed().as_secs_f64(), run.steps, rollout.success))
    };
    let mut timings = Vec::new();
    let mut seconds = vec![Vec::new(); optimizers.len()];
    let mut outcome = Vec::new();
    for &optimizer in &optimizers {
        let (_, steps, success) = trial(optimizer)?;
        outcome.push((steps, success));
    }
    for round in 0..rounds.max(1) as usize {
        for k in 0..optimizers.len() {
            let k = (k + round) % optimizers.len();
            seconds[k].push(trial(optimizers[k])?.0);
        }
    }
    let settings = DqnSettings::default();
    for (k, &(optimizer, robust)) in optimizers.iter().enumerate() {
        let dqn_trial_seconds = median(&seconds[k]);
        let (environment_steps, success) = outcome[k];
        // Training learns at every `learn_every`-th environment step once the replay holds
        // `max(warmup, batch)` transitions (it holds one a step until it is full).
        let every = settings.learn_every as u64;
        let first = settings.warmup.max(settings.batch) as u64;
        let learning_steps = (environment_steps / every).saturating_sub((first - 1) / every);
        timings.push(DqnTiming {
            optimizer: optimizer.name(),
            robust_ber: robust.map(|r| r.ber),
            dqn_trial_seconds,
            rounds: seconds[k].clone(),
            learning_steps_per_second: learning_steps as f64 / dqn_trial_seconds,
            environment_steps,
            success,
        });
    }
    Ok(DqnReport {
        benchmark: "dqn",
        map: "maps/middle.txt",
        episodes: settings.episodes,
        seed: seed.value(),
        speedup: timings[1].dqn_trial_seconds / timings[0].dqn_trial_seconds,
        robust_overhead: timings[2].dqn_trial_seconds / timings[0].dqn_trial_seconds,
        timings,
    })
}
