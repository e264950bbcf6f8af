//! The one rollout loop of Grid World policies (a table's or a network's greedy choice,
//! under faults or not), and what an evaluation of several rollouts gives.

use super::{GridWorld, Outcome};
use crate::error::Result;
use crate::faults::{Clock, FaultSchedule, InferenceFaults, InjectionLog, Safeguard};
use crate::greedy::Decision;
use navfi_core::{Buffer, TrialSeed};
use serde::Serialize;

/// A Grid World policy held in a network of fault sites (the DQN's, or an imported model's):
/// what its evaluation under faults needs of it.
pub trait NetworkPolicy: Clone {
    /// Every fault site, parameters first.
    fn sites(&self) -> Vec<&Buffer>;
    /// Every fault site, to inject into (the same order).
    fn sites_mut(&mut self) -> Vec<&mut Buffer>;
    /// How many of the sites are parameters.
    fn parameter_count(&self) -> usize;
    /// The greedy decision in `state` through the sites; `hook` sees each inference buffer
    /// right after a pass writes it (dynamic faults).
    fn decide_with(&mut self, state: usize, hook: &mut dyn FnMut(&mut Buffer)) -> Decision;
}

/// The greedy rollout of `policy` from the source, at most `cap` steps, no faults injected.
pub fn greedy_rollout_network<P: NetworkPolicy>(
    world: &GridWorld,
    policy: &mut P,
    cap: u32,
) -> Rollout {
    rollout(world, cap, |state, _| {
        Ok(policy.decide_with(state, &mut |_| {}))
    })
    .expect("no faults, no errors")
}

/// `rollouts` greedy rollouts of a network policy, at most `cap` steps each, under
/// `schedule`'s inference faults (see [`crate::gridworld::dqn::evaluate_dqn`], which is this
/// for the DQN), each on a fresh copy of `policy`, which is left as it was.
pub fn evaluate_network<P: NetworkPolicy>(
    world: &GridWorld,
    policy: &P,
    cap: u32,
    schedule: &FaultSchedule,
    seed: TrialSeed,
    rollouts: u32,
    safeguard: Option<Safeguard>,
) -> Result<Evaluation> {
    crate::limits::check_rollouts("rollouts", rollouts.into())?;
    schedule.check_inference(cap)?;
    let mut faults = InferenceFaults::safeguarded(
        schedule,
        &policy.sites(),
        policy.parameter_count(),
        safeguard,
        seed,
    )?;
    let mut results = Vec::with_capacity(rollouts as usize);
    for episode in 0..rollouts as u64 {
        let mut copy = policy.clone();
        faults.start_episode(&mut copy.sites_mut(), episode)?;
        let result = rollout(world, cap, |state, step| {
            let clock = Clock { episode, step };
            if faults.has_step_faults() {
                faults.before_step(&mut copy.sites_mut(), clock)?;
            }
            let decision = copy.decide_with(state, &mut |buffer| faults.on_write(buffer, clock));
            faults.take_failure()?;
            Ok(decision)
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

/// The end of a training episode that earned `reward`: the greedy rollout `greedy` makes,
/// where the greedy curve is tracked or adaptive exploration reads the greedy reward (once:
/// a greedy rollout changes no state of the learner and draws nothing), fed to
/// `adaptive` with the episode's reward, and its success to `greedy_success` when tracked.
pub(crate) fn end_training_episode(
    episode: u64,
    reward: f32,
    track_greedy: bool,
    adaptive: Option<&mut crate::exploration::AdaptiveExploration>,
    greedy_success: &mut Vec<bool>,
    greedy: impl FnOnce() -> Rollout,
) {
    let wants_greedy = adaptive.as_ref().is_some_and(|a| a.wants_greedy_reward());
    let greedy = (track_greedy || wants_greedy).then(greedy);
    if let Some(a) = adaptive {
        let greedy_reward = greedy.as_ref().map(|r| f64::from(r.outcome.reward()));
        a.end_episode(episode, reward as f64, greedy_reward);
    }
    if track_greedy {
        greedy_success.extend(greedy.map(|r| r.success));
    }
}

/// One rollout: where it went and how it ended.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Rollout {
    /// Whether it reached the goal.
    pub success: bool,
    /// How it ended: goal, hell, or continue (the step cap).
    pub outcome: Outcome,
    /// Steps taken.
    pub steps: u32,
    /// `[row, col]` of every state visited, from the source to where it stopped.
    pub path: Vec<[usize; 2]>,
    /// The action of every step (a golden-run comparison reads them; not serialized).
    #[serde(skip)]
    pub actions: Vec<u8>,
    /// The smallest decision margin of the rollout (`None` if every decision saw a
    /// non-finite Q-value, or there was none; not serialized).
    #[serde(skip)]
    pub min_margin: Option<f32>,
    /// Decisions that saw a NaN or infinite Q-value (not serialized).
    #[serde(skip)]
    pub non_finite_decisions: u32,
}

/// A rollout from the source, at most `cap` steps, deciding with `act(state, step)` (step
/// from 0); an error of `act` (a fault that cannot be injected) ends it.
pub fn rollout(
    world: &GridWorld,
    cap: u32,
    mut act: impl FnMut(usize, u64) -> Result<Decision>,
) -> Result<Rollout> {
    let map = world.map();
    let mut state = world.start();
    let mut path = vec![position(map.position(state))];
    let mut actions = Vec::new();
    let mut min_margin: Option<f32> = None;
    let mut non_finite_decisions = 0;
    let mut outcome = Outcome::Continue;
    let mut steps = 0;
    while steps < cap {
        let decision = act(state, steps as u64)?;
        actions.push(decision.action as u8);
        match decision.margin {
            Some(m) => min_margin = Some(min_margin.map_or(m, |least| least.min(m))),
            None => non_finite_decisions += 1,
        }
        let step = world.step(state, decision.action);
        steps += 1;
        state = step.next as usize;
        path.push(position(map.position(state)));
        outcome = step.outcome;
        if outcome != Outcome::Continue {
            break;
        }
    }
    Ok(Rollout {
        success: outcome == Outcome::Goal,
        outcome,
        steps,
        path,
        actions,
        min_margin,
        non_finite_decisions,
    })
}

fn position((row, col): (usize, usize)) -> [usize; 2] {
    [row, col]
}

/// Rollouts of a trained policy (table or network) under inference faults.
#[derive(Debug, Clone)]
pub struct Evaluation {
    /// Every rollout, in order.
    pub rollouts: Vec<Rollout>,
    /// What was injected, over all rollouts.
    pub injections: InjectionLog,
    /// Values the range guard flagged (0 without a guard).
    pub alarms: u64,
}

impl Evaluation {
    /// Fraction of rollouts that reached the goal.
    pub fn success_rate(&self) -> f64 {
        let successes = self.rollouts.iter().filter(|r| r.success).count();
        successes as f64 / self.rollouts.len().max(1) as f64
    }
}
