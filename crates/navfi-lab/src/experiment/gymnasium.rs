//! Gymnasium trials: a user's ONNX policy under a point's inference faults, in an
//! environment the Python driver steps. navfi keeps everything that decides the record:
//! the network and its faults (the same [`InferenceFaults`] as every other system, from
//! the trial seed's `"faults"` stream, so a fault draw is the native one), the episodes'
//! reset seeds, the success rule, the golden comparison. The driver ([`EpisodeStepper`])
//! only moves observations in and actions out.
//!
//! Reset seeds are the campaign's, per repetition (`TrialSeed::derive(seed, "environment",
//! repetition)`), not per point: every point of a repetition meets the same episodes, so
//! points differ by their faults alone (paired, as mitigations already are) and a trial's
//! fault-free twin is the same for every point.

use crate::campaign::Evaluation;
use crate::campaign::gymnasium::{ActionRule, EpisodeEnd, GymnasiumSettings, GymnasiumSystem};
use crate::error::{Error, Result};
use navfi_core::{Buffer, TrialSeed};
use navfi_nn::OnnxNetwork;
use navfi_nn::guard::RangeProfile;
use navfi_rl::{Clock, InferenceFaults};
use rand::Rng;
use std::collections::BTreeMap;
use std::sync::Arc;

/// Episodes of the fault-free run the range guard's profile is taken over (at least): a
/// trial's few episodes would leave states unseen, and the guard would flag their values.
pub const PROFILE_EPISODES: u32 = 20;

/// What steps a Gymnasium trial's episodes: the Python driver (navfi-py), or a test's own
/// environment.
pub trait EpisodeStepper: Send + Sync {
    /// Runs every episode of `trial`: for each, [`GymnasiumTrial::start_episode`] (the reset
    /// seed), a [`GymnasiumTrial::decide`] a step until the environment ends the episode or
    /// [`GymnasiumTrial::step_cap`] steps, then [`GymnasiumTrial::end_episode`]; returns the
    /// trial. An error (the environment's, the driver's) ends the campaign's run with it.
    fn run(&self, trial: GymnasiumTrial) -> std::result::Result<GymnasiumTrial, String>;
}

/// One trial's episodes as the driver steps them: the network (a fresh copy each episode,
/// struck by the trial's faults), and what the episodes did.
pub struct GymnasiumTrial {
    settings: Arc<GymnasiumSettings>,
    fault_free: Arc<OnnxNetwork>,
    network: OnnxNetwork,
    faults: Option<InferenceFaults>,
    reset_seeds: Vec<u64>,
    /// The open episode's index, if one is open.
    open: Option<u64>,
    step: u64,
    ends: Vec<(EpisodeEnd, bool)>,
    /// Each episode's actions (argmax: the index; clip: the outputs' bits hashed), for the
    /// golden comparison.
    actions: Vec<Vec<u64>>,
    min_margin: Option<f32>,
    non_finite_decisions: u64,
    /// A profiling run's ranges, widened by every pass.
    profile: Option<RangeProfile>,
    outputs: Vec<f32>,
}

impl GymnasiumTrial {
    fn new(
        system: &GymnasiumSystem,
        settings: Arc<GymnasiumSettings>,
        faults: Option<InferenceFaults>,
        reset_seeds: Vec<u64>,
    ) -> Self {
        Self {
            settings,
            fault_free: system.network.clone(),
            network: (*system.network).clone(),
            faults,
            reset_seeds,
            open: None,
            step: 0,
            ends: Vec::new(),
            actions: Vec::new(),
            min_margin: None,
            non_finite_decisions: 0,
            profile: None,
            outputs: Vec::new(),
        }
    }

    /// The settings the driver needs (environment, preprocessing, rules).
    pub fn settings(&self) -> &GymnasiumSettings {
        &self.settings
    }

    /// Episodes the trial runs.
    pub fn episodes(&self) -> u32 {
        self.reset_seeds.len() as u32
    }

    /// Steps an episode may take at most.
    pub fn step_cap(&self) -> u32 {
        self.settings.step_cap
    }

    /// The model's input shape and its number of values.
    pub fn input_shape(&self) -> &[usize] {
        self.fault_free.input_shape()
    }

