//! A Gymnasium campaign's `[system]` (`env = "gymnasium"`): a registered environment id, a
//! user's ONNX policy, and the declared rules that join them (observation preprocessing,
//! action selection, episodes, step cap, success, recorded `info` keys). The environment is
//! stepped from Python (`python -m navfi run FILE`); this module reads and checks
//! everything that can be checked without it, so that a bad key is refused before any
//! Python runs.
//!
//! ```toml
//! [system]
//! env = "gymnasium"
//! id = "FrozenLake-v1"                       # a registered id
//! module = "minigrid"                         # optional: imported first (registers ids)
//! kwargs = { is_slippery = false }            # optional: gymnasium.make's keyword arguments
//! wrappers = ["minigrid.wrappers:ImgObsWrapper"]  # optional: module:callable, in order
//! policy = "frozenlake-dqn.onnx"
//! weight_format = "q1.4.11"                   # (or `format`)
//! activation_format = "q1.7.8"
//! observation = { one_hot = true }            # or key, transpose = "hwc-chw", scale, mean, std
//! action = "argmax"                           # or "clip" (a Box action: the outputs, clipped)
//! action_map = [3, 1, 0, 2]                   # optional (argmax): output k is action map[k]
//! episodes = 10                               # a trial's episodes
//! step_cap = 100                              # steps of an episode at most
//! success = "reward>0"                        # or terminated, truncated, info:KEY, not info:KEY
//! metrics = ["info:crashed"]                  # numeric info keys recorded (last step's)
//! ```

use super::file::{ObservationTable, OneOrMany, Source, SystemTable, at};
use super::system::{read_onnx_model, training_keys};
use crate::error::Result;
use navfi_core::Format;
use navfi_nn::OnnxNetwork;
use serde::{Deserialize, Serialize};
use std::ops::Range;
use std::sync::Arc;

/// The most episodes a trial may run, and the longest episode (both as Grid World's
/// rollouts: `navfi_rl::limits::MAX_ROLLOUTS`).
const MAX_EPISODES: u32 = navfi_rl::limits::MAX_ROLLOUTS;

/// A Gymnasium campaign's system: its settings (what stores keep) and the policy's network,
/// read and checked once.
#[derive(Debug, Clone, PartialEq)]
pub struct GymnasiumSystem {
    /// Everything but the network.
    pub settings: GymnasiumSettings,
    /// The policy's network, fault-free, in the settings' formats.
    pub network: Arc<OnnxNetwork>,
}

/// What a store keeps of a Gymnasium campaign's system (the policy file by its checksum).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GymnasiumSettings {
    /// The environment id, as `gymnasium.make` takes it.
    pub id: String,
    /// A module imported before `make` (one that registers the id), if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub module: Option<String>,
    /// `gymnasium.make`'s keyword arguments (a JSON object).
    #[serde(default)]
    pub kwargs: serde_json::Map<String, serde_json::Value>,
    /// Wrappers applied in order, each `module:callable` (called with the environment).
    #[serde(default)]
    pub wrappers: Vec<String>,
    /// The ONNX model as the campaign names it.
    pub policy: String,
    /// FNV-1a 64 of the model file: a store refuses a campaign whose model changed.
    pub policy_checksum: String,
    /// Format of the weights and biases.
    pub weight_format: Format,
    /// Format of the input and node outputs.
    pub activation_format: Format,
    /// How an observation becomes the model's input.
    pub observation: Observation,
    /// How the model's outputs become an action.
    pub action: ActionRule,
    /// Under `argmax`: the environment's action of each output (output k is action
    /// `action_map[k]`); empty: output k is action k (from the space's `start`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub action_map: Vec<u64>,
    /// Episodes of a trial, each reset with its own seed.
    pub episodes: u32,
    /// Steps of an episode at most (an episode the environment has not ended by then ends
    /// there, neither terminated nor truncated).
    pub step_cap: u32,
    /// When an episode counts as a success.
    pub success: SuccessRule,
    /// `info` keys whose numeric value at an episode's last step each trial records (the
    /// mean over its episodes), without the `info:` prefix.
    #[serde(default)]
    pub metrics: Vec<String>,
}

