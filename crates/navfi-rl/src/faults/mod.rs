//! Faults during a run, what every agent shares:
//!
//! - [`schedule`]: [`FaultSchedule`] says which faults of a plan are due at a
//!   [`navfi_core::Moment`] and injects them; [`InjectionLog`] keeps what was applied, with
//!   episode and step.
//! - [`inference`]: [`InferenceFaults`], the one inference-fault sequence of Q-table
//!   rollouts, DQN rollouts and drone flights (static faults into a fresh copy, step faults
//!   into parameters, dynamic faults into an inference buffer right after a pass writes it,
//!   the range guard after each).
//! - [`training`]: [`TrainingFaults`], the one training-fault sequence of the tabular, DQN
//!   and drone trainers; a one-read fault ends when the step it was armed for ends.

pub mod inference;
pub mod schedule;
pub mod training;

pub use inference::{InferenceFaults, Safeguard};
pub use schedule::{Clock, FaultSchedule, InjectionEvent, InjectionLog, PreparedSchedule};
pub use training::TrainingFaults;

/// Faults kept in a run's list (counts stay exact past it).
pub const FAULT_LIST_CAP: usize = 100_000;
