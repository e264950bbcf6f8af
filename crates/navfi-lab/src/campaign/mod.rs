//! Campaign files (TOML): the system, the fault sweep, the repetitions, the seed.
//!
//! ```toml
//! [campaign]
//! name = "fig4a-transient"          # names the store's campaign and the report
//! seed = 2026                       # every trial's seed derives from it
//! repetitions = 1000                # per point; or target_margin (+ confidence, caps)
//!
//! [system]
//! env = "gridworld"                 # or "drone" (below)
//! map = "middle"                    # a shipped map (low, middle, high) or a path
//! agent = "tabular"
//! episodes = 1000
//! format = "q1.0.7"
//!
//! [evaluation]
//! stage = "training"                # faults during training, or "inference"
//!
//! [[sweep]]                         # each sweep is the product of its axes
//! model = "flip"
//! ber = [0.001, 0.01]
//! episode = [100, 500, 900]         # training transients: the injection episode
//!                                   # (or step = [...]: the injection step)
//! ```
//!
//! Drone campaigns (`env = "drone"`) name a trained C3F2 `policy` file instead of training
//! one. In inference they fly it under the faults; with `stage = "training"` and
//! `fine_tune_iterations = N` (optional `warmup`, `ramp_end`) each trial fine-tunes fc1 and
//! fc2 under the faults first. Sites named `guard.<site>` are the range guard's stored
//! profile: a fault site only for patterns that name `guard.`, in guarded inference.
//!
//! Every key is checked: unknown keys, wrong types and values out of range are
//! [`Error::Campaign`]s naming the file, line, column and key.

use crate::error::{Error, Result};
use navfi_core::{
    BitSelector, FaultAmount, FaultModel, FaultSpec, Format, Persistence, SitePattern, Timing,
};
use navfi_nn::guard::{PROFILE_PREFIX, asks_for_profile, profile_part};
use navfi_rl::{DqnSettings, EpsilonSchedule, Rounding, TabularSettings};
use serde::{Deserialize, Serialize};
use std::ops::Range;
use toml::Spanned;

/// A parsed, checked campaign.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Campaign {
    /// The campaign's name.
    pub name: String,
    /// What it reproduces, for the report.
    pub description: String,
    /// The campaign seed.
    pub seed: u64,
    /// How many repetitions each point gets.
    pub repetitions: Repetitions,
    /// The system under test.
    pub system: System,
    /// What a trial does and records.
    pub evaluation: Evaluation,
    /// The points, in file order, without repeats.
    pub points: Vec<Point>,
}

/// Repetitions per point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Repetitions {
    /// Exactly this many.
    Fixed(u64),
    /// Until the success rate's Wilson interval half-width is at most `margin` at
    /// `confidence`, from `min` repetitions in steps that double, and never past `max`.
    TargetMargin {
        /// The half-width wanted.
        margin: f64,
        /// The confidence level, e.g. 0.95.
        confidence: f64,
        /// Repetitions before the first check.
        min: u64,
        /// The cap.
        max: u64,
    },
}

/// The system: Grid World with tabular Q-learning or DQN.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct System {
    /// `gridworld`.
    pub env: String,
    /// The map as given (shipped name or path).
    pub map: String,
    /// The map's text, read when the campaign was loaded (so a store is self-contained).
    pub map_text: String,
    /// `tabular` or `dqn`.
    pub agent: String,
    /// Agent settings.
    pub settings: AgentSettings,
}

/// The settings of the campaign's agent. Serialized as the agent's settings alone, so a
/// tabular campaign's digest is what it was before DQN existed.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum AgentSettings {
    /// Tabular Q-learning.
    Tabular(TabularSettings),
    /// DQN.
    Dqn(DqnSettings),
    /// The drone's trained C3F2 policy.
    Drone(DroneSystem),
}

/// A drone campaign's policy: a trained C3F2 file (its bytes kept, its checksum and
/// training settings in the digest) and the evaluation flights' step cap.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DroneSystem {
    /// The policy file as the campaign names it.
    pub policy: String,
    /// FNV-1a 64 of the file: a store refuses a campaign whose policy changed.
    pub policy_checksum: String,
    /// The settings the policy was trained with (its formats among them).
    pub training: navfi_rl::drone_dqn::DroneSettings,
    /// The seed it was trained with.
    pub policy_seed: u64,
    /// Steps of an evaluation flight before it counts as safe for good.
    pub cap: u32,
    /// Training-stage campaigns: how each trial fine-tunes the policy (under the point's
    /// faults) before its flights. `None` for inference campaigns, and then not serialized,
    /// so their digests are what they were before training campaigns existed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fine_tuning: Option<FineTuning>,
    /// The file's bytes.
    #[serde(skip)]
    pub bytes: std::sync::Arc<Vec<u8>>,
}

/// How a drone training trial fine-tunes the campaign's policy: fc1 and fc2 learn online,
/// conv1-conv3 frozen, with the policy's own training settings otherwise.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct FineTuning {
    /// Iterations (environment steps) of the fine-tuning.
    pub iterations: u64,
    /// Iterations of random actions before learning starts.
    pub warmup: u64,
    /// The iteration by which the greedy probability reaches 1 - e^-2 (then capped).
    pub ramp_end: u64,
}

impl DroneSystem {
    /// The settings a training trial fine-tunes with (`None` for inference campaigns).
    pub fn fine_tuning_settings(&self) -> Option<navfi_rl::drone_dqn::DroneSettings> {
        self.fine_tuning
            .map(|f| navfi_rl::drone_dqn::DroneSettings {
                iterations: f.iterations,
                warmup: f.warmup,
                ramp_end: f.ramp_end,
                trainable: navfi_rl::drone_dqn::Trainable::Head,
                ..self.training.clone()
            })
    }
}

/// The C3F2 network's sites in order: parameters, then the inference buffers a pass writes.
const C3F2_SITES: [(&str, bool); 18] = [
    ("conv1.weights", true),
    ("conv1.bias", true),
    ("conv2.weights", true),
    ("conv2.bias", true),
    ("conv3.weights", true),
    ("conv3.bias", true),
    ("fc1.weights", true),
    ("fc1.bias", true),
    ("fc2.weights", true),
    ("fc2.bias", true),
    ("input", false),
    ("conv1.activation", false),
    ("pool1.output", false),
    ("conv2.activation", false),
    ("pool2.output", false),
    ("conv3.activation", false),
    ("fc1.activation", false),
    ("output", false),
];

impl AgentSettings {
    /// Training episodes (before any extra ones); 0 for the drone, whose campaigns fly a
    /// trained policy.
    pub fn episodes(&self) -> u32 {
        match self {
            Self::Tabular(s) => s.episodes,
            Self::Dqn(s) => s.episodes,
            Self::Drone(_) => 0,
        }
    }