/// How an observation becomes the model's input, declared: nothing is guessed from the
/// observation's shape. The Python driver applies it in this order: `key`, `one_hot`,
/// `transpose`, then `x * scale`, then `(x - mean) / std` (per channel: the first axis after
/// the transpose), then flattening in row-major order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    /// Dict observations: the key whose value the policy reads.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub key: Option<String>,
    /// Discrete observations: fed as a one-hot vector of the space's size (else as the one
    /// number of the index).
    #[serde(default)]
    pub one_hot: bool,
    /// Image observations: height x width x channels moved to channels first.
    #[serde(default)]
    pub transpose_hwc_to_chw: bool,
    /// Multiplies every value (after the transpose).
    pub scale: f64,
    /// Subtracted after scaling: one value, or one a channel.
    #[serde(default)]
    pub mean: Vec<f64>,
    /// Divides after the mean: one value, or one a channel.
    #[serde(default)]
    pub std: Vec<f64>,
}

/// How a pass's outputs become the environment's action.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ActionRule {
    /// A Discrete action: the index of the largest output (ties to the lowest, NaN never
    /// chosen: navfi's agents' rule).
    Argmax,
    /// A Box action: the outputs as the action (a deterministic actor), clipped to the
    /// action space's bounds.
    Clip,
}

/// When an episode counts as a success, read at its end.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum SuccessRule {
    /// The episode's return (the sum of its rewards) compared with a threshold:
    /// `reward>X`, `reward>=X`, `reward<X`, `reward<=X` (`return` for `reward` too).
    Return {
        /// The comparison.
        comparison: Comparison,
        /// The threshold.
        threshold: f64,
    },
    /// The environment terminated the episode (not truncated, not the step cap).
    Terminated,
    /// The environment truncated the episode (a time limit reached without termination).
    Truncated,
    /// An `info` key at the last step is non-zero (`info:KEY`), or zero (`not info:KEY`).
    Info {
        /// The key.
        key: String,
        /// Success when the value is zero or missing instead.
        negated: bool,
    },
}

/// A comparison of a success rule.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Comparison {
    /// `>`
    Above,
    /// `>=`
    AtLeast,
    /// `<`
    Below,
    /// `<=`
    AtMost,
}

impl Comparison {
    const ALL: [(&'static str, Comparison); 4] = [
        (">=", Self::AtLeast),
        ("<=", Self::AtMost),
        (">", Self::Above),
        ("<", Self::Below),
    ];

    fn symbol(self) -> &'static str {
        Self::ALL
            .iter()
            .find(|(_, c)| *c == self)
            .expect("listed")
            .0
    }

    /// Whether `value` passes against `threshold`.
    pub fn holds(self, value: f64, threshold: f64) -> bool {
        match self {
            Self::Above => value > threshold,
            Self::AtLeast => value >= threshold,
            Self::Below => value < threshold,
            Self::AtMost => value <= threshold,
        }
    }
}

/// What an episode ended with, as the Python driver reports it.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeEnd {
    /// The sum of its rewards.
    pub episode_return: f64,
    /// Its steps.
    pub length: u32,
    /// The environment terminated it.
    pub terminated: bool,
    /// The environment truncated it.
    pub truncated: bool,
    /// The numeric `info` values of its last step that the campaign reads (its success key
    /// and metrics), by key; a key the step's info lacked is absent.
    pub info: std::collections::BTreeMap<String, f64>,
}

impl SuccessRule {
    /// Whether `end` is a success.
    pub fn holds(&self, end: &EpisodeEnd) -> bool {
        match self {
            Self::Return {
                comparison,
                threshold,
            } => comparison.holds(end.episode_return, *threshold),
            Self::Terminated => end.terminated,
            Self::Truncated => end.truncated && !end.terminated,
            Self::Info { key, negated } => {
                let set = end.info.get(key).is_some_and(|v| *v != 0.0);
                set != *negated
            }
        }
    }

    /// The `info` key it reads, if any.
    pub fn info_key(&self) -> Option<&str> {
        match self {
            Self::Info { key, .. } => Some(key),
            _ => None,
        }
    }
}

impl std::str::FromStr for SuccessRule {
    type Err = String;

