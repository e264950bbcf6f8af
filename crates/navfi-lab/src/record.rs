//! A trial's record: what it measured ([`Metrics`]), the digest of the faults it applied, and
//! its CSV row. The store keeps records; exports and summaries read them.

use navfi_core::seed::fnv1a;
use navfi_rl::InjectionLog;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// What a trial measured. Fields a campaign did not ask for are `None`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// The greedy policy reached the goal (training: after all episodes; inference: the
    /// fraction of rollouts, rounded, is `success_rate`).
    pub success: bool,
    /// Fraction of evaluation rollouts that reached the goal.
    pub success_rate: f64,
    /// Steps of the (first) evaluation rollout when it reached the goal.
    pub steps_to_goal: Option<u32>,
    /// Mean cumulative reward per training episode (training stage).
    pub mean_reward: Option<f64>,
    /// Episodes from the (first) fault until the greedy policy reached the goal for good
    /// (see `navfi_rl::converged_from`); `None` if it never did, or for inference.
    pub episodes_to_converge: Option<u64>,
    /// Episodes from the (first) fault, or from the start without one, until the agent's
    /// steady exploitation state: the first window of 50 greedy evaluations (one after each
    /// episode) with a success rate above 95% starts there (the paper's Fig. 6 criterion;
    /// `navfi_rl::SteadyCriterion`). Fault-free, it is the paper's T. `None` if no window
    /// qualifies before the run ends, for inference, and in records made before it existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub episodes_to_steady: Option<u64>,
    /// With `extra_episodes`: whether the greedy policy reached the goal after the first
    /// `system.episodes` episodes (success is then after all of them).
    pub success_before_extra: Option<bool>,
    /// Cumulative reward of every training episode (-1, 0 or 1 each), when asked for.
    pub reward_curve: Option<Vec<i8>>,
    /// Zero and one bits of the stored policy, when asked for.
    pub bits: Option<(u64, u64)>,
    /// Value histogram of the stored policy (32 bins over the format's range).
    pub histogram: Option<Vec<u64>>,
    /// Environment steps in the trial.
    pub steps: u64,
    /// Adaptive exploration: detections (transient and permanent).
    #[serde(default)]
    pub detections: Option<u32>,
    /// Mean exploration rate over the training episodes (training stage).
    #[serde(default)]
    pub mean_exploration: Option<f64>,
    /// Largest exploration rate after the first `steady` episodes, i.e. what adjustments
    /// raised it to (training stage; the schedule's end rate without any).
    #[serde(default)]
    pub max_late_exploration: Option<f64>,
    /// Range guard: values flagged over the trial's rollouts.
    #[serde(default)]
    pub alarms: Option<u64>,
    /// Drone: the mean horizontal distance of the trial's flights, metres (its Mean Safe
    /// Flight); `success` is then that every flight reached the step cap safely.
    #[serde(default)]
    pub distance: Option<f64>,
    /// Faults that turned a finite word into NaN or an infinity, by site (float formats
    /// only; see `navfi_rl::InjectionLog::non_finite`). Left out of the stored JSON when
    /// empty, so fixed-point records are as before.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub non_finite: BTreeMap<String, u64>,
    /// The step a `step=random` (or `step=A..B`) fault struck at, as the trial drew it
    /// (drone fine-tuning); `None` without one, and left out of the stored JSON then.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub injection_step: Option<u64>,
    /// Learning samples a DQN rejected because its replay memory read back no transition
    /// (faults in `replay.*`: a state or action index past the map's; `navfi_rl`'s
    /// `gridworld::replay`). Left out of the stored JSON when 0, so records are as before.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub replay_rejected: u64,
    /// The trial against its fault-free twin (`[evaluation] golden = true`); `None` without
    /// it, and left out of the stored JSON then.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub golden: Option<GoldenComparison>,
    /// Gymnasium: the mean return (sum of rewards) of the trial's episodes; `None` for the
    /// other systems, and left out of the stored JSON then.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_return: Option<f64>,
    /// Gymnasium: the campaign's `metrics` (`info` keys), each the mean over the trial's
    /// episodes of its value at the episode's last step (episodes whose info lacked it left
    /// out). Empty otherwise, and left out of the stored JSON then.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub info: BTreeMap<String, f64>,
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