    /// Opens the next episode (a fresh copy of the policy, struck by the trial's static
    /// faults): returns its reset seed. Errors when one is open or every episode has run.
    pub fn start_episode(&mut self) -> std::result::Result<u64, String> {
        if self.open.is_some() {
            return Err("start_episode: the last episode was not ended (end_episode)".into());
        }
        let episode = self.ends.len() as u64;
        let Some(&seed) = self.reset_seeds.get(episode as usize) else {
            return Err(format!(
                "start_episode: every one of the trial's {} episodes has run",
                self.reset_seeds.len()
            ));
        };
        self.network.clone_from(&self.fault_free);
        if let Some(faults) = self.faults.as_mut() {
            faults
                .start_episode(&mut self.network.sites_mut(), episode)
                .map_err(|e| e.to_string())?;
        }
        if let Some(profile) = self.profile.as_mut() {
            for parameters in navfi_nn::Network::parameters(&self.network) {
                profile.observe(parameters);
            }
        }
        self.open = Some(episode);
        self.step = 0;
        self.actions.push(Vec::new());
        Ok(seed)
    }

    /// One step's pass of `input` (the preprocessed observation, flat, row-major) through
    /// the faulty sites: its outputs. Under `argmax`, [`action`](Self::action) is then the
    /// step's action. Errors: no open episode, the step cap reached, an input of the wrong
    /// size, a fault that could not be injected.
    pub fn decide(&mut self, input: &[f32]) -> std::result::Result<&[f32], String> {
        let Some(episode) = self.open else {
            return Err("decide: no episode is open (start_episode)".into());
        };
        if self.step >= self.settings.step_cap as u64 {
            return Err(format!(
                "decide: the episode has taken its step_cap of {} steps: end it",
                self.settings.step_cap
            ));
        }
        if input.len() != self.network.inputs() {
            return Err(format!(
                "the observation gives {} values and the policy's input {:?} takes {}: declare the preprocessing in [system] observation",
                input.len(),
                self.network.input_shape(),
                self.network.inputs()
            ));
        }
        let clock = Clock {
            episode,
            step: self.step,
        };
        let outputs = match (self.faults.as_mut(), self.profile.as_mut()) {
            (Some(faults), _) => {
                if faults.has_step_faults() {
                    faults
                        .before_step(&mut self.network.sites_mut(), clock)
                        .map_err(|e| e.to_string())?;
                }
                let outputs = self.network.forward(input, &mut |buffer: &mut Buffer| {
                    faults.on_write(buffer, clock)
                });
                faults.take_failure().map_err(|e| e.to_string())?;
                outputs
            }
            (None, Some(profile)) => self
                .network
                .forward(input, &mut |buffer: &mut Buffer| profile.observe(buffer)),
            (None, None) => self.network.forward(input, &mut |_| {}),
        };
        self.outputs.clear();
        self.outputs.extend_from_slice(outputs);
        let code = match self.settings.action {
            ActionRule::Argmax => {
                let decision = navfi_rl::greedy::decide(&self.outputs);
                match decision.margin {
                    Some(m) => self.min_margin = Some(self.min_margin.map_or(m, |l| l.min(m))),
                    None => self.non_finite_decisions += 1,
                }
                decision.action as u64
            }
            ActionRule::Clip => {
                if self.outputs.iter().any(|v| !v.is_finite()) {
                    self.non_finite_decisions += 1;
                }
                let bits: Vec<u8> = self
                    .outputs
                    .iter()
                    .flat_map(|v| v.to_bits().to_le_bytes())
                    .collect();
                navfi_core::seed::fnv1a_bytes(&bits)
            }
        };
        self.actions
            .last_mut()
            .expect("an open episode has its list")
            .push(code);
        self.step += 1;
        Ok(&self.outputs)
    }

    /// The last step's action under `argmax` (the largest output, ties to the lowest index,
    /// NaN never chosen); `None` before a step or under `clip`.
    pub fn action(&self) -> Option<usize> {
        match self.settings.action {
            ActionRule::Argmax if self.step > 0 => self
                .actions
                .last()
                .and_then(|a| a.last())
                .map(|&a| a as usize),
            _ => None,
        }
    }

    /// Ends the open episode with what the environment said of it (its length is the
    /// decisions taken): returns whether it succeeded by the campaign's rule.
    pub fn end_episode(
        &mut self,
        episode_return: f64,
        terminated: bool,
        truncated: bool,
        info: BTreeMap<String, f64>,
    ) -> std::result::Result<bool, String> {
        if self.open.take().is_none() {
            return Err("end_episode: no episode is open (start_episode)".into());
        }
        let end = EpisodeEnd {
            episode_return,
            length: self.step as u32,
            terminated,
            truncated,
            info,
        };
        let success = self.settings.success.holds(&end);
        self.ends.push((end, success));
        Ok(success)
    }