    fn from_str(text: &str) -> std::result::Result<Self, String> {
        let text = text.trim();
        let expected = "is not a success rule: give reward>X (or >=, <, <=; `return` too), terminated, truncated, info:KEY or not info:KEY";
        match text {
            "terminated" => return Ok(Self::Terminated),
            "truncated" => return Ok(Self::Truncated),
            _ => {}
        }
        let (negated, rest) = match text.strip_prefix("not ") {
            Some(rest) => (true, rest.trim_start()),
            None => (false, text),
        };
        if let Some(key) = rest.strip_prefix("info:") {
            if key.is_empty() || key.contains(char::is_whitespace) {
                return Err(format!("`{text}`: an info key is one word after `info:`"));
            }
            return Ok(Self::Info {
                key: key.to_string(),
                negated,
            });
        }
        if negated {
            return Err(format!("`{text}` {expected}"));
        }
        let Some(rest) = text
            .strip_prefix("reward")
            .or_else(|| text.strip_prefix("return"))
        else {
            return Err(format!("`{text}` {expected}"));
        };
        let rest = rest.trim_start();
        let Some((comparison, number)) = Comparison::ALL
            .iter()
            .find_map(|(symbol, c)| rest.strip_prefix(symbol).map(|n| (*c, n)))
        else {
            return Err(format!("`{text}` {expected}"));
        };
        match number.trim().parse::<f64>() {
            Ok(threshold) if threshold.is_finite() => Ok(Self::Return {
                comparison,
                threshold,
            }),
            _ => Err(format!(
                "`{text}`: the threshold `{}` is not a finite number",
                number.trim()
            )),
        }
    }
}

impl TryFrom<String> for SuccessRule {
    type Error = String;
    fn try_from(text: String) -> std::result::Result<Self, String> {
        text.parse()
    }
}

impl From<SuccessRule> for String {
    fn from(rule: SuccessRule) -> String {
        rule.to_string()
    }
}

impl std::fmt::Display for SuccessRule {
    /// The canonical text (`reward>0`, `terminated`, `not info:crashed`).
    fn fmt(&self, out: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Return {
                comparison,
                threshold,
            } => write!(out, "reward{}{threshold}", comparison.symbol()),
            Self::Terminated => out.write_str("terminated"),
            Self::Truncated => out.write_str("truncated"),
            Self::Info { key, negated } => {
                write!(out, "{}info:{key}", if *negated { "not " } else { "" })
            }
        }
    }
}

impl GymnasiumSettings {
    /// One line on the environment and policy, for plans and reports.
    pub fn storage(&self) -> String {
        let observation = &self.observation;
        let mut steps: Vec<String> = Vec::new();
        if let Some(key) = &observation.key {
            steps.push(format!("key `{key}`"));
        }
        if observation.one_hot {
            steps.push("one-hot".into());
        }
        if observation.transpose_hwc_to_chw {
            steps.push("HWC to CHW".into());
        }
        if observation.scale != 1.0 {
            steps.push(format!("x {}", observation.scale));
        }
        if !observation.mean.is_empty() {
            steps.push(format!("- mean {:?}", observation.mean));
        }
        if !observation.std.is_empty() {
            steps.push(format!("/ std {:?}", observation.std));
        }
        format!(
            "Gymnasium {}{} with the ONNX policy {} (fnv1a64 {}); weights {}, activations {}; observation {}; action {}; {} a trial of at most {} steps; success {}",
            self.id,
            if self.kwargs.is_empty() {
                String::new()
            } else {
                format!(" {}", serde_json::Value::Object(self.kwargs.clone()))
            },
            self.policy,
            self.policy_checksum,
            self.weight_format,
            self.activation_format,
            if steps.is_empty() {
                "as given".to_string()
            } else {
                steps.join(", ")
            },
            match (self.action, self.action_map.is_empty()) {
                (ActionRule::Argmax, true) => "argmax of the outputs".to_string(),
                (ActionRule::Argmax, false) => format!(
                    "argmax of the outputs, output k the action {:?}[k]",
                    self.action_map
                ),
                (ActionRule::Clip, _) => "the outputs clipped to the action space".to_string(),
            },
            if self.episodes == 1 {
                "1 episode".to_string()
            } else {
                format!("{} episodes", self.episodes)
            },
            self.step_cap,
            self.success
        )
    }

    /// The `info` keys a trial reads at an episode's end: the success rule's, then the
    /// metrics, each once.
    pub fn info_keys(&self) -> Vec<String> {
        let mut keys: Vec<String> = self
            .success
            .info_key()
            .map(str::to_string)
            .into_iter()
            .collect();
        for key in &self.metrics {
            if !keys.contains(key) {
                keys.push(key.clone());
            }
        }
        keys
    }
}