/// How a trial's outcome compares with its golden run: the same trial without faults (for
/// a Grid World inference trial, the fault-free policy's greedy rollouts, which are the same
/// for every repetition; for a drone trial, its twin flown in lockstep: the same seed,
/// spawns, action noise and mitigation, without faults; for a training trial, the same
/// training without faults, its final policy against the trial's).
///
/// Training trials: Grid World compares the final greedy policies (the action of every
/// state, the greedy rollout's path; `first_divergence` is the first training *episode*
/// whose reward or greedy success differs, alarms are detections beyond the twin's); the
/// drone compares the flights of the two fine-tuned policies as an inference trial does.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GoldenComparison {
    /// The outcome class.
    pub class: OutcomeClass,
    /// The first step (from 0, over the trial's rollouts or flights) whose action differs
    /// from the fault-free policy's in the same state (drone: from the twin's action at the
    /// same step); `None` if none does.
    pub first_divergence: Option<u32>,
    /// Fraction of the trial's decisions whose action differs from the fault-free policy's
    /// in the same state (drone: from the twin's at the same step, a step past the twin's
    /// end counted as differing).
    pub differing_fraction: f64,
    /// The smallest margin (chosen Q-value less the best other) of the trial's decisions with
    /// finite Q-values; `None` if none had.
    pub min_margin: Option<f64>,
    /// Decisions that read a NaN or infinite Q-value (any makes the trial crashed).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub non_finite_decisions: u64,
    /// The bits the trial's faults changed, by `site:field` (`qtable:integer`,
    /// `fc1.weights:fraction`; a site without a known format by its name alone), counted
    /// from the kept fault list (see `truncated`): what the report's vulnerability table
    /// reads.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub struck: BTreeMap<String, u64>,
    /// The fault list was cut at its cap, so `struck` counts only its first faults.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub truncated: bool,
}

/// The class of a trial's outcome against its golden run, the first that applies in this
/// order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OutcomeClass {
    /// A NaN or infinite Q-value reached a decision.
    Crashed,
    /// A rollout failed (hell or the step cap) on another path than the golden run's; a
    /// drone flight ended by a collision in fewer steps than its twin.
    Failed,
    /// The guard or a code raised an alarm, and no rollout failed.
    Detected,
    /// Every rollout followed the golden run's path, without alarms.
    Masked,
    /// The rest: a rollout reached what the golden run reached on another path; a flight
    /// parted from its twin's path and flew at least as many steps.
    Degraded,
}

impl OutcomeClass {
    /// Every class, mildest first (the order reports show them in).
    pub const ALL: [OutcomeClass; 5] = [
        Self::Masked,
        Self::Degraded,
        Self::Detected,
        Self::Failed,
        Self::Crashed,
    ];

    /// The class of a trial that `crashed` (a non-finite Q-value reached a decision),
    /// `failed` (a rollout failed, or a flight ended early, where its twin did not),
    /// raised an alarm (`alarmed`), or `diverged` from its twin: the first that applies.
    pub const fn of(crashed: bool, failed: bool, alarmed: bool, diverged: bool) -> Self {
        if crashed {
            Self::Crashed
        } else if failed {
            Self::Failed
        } else if alarmed {
            Self::Detected
        } else if diverged {
            Self::Degraded
        } else {
            Self::Masked
        }
    }

    /// The name in records and reports.
    pub const fn name(&self) -> &'static str {
        match self {
            Self::Crashed => "crashed",
            Self::Failed => "failed",
            Self::Detected => "detected",
            Self::Masked => "masked",
            Self::Degraded => "degraded",
        }
    }
}