    /// Checks that the driver ran every episode and closed it.
    fn check_complete(&self) -> std::result::Result<(), String> {
        if self.open.is_some() || self.ends.len() != self.reset_seeds.len() {
            return Err(format!(
                "the driver ended {} of the trial's {} episodes",
                self.ends.len(),
                self.reset_seeds.len()
            ));
        }
        Ok(())
    }
}

/// Runs a Gymnasium campaign's trials through a stepper; holds what trials share (the
/// guard's profile, made on first use).
pub(super) struct GymnasiumExperiment<'a> {
    system: &'a GymnasiumSystem,
    settings: Arc<GymnasiumSettings>,
    campaign_seed: u64,
    evaluation: &'a Evaluation,
    stepper: Option<Arc<dyn EpisodeStepper>>,
    profile: std::sync::OnceLock<std::result::Result<RangeProfile, String>>,
}

impl<'a> GymnasiumExperiment<'a> {
    pub(super) fn new(
        system: &'a GymnasiumSystem,
        campaign_seed: u64,
        evaluation: &'a Evaluation,
        stepper: Option<Arc<dyn EpisodeStepper>>,
    ) -> Self {
        Self {
            system,
            settings: Arc::new(system.settings.clone()),
            campaign_seed,
            evaluation,
            stepper,
            profile: std::sync::OnceLock::new(),
        }
    }

    /// The reset seeds of `episodes` episodes of repetition `repetition` for `purpose`
    /// (`"environment"`: a trial's, the same for every point).
    fn reset_seeds(&self, purpose: &str, repetition: u64, episodes: u32) -> Vec<u64> {
        let mut stream =
            TrialSeed::derive(self.campaign_seed, purpose, repetition).stream("resets");
        (0..episodes)
            .map(|_| u64::from(stream.next_u32()))
            .collect()
    }

    fn stepper(&self) -> Result<&dyn EpisodeStepper> {
        self.stepper.as_deref().ok_or_else(|| Error::NeedsPython {
            file: "this campaign".into(),
            id: self.settings.id.clone(),
        })
    }

    /// `trial` stepped to its end and checked complete.
    fn step(&self, trial: GymnasiumTrial, point: &str, repetition: u64) -> Result<GymnasiumTrial> {
        let failed = |message: String| Error::Environment {
            point: point.to_string(),
            repetition,
            message,
        };
        let trial = self.stepper()?.run(trial).map_err(failed)?;
        trial.check_complete().map_err(failed)?;
        Ok(trial)
    }

    /// The range guard's profile: the parameters as stored, widened by every pass of a
    /// fault-free run of [`PROFILE_EPISODES`] episodes (a trial's episodes where more) from
    /// the campaign seed's `"profile"` seeds; made once (each worker process makes the same).
    pub(super) fn profile(&self) -> Result<RangeProfile> {
        self.profile
            .get_or_init(|| {
                let mut trial = GymnasiumTrial::new(
                    self.system,
                    self.settings.clone(),
                    None,
                    self.reset_seeds("profile", 0, PROFILE_EPISODES.max(self.settings.episodes)),
                );
                trial.profile = Some(RangeProfile::default());
                self.step(trial, "profile", 0)
                    .map(|t| t.profile.expect("set above"))
                    .map_err(|e| e.to_string())
            })
            .clone()
            .map_err(|message| Error::Environment {
                point: "profile".into(),
                repetition: 0,
                message,
            })
    }