/// The keys only a Gymnasium system takes, with where the file gives them.
pub(super) fn own_keys(table: &SystemTable) -> Vec<(&'static str, Option<Range<usize>>)> {
    vec![
        ("id", at(&table.id)),
        ("module", at(&table.module)),
        ("kwargs", at(&table.kwargs)),
        ("wrappers", at(&table.wrappers)),
        ("observation", at(&table.observation)),
        ("action", at(&table.action)),
        ("action_map", at(&table.action_map)),
        ("step_cap", at(&table.step_cap)),
        ("success", at(&table.success)),
        ("metrics", at(&table.metrics)),
    ]
}

/// The Gymnasium system a `[system]` table describes, its model read through `read_file`.
pub(super) fn system(
    table: &SystemTable,
    source: &Source,
    read_file: &impl Fn(&str) -> std::result::Result<Vec<u8>, String>,
) -> Result<GymnasiumSystem> {
    let env_span = table.env.span();
    let mut foreign = vec![
        ("map", at(&table.map)),
        ("agent", at(&table.agent)),
        ("policies", at(&table.policies)),
        ("eval_step_cap", at(&table.eval_step_cap)),
        ("fine_tune_iterations", at(&table.fine_tune_iterations)),
        ("warmup", at(&table.warmup)),
        ("ramp_end", at(&table.ramp_end)),
        ("replay_state_format", at(&table.replay_state_format)),
    ];
    // `episodes` is a Gymnasium trial's too; the other training keys are not.
    foreign.extend(
        training_keys(table)
            .into_iter()
            .filter(|(key, _)| *key != "episodes"),
    );
    source.refuse_keys(
        &foreign,
        "not a Gymnasium setting: a Gymnasium campaign evaluates a user's ONNX policy in the environment `id` (see navfi_lab::campaign::gymnasium)",
    )?;
    let Some(id) = &table.id else {
        return Err(source.error(
            env_span,
            "system.id: a Gymnasium campaign needs the environment's id (id = \"FrozenLake-v1\")",
        ));
    };
    if id.get_ref().trim().is_empty() {
        return Err(source.error(id.span(), "system.id: must not be empty"));
    }
    let module = match &table.module {
        Some(module) if !is_module_path(module.get_ref()) => {
            return Err(source.error(
                module.span(),
                format!(
                    "system.module: `{}` is not a Python module path (words of letters, digits and _ joined by dots)",
                    module.get_ref()
                ),
            ));
        }
        module => module.as_ref().map(|m| m.get_ref().clone()),
    };
    let kwargs = match &table.kwargs {
        Some(kwargs) => match serde_json::to_value(kwargs.get_ref()) {
            Ok(serde_json::Value::Object(map)) if !kwargs.get_ref().values().any(holds_date) => map,
            _ => {
                return Err(source.error(
                    kwargs.span(),
                    "system.kwargs: a table of gymnasium.make's keyword arguments (no dates)",
                ));
            }
        },
        None => serde_json::Map::new(),
    };
    let wrappers = table
        .wrappers
        .as_ref()
        .map_or(Ok(Vec::new()), |wrappers| {
            for wrapper in wrappers.get_ref() {
                let valid = wrapper
                    .split_once(':')
                    .is_some_and(|(module, name)| is_module_path(module) && is_module_path(name));
                if !valid {
                    return Err(source.error(
                        wrappers.span(),
                        format!(
                            "system.wrappers: `{wrapper}` is not `module:callable` (e.g. \"minigrid.wrappers:ImgObsWrapper\")"
                        ),
                    ));
                }
            }
            Ok(wrappers.get_ref().clone())
        })?;
    let Some(policy) = &table.policy else {
        return Err(source.error(
            env_span,
            "system.policy: a Gymnasium campaign evaluates a user's ONNX model: give policy = \"model.onnx\"",
        ));
    };
    let (model, bytes) = read_onnx_model(table, source, policy, "weight_format", read_file)?;
    let network = model.network;
    let action = match table
        .action
        .as_ref()
        .map(|a| (a.get_ref().as_str(), a.span()))
    {
        None | Some(("argmax", _)) => ActionRule::Argmax,
        Some(("clip", _)) => ActionRule::Clip,
        Some((other, span)) => {
            return Err(source.error(
                span,
                format!(
                    "system.action: `{other}` is not an action rule navfi has: argmax (a Discrete action) or clip (a Box action: the outputs clipped to its bounds)"
                ),
            ));
        }
    };
    if action == ActionRule::Argmax && network.outputs() < 2 {
        return Err(source.error(
            at(&table.action).unwrap_or(policy.span()),
            format!(
                "system.action: argmax chooses among the model's outputs, and {} has {}",
                policy.get_ref(),
                network.outputs()
            ),
        ));
    }
    let action_map = match &table.action_map {
        None => Vec::new(),
        Some(map) => {
            let values = map.get_ref();
            let distinct: std::collections::HashSet<_> = values.iter().collect();
            if action != ActionRule::Argmax {
                return Err(source.error(
                    map.span(),
                    "system.action_map: maps the outputs of argmax to actions; a clip action is the outputs themselves",
                ));
            }
            if values.len() != network.outputs() || distinct.len() != values.len() {
                return Err(source.error(
                    map.span(),
                    format!(
                        "system.action_map: give one distinct action a model output ({} outputs), not {values:?}",
                        network.outputs()
                    ),
                ));
            }
            values.clone()
        }
    };
    let observation = observation(table.observation.as_ref(), source)?;
    let episodes = table.episodes.as_ref().map_or(Ok(10), |e| {
        let n = *e.get_ref();
        if (1..=MAX_EPISODES).contains(&n) {
            Ok(n)
        } else {
            Err(source.error(
                e.span(),
                format!("system.episodes: {n}: must be 1 to {MAX_EPISODES} (navfi_rl::limits::MAX_ROLLOUTS)"),
            ))
        }
    })?;
    let Some(step_cap) = &table.step_cap else {
        return Err(source.error(
            env_span,
            "system.step_cap: a Gymnasium campaign needs the most steps of an episode (step_cap = 200)",
        ));
    };
    if !(1..=MAX_EPISODES).contains(step_cap.get_ref()) {
        return Err(source.error(
            step_cap.span(),
            format!(
                "system.step_cap: {}: must be 1 to {MAX_EPISODES}",
                step_cap.get_ref()
            ),
        ));
    }
    let Some(success) = &table.success else {
        return Err(source.error(
            env_span,
            "system.success: a Gymnasium campaign declares when an episode succeeds (success = \"reward>0\", \"terminated\", \"info:is_success\" or \"not info:crashed\")",
        ));
    };
    let success: SuccessRule = success
        .get_ref()
        .parse()
        .map_err(|e: String| source.error(success.span(), format!("system.success: {e}")))?;
    let metrics = match &table.metrics {
        None => Vec::new(),
        Some(metrics) => {
            let mut keys = Vec::new();
            for metric in metrics.get_ref() {
                match metric.strip_prefix("info:") {
                    Some(key) if !key.is_empty() && !key.contains(char::is_whitespace) => {
                        if !keys.iter().any(|k| k == key) {
                            keys.push(key.to_string());
                        }
                    }
                    _ => {
                        return Err(source.error(
                            metrics.span(),
                            format!(
                                "system.metrics: `{metric}` is not `info:KEY` (a numeric key of the step's info dict)"
                            ),
                        ));
                    }
                }
            }
            keys
        }
    };
    let network_formats = network.formats();
    Ok(GymnasiumSystem {
        settings: GymnasiumSettings {
            id: id.get_ref().trim().to_string(),
            module,
            kwargs,
            wrappers,
            policy: policy.get_ref().clone(),
            policy_checksum: format!("{:016x}", navfi_core::seed::fnv1a_bytes(&bytes)),
            weight_format: network_formats.weights,
            activation_format: network_formats.activations,
            observation,
            action,
            action_map,
            episodes,
            step_cap: *step_cap.get_ref(),
            success,
            metrics,
        },
        network: Arc::new(network),
    })
}