    /// The exploration schedule (the default for the drone, which does not train here).
    pub fn epsilon(&self) -> EpsilonSchedule {
        match self {
            Self::Tabular(s) => s.epsilon,
            Self::Dqn(s) => s.epsilon,
            Self::Drone(_) => EpsilonSchedule::default(),
        }
    }

    /// The fault sites of the agent's policy with their formats, in injection order.
    pub fn sites(&self) -> Vec<(&'static str, Format)> {
        match self {
            Self::Tabular(s) => vec![(navfi_rl::QTABLE_SITE, s.format)],
            Self::Dqn(s) => {
                let (w, a) = (s.weight_format, s.activation_format);
                vec![
                    ("fc1.weights", w),
                    ("fc1.bias", w),
                    ("fc2.weights", w),
                    ("fc2.bias", w),
                    ("input", a),
                    ("fc1.activation", a),
                    ("output", a),
                ]
            }
            Self::Drone(d) => C3F2_SITES
                .iter()
                .map(|&(name, parameter)| {
                    let format = if parameter {
                        d.training.weight_format
                    } else {
                        d.training.activation_format
                    };
                    (name, format)
                })
                .collect(),
        }
    }

    /// One line on the policy's storage, for plans and reports.
    pub fn storage(&self) -> String {
        match self {
            Self::Tabular(s) => format!("table {} with {:?} rounding", s.format, s.rounding),
            Self::Dqn(s) => format!(
                "weights {} (stochastic rounding), activations {}, hidden {}",
                s.weight_format, s.activation_format, s.hidden
            ),
            Self::Drone(d) => {
                let fine_tuning = d.fine_tuning.map_or(String::new(), |f| {
                    format!(
                        "; each trial fine-tunes fc1 and fc2 for {} iterations (warm-up {}, ramp end {}) under the faults",
                        f.iterations, f.warmup, f.ramp_end
                    )
                });
                format!(
                    "C3F2 policy {} (fnv1a64 {}), weights {}, activations {}; flights of at most {} steps{fine_tuning}",
                    d.policy,
                    d.policy_checksum,
                    d.training.weight_format,
                    d.training.activation_format,
                    d.cap
                )
            }
        }
    }
}

/// What one trial does.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Evaluation {
    /// Where the faults strike.
    pub stage: Stage,
    /// Training episodes after the first `system.episodes` (Fig. 6b: success after 1000 more
    /// episodes under stuck-at faults); success is recorded at both ends.
    pub extra_episodes: u32,
    /// Greedy rollouts per inference trial.
    pub rollouts: u32,
    /// Record the cumulative reward of every training episode (Fig. 5a).
    pub reward_curve: bool,
    /// Record the stored policy's bit statistics and value histogram (Fig. 4b).
    pub bit_statistics: bool,
    /// The mitigation axis: every point is run under each, on identical seeds.
    pub mitigations: Vec<Mitigation>,
}

/// A fault mitigation a campaign can switch on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mitigation {
    /// None: the baseline.
    None,
    /// Adaptive exploration-rate adjustment in training (the paper's Sec. 5.1), with its
    /// defaults for the tabular agent (x = 25%, y = 50, alpha = 0.8, T = 100).
    AdaptiveExploration,
    /// Range-based anomaly detection in inference (the paper's Sec. 5.2): flagged values are
    /// read as zero.
    RangeGuard,
    /// The Ranger-style baseline: flagged values are read as the nearest bound.
    RangeClip,
}

impl Mitigation {
    /// The name in campaign files and point keys.
    pub const fn name(&self) -> &'static str {
        match self {
            Self::None => "none",
            Self::AdaptiveExploration => "adaptive-exploration",
            Self::RangeGuard => "range-guard",
            Self::RangeClip => "range-clip",
        }
    }
}

/// Where the faults strike.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Stage {
    /// During training: the trial trains with the faults and evaluates fault-free.
    Training,
    /// During inference: one fault-free policy (trained once, from the campaign seed) is
    /// evaluated under the faults.
    Inference,
}

/// One point of the sweep: a fault (or none) under a mitigation, with the axis values that
/// made it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Point {
    /// The canonical key: the fault in its text form (or `none`), then `|mitigation` unless
    /// the mitigation is none.
    pub key: String,
    /// The key trial seeds derive from: the fault's alone, so that the points of one fault
    /// under different mitigations are paired (identical seeds, identical fault lists).
    pub seed_key: String,
    /// The mitigation.
    pub mitigation: Mitigation,
    /// The fault, if any.
    pub fault: Option<FaultSpec>,
    /// The axis values, for grouping in reports.
    pub axes: Axes,
}

/// The axis values of a point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Axes {
    /// `none`, `flip`, `stuck0` or `stuck1`.
    pub model: String,
    /// The bit error rate, if the amount is a rate.
    pub ber: Option<f64>,
    /// The exact count, if the amount is a count.
    pub count: Option<u64>,
    /// The injection episode (training transients).
    pub episode: Option<u64>,
    /// The injection step (training transients timed by steps; a drone's iterations). Not
    /// serialized when absent, so older campaigns keep their digests.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub step: Option<u64>,
    /// `transient-1`, `transient-m` or `permanent`.
    pub mode: String,
    /// The bit selector, as text.
    pub bits: String,
    /// The site pattern.
    pub site: String,
    /// The mitigation's name.
    #[serde(default = "no_mitigation")]
    pub mitigation: String,
}

fn no_mitigation() -> String {
    "none".into()
}