    /// Repetition `repetition` of `point`: its metrics and what its faults did.
    pub(super) fn trial(
        &self,
        point: &crate::campaign::Point,
        repetition: u64,
        schedule: &navfi_rl::FaultSchedule,
        seed: TrialSeed,
    ) -> Result<(crate::record::Metrics, navfi_rl::InjectionLog)> {
        let trial_error = |source: navfi_rl::Error| Error::Trial {
            point: point.key.clone(),
            repetition,
            source: Box::new(source),
        };
        schedule
            .check_inference(self.settings.step_cap)
            .map_err(trial_error)?;
        let network = &self.system.network;
        let mut profile_error = None;
        let safeguard =
            super::safeguard(point.mitigation, self.evaluation, || match self.profile() {
                Ok(profile) => profile,
                Err(e) => {
                    profile_error = Some(e);
                    RangeProfile::default()
                }
            });
        if let Some(e) = profile_error {
            return Err(e);
        }
        let sites = navfi_nn::Network::sites(network.as_ref());
        let parameters = navfi_nn::Network::parameters(network.as_ref()).len();
        let faults = InferenceFaults::safeguarded(schedule, &sites, parameters, safeguard, seed)
            .map_err(trial_error)?;
        let seeds = self.reset_seeds("environment", repetition, self.settings.episodes);
        let trial = GymnasiumTrial::new(
            self.system,
            self.settings.clone(),
            Some(faults),
            seeds.clone(),
        );
        let mut trial = self.step(trial, &point.key, repetition)?;
        let (log, alarms) = trial
            .faults
            .take()
            .expect("a faulty trial keeps its faults")
            .finish();
        let golden = if self.evaluation.golden {
            let twin = GymnasiumTrial::new(self.system, self.settings.clone(), None, seeds);
            let twin = self.step(twin, &point.key, repetition)?;
            let mut comparison = compare(&trial, &twin, alarms > 0);
            (comparison.struck, comparison.truncated) = super::struck_fields(&log, &sites, &[]);
            Some(comparison)
        } else {
            None
        };
        let episodes = trial.ends.len().max(1) as f64;
        let successes = trial.ends.iter().filter(|(_, s)| *s).count();
        let success_rate = successes as f64 / episodes;
        let (first, first_success) = &trial.ends[0];
        let mut info: BTreeMap<String, (f64, u32)> = BTreeMap::new();
        for (end, _) in &trial.ends {
            for key in &self.settings.metrics {
                if let Some(value) = end.info.get(key) {
                    let entry = info.entry(key.clone()).or_default();
                    entry.0 += value;
                    entry.1 += 1;
                }
            }
        }
        let metrics = crate::record::Metrics {
            success: success_rate >= 0.5,
            success_rate,
            steps_to_goal: first_success.then_some(first.length),
            mean_reward: None,
            episodes_to_converge: None,
            episodes_to_steady: None,
            success_before_extra: None,
            reward_curve: None,
            bits: None,
            histogram: None,
            steps: trial.ends.iter().map(|(e, _)| e.length as u64).sum(),
            detections: None,
            mean_exploration: None,
            max_late_exploration: None,
            alarms: point.mitigation.raises_alarms().then_some(alarms),
            distance: None,
            non_finite: Default::default(),
            injection_step: None,
            replay_rejected: 0,
            golden,
            mean_return: Some(
                trial
                    .ends
                    .iter()
                    .map(|(e, _)| e.episode_return)
                    .sum::<f64>()
                    / episodes,
            ),
            info: info
                .into_iter()
                .map(|(key, (sum, n))| (key, sum / n as f64))
                .collect(),
        };
        Ok((metrics, log))
    }
}

/// The faulty trial against its fault-free twin (the same episodes without faults): crashed
/// (a NaN or infinite output reached a decision), failed (an episode failed on other
/// actions than its twin's), detected (an alarm, nothing failed), degraded (other actions,
/// nothing failed), masked (every action the twin's).
fn compare(
    trial: &GymnasiumTrial,
    twin: &GymnasiumTrial,
    alarmed: bool,
) -> crate::record::GoldenComparison {
    let mut first_divergence = None;
    let (mut decisions, mut differing) = (0u64, 0u64);
    let mut failed = false;
    let mut offset = 0u64;
    for (k, (actions, twin_actions)) in trial.actions.iter().zip(&twin.actions).enumerate() {
        let longest = actions.len().max(twin_actions.len());
        let mut diverged = false;
        for step in 0..longest {
            let differs = actions.get(step) != twin_actions.get(step);
            if step < actions.len() {
                decisions += 1;
                differing += differs as u64;
            }
            if differs && !diverged {
                diverged = true;
                first_divergence.get_or_insert((offset + step as u64) as u32);
            }
        }
        failed |= diverged && !trial.ends[k].1;
        offset += actions.len() as u64;
    }
    let crashed = trial.non_finite_decisions > 0;
    let diverged = first_divergence.is_some();
    crate::record::GoldenComparison {
        class: crate::record::OutcomeClass::of(crashed, failed, alarmed, diverged),
        first_divergence,
        differing_fraction: differing as f64 / decisions.max(1) as f64,
        min_margin: trial.min_margin.map(f64::from),
        non_finite_decisions: trial.non_finite_decisions,
        struck: BTreeMap::new(),
        truncated: false,
    }
}
