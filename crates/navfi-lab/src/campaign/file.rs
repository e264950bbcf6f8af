//! The campaign file's shape: the TOML tables as serde reads them (every key spanned, so an
//! error names its line and column), and [`Source`], which turns a span into that error.

use crate::error::{Error, Result};
use serde::Deserialize;
use std::ops::Range;
use toml::Spanned;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct File {
    pub(super) campaign: CampaignTable,
    pub(super) system: SystemTable,
    #[serde(default)]
    pub(super) evaluation: Option<Spanned<EvaluationTable>>,
    #[serde(default, rename = "sweep")]
    pub(super) sweeps: Vec<Spanned<SweepTable>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct CampaignTable {
    pub(super) name: Spanned<String>,
    #[serde(default)]
    pub(super) description: String,
    pub(super) seed: u64,
    pub(super) repetitions: Option<Spanned<u64>>,
    pub(super) target_margin: Option<Spanned<f64>>,
    pub(super) confidence: Option<Spanned<f64>>,
    pub(super) min_repetitions: Option<Spanned<u64>>,
    pub(super) max_repetitions: Option<Spanned<u64>>,
    pub(super) seeding: Option<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SystemTable {
    pub(super) env: Spanned<String>,
    /// Grid World's and the drone's map (a Gymnasium campaign has none).
    pub(super) map: Option<Spanned<String>>,
    pub(super) agent: Option<Spanned<String>>,
    pub(super) episodes: Option<Spanned<u32>>,
    pub(super) learning_rate: Option<Spanned<f32>>,
    pub(super) discount: Option<Spanned<f32>>,
    #[serde(alias = "weight_format")]
    pub(super) format: Option<Spanned<String>>,
    pub(super) activation_format: Option<Spanned<String>>,
    pub(super) policy: Option<Spanned<String>>,
    pub(super) policies: Option<Spanned<Vec<String>>>,
    pub(super) hidden: Option<Spanned<usize>>,
    pub(super) optimizer: Option<Spanned<String>>,
    pub(super) final_learning_rate: Option<Spanned<f32>>,
    pub(super) tie_tolerance: Option<Spanned<f32>>,
    pub(super) final_tie_tolerance: Option<Spanned<f32>>,
    pub(super) batch: Option<Spanned<usize>>,
    pub(super) learn_every: Option<Spanned<u32>>,
    pub(super) target_sync: Option<Spanned<u32>>,
    pub(super) replay_reward_format: Option<Spanned<String>>,
    pub(super) replay_state_format: Option<Spanned<String>>,
    pub(super) rounding: Option<Spanned<String>>,
    pub(super) epsilon: Option<Spanned<EpsilonTable>>,
    pub(super) train_step_cap: Option<Spanned<u32>>,
    pub(super) eval_step_cap: Option<Spanned<u32>>,
    pub(super) fine_tune_iterations: Option<Spanned<u64>>,
    pub(super) warmup: Option<Spanned<u64>>,
    pub(super) ramp_end: Option<Spanned<u64>>,
    /// DQN: bit-error-robust learning (`robust = { ber = 0.01, clip = 0.5 }`).
    pub(super) robust: Option<Spanned<RobustTable>>,
    // A Gymnasium campaign's environment and episode rules (see `campaign::gymnasium`).
    pub(super) id: Option<Spanned<String>>,
    pub(super) module: Option<Spanned<String>>,
    pub(super) kwargs: Option<Spanned<toml::Table>>,
    pub(super) wrappers: Option<Spanned<Vec<String>>>,
    pub(super) observation: Option<Spanned<ObservationTable>>,
    pub(super) action: Option<Spanned<String>>,
    pub(super) action_map: Option<Spanned<Vec<u64>>>,
    pub(super) step_cap: Option<Spanned<u32>>,
    pub(super) success: Option<Spanned<String>>,
    pub(super) metrics: Option<Spanned<Vec<String>>>,
}

/// A DQN's random bit error training: the training BER and the optional clip bound.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RobustTable {
    pub(super) ber: f64,
    pub(super) clip: Option<f32>,
}

/// A Gymnasium campaign's declared observation preprocessing.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ObservationTable {
    pub(super) key: Option<String>,
    #[serde(default)]
    pub(super) one_hot: bool,
    pub(super) transpose: Option<String>,
    pub(super) scale: Option<f64>,
    pub(super) mean: Option<OneOrMany<f64>>,
    pub(super) std: Option<OneOrMany<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct EpsilonTable {
    pub(super) start: f64,
    pub(super) end: f64,
    pub(super) decay_episodes: u32,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(super) struct EvaluationTable {
    pub(super) stage: Option<Spanned<String>>,
    pub(super) extra_episodes: Option<Spanned<u32>>,
    pub(super) rollouts: Option<Spanned<u32>>,
    #[serde(default)]
    pub(super) reward_curve: bool,
    #[serde(default)]
    pub(super) bit_statistics: bool,
    pub(super) mitigation: Option<Spanned<OneOrMany<String>>>,
    pub(super) adaptive: Option<Spanned<super::AdaptiveOverrides>>,
    pub(super) golden: Option<Spanned<bool>>,
    pub(super) trained_policies: Option<Spanned<u32>>,
    pub(super) code_sites: Option<Spanned<String>>,
    pub(super) guard_compares: Option<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SweepTable {
    pub(super) model: Spanned<OneOrMany<String>>,
    pub(super) ber: Option<Spanned<OneOrMany<f64>>>,
    pub(super) count: Option<Spanned<OneOrMany<u64>>>,
    /// Supply voltages (V): a chip's weak cells instead of a BER.
    pub(super) voltage: Option<Spanned<OneOrMany<f64>>>,
    /// Which chips' weak cells at each voltage (numbers from 1) ...
    pub(super) chip: Option<Spanned<OneOrMany<u64>>>,
    /// ... or how many: chips 1 to N.
    pub(super) chips: Option<Spanned<u64>>,
    pub(super) episode: Option<Spanned<OneOrMany<u64>>>,
    pub(super) step: Option<Spanned<OneOrMany<StepValue>>>,
    pub(super) mode: Option<Spanned<OneOrMany<String>>>,
    pub(super) bits: Option<Spanned<OneOrMany<String>>>,
    pub(super) site: Option<Spanned<OneOrMany<String>>>,
    pub(super) format: Option<Spanned<OneOrMany<String>>>,
}

/// A step of a sweep's `step` axis: a number, or `"random"` / `"A..B"` (a step each trial
/// draws).
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub(super) enum StepValue {
    Number(u64),
    Text(String),
}

/// A value or a list of them.
#[derive(Deserialize, Clone)]
#[serde(
    untagged,
    expecting = "one value of the key's type (a number, or a word in quotes) or a list of them"
)]
pub(super) enum OneOrMany<T> {
    One(T),
    Many(Vec<T>),
}

impl<T: Clone> OneOrMany<T> {
    pub(super) fn to_vec(&self) -> Vec<T> {
        match self {
            Self::One(value) => vec![value.clone()],
            Self::Many(values) => values.clone(),
        }
    }
}

/// The span of a key the file may give.
pub(super) fn at<T>(key: &Option<Spanned<T>>) -> Option<Range<usize>> {
    key.as_ref().map(|k| k.span())
}

/// Where in the text a problem is.
pub(super) struct Source<'a> {
    pub(super) file: &'a str,
    pub(super) text: &'a str,
}

