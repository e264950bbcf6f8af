//! navfi-lab: campaigns from file to report.
//!
//! - [`campaign`]: [`Campaign`] files (TOML) with errors naming file, line and key.
//! - [`experiment`]: [`Experiment`] runs one trial, a pure function of (point, repetition),
//!   into a [`TrialRecord`] ([`record`]: metrics, fault digest, CSV row).
//! - [`runner`]: [`run`] runs a campaign's missing trials in parallel into a [`Store`].
//! - [`store`]: the SQLite [`Store`], one row per trial, resumable and mergeable.
//! - [`stats`] and [`summary`]: intervals, paired tests, sample sizes; per-point summaries.
//! - [`shipped`]: the shipped campaigns and policies, compiled in; [`mod@bench`]: the workloads of
//!   `navfi bench`.
//! - [`report`]: HTML with SVG figures and their CSV; [`plot`] is the only plotters user;
//!   [`top_view`] draws a drone map from above with flown paths (PNG); [`filters`] measures
//!   what training did to a C3F2 policy's layers and pictures conv1's filters.
//! - [`plan`]: a campaign's cost, timed on a sample of its trials; [`slurm`]: job-array and
//!   merge scripts for a cluster, and what the shards' stores hold.

pub mod bench;
pub mod campaign;
pub mod error;
pub mod experiment;
pub mod files;
pub mod filters;
pub mod paper;
pub mod plan;
pub mod plot;
pub mod record;
pub mod report;
pub mod runner;
pub mod shipped;
pub mod slurm;
pub mod stats;
pub mod store;
pub mod summary;
pub mod top_view;

pub use campaign::{Campaign, Point, Repetitions, Seeding, Stage};
pub use error::{Error, Result};
pub use experiment::Experiment;
pub use record::{Metrics, TrialRecord};
pub use runner::{Pace, Progress, RunOptions, RunSummary, Shard, Silent, run, run_stepped};
pub use store::Store;
