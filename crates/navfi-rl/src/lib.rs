//! navfi-rl: navigation environments, learning agents whose state lives in fault sites, the
//! scheduling of faults during a run, and the metrics of runs.
//!
//! - [`gridworld`]: [`GridMap`] (text maps with precise errors) and [`GridWorld`].
//! - [`tabular`]: tabular Q-learning on a [`QTable`] buffer: [`train`], [`evaluate`].
//! - [`dqn`]: DQN on a `navfi_nn::Mlp` whose buffers are the fault sites: [`train_dqn`].
//! - [`drone`]: the drone simulator: voxel world, camera, actions, collisions, reward.
//! - [`exploration`]: the [`EpsilonSchedule`] of epsilon-greedy agents.
//! - [`schedule`]: [`FaultSchedule`] injects a plan's faults when due and logs them.
//! - [`metrics`]: convergence after a fault, bit statistics of a stored policy.
//!
//! Every run is a pure function of its settings, fault plan and [`navfi_core::TrialSeed`].

pub mod dqn;
pub mod drone;
pub mod drone_dqn;
pub mod error;
pub mod exploration;
pub mod gridworld;
pub mod inference;
pub mod metrics;
pub mod schedule;
pub mod tabular;

pub use dqn::{
    DqnPolicy, DqnRun, DqnSettings, OptimizerKind, evaluate_dqn, greedy_rollout_dqn, train_dqn,
};
pub use error::{Error, Result};
pub use exploration::{
    AdaptiveExploration, AdaptiveSettings, DetectedFault, EpsilonSchedule, ExplorationEvent,
};
pub use gridworld::{Action, Cell, GridMap, GridWorld, Outcome, StepCaps};
pub use metrics::{BitStatistics, Histogram, converged_from};
pub use schedule::{Clock, FaultSchedule, InjectionEvent, InjectionLog, PreparedSchedule};
pub use tabular::{
    Evaluation, QTABLE_SITE, QTable, Rollout, Rounding, TabularSettings, TrainingRun, evaluate,
    evaluate_guarded, greedy_rollout, train,
};