impl Metrics {
    /// Faults that left a word NaN or infinite, over every site.
    pub fn non_finite_faults(&self) -> u64 {
        self.non_finite.values().sum()
    }
}

/// One trial's record, as stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialRecord {
    /// The point key.
    pub point: String,
    /// The repetition, from 0.
    pub repetition: u64,
    /// The trial seed.
    pub seed: u64,
    /// What it measured.
    pub metrics: Metrics,
    /// Faults applied.
    pub faults_applied: u64,
    /// FNV-1a digest of the applied fault list (site, word, bit, before, after each), so two
    /// runs can be compared without storing every fault.
    pub faults_digest: String,
    /// Wall time of the trial in microseconds (not part of the result: it differs run to run).
    pub duration_us: u64,
}

/// The FNV-1a digest of the applied faults (and their count, for lists cut at their cap):
/// site, word, bit, word before and after of each, in the order they were applied.
pub fn fault_digest(log: &InjectionLog) -> String {
    let mut text = format!("{};", log.applied);
    for fault in &log.faults.faults {
        text.push_str(&format!(
            "{}:{}:{}:{:x}:{:x};",
            log.faults.site_name(fault),
            fault.index,
            fault.bit,
            fault.before,
            fault.after
        ));
    }
    format!("{:016x}", fnv1a(&text))
}

/// The columns of [`csv_row`], one line with its newline: `navfi export --csv`'s header.
pub const CSV_HEADER: &str = "point,repetition,seed,success,success_rate,steps_to_goal,mean_reward,episodes_to_converge,success_before_extra,faults_applied,faults_digest,steps,duration_us,detections,mean_exploration,max_late_exploration,alarms,distance,non_finite_faults,episodes_to_steady,injection_step,outcome,first_divergence,differing_fraction,min_margin,non_finite_decisions\n";

/// `text` as a quoted CSV field (quotes doubled).
pub(crate) fn csv_quoted(text: &str) -> String {
    format!("\"{}\"", text.replace('"', "\"\""))
}

/// One record as a CSV line (with its newline) under [`CSV_HEADER`]: the point quoted, booleans
/// as 0/1, absent metrics empty.
pub fn csv_row(record: &TrialRecord) -> String {
    let optional = |value: Option<String>| value.unwrap_or_default();
    let metrics = &record.metrics;
    let golden = metrics.golden.as_ref();
    format!(
        "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
        csv_quoted(&record.point),
        record.repetition,
        record.seed,
        metrics.success as u8,
        metrics.success_rate,
        optional(metrics.steps_to_goal.map(|v| v.to_string())),
        optional(metrics.mean_reward.map(|v| v.to_string())),
        optional(metrics.episodes_to_converge.map(|v| v.to_string())),
        optional(metrics.success_before_extra.map(|v| (v as u8).to_string())),
        record.faults_applied,
        record.faults_digest,
        metrics.steps,
        record.duration_us,
        optional(metrics.detections.map(|v| v.to_string())),
        optional(metrics.mean_exploration.map(|v| v.to_string())),
        optional(metrics.max_late_exploration.map(|v| v.to_string())),
        optional(metrics.alarms.map(|v| v.to_string())),
        optional(metrics.distance.map(|v| v.to_string())),
        metrics.non_finite_faults(),
        optional(metrics.episodes_to_steady.map(|v| v.to_string())),
        optional(metrics.injection_step.map(|v| v.to_string())),
        optional(golden.map(|g| g.class.name().to_string())),
        optional(
            golden
                .and_then(|g| g.first_divergence)
                .map(|v| v.to_string())
        ),
        optional(golden.map(|g| g.differing_fraction.to_string())),
        optional(golden.and_then(|g| g.min_margin).map(|v| v.to_string())),
        optional(golden.map(|g| g.non_finite_decisions.to_string())),
    )
}