/// The declared preprocessing, checked: a transpose navfi knows, a finite non-zero scale,
/// finite means and positive standard deviations.
fn observation(
    table: Option<&toml::Spanned<ObservationTable>>,
    source: &Source,
) -> Result<Observation> {
    let Some(spanned) = table else {
        return Ok(Observation {
            key: None,
            one_hot: false,
            transpose_hwc_to_chw: false,
            scale: 1.0,
            mean: Vec::new(),
            std: Vec::new(),
        });
    };
    let (table, span) = (spanned.get_ref(), spanned.span());
    let error =
        |message: String| source.error(span.clone(), format!("system.observation.{message}"));
    let transpose_hwc_to_chw = match table.transpose.as_deref() {
        None | Some("none") => false,
        Some("hwc-chw") => true,
        Some(other) => {
            return Err(error(format!(
                "transpose: `{other}` is not one navfi has: hwc-chw (an image's height x width x channels to channels first) or none"
            )));
        }
    };
    let scale = table.scale.unwrap_or(1.0);
    if !scale.is_finite() || scale == 0.0 {
        return Err(error(format!("scale: {scale}: must be finite and not 0")));
    }
    let list = |values: &Option<OneOrMany<f64>>| values.as_ref().map_or(Vec::new(), |v| v.to_vec());
    let (mean, std) = (list(&table.mean), list(&table.std));
    if let Some(m) = mean.iter().find(|m| !m.is_finite()) {
        return Err(error(format!("mean: {m}: must be finite")));
    }
    if let Some(s) = std.iter().find(|s| !s.is_finite() || **s <= 0.0) {
        return Err(error(format!("std: {s}: must be finite and above 0")));
    }
    if table.one_hot && transpose_hwc_to_chw {
        return Err(error(
            "one_hot: a one-hot index is no image: give one_hot or transpose, not both".into(),
        ));
    }
    if let Some(key) = table.key.as_ref().filter(|k| k.is_empty()) {
        return Err(error(format!("key: `{key}`: must not be empty")));
    }
    Ok(Observation {
        key: table.key.clone(),
        one_hot: table.one_hot,
        transpose_hwc_to_chw,
        scale,
        mean,
        std,
    })
}

