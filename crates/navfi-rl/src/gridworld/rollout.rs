//! The one rollout loop of Grid World policies (a table's or a network's greedy choice,
//! under faults or not), and what an evaluation of several rollouts gives.

use super::{GridWorld, Outcome};
use crate::error::Result;
use crate::faults::InjectionLog;
use serde::Serialize;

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
}

/// A rollout from the source, at most `cap` steps, choosing with `act(state, step)` (step
/// from 0); an error of `act` (a fault that cannot be injected) ends it.
pub fn rollout(
    world: &GridWorld,
    cap: u32,
    mut act: impl FnMut(usize, u64) -> Result<usize>,
) -> Result<Rollout> {
    let map = world.map();
    let mut state = world.start();
    let mut path = vec![position(map.position(state))];
    let mut outcome = Outcome::Continue;
    let mut steps = 0;
    while steps < cap {
        let step = world.step(state, act(state, steps as u64)?);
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