impl Source<'_> {
    /// An error at the first of `keys` (name, span if the file gives it) that the file
    /// gives: `system.KEY: why`. The keys do not belong to this system.
    pub(super) fn refuse_keys(
        &self,
        keys: &[(&str, Option<Range<usize>>)],
        why: &str,
    ) -> Result<()> {
        match keys.iter().find(|(_, span)| span.is_some()) {
            Some((key, Some(span))) => {
                Err(self.error(span.clone(), format!("system.{key}: {why}")))
            }
            _ => Ok(()),
        }
    }

    /// The `table.key` whose value stands at byte `at` (a `key = value` line under a
    /// `[table]` or `[[table]]` header), for errors the TOML reader gives without it.
    pub(super) fn key_at(&self, at: usize) -> Option<String> {
        let before = &self.text[..at.min(self.text.len())];
        let line_start = before.rfind('\n').map_or(0, |i| i + 1);
        let (key, _) = before[line_start..].split_once('=')?;
        let key = key.trim();
        if key.is_empty() || key.starts_with('#') {
            return None;
        }
        let table = before[..line_start]
            .lines()
            .rev()
            .map(str::trim)
            .find(|l| l.starts_with('['))
            .map(|l| l.trim_matches(|c| c == '[' || c == ']').trim().to_string());
        Some(match table {
            Some(table) => format!("{table}.{key}"),
            None => key.to_string(),
        })
    }

    pub(super) fn error(&self, span: Range<usize>, message: impl Into<String>) -> Error {
        let before = &self.text[..span.start.min(self.text.len())];
        let line = before.matches('\n').count() + 1;
        let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
        Error::Campaign {
            file: self.file.to_string(),
            line: if span == (0..0) { 0 } else { line },
            column: if span == (0..0) { 0 } else { column },
            message: message.into(),
        }
    }
}
