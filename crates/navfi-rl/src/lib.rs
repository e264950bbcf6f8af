//! navfi-rl: navigation environments, learning agents whose state lives in fault sites, the
//! scheduling of faults during a run, and the metrics of runs.
//!
//! - [`gridworld`]: [`GridMap`] (text maps with precise errors) and [`GridWorld`], and its
//!   agents: tabular Q-learning on a [`QTable`] buffer ([`train`], [`evaluate`]), DQN on a
//!   `navfi_nn::Mlp` whose buffers are the fault sites ([`train_dqn`]), one rollout loop.
//! - [`greedy`]: actions from Q-values (ties to the lowest, or at random), for every agent.
//! - [`drone`]: the drone simulator (voxel world, camera, actions, collisions, reward) and
//!   its C3F2 Double DQN agent ([`drone::agent`]).
//! - [`exploration`]: the [`EpsilonSchedule`] of epsilon-greedy agents.
//! - [`faults`]: [`FaultSchedule`] injects a plan's faults when due and logs them;
//!   [`InferenceFaults`] is the inference-fault sequence every agent shares.
//! - [`learner`]: the learner's own memory as fault sites (target network, exploration
//!   rate, replay memory, optimizer moments), shared by the DQN and the drone.
//! - [`metrics`]: convergence after a fault, bit statistics of a stored policy.
//! - [`limits`]: the sizes refused before any work (episodes, rollouts, map cells, a
//!   trial's memory).
//!
//! Every run is a pure function of its settings, fault plan and [`navfi_core::TrialSeed`].

pub mod drone;
pub mod error;
pub mod exploration;
pub mod faults;
pub mod greedy;
pub mod gridworld;
pub mod learner;
pub mod limits;
pub mod metrics;

pub use error::{Error, Result};
pub use exploration::{
    AdaptiveExploration, AdaptiveSettings, DetectedFault, EpsilonSchedule, ExplorationEvent,
    PermanentReward,
};
pub use faults::{
    Clock, FaultSchedule, InferenceFaults, InjectionEvent, InjectionLog, PreparedSchedule,
    Safeguard,
};
pub use gridworld::dqn::{
    DqnPolicy, DqnRun, DqnSettings, DqnTraining, OptimizerKind, evaluate_dqn, greedy_rollout_dqn,
    train_dqn,
};
pub use gridworld::imported::{GridInput, ImportedGridPolicy};
pub use gridworld::rollout::{
    Evaluation, NetworkPolicy, Rollout, evaluate_network, greedy_rollout_network,
};
pub use gridworld::tabular::{
    QTABLE_SITE, QTable, Rounding, TabularSettings, TrainingRun, evaluate, evaluate_guarded,
    greedy_rollout, train,
};
pub use gridworld::{Action, Cell, GridMap, GridWorld, Outcome, StepCaps};
pub use metrics::{BitStatistics, Histogram, SteadyCriterion, converged_from};