/// Whether a TOML value is or holds a date (which Python's keyword arguments have no
/// JSON form for).
fn holds_date(value: &toml::Value) -> bool {
    match value {
        toml::Value::Datetime(_) => true,
        toml::Value::Array(values) => values.iter().any(holds_date),
        toml::Value::Table(table) => table.values().any(holds_date),
        _ => false,
    }
}

/// Whether `text` is a dotted Python name (`minigrid.wrappers`, `ImgObsWrapper`).
fn is_module_path(text: &str) -> bool {
    !text.is_empty()
        && text.split('.').all(|word| {
            !word.is_empty()
                && !word.starts_with(|c: char| c.is_ascii_digit())
                && word.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        })
}

/// A Gymnasium campaign's `[evaluation]`: inference only (the policy is evaluated, not
/// trained), its episodes `system.episodes` (not `rollouts`), no training records, no
/// adaptive exploration.
pub(super) fn check_evaluation(
    evaluation: &super::Evaluation,
    table: Option<&super::file::EvaluationTable>,
    source: &Source,
) -> Result<()> {
    let Some(table) = table else {
        return Ok(());
    };
    if evaluation.stage == super::Stage::Training {
        let span = table.stage.as_ref().map_or(0..0, |s| s.span());
        return Err(source.error(
            span,
            "evaluation.stage: a Gymnasium campaign evaluates a user's policy, it does not train one: give stage = \"inference\"",
        ));
    }
    let refused = [
        (
            "rollouts",
            at(&table.rollouts),
            "a trial's episodes are system.episodes",
        ),
        (
            "extra_episodes",
            at(&table.extra_episodes),
            "a training setting",
        ),
        (
            "adaptive",
            at(&table.adaptive),
            "adaptive exploration is for the Grid World agents' training",
        ),
    ];
    if let Some((key, Some(span), why)) = refused.iter().find(|(_, span, _)| span.is_some()) {
        return Err(source.error(
            span.clone(),
            format!("evaluation.{key}: {why}, not a Gymnasium campaign's"),
        ));
    }
    if table.reward_curve || table.bit_statistics {
        return Err(source.error(
            0..0,
            "evaluation: reward_curve and bit_statistics are Grid World records, not a Gymnasium campaign's",
        ));
    }
    if evaluation
        .mitigations
        .contains(&super::Mitigation::AdaptiveExploration)
    {
        let span = table.mitigation.as_ref().map_or(0..0, |m| m.span());
        return Err(source.error(
            span,
            "evaluation.mitigation: adaptive-exploration is for the Grid World agents' training; a Gymnasium campaign takes none, range-guard, range-clip, secded, parity or tmr",
        ));
    }
    Ok(())
}