// ---- the file's shape ----

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    campaign: CampaignTable,
    system: SystemTable,
    #[serde(default)]
    evaluation: Option<Spanned<EvaluationTable>>,
    #[serde(default, rename = "sweep")]
    sweeps: Vec<Spanned<SweepTable>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CampaignTable {
    name: Spanned<String>,
    #[serde(default)]
    description: String,
    seed: u64,
    repetitions: Option<Spanned<u64>>,
    target_margin: Option<Spanned<f64>>,
    confidence: Option<Spanned<f64>>,
    min_repetitions: Option<Spanned<u64>>,
    max_repetitions: Option<Spanned<u64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SystemTable {
    env: Spanned<String>,
    map: Spanned<String>,
    agent: Option<Spanned<String>>,
    episodes: Option<Spanned<u32>>,
    learning_rate: Option<Spanned<f32>>,
    discount: Option<Spanned<f32>>,
    format: Option<Spanned<String>>,
    activation_format: Option<Spanned<String>>,
    policy: Option<Spanned<String>>,
    hidden: Option<Spanned<usize>>,
    rounding: Option<Spanned<String>>,
    epsilon: Option<Spanned<EpsilonTable>>,
    train_step_cap: Option<Spanned<u32>>,
    eval_step_cap: Option<Spanned<u32>>,
    fine_tune_iterations: Option<Spanned<u64>>,
    warmup: Option<Spanned<u64>>,
    ramp_end: Option<Spanned<u64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct EpsilonTable {
    start: f64,
    end: f64,
    decay_episodes: u32,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct EvaluationTable {
    stage: Option<Spanned<String>>,
    #[serde(default)]
    extra_episodes: u32,
    rollouts: Option<Spanned<u32>>,
    #[serde(default)]
    reward_curve: bool,
    #[serde(default)]
    bit_statistics: bool,
    mitigation: Option<Spanned<OneOrMany<String>>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepTable {
    model: Spanned<OneOrMany<String>>,
    ber: Option<Spanned<OneOrMany<f64>>>,
    count: Option<Spanned<OneOrMany<u64>>>,
    episode: Option<Spanned<OneOrMany<u64>>>,
    step: Option<Spanned<OneOrMany<u64>>>,
    mode: Option<Spanned<OneOrMany<String>>>,
    bits: Option<Spanned<OneOrMany<String>>>,
    site: Option<Spanned<OneOrMany<String>>>,
}

/// A value or a list of them.
#[derive(Deserialize, Clone)]
#[serde(untagged)]
enum OneOrMany<T> {
    One(T),
    Many(Vec<T>),
}

impl<T: Clone> OneOrMany<T> {
    fn to_vec(&self) -> Vec<T> {
        match self {
            Self::One(value) => vec![value.clone()],
            Self::Many(values) => values.clone(),
        }
    }
}

/// The span of a key the file may give.
fn at<T>(key: &Option<Spanned<T>>) -> Option<Range<usize>> {
    key.as_ref().map(|k| k.span())
}

/// Where in the text a problem is.
struct Source<'a> {
    file: &'a str,
    text: &'a str,
}

impl Source<'_> {
    /// An error at the first of `keys` (name, span if the file gives it) that the file
    /// gives: `system.KEY: why`. The keys do not belong to this system.
    fn refuse_keys(&self, keys: &[(&str, Option<Range<usize>>)], why: &str) -> Result<()> {
        match keys.iter().find(|(_, span)| span.is_some()) {
            Some((key, Some(span))) => {
                Err(self.error(span.clone(), format!("system.{key}: {why}")))
            }
            _ => Ok(()),
        }
    }

    fn error(&self, span: Range<usize>, message: impl Into<String>) -> Error {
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

impl Campaign {
    /// Parses and checks a campaign; `file` is what errors name. `read_file` reads a map or
    /// policy path
    /// (relative paths are the caller's to resolve), so this module does no I/O itself.
    pub fn parse(
        text: &str,
        file: &str,
        read_file: impl Fn(&str) -> std::result::Result<Vec<u8>, String>,
    ) -> Result<Self> {
        let source = Source { file, text };
        let parsed: File = toml::from_str(text)
            .map_err(|e| source.error(e.span().unwrap_or(0..0), e.message().trim().to_string()))?;
        let campaign = &parsed.campaign;
        if campaign.name.get_ref().trim().is_empty() {
            return Err(source.error(campaign.name.span(), "campaign.name: must not be empty"));
        }
        let repetitions = repetitions(campaign, &source)?;
        let system = system(&parsed.system, &source, read_file)?;
        let evaluation_table = parsed.evaluation.as_ref().map(|e| e.get_ref());
        let evaluation = evaluation(evaluation_table, &source)?;
        if let AgentSettings::Drone(drone) = &system.settings {
            let stage_span = evaluation_table
                .and_then(|e| e.stage.as_ref())
                .map_or(0..0, |s| s.span());
            match (evaluation.stage, &drone.fine_tuning) {
                (Stage::Training, None) => {
                    return Err(source.error(
                        stage_span,
                        "evaluation.stage: a drone training campaign fine-tunes its policy under the faults: give system.fine_tune_iterations (or stage = \"inference\")",
                    ));
                }
                (Stage::Inference, Some(_)) => {
                    let span = parsed
                        .system
                        .fine_tune_iterations
                        .as_ref()
                        .map_or(0..0, |k| k.span());
                    return Err(source.error(
                        span,
                        "system.fine_tune_iterations: inference campaigns fly the policy as it is; fine-tuning is for stage = \"training\"",
                    ));
                }
                _ => {}
            }
            if evaluation
                .mitigations
                .contains(&Mitigation::AdaptiveExploration)
            {
                let span = evaluation_table
                    .and_then(|e| e.mitigation.as_ref())
                    .map_or(0..0, |m| m.span());
                return Err(source.error(
                    span,
                    "evaluation.mitigation: adaptive-exploration is for the Grid World agents; the drone's greedy probability follows its schedule",
                ));
            }
        }
        let mut points: Vec<Point> = Vec::new();
        if parsed.sweeps.is_empty() {
            return Err(source.error(0..0, "no [[sweep]]: a campaign needs at least one point (model = \"none\" for a fault-free baseline)"));
        }
        for sweep in &parsed.sweeps {
            let guarded = evaluation
                .mitigations
                .iter()
                .any(|m| matches!(m, Mitigation::RangeGuard | Mitigation::RangeClip));
            for point in sweep_points(sweep, evaluation.stage, guarded, &system.settings, &source)?
            {
                for &mitigation in &evaluation.mitigations {
                    let mut point = point.clone();
                    point.mitigation = mitigation;
                    point.axes.mitigation = mitigation.name().to_string();
                    if mitigation != Mitigation::None {
                        point.key = format!("{}|{}", point.seed_key, mitigation.name());
                    }
                    if !points.iter().any(|p| p.key == point.key) {
                        points.push(point);
                    }
                }
            }
        }
        Ok(Self {
            name: campaign.name.get_ref().clone(),
            description: campaign.description.clone(),
            seed: campaign.seed,
            repetitions,
            system,
            evaluation,
            points,
        })
    }

    /// A digest of everything that decides the trials' results (not comments or layout,
    /// nor the repetitions: a trial is a function of its point and repetition alone, so a
    /// store can take more of them later): stores refuse a campaign with another digest.
    pub fn digest(&self) -> String {
        let mut canonical = serde_json::to_value(self).expect("campaigns serialize");
        if let Some(fields) = canonical.as_object_mut() {
            fields.remove("repetitions");
        }
        format!("{:016x}", navfi_core::seed::fnv1a(&canonical.to_string()))
    }

    /// Total trials when repetitions are fixed (the cap in target-margin mode).
    pub fn max_trials(&self) -> u64 {
        let per_point = match self.repetitions {
            Repetitions::Fixed(n) => n,
            Repetitions::TargetMargin { max, .. } => max,
        };
        per_point * self.points.len() as u64
    }
}

fn repetitions(campaign: &CampaignTable, source: &Source) -> Result<Repetitions> {
    match (&campaign.repetitions, &campaign.target_margin) {
        (Some(_), Some(margin)) => Err(source.error(
            margin.span(),
            "campaign.target_margin: give either repetitions or target_margin, not both",
        )),
        (None, None) => {
            Err(source.error(0..0, "campaign: give repetitions = N or target_margin = E"))
        }
        (Some(n), None) => {
            if *n.get_ref() == 0 {
                return Err(source.error(n.span(), "campaign.repetitions: must be at least 1"));
            }
            Ok(Repetitions::Fixed(*n.get_ref()))
        }
        (None, Some(margin)) => {
            let m = *margin.get_ref();
            if !(m > 0.0 && m < 0.5) {
                return Err(
                    source.error(margin.span(), "campaign.target_margin: must be in (0, 0.5)")
                );
            }
            let confidence = campaign.confidence.as_ref().map_or(Ok(0.95), |c| {
                let v = *c.get_ref();
                if v > 0.0 && v < 1.0 {
                    Ok(v)
                } else {
                    Err(source.error(c.span(), "campaign.confidence: must be in (0, 1)"))
                }
            })?;
            let min = campaign
                .min_repetitions
                .as_ref()
                .map_or(100, |m| *m.get_ref());
            let max = campaign
                .max_repetitions
                .as_ref()
                .map_or(10_000, |m| *m.get_ref());
            if min == 0 || max < min {
                let span = campaign
                    .max_repetitions
                    .as_ref()
                    .or(campaign.min_repetitions.as_ref())
                    .map_or(0..0, |s| s.span());
                return Err(source.error(
                    span,
                    "campaign.min_repetitions / max_repetitions: need 1 <= min <= max",
                ));
            }
            Ok(Repetitions::TargetMargin {
                margin: m,
                confidence,
                min,
                max,
            })
        }
    }
}

fn system(
    table: &SystemTable,
    source: &Source,
    read_file: impl Fn(&str) -> std::result::Result<Vec<u8>, String>,
) -> Result<System> {
    let map = table.map.get_ref();
    match table.env.get_ref().as_str() {
        "gridworld" => {}
        "drone" => return drone_system(table, source, read_file),
        other => {
            return Err(source.error(
                table.env.span(),
                format!("system.env: `{other}` is not an environment navfi has (gridworld, drone)"),
            ));
        }
    }
    source.refuse_keys(
        &[
            ("policy", at(&table.policy)),
            ("fine_tune_iterations", at(&table.fine_tune_iterations)),
            ("warmup", at(&table.warmup)),
            ("ramp_end", at(&table.ramp_end)),
        ],
        "a drone setting; Grid World campaigns train their policies",
    )?;
    let map_text = match navfi_rl::gridworld::SHIPPED_MAPS
        .iter()
        .find(|(name, _)| name == map)
    {
        Some((_, text)) => text.to_string(),
        None => read_file(map)
            .and_then(|bytes| String::from_utf8(bytes).map_err(|_| "not UTF-8 text".into()))
            .map_err(|e| source.error(table.map.span(), format!("system.map: {e}")))?,
    };
    navfi_rl::GridMap::parse(&map_text, map)
        .map_err(|e| source.error(table.map.span(), format!("system.map: {e}")))?;
    let agent = table
        .agent
        .as_ref()
        .map_or("tabular", |a| a.get_ref().as_str());
    let agent_span = table.agent.as_ref().map_or(0..0, |a| a.span());
    let settings = match agent {
        "tabular" => AgentSettings::Tabular(tabular_settings(table, source)?),
        "dqn" => AgentSettings::Dqn(dqn_settings(table, source)?),
        other => {
            return Err(source.error(
                agent_span,
                format!(
                    "system.agent: `{other}` is not a Grid World agent navfi has (tabular, dqn)"
                ),
            ));
        }
    };
    Ok(System {
        env: table.env.get_ref().clone(),
        map: map.clone(),
        map_text,
        agent: agent.to_string(),
        settings,
    })
}

/// A drone campaign's system: a map and a trained C3F2 policy file, flown in inference.
fn drone_system(
    table: &SystemTable,
    source: &Source,
    read_file: impl Fn(&str) -> std::result::Result<Vec<u8>, String>,
) -> Result<System> {
    let map = table.map.get_ref();
    let Some(drone_map) = navfi_rl::drone::maps::DroneMap::named(map) else {
        return Err(source.error(
            table.map.span(),
            format!("system.map: `{map}` is not a drone map (long, vanleer)"),
        ));
    };
    if let Some(agent) = table.agent.as_ref().filter(|a| a.get_ref() != "c3f2") {
        return Err(source.error(
            agent.span(),
            format!(
                "system.agent: `{}`: the drone's agent is c3f2",
                agent.get_ref()
            ),
        ));
    }
    source.refuse_keys(
        &[
            ("episodes", at(&table.episodes)),
            ("learning_rate", at(&table.learning_rate)),
            ("discount", at(&table.discount)),
            ("format", at(&table.format)),
            ("activation_format", at(&table.activation_format)),
            ("hidden", at(&table.hidden)),
            ("rounding", at(&table.rounding)),
            ("epsilon", at(&table.epsilon)),
            ("train_step_cap", at(&table.train_step_cap)),
        ],
        "the drone's policy comes from its file; this key is for Grid World",
    )?;
    let Some(policy) = &table.policy else {
        return Err(source.error(
            table.env.span(),
            "system.policy: a drone campaign needs the trained policy file (navfi drone train)",
        ));
    };
    let bytes = read_file(policy.get_ref())
        .map_err(|e| source.error(policy.span(), format!("system.policy: {e}")))?;
    // The profile too: trials rely on the file having been checked whole.
    let (_, config, _) = navfi_rl::drone_dqn::load_policy_and_profile(&bytes)
        .map_err(|e| source.error(policy.span(), format!("system.policy: {e}")))?;
    let cap = table.eval_step_cap.as_ref().map_or(500, |c| *c.get_ref());
    if cap == 0 {
        let span = table.eval_step_cap.as_ref().map_or(0..0, |c| c.span());
        return Err(source.error(span, "system.eval_step_cap: must be at least 1"));
    }
    let fine_tuning = fine_tuning(table, source)?;
    let system = DroneSystem {
        policy: policy.get_ref().clone(),
        policy_checksum: format!("{:016x}", navfi_core::seed::fnv1a_bytes(&bytes)),
        training: config.settings,
        policy_seed: config.seed,
        cap,
        fine_tuning,
        bytes: std::sync::Arc::new(bytes),
    };
    if let Some(settings) = system.fine_tuning_settings() {
        settings.validate().map_err(|e| {
            let span = table
                .ramp_end
                .as_ref()
                .or(table.warmup.as_ref())
                .or(table.fine_tune_iterations.as_ref())
                .map_or(0..0, |k| k.span());
            source.error(span, format!("system.{e}"))
        })?;
    }
    Ok(System {
        env: "drone".into(),
        map: drone_map.name.to_string(),
        map_text: String::new(),
        agent: "c3f2".into(),
        settings: AgentSettings::Drone(system),
    })
}

/// A drone campaign's fine-tuning keys: `fine_tune_iterations` (training campaigns), with
/// `warmup` (default a tenth of it) and `ramp_end` (default half of it).
fn fine_tuning(table: &SystemTable, source: &Source) -> Result<Option<FineTuning>> {
    let Some(iterations) = &table.fine_tune_iterations else {
        source.refuse_keys(
            &[
                ("warmup", at(&table.warmup)),
                ("ramp_end", at(&table.ramp_end)),
            ],
            "a fine-tuning setting; give fine_tune_iterations too",
        )?;
        return Ok(None);
    };
    let count = *iterations.get_ref();
    if count < 10 {
        return Err(source.error(
            iterations.span(),
            "system.fine_tune_iterations: must be at least 10",
        ));
    }
    Ok(Some(FineTuning {
        iterations: count,
        warmup: table.warmup.as_ref().map_or(count / 10, |w| *w.get_ref()),
        ramp_end: table.ramp_end.as_ref().map_or(count / 2, |r| *r.get_ref()),
    }))
}

fn positive_episodes(table: &SystemTable, source: &Source) -> Result<Option<u32>> {
    match &table.episodes {
        Some(episodes) if *episodes.get_ref() == 0 => {
            Err(source.error(episodes.span(), "system.episodes: must be at least 1"))
        }
        Some(episodes) => Ok(Some(*episodes.get_ref())),
        None => Ok(None),
    }
}

fn parse_format_key(
    key: &Option<Spanned<String>>,
    name: &str,
    source: &Source,
) -> Result<Option<Format>> {
    key.as_ref()
        .map(|format| {
            format
                .get_ref()
                .parse::<Format>()
                .map_err(|e| source.error(format.span(), format!("system.{name}: {e}")))
        })
        .transpose()
}

/// The `[system]` keys both Grid World agents share, read and checked once.
struct CommonKeys {
    episodes: Option<u32>,
    learning_rate: Option<f32>,
    discount: Option<f32>,
    epsilon: Option<EpsilonSchedule>,
    caps: navfi_rl::StepCaps,
}

impl CommonKeys {
    fn of(table: &SystemTable, source: &Source) -> Result<Self> {
        Ok(Self {
            episodes: positive_episodes(table, source)?,
            learning_rate: table.learning_rate.as_ref().map(|r| *r.get_ref()),
            discount: table.discount.as_ref().map(|d| *d.get_ref()),
            epsilon: table.epsilon.as_ref().map(|epsilon| {
                let e = epsilon.get_ref();
                EpsilonSchedule {
                    start: e.start,
                    end: e.end,
                    decay_episodes: e.decay_episodes,
                }
            }),
            caps: navfi_rl::StepCaps {
                train: table.train_step_cap.as_ref().map(|c| *c.get_ref()),
                eval: table.eval_step_cap.as_ref().map(|c| *c.get_ref()),
            },
        })
    }

    /// Sets the agent's fields the file gives (the step caps always: absent means default).
    fn apply(
        &self,
        episodes: &mut u32,
        learning_rate: &mut f32,
        discount: &mut f32,
        epsilon: &mut EpsilonSchedule,
        caps: &mut navfi_rl::StepCaps,
    ) {
        *episodes = self.episodes.unwrap_or(*episodes);
        *learning_rate = self.learning_rate.unwrap_or(*learning_rate);
        *discount = self.discount.unwrap_or(*discount);
        *epsilon = self.epsilon.unwrap_or(*epsilon);
        *caps = self.caps;
    }
}

/// A settings error at the key it names.
fn setting_error(table: &SystemTable, source: &Source, error: navfi_rl::Error) -> Error {
    let span = match &error {
        navfi_rl::Error::BadSetting { name, .. } if name.ends_with("learning_rate") => {
            at(&table.learning_rate)
        }
        navfi_rl::Error::BadSetting {
            name: "discount", ..
        } => at(&table.discount),
        navfi_rl::Error::BadSetting { name, .. } if name.starts_with("epsilon") => {
            at(&table.epsilon)
        }
        navfi_rl::Error::BadSetting { name: "batch", .. } => at(&table.hidden),
        _ => None,
    };
    source.error(span.unwrap_or(0..0), format!("system.{error}"))
}

fn tabular_settings(table: &SystemTable, source: &Source) -> Result<TabularSettings> {
    source.refuse_keys(
        &[
            ("activation_format", at(&table.activation_format)),
            ("hidden", at(&table.hidden)),
        ],
        "a DQN setting; this agent is tabular",
    )?;
    let common = CommonKeys::of(table, source)?;
    let mut settings = TabularSettings::default();
    common.apply(
        &mut settings.episodes,
        &mut settings.learning_rate,
        &mut settings.discount,
        &mut settings.epsilon,
        &mut settings.caps,
    );
    if let Some(format) = parse_format_key(&table.format, "format", source)? {
        settings.format = format;
    }
    if let Some(rounding) = &table.rounding {
        settings.rounding = match rounding.get_ref().as_str() {
            "stochastic" => Rounding::Stochastic,
            "nearest" => Rounding::Nearest,
            other => {
                return Err(source.error(
                    rounding.span(),
                    format!("system.rounding: `{other}` is not stochastic or nearest"),
                ));
            }
        };
    }
    settings
        .validate()
        .map_err(|e| setting_error(table, source, e))?;
    Ok(settings)
}

fn dqn_settings(table: &SystemTable, source: &Source) -> Result<DqnSettings> {
    source.refuse_keys(
        &[("rounding", at(&table.rounding))],
        "a tabular setting; DQN weights always round stochastically",
    )?;
    let common = CommonKeys::of(table, source)?;
    let mut settings = DqnSettings::default();
    common.apply(
        &mut settings.episodes,
        &mut settings.learning_rate,
        &mut settings.discount,
        &mut settings.epsilon,
        &mut settings.caps,
    );
    if let Some(format) = parse_format_key(&table.format, "format", source)? {
        settings.weight_format = format;
    }
    if let Some(format) = parse_format_key(&table.activation_format, "activation_format", source)? {
        settings.activation_format = format;
    }
    if let Some(hidden) = &table.hidden {
        settings.hidden = *hidden.get_ref();
    }
    settings
        .validate()
        .map_err(|e| setting_error(table, source, e))?;
    Ok(settings)
}

fn evaluation(table: Option<&EvaluationTable>, source: &Source) -> Result<Evaluation> {
    let default = EvaluationTable::default();
    let table = table.unwrap_or(&default);
    let stage = match &table.stage {
        None => Stage::Training,
        Some(stage) => match stage.get_ref().as_str() {
            "training" => Stage::Training,
            "inference" => Stage::Inference,
            other => {
                return Err(source.error(
                    stage.span(),
                    format!("evaluation.stage: `{other}` is not training or inference"),
                ));
            }
        },
    };
    let rollouts = match &table.rollouts {
        Some(r) if *r.get_ref() == 0 => {
            return Err(source.error(r.span(), "evaluation.rollouts: must be at least 1"));
        }
        Some(r) => *r.get_ref(),
        None => 1,
    };
    let mitigations = match &table.mitigation {
        None => vec![Mitigation::None],
        Some(list) => {
            let mut out = Vec::new();
            for name in list.get_ref().to_vec() {
                let mitigation = match name.as_str() {
                    "none" => Mitigation::None,
                    "adaptive-exploration" if stage == Stage::Training => Mitigation::AdaptiveExploration,
                    "adaptive-exploration" => return Err(source.error(list.span(), "evaluation.mitigation: adaptive-exploration acts in training; this campaign's stage is inference")),
                    "range-guard" if stage == Stage::Inference => Mitigation::RangeGuard,
                    "range-clip" if stage == Stage::Inference => Mitigation::RangeClip,
                    "range-guard" | "range-clip" => return Err(source.error(list.span(), format!("evaluation.mitigation: {name} acts in inference; this campaign's stage is training"))),
                    other => return Err(source.error(list.span(), format!("evaluation.mitigation: `{other}` is not none, adaptive-exploration, range-guard or range-clip"))),
                };
                if !out.contains(&mitigation) {
                    out.push(mitigation);
                }
            }
            out
        }
    };
    Ok(Evaluation {
        stage,
        extra_episodes: table.extra_episodes,
        rollouts,
        reward_curve: table.reward_curve,
        bit_statistics: table.bit_statistics,
        mitigations,
    })
}

fn sweep_points(
    sweep: &Spanned<SweepTable>,
    stage: Stage,
    guarded: bool,
    agent: &AgentSettings,
    source: &Source,
) -> Result<Vec<Point>> {
    let table = sweep.get_ref();
    let models = table.model.get_ref().to_vec();
    let list_or = |axis: &Option<Spanned<OneOrMany<String>>>, default: &str| {
        axis.as_ref()
            .map_or(vec![default.to_string()], |a| a.get_ref().to_vec())
    };
    let modes = table.mode.as_ref().map(|m| m.get_ref().to_vec());
    let bits_list = list_or(&table.bits, "all");
    let sites = list_or(&table.site, "*");
    let span = |axis: Option<Range<usize>>| axis.unwrap_or_else(|| sweep.span());
    // The formats of the sites each pattern matches; a pattern matching none is an error.
    // The guard's profile (`guard.<site>`, in the site's format) is a site only for a
    // pattern that names it, and only where a guard runs.
    let mut agent_sites: Vec<(String, Format)> = agent
        .sites()
        .into_iter()
        .map(|(name, format)| (name.to_string(), format))
        .collect();
    if sites
        .iter()
        .any(|site| asks_for_profile(&SitePattern::new(site.clone())))
    {
        if stage != Stage::Inference || !guarded {
            return Err(source.error(
                span(at(&table.site)),
                "sweep.site: the guard's profile (guard.*) is memory only where the range guard runs: stage = \"inference\" with range-guard or range-clip in evaluation.mitigation",
            ));
        }
        let profile: Vec<(String, Format)> = agent_sites
            .iter()
            .map(|(name, format)| (format!("{PROFILE_PREFIX}{name}"), *format))
            .collect();
        // What a pattern strikes of the profile is its `guard.` part alone.
        for site in &sites {
            if let Some(part) = profile_part(&SitePattern::new(site.clone()))
                && !profile.iter().any(|(name, _)| part.matches(name))
            {
                let names: Vec<&str> = profile.iter().map(|(name, _)| name.as_str()).collect();
                return Err(source.error(
                    span(at(&table.site)),
                    format!(
                        "sweep.site: `{}` matches none of the guard's profile ({})",
                        part.as_str(),
                        names.join(", ")
                    ),
                ));
            }
        }
        agent_sites.extend(profile);
    }
    let mut site_formats = Vec::new();
    for site in &sites {
        let pattern = SitePattern::new(site.clone());
        let formats: Vec<Format> = agent_sites
            .iter()
            .filter(|(name, _)| pattern.matches(name))
            .map(|&(_, format)| format)
            .collect();
        if formats.is_empty() {
            let names: Vec<&str> = agent_sites.iter().map(|(name, _)| name.as_str()).collect();
            return Err(source.error(
                span(at(&table.site)),
                format!(
                    "sweep.site: `{site}` matches no site of this agent ({})",
                    names.join(", ")
                ),
            ));
        }
        site_formats.push(formats);
    }
    let mut points = Vec::new();
    for model_name in &models {
        if model_name == "none" {
            points.push(Point {
                key: "none".into(),
                seed_key: "none".into(),
                mitigation: Mitigation::None,
                fault: None,
                axes: Axes {
                    model: "none".into(),
                    ber: None,
                    count: None,
                    episode: None,
                    step: None,
                    mode: "none".into(),
                    bits: "all".into(),
                    site: "*".into(),
                    mitigation: no_mitigation(),
                },
            });
            continue;
        }
        let model: FaultModel = model_name.parse().map_err(|e| {
            source.error(
                table.model.span(),
                format!("sweep.{e} (or none, for a fault-free point)"),
            )
        })?;
        let model_name = model.name();
        let amounts: Vec<FaultAmount> = match (&table.ber, &table.count) {
            (Some(_), Some(count)) => {
                return Err(source.error(
                    count.span(),
                    "sweep.count: give either ber or count, not both",
                ));
            }
            (None, None) => {
                return Err(source.error(sweep.span(), "sweep: give ber = [...] or count = [...]"));
            }
            (Some(ber), None) => ber
                .get_ref()
                .to_vec()
                .into_iter()
                .map(|p| {
                    navfi_core::BitErrorRate::new(p)
                        .map(FaultAmount::Ber)
                        .map_err(|e| source.error(ber.span(), format!("sweep.ber: {e}")))
                })
                .collect::<Result<_>>()?,
            (None, Some(count)) => count
                .get_ref()
                .to_vec()
                .into_iter()
                .map(FaultAmount::Count)
                .collect(),
        };
        let default_mode = match (model, stage) {
            (FaultModel::BitFlip, _) => "transient-m",
            _ => "permanent",
        };
        let modes = modes
            .clone()
            .unwrap_or_else(|| vec![default_mode.to_string()]);
        let times = injection_times(table, sweep, model, model_name, stage, source)?;
        for amount in &amounts {
            for mode in &modes {
                let persistence: Persistence = mode
                    .parse()
                    .map_err(|e| source.error(span(at(&table.mode)), format!("sweep.{e}")))?;
                for bits_text in &bits_list {
                    let bits: BitSelector = bits_text
                        .parse()
                        .map_err(|e| source.error(span(at(&table.bits)), format!("sweep.{e}")))?;
                    for &format in site_formats.iter().flatten() {
                        bits.mask(format).map_err(|e| {
                            source.error(span(at(&table.bits)), format!("sweep.bits: {e}"))
                        })?;
                    }
                    for site in &sites {
                        for &time in &times {
                            let timing = match (time, persistence) {
                                (Some(time), _) => time,
                                (None, Persistence::OneRead) => Timing::EveryStep,
                                (None, _) => Timing::Static,
                            };
                            let (episode, step) = match timing {
                                Timing::AtEpisode(k) => (Some(k), None),
                                Timing::AtStep(k) => (None, Some(k)),
                                _ => (None, None),
                            };
                            let fault = FaultSpec::new(model, *amount)
                                .with_bits(bits.clone())
                                .with_sites(SitePattern::new(site.clone()))
                                .with_timing(timing)
                                .with_persistence(persistence)
                                .map_err(|e| {
                                    source.error(span(at(&table.mode)), format!("sweep.mode: {e}"))
                                })?;
                            let (ber, count) = match amount {
                                FaultAmount::Ber(rate) => (Some(rate.value()), None),
                                FaultAmount::Count(n) => (None, Some(*n)),
                            };
                            points.push(Point {
                                key: fault.to_string(),
                                seed_key: fault.to_string(),
                                mitigation: Mitigation::None,
                                axes: Axes {
                                    model: model_name.to_string(),
                                    ber,
                                    count,
                                    episode,
                                    step,
                                    mode: persistence.name().to_string(),
                                    bits: bits.to_string(),
                                    site: site.clone(),
                                    mitigation: no_mitigation(),
                                },
                                fault: Some(fault),
                            });
                        }
                    }
                }
            }
        }
    }
    Ok(points)
}

/// When a sweep's training flips strike: at each of its `episode`s or `step`s (one of
/// them, for flips in training only); `[None]` (the fault's default timing) otherwise.
fn injection_times(
    table: &SweepTable,
    sweep: &Spanned<SweepTable>,
    model: FaultModel,
    model_name: &str,
    stage: Stage,
    source: &Source,
) -> Result<Vec<Option<Timing>>> {
    let axis = match (&table.episode, &table.step) {
        (Some(_), Some(step)) => {
            return Err(source.error(
                step.span(),
                "sweep.step: give either episode or step, not both",
            ));
        }
        (Some(e), None) => Some(("episode", e, Timing::AtEpisode as fn(u64) -> Timing)),
        (None, Some(s)) => Some(("step", s, Timing::AtStep as fn(u64) -> Timing)),
        (None, None) => None,
    };
    match (axis, model, stage) {
        (Some((_, values, timing)), FaultModel::BitFlip, Stage::Training) => Ok(values
            .get_ref()
            .to_vec()
            .into_iter()
            .map(|k| Some(timing(k)))
            .collect()),
        (Some((name, values, _)), _, Stage::Inference) => Err(source.error(
            values.span(),
            format!("sweep.{name}: inference faults have no injection {name}"),
        )),
        (Some((name, values, _)), _, Stage::Training) => Err(source.error(
            values.span(),
            format!(
                "sweep.{name}: a {model_name} fault lasts the whole run; give {name}s only for flip"
            ),
        )),
        (None, FaultModel::BitFlip, Stage::Training) => Err(source.error(
            sweep.span(),
            "sweep.episode: training flips need the injection episode(s) (or step(s))",
        )),
        (None, _, _) => Ok(vec![None]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Campaign> {
        Campaign::parse(text, "c.toml", |path| Err(format!("no file {path}")))
    }

    const BASE: &str = "[campaign]\nname = \"t\"\nseed = 1\nrepetitions = 10\n\n[system]\nenv = \"gridworld\"\nmap = \"middle\"\n";

    fn with(extra: &str) -> String {
        format!("{BASE}{extra}")
    }

    fn error_at(text: &str) -> (usize, String) {
        match parse(text) {
            Err(Error::Campaign { line, message, .. }) => (line, message),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn sweeps_are_products_of_their_axes() {
        let campaign = parse(&with(
            "\n[[sweep]]\nmodel = \"flip\"\nber = [0.001, 0.01]\nepisode = [100, 900]\n\n[[sweep]]\nmodel = [\"stuck0\", \"stuck1\"]\nber = 0.002\n\n[[sweep]]\nmodel = \"none\"\n",
        ))
        .unwrap();
        let keys: Vec<&str> = campaign.points.iter().map(|p| p.key.as_str()).collect();
        assert_eq!(
            keys,
            [
                "flip:ber=0.001:episode=100",
                "flip:ber=0.001:episode=900",
                "flip:ber=0.01:episode=100",
                "flip:ber=0.01:episode=900",
                "stuck0:ber=0.002",
                "stuck1:ber=0.002",
                "none"
            ]
        );
        assert_eq!(campaign.max_trials(), 70);
        assert_eq!(campaign.points[0].axes.episode, Some(100));
        assert_eq!(
            campaign.system.settings,
            AgentSettings::Tabular(TabularSettings::default())
        );
    }

    #[test]
    fn inference_modes_pick_their_timing() {
        let campaign = parse(&with(
            "\n[evaluation]\nstage = \"inference\"\n\n[[sweep]]\nmodel = \"flip\"\nber = 0.01\nmode = [\"transient-1\", \"transient-m\"]\n",
        ))
        .unwrap();
        let keys: Vec<&str> = campaign.points.iter().map(|p| p.key.as_str()).collect();
        assert_eq!(
            keys,
            ["flip:ber=0.01:mode=transient-1:step=every", "flip:ber=0.01"]
        );
    }

    #[test]
    fn errors_name_line_and_key() {
        let (line, message) = error_at(&with("colour = 3\n[[sweep]]\nmodel = \"none\"\n"));
        assert_eq!(line, 9);
        assert!(message.contains("colour"), "{message}");
        let (line, message) = error_at(&with("episodes = \"many\"\n[[sweep]]\nmodel = \"none\"\n"));
        assert_eq!(line, 9);
        assert!(message.contains("invalid type"), "{message}");
        let (line, message) = error_at(&with(
            "[[sweep]]\nmodel = \"flip\"\nber = [0.1, 1.5]\nepisode = 3\n",
        ));
        assert_eq!(line, 11);
        assert!(message.contains("sweep.ber"), "{message}");
        let (line, message) = error_at(&with("[[sweep]]\nmodel = \"zap\"\nber = 0.1\n"));
        assert_eq!(line, 10);
        assert!(message.contains("sweep.model"), "{message}");
        let (line, message) = error_at(&with("format = \"q9\"\n[[sweep]]\nmodel = \"none\"\n"));
        assert_eq!(line, 9);
        assert!(message.contains("system.format"), "{message}");
        let (_, message) = error_at(&with("learning_rate = 3.0\n[[sweep]]\nmodel = \"none\"\n"));
        assert!(message.contains("learning_rate"), "{message}");
        let (_, message) = error_at(&with("[[sweep]]\nmodel = \"flip\"\nber = 0.1\n"));
        assert!(message.contains("episode"), "{message}");
        let (_, message) = error_at(&with(
            "[[sweep]]\nmodel = \"stuck1\"\nber = 0.1\nbits = \"exponent\"\n",
        ));
        assert!(message.contains("exponent"), "{message}");
        let (_, message) = error_at(BASE);
        assert!(message.contains("sweep"), "{message}");
        let (line, message) = error_at(&BASE.replace("map = \"middle\"", "map = \"maps/x.txt\""));
        assert_eq!(line, 8);
        assert!(message.contains("no file maps/x.txt"), "{message}");
    }

    #[test]
    fn sweeps_take_the_words_of_the_fault_grammar() {
        // The --fault grammar's spellings, in a sweep, make the points of its canonical words.
        let spelled = parse(&with(
            "[evaluation]\nstage = \"inference\"\n[[sweep]]\nmodel = [\"BitFlip\", \"stuck-at-1\"]\nber = 0.01\nmode = [\"t1\", \"TM\"]\nbits = \"7,0\"\n",
        ))
        .unwrap();
        let canonical = parse(&with(
            "[evaluation]\nstage = \"inference\"\n[[sweep]]\nmodel = [\"flip\", \"stuck1\"]\nber = 0.01\nmode = [\"transient-1\", \"transient-m\"]\nbits = \"0,7\"\n",
        ))
        .unwrap();
        assert_eq!(spelled.points, canonical.points);
        assert_eq!(spelled.digest(), canonical.digest());
        for point in &canonical.points {
            let spec = point.fault.as_ref().unwrap();
            // Each point's key is a --fault spec that parses back to its fault.
            assert_eq!(&point.key.parse::<FaultSpec>().unwrap(), spec);
            assert_eq!(point.axes.model, spec.model().name());
            assert_eq!(point.axes.mode, spec.persistence().name());
            assert_eq!(point.axes.bits, "0,7");
        }
        // A word neither accepts is refused with the grammar's own reason.
        for (key, sweep, word) in [
            ("model", "model = \"zap\"\nber = 0.1", "zap"),
            (
                "mode",
                "model = \"flip\"\nber = 0.1\nmode = \"forever\"",
                "forever",
            ),
            ("bits", "model = \"flip\"\nber = 0.1\nbits = \"top\"", "top"),
        ] {
            let (_, message) = error_at(&with(&format!(
                "[evaluation]\nstage = \"inference\"\n[[sweep]]\n{sweep}\n"
            )));
            let grammar = format!("flip:ber=0.1:{key}={word}")
                .replace("flip:ber=0.1:model=zap", "zap:ber=0.1")
                .parse::<FaultSpec>()
                .unwrap_err();
            let navfi_core::Error::BadFaultSpec { reason, .. } = grammar else {
                panic!("{grammar:?}")
            };
            assert!(
                message.starts_with(&format!("sweep.{key}: {reason}")),
                "{message} / {reason}"
            );
        }
    }

    #[test]
    fn the_digest_follows_results_not_layout() {
        let a = parse(&with("[[sweep]]\nmodel = \"none\"\n")).unwrap();
        let b = parse(&with("# a comment\n[[sweep]]\nmodel   =   \"none\"\n")).unwrap();
        let c =
            parse(&with("[[sweep]]\nmodel = \"none\"\n").replace("seed = 1", "seed = 2")).unwrap();
        assert_eq!(a.digest(), b.digest());
        assert_ne!(a.digest(), c.digest());
        let more = parse(
            &with("[[sweep]]\nmodel = \"none\"\n").replace("repetitions = ", "repetitions = 1"),
        )
        .unwrap();
        assert_ne!(a.repetitions, more.repetitions);
        assert_eq!(
            a.digest(),
            more.digest(),
            "repetitions are not in the digest"
        );
    }

    #[test]
    fn a_mitigation_axis_pairs_points_on_seeds() {
        let campaign = parse(&with("\n[evaluation]\nmitigation = [\"none\", \"adaptive-exploration\"]\n\n[[sweep]]\nmodel = \"stuck1\"\nber = 0.001\n")).unwrap();
        let keys: Vec<(&str, &str)> = campaign
            .points
            .iter()
            .map(|p| (p.key.as_str(), p.seed_key.as_str()))
            .collect();
        assert_eq!(
            keys,
            [
                ("stuck1:ber=0.001", "stuck1:ber=0.001"),
                ("stuck1:ber=0.001|adaptive-exploration", "stuck1:ber=0.001")
            ]
        );
        assert_eq!(
            campaign.points[1].mitigation,
            Mitigation::AdaptiveExploration
        );
        let (_, message) = error_at(&with(
            "\n[evaluation]\nmitigation = \"range-guard\"\n[[sweep]]\nmodel = \"none\"\n",
        ));
        assert!(message.contains("range-guard"), "{message}");
    }

    #[test]
    fn target_margin_mode_is_checked() {
        let text = BASE.replace(
            "repetitions = 10",
            "target_margin = 0.02\nmax_repetitions = 2000",
        );
        let campaign = parse(&format!("{text}[[sweep]]\nmodel = \"none\"\n")).unwrap();
        assert_eq!(
            campaign.repetitions,
            Repetitions::TargetMargin {
                margin: 0.02,
                confidence: 0.95,
                min: 100,
                max: 2000
            }
        );
        let bad = BASE.replace("repetitions = 10", "target_margin = 0.7");
        assert!(
            error_at(&format!("{bad}[[sweep]]\nmodel = \"none\"\n"))
                .1
                .contains("target_margin")
        );
    }
}
