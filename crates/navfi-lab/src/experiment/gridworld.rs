//! Grid World trials: a tabular or DQN agent trained under the point's faults (training), or
//! the one fault-free policy of the campaign evaluated under them (inference).

use super::forking::{ForkPlan, Prefixes, fork_episode, group_of};
use super::{safeguard, struck_fields};
use crate::campaign::{
    AdaptiveOverrides, Evaluation, GridAgent, GridWorldSystem, Mitigation, Point, Seeding, Stage,
};
use crate::error::{Error, Result};
use crate::record::{GoldenComparison, Metrics, OutcomeClass};
use navfi_core::{Format, TrialSeed};
use navfi_nn::guard::RangeProfile;
use navfi_rl::{
    BitStatistics, DqnPolicy, DqnRun, DqnSettings, DqnTraining, Evaluation as Rollouts,
    FaultSchedule, GridWorld, ImportedGridPolicy, InjectionLog, QTable, Rollout, Safeguard,
    SteadyCriterion, TabularSettings, converged_from, evaluate_dqn, evaluate_guarded,
    evaluate_network, greedy_rollout, greedy_rollout_dqn, greedy_rollout_network, train, train_dqn,
};
use std::sync::OnceLock;

/// A trained, fault-free policy of either agent.
#[derive(Debug, Clone)]
pub enum Policy {
    /// A Q-table.
    Table(QTable),
    /// A DQN's online network (boxed: it is much larger than a table handle).
    Network(Box<DqnPolicy>),
    /// A user's own network, with the guard profile its file stores (if any).
    Imported(Box<ImportedGridPolicy>, Option<RangeProfile>),
}

impl Policy {
    /// The range guard's profile of the policy (taken fault-free, once, after training).
    pub fn profile(&self) -> RangeProfile {
        match self {
            Self::Table(table) => table.profile(),
            Self::Network(network) => network.profile(),
            Self::Imported(_, Some(stored)) => stored.clone(),
            Self::Imported(network, None) => network.profile(),
        }
    }

    /// The policy's fault sites (the table, or the network's buffers).
    fn sites(&self) -> Vec<&navfi_core::Buffer> {
        match self {
            Self::Table(table) => vec![table.buffer()],
            Self::Network(network) => network.network().sites(),
            Self::Imported(network, _) => network.network().sites(),
        }
    }

    /// The fault-free greedy action of every state.
    fn actions(&self, world: &GridWorld) -> Vec<u8> {
        match self {
            Self::Table(table) => (0..world.states()).map(|s| table.greedy(s) as u8).collect(),
            Self::Network(network) => {
                let mut network = network.clone();
                (0..world.states())
                    .map(|s| network.greedy(s) as u8)
                    .collect()
            }
            Self::Imported(network, _) => {
                let mut network = network.clone();
                (0..world.states())
                    .map(|s| network.greedy(s) as u8)
                    .collect()
            }
        }
    }

    /// Bit statistics of the stored policy (the table, or the weights and biases).
    pub fn bit_statistics(&self) -> BitStatistics {
        match self {
            Self::Table(table) => BitStatistics::of(table.buffer(), 32),
            Self::Network(network) => network.bit_statistics(32),
            Self::Imported(network, _) => network.bit_statistics(32),
        }
    }
}

/// What a training trial produced, whichever the agent.
struct Trained {
    episode_rewards: Vec<f32>,
    greedy_success: Vec<bool>,
    steps: u64,
    injections: InjectionLog,
    exploration_rates: Vec<f32>,
    detections: Option<u32>,
    rollout: Rollout,
    policy: Policy,
    replay_rejected: u64,
}

/// What a Grid World campaign's trials share: the world, and for each policy format the
/// campaign's points use (a sweep's format axis; else the system's alone) the agent in that
/// format and, for inference, its one fault-free policy (trained on first use) with its
/// range-guard profile.
pub(super) struct GridWorldExperiment<'a> {
    evaluation: &'a Evaluation,
    campaign_seed: u64,
    world: GridWorld,
    slots: Vec<PolicySlot>,
    /// A paired DQN training campaign's fault-free prefixes (see [`super::forking`]).
    prefixes: Option<Prefixes>,
}

/// The agent of one policy format and its fault-free policy.
struct PolicySlot {
    format: Option<Format>,
    agent: GridAgent,
    /// The fault-free policies inference evaluates (`[evaluation] trained_policies`, one
    /// unless asked): repetition r evaluates number `r mod len`.
    trained: Vec<TrainedPolicy>,
}

/// One fault-free policy of a slot, made on first use, with what is taken from it once.
#[derive(Default)]
struct TrainedPolicy {
    policy: OnceLock<std::result::Result<Policy, String>>,
    /// The trained policy's range-guard profile, taken once after training and kept with it.
    profile: OnceLock<RangeProfile>,
    /// The golden run, made on first use.
    golden: OnceLock<Golden>,
}

impl PolicySlot {
    /// The policy repetition `repetition` evaluates (number `repetition mod N`).
    fn trained_for(&self, repetition: u64) -> &TrainedPolicy {
        &self.trained[(repetition % self.trained.len() as u64) as usize]
    }
}

/// A fault-free policy's golden run: its greedy rollout (the same for every repetition:
/// Grid World's rollouts start at the source and are deterministic) and its action in every
/// state.
struct Golden {
    rollout: Rollout,
    actions: Vec<u8>,
}

impl Golden {
    fn of(world: &GridWorld, agent: &GridAgent, policy: &Policy) -> Self {
        let rollout = match (agent, policy) {
            (GridAgent::Tabular(settings), Policy::Table(table)) => {
                greedy_rollout(world, table, settings.eval_cap(world))
            }
            (GridAgent::Dqn(settings), Policy::Network(network)) => greedy_rollout_dqn(
                world,
                &mut network.as_ref().clone(),
                settings.eval_cap(world),
            ),
            (GridAgent::Imported(settings), Policy::Imported(network, _)) => {
                greedy_rollout_network(
                    world,
                    &mut network.as_ref().clone(),
                    settings.caps.eval(world),
                )
            }
            _ => unreachable!("a policy is trained from its agent's settings"),
        };
        Self {
            rollout,
            actions: policy.actions(world),
        }
    }

    /// `result`'s rollouts (with `alarms` raised) against the golden run.
    fn compare(&self, world: &GridWorld, result: &Rollouts) -> GoldenComparison {
        let mut first_divergence: Option<u32> = None;
        let (mut decisions, mut differing) = (0u64, 0u64);
        let mut min_margin: Option<f32> = None;
        let (mut failed, mut diverged) = (false, false);
        let mut non_finite_decisions = 0u64;
        for rollout in &result.rollouts {
            for (step, (&action, position)) in rollout.actions.iter().zip(&rollout.path).enumerate()
            {
                let state = position[0] * world.map().cols() + position[1];
                if action != self.actions[state] {
                    differing += 1;
                    first_divergence =
                        Some(first_divergence.map_or(step as u32, |f| f.min(step as u32)));
                }
            }
            decisions += rollout.actions.len() as u64;
            if let Some(m) = rollout.min_margin {
                min_margin = Some(min_margin.map_or(m, |least| least.min(m)));
            }
            non_finite_decisions += u64::from(rollout.non_finite_decisions);
            let same_path = rollout.path == self.rollout.path;
            diverged |= !same_path;
            failed |= !rollout.success && !same_path;
        }
        GoldenComparison {
            class: OutcomeClass::of(
                non_finite_decisions > 0,
                failed,
                result.alarms > 0,
                diverged,
            ),
            first_divergence,
            differing_fraction: differing as f64 / decisions.max(1) as f64,
            min_margin: min_margin.map(f64::from),
            non_finite_decisions,
            struck: Default::default(),
            truncated: false,
        }
    }
}

impl<'a> GridWorldExperiment<'a> {
    /// The experiment of a Grid World campaign with this system, evaluation, seed, seeding
    /// and points (a point's `format`, `None`: the system's).
    pub(super) fn new(
        system: &'a GridWorldSystem,
        evaluation: &'a Evaluation,
        seed: u64,
        seeding: Seeding,
        points: &[Point],
    ) -> Self {
        let mut slots: Vec<PolicySlot> = Vec::new();
        for format in points.iter().map(|p| p.format) {
            if !slots.iter().any(|slot| slot.format == format) {
                slots.push(PolicySlot {
                    format,
                    agent: system.agent.with_format(format),
                    trained: (0..evaluation.trained_policies)
                        .map(|_| TrainedPolicy::default())
                        .collect(),
                });
            }
        }
        let forks = seeding == Seeding::Paired
            && evaluation.stage == Stage::Training
            && matches!(system.agent, GridAgent::Dqn(_));
        let prefixes = forks.then(|| {
            let end = u64::from(system.agent.episodes() + evaluation.extra_episodes);
            let slot_of = |p: &Point| slot_index(&slots, p);
            Prefixes::new(ForkPlan::new(points, slot_of, end, evaluation.golden))
        });
        Self {
            evaluation,
            campaign_seed: seed,
            world: GridWorld::new(system.map.clone()),
            slots,
            prefixes,
        }
    }

    /// Makes what every trial shares: for inference, each format's fault-free policy
    /// (trained or loaded). Trials make it on first use anyway; `prepare` lets a caller
    /// time it apart from them. Errors as the first trial would.
    pub(super) fn prepare(&self) -> Result<()> {
        if self.evaluation.stage == Stage::Inference {
            for slot in &self.slots {
                // Repetitions 0..N meet policies 0..N.
                for repetition in 0..slot.trained.len() as u64 {
                    self.policy(slot, repetition)?;
                }
            }
        }
        Ok(())
    }

    /// How many training runs went on from their repetition's fault-free prefix so far.
    pub(super) fn forks(&self) -> u64 {
        self.prefixes.as_ref().map_or(0, Prefixes::forks)
    }

    /// The slot of `point`'s policy format (made in `new` from the campaign's points).
    fn slot(&self, point: &Point) -> &PolicySlot {
        &self.slots[slot_index(&self.slots, point)]
    }

    /// Trains `point`'s DQN `agent` (`extra` episodes after its own, adaptive exploration
    /// if asked) under `schedule` from `seed`, forked from the repetition's fault-free
    /// prefix where the campaign forks (the records the same as training whole).
    #[allow(clippy::too_many_arguments)]
    fn train(
        &self,
        point: &Point,
        agent: &GridAgent,
        extra: u32,
        adaptive: Option<&AdaptiveOverrides>,
        schedule: &FaultSchedule,
        seed: TrialSeed,
        at: Option<u64>,
    ) -> navfi_rl::Result<Trained> {
        if let (Some(prefixes), GridAgent::Dqn(base), Some(at)) = (&self.prefixes, agent, at) {
            let settings = dqn_settings(agent, base, extra, adaptive);
            let group = group_of(slot_index(&self.slots, point), point);
            let none = FaultSchedule::default();
            let forked = prefixes.forked(
                group,
                at,
                seed.value(),
                || DqnTraining::new(&self.world, &settings, &none, seed),
                |run| run.fork(schedule),
            )?;
            if let Some(run) = forked {
                return Ok(trained_dqn(&self.world, &settings, run.finish()?));
            }
        }
        train_agent(&self.world, agent, extra, adaptive, schedule, seed)
    }

    /// One trial: training under the point's faults, or inference of the fault-free policy
    /// under them.
    pub(super) fn trial(
        &self,
        point: &Point,
        repetition: u64,
        schedule: &FaultSchedule,
        seed: TrialSeed,
    ) -> Result<(Metrics, InjectionLog)> {
        match self.evaluation.stage {
            Stage::Training => self.training_trial(point, repetition, schedule, seed),
            Stage::Inference => self.inference_trial(point, repetition, schedule, seed),
        }
    }

    /// Trains under the faults, then measures the greedy policy, convergence after the
    /// fault, rewards and exploration.
    fn training_trial(
        &self,
        point: &Point,
        repetition: u64,
        schedule: &FaultSchedule,
        seed: TrialSeed,
    ) -> Result<(Metrics, InjectionLog)> {
        let fail = |source| Error::Trial {
            point: point.key.clone(),
            repetition,
            source: Box::new(source),
        };
        let evaluation = self.evaluation;
        let agent = &self.slot(point).agent;
        let episodes = agent.episodes();
        let adaptive =
            (point.mitigation == Mitigation::AdaptiveExploration).then_some(&evaluation.adaptive);
        let extra = evaluation.extra_episodes;
        let end = u64::from(episodes + extra);
        let at = fork_episode(point, end);
        let run = self
            .train(point, agent, extra, adaptive, schedule, seed, at)
            .map_err(fail)?;
        // The golden run: the same training (seed, settings, mitigation) without faults.
        let golden = if evaluation.golden {
            let none = FaultSchedule::default();
            let twin = self
                .train(point, agent, extra, adaptive, &none, seed, Some(end))
                .map_err(fail)?;
            let mut comparison = compare_training(&self.world, &run, &twin);
            let learner = match agent {
                GridAgent::Dqn(settings) => {
                    DqnPolicy::learner_site_formats(settings).map_err(fail)?
                }
                _ => Vec::new(),
            };
            (comparison.struck, comparison.truncated) =
                struck_fields(&run.injections, &run.policy.sites(), &learner);
            Some(comparison)
        } else {
            None
        };
        let rollout = &run.rollout;
        // From the injection episode of a training transient, else from the start.
        let from = match point.fault.as_ref().map(|f| f.timing()) {
            Some(navfi_core::Timing::AtEpisode(k)) => k as usize,
            _ => 0,
        };
        let episodes_to_converge =
            converged_from(&run.greedy_success, from).map(|e| (e - from) as u64);
        let episodes_to_steady = SteadyCriterion::default()
            .steady_from(&run.greedy_success, from)
            .map(|e| (e - from) as u64);
        let success_before_extra =
            (evaluation.extra_episodes > 0).then(|| run.greedy_success[episodes as usize - 1]);
        let mean_reward = run.episode_rewards.iter().map(|&r| r as f64).sum::<f64>()
            / run.episode_rewards.len().max(1) as f64;
        let (bits, histogram) = bit_statistics(evaluation.bit_statistics, &run.policy);
        let steady = agent.epsilon().decay_episodes as usize;
        let metrics = Metrics {
            success: rollout.success,
            success_rate: rollout.success as u8 as f64,
            steps_to_goal: rollout.success.then_some(rollout.steps),
            mean_reward: Some(mean_reward),
            episodes_to_converge,
            episodes_to_steady,
            success_before_extra,
            reward_curve: evaluation
                .reward_curve
                .then(|| run.episode_rewards.iter().map(|&r| r as i8).collect()),
            bits,
            histogram,
            steps: run.steps,
            detections: run.detections,
            mean_exploration: Some(
                run.exploration_rates.iter().map(|&r| r as f64).sum::<f64>()
                    / run.exploration_rates.len().max(1) as f64,
            ),
            max_late_exploration: run
                .exploration_rates
                .get(steady..)
                .map(|late| late.iter().copied().fold(0.0f32, f32::max) as f64),
            alarms: None,
            distance: None,
            non_finite: Default::default(),
            injection_step: None,
            replay_rejected: run.replay_rejected,
            golden,
            mean_return: None,
            info: Default::default(),
        };
        Ok((metrics, run.injections))
    }

    /// Evaluates the fault-free policy's rollouts under the faults (with the guard, if the
    /// point's mitigation is one).
    fn inference_trial(
        &self,
        point: &Point,
        repetition: u64,
        schedule: &FaultSchedule,
        seed: TrialSeed,
    ) -> Result<(Metrics, InjectionLog)> {
        let evaluation = self.evaluation;
        let (result, policy) = self.evaluate(point, repetition, schedule, seed)?;
        let golden = evaluation.golden.then(|| {
            let slot = self.slot(point);
            let golden = slot
                .trained_for(repetition)
                .golden
                .get_or_init(|| Golden::of(&self.world, &slot.agent, policy));
            let mut comparison = golden.compare(&self.world, &result);
            (comparison.struck, comparison.truncated) =
                struck_fields(&result.injections, &policy.sites(), &[]);
            comparison
        });
        let first = &result.rollouts[0];
        let (bits, histogram) = bit_statistics(evaluation.bit_statistics, policy);
        let metrics = Metrics {
            success: result.success_rate() >= 0.5,
            success_rate: result.success_rate(),
            steps_to_goal: first.success.then_some(first.steps),
            mean_reward: None,
            episodes_to_converge: None,
            episodes_to_steady: None,
            success_before_extra: None,
            reward_curve: None,
            bits,
            histogram,
            steps: result.rollouts.iter().map(|r| r.steps as u64).sum(),
            detections: None,
            mean_exploration: None,
            max_late_exploration: None,
            alarms: point.mitigation.raises_alarms().then_some(result.alarms),
            distance: None,
            non_finite: Default::default(),
            injection_step: None,
            replay_rejected: 0,
            golden,
            mean_return: None,
            info: Default::default(),
        };
        Ok((metrics, result.injections))
    }

    /// The fault-free policy that inference trials of `slot`'s format evaluate in
    /// repetition `repetition`: number `repetition mod trained_policies`, trained once, from
    /// the campaign seed's `"policy"` point, repetition of that number (the same seed in
    /// every format; number 0 alone without the key).
    fn policy<'s>(&self, slot: &'s PolicySlot, repetition: u64) -> Result<&'s Policy> {
        let number = repetition % slot.trained.len() as u64;
        let result = slot.trained[number as usize].policy.get_or_init(|| {
            let seed = TrialSeed::derive(self.campaign_seed, "policy", number);
            let none = FaultSchedule::default();
            match &slot.agent {
                GridAgent::Tabular(settings) => {
                    train(&self.world, settings, &none, seed).map(|run| Policy::Table(run.table))
                }
                GridAgent::Dqn(settings) => train_dqn(&self.world, settings, &none, seed)
                    .map(|run| Policy::Network(Box::new(run.policy))),
                GridAgent::Imported(settings) => settings
                    .policy(&self.world)
                    .map(|(network, profile)| Policy::Imported(Box::new(network), profile)),
            }
            .map_err(|e| e.to_string())
        });
        result.as_ref().map_err(|message| Error::Trial {
            point: "policy".into(),
            repetition: number,
            source: Box::new(navfi_rl::Error::BadSetting {
                name: "policy",
                value: message.clone(),
                reason: "the fault-free policy could not be trained or loaded",
            }),
        })
    }

    /// Evaluates the fault-free policy under `schedule`'s inference faults.
    fn evaluate(
        &self,
        point: &Point,
        repetition: u64,
        schedule: &FaultSchedule,
        seed: TrialSeed,
    ) -> Result<(Rollouts, &Policy)> {
        let slot = self.slot(point);
        let policy = self.policy(slot, repetition)?;
        let safeguard = safeguard(point.mitigation, self.evaluation, || {
            slot.trained_for(repetition)
                .profile
                .get_or_init(|| policy.profile())
                .clone()
        });
        let rollouts = self.evaluation.rollouts;
        let result = evaluate_policy(
            &self.world,
            &slot.agent,
            policy,
            schedule,
            seed,
            rollouts,
            safeguard,
        );
        let evaluation = result.map_err(|source| Error::Trial {
            point: point.key.clone(),
            repetition,
            source: Box::new(source),
        })?;
        Ok((evaluation, policy))
    }
}

/// Trains `agent` on `world` with `schedule`'s faults from `seed`: `extra` episodes after
/// its own, with adaptive exploration if `adaptive` (the campaign's settings over the
/// agent's defaults), the greedy policy's success tracked after every episode and its
/// greedy rollout at the end.
fn train_agent(
    world: &GridWorld,
    agent: &GridAgent,
    extra: u32,
    adaptive: Option<&AdaptiveOverrides>,
    schedule: &FaultSchedule,
    seed: TrialSeed,
) -> navfi_rl::Result<Trained> {
    Ok(match agent {
        GridAgent::Tabular(base) => {
            let settings = TabularSettings {
                episodes: base.episodes + extra,
                track_greedy: true,
                adaptive: adaptive.map(|a| agent.adaptive_settings(a)),
                ..base.clone()
            };
            let run = train(world, &settings, schedule, seed)?;
            Trained {
                rollout: greedy_rollout(world, &run.table, settings.eval_cap(world)),
                detections: adaptive.map(|_| run.exploration_events.len() as u32),
                episode_rewards: run.episode_rewards,
                greedy_success: run.greedy_success,
                steps: run.steps,
                injections: run.injections,
                exploration_rates: run.exploration_rates,
                policy: Policy::Table(run.table),
                replay_rejected: 0,
            }
        }
        GridAgent::Dqn(base) => {
            let settings = dqn_settings(agent, base, extra, adaptive);
            trained_dqn(
                world,
                &settings,
                train_dqn(world, &settings, schedule, seed)?,
            )
        }
        GridAgent::Imported(_) => {
            return Err(navfi_rl::Error::BadSetting {
                name: "agent",
                value: "onnx".into(),
                reason: "a user's network is evaluated, not trained (stage = \"inference\")",
            });
        }
    })
}

/// The settings a DQN training trial runs: `base` with `extra` more episodes, the greedy
/// policy tracked, adaptive exploration if asked (`agent`'s settings over the overrides).
fn dqn_settings(
    agent: &GridAgent,
    base: &DqnSettings,
    extra: u32,
    adaptive: Option<&AdaptiveOverrides>,
) -> DqnSettings {
    DqnSettings {
        episodes: base.episodes + extra,
        track_greedy: true,
        adaptive: adaptive.map(|a| agent.adaptive_settings(a)),
        ..base.clone()
    }
}

/// A DQN training run of `settings` as a trial reads it, with its final greedy rollout.
fn trained_dqn(world: &GridWorld, settings: &DqnSettings, mut run: DqnRun) -> Trained {
    Trained {
        rollout: greedy_rollout_dqn(world, &mut run.policy, settings.eval_cap(world)),
        detections: settings
            .adaptive
            .map(|_| run.exploration_events.len() as u32),
        episode_rewards: run.episode_rewards,
        greedy_success: run.greedy_success,
        steps: run.steps,
        injections: run.injections,
        exploration_rates: run.exploration_rates,
        policy: Policy::Network(Box::new(run.policy)),
        replay_rejected: run.replay_rejected,
    }
}

/// The index of `point`'s slot among `slots` (one for each policy format of the points).
fn slot_index(slots: &[PolicySlot], point: &Point) -> usize {
    slots
        .iter()
        .position(|slot| slot.format == point.format)
        .expect("a slot for every point's format")
}

/// A training trial's run against its golden twin (the same training without faults): the
/// final greedy policies compared state by state and by their rollouts; the first training
/// episode whose reward or greedy success differs; detections beyond the twin's as alarms.
fn compare_training(world: &GridWorld, run: &Trained, twin: &Trained) -> GoldenComparison {
    let (actions, golden) = (run.policy.actions(world), twin.policy.actions(world));
    let differing = actions.iter().zip(&golden).filter(|(a, b)| a != b).count();
    let first_divergence = run
        .episode_rewards
        .iter()
        .zip(&twin.episode_rewards)
        .zip(run.greedy_success.iter().zip(&twin.greedy_success))
        .position(|((a, b), (c, d))| a != b || c != d)
        .map(|episode| episode as u32);
    let rollout = &run.rollout;
    let same_path = rollout.path == twin.rollout.path;
    let alarmed = run.detections.unwrap_or(0) > twin.detections.unwrap_or(0);
    GoldenComparison {
        class: OutcomeClass::of(
            rollout.non_finite_decisions > 0,
            !rollout.success && !same_path,
            alarmed,
            !same_path || differing > 0,
        ),
        first_divergence,
        differing_fraction: differing as f64 / actions.len().max(1) as f64,
        min_margin: rollout.min_margin.map(f64::from),
        non_finite_decisions: u64::from(rollout.non_finite_decisions),
        struck: Default::default(),
        truncated: false,
    }
}

/// `rollouts` greedy rollouts of `policy` (trained from `agent`) under `schedule`'s
/// inference faults, with the safeguard if given.
fn evaluate_policy(
    world: &GridWorld,
    agent: &GridAgent,
    policy: &Policy,
    schedule: &FaultSchedule,
    seed: TrialSeed,
    rollouts: u32,
    safeguard: Option<Safeguard>,
) -> navfi_rl::Result<Rollouts> {
    match (agent, policy) {
        (GridAgent::Tabular(settings), Policy::Table(table)) => {
            evaluate_guarded(world, table, settings, schedule, seed, rollouts, safeguard)
        }
        (GridAgent::Dqn(settings), Policy::Network(network)) => evaluate_dqn(
            world, network, settings, schedule, seed, rollouts, safeguard,
        ),
        (GridAgent::Imported(settings), Policy::Imported(network, _)) => evaluate_network(
            world,
            network.as_ref(),
            settings.caps.eval(world),
            schedule,
            seed,
            rollouts,
            safeguard,
        ),
        _ => unreachable!("a policy is trained from its agent's settings"),
    }
}

fn bit_statistics(wanted: bool, policy: &Policy) -> (Option<(u64, u64)>, Option<Vec<u64>>) {
    if !wanted {
        return (None, None);
    }
    let stats = policy.bit_statistics();
    (
        Some((stats.zeros, stats.ones)),
        Some(stats.histogram.counts),
    )
}

/// One Grid World agent trained (under `training` faults) and evaluated (under
/// `evaluation` faults), outside a campaign: what `navfi gridworld train` reports.
#[derive(Debug, Clone)]
pub struct TrainedAgent {
    /// Cumulative reward of every training episode.
    pub episode_rewards: Vec<f32>,
    /// Whether the greedy policy reached the goal after each training episode.
    pub greedy_success: Vec<bool>,
    /// Environment steps of the training.
    pub steps: u64,
    /// What training injected.
    pub injections: InjectionLog,
    /// The evaluation rollouts.
    pub evaluation: Rollouts,
    /// Zero and one bits (and the value histogram) of the stored policy after training.
    pub bits: BitStatistics,
    /// Step caps of a training episode and of an evaluation rollout.
    pub caps: (u32, u32),
    /// The first episode from which the greedy policy reaches the goal for good.
    pub converged_at: Option<usize>,
    /// The first episode of the steady exploitation state: the greedy policy succeeds in
    /// more than 95% of the 50 evaluations from it ([`SteadyCriterion`]); fault-free, the
    /// paper's T.
    pub steady_at: Option<usize>,
    /// The episode of the first training injection, if any.
    pub first_fault_episode: Option<usize>,
    /// Episodes from that injection until the greedy policy reached the goal for good.
    pub episodes_to_converge_after_fault: Option<usize>,
    /// Fraction of the last 100 training episodes that reached the goal.
    pub goal_rate_last_100_episodes: f64,
    /// The policy as trained (training faults in its words), before evaluation's faults.
    pub policy: Policy,
}

/// Trains `agent` on `world` with `training` faults from `seed`, then evaluates its greedy
/// policy in `rollouts` rollouts under `evaluation` faults. Errors: no rollouts, settings or
/// faults the agent refuses.
pub fn train_and_evaluate(
    world: &GridWorld,
    agent: &GridAgent,
    training: &FaultSchedule,
    evaluation: &FaultSchedule,
    rollouts: u32,
    seed: TrialSeed,
) -> navfi_rl::Result<TrainedAgent> {
    // Before training: a run that cannot be evaluated does not start.
    navfi_rl::limits::check_rollouts("rollouts", rollouts.into())?;
    let world_caps = agent.caps(world);
    evaluation.check_inference(world_caps.1)?;
    let trained = train_agent(world, agent, 0, None, training, seed)?;
    let evaluation = evaluate_policy(
        world,
        agent,
        &trained.policy,
        evaluation,
        seed,
        rollouts,
        None,
    )?;
    let converged_at = converged_from(&trained.greedy_success, 0);
    let steady_at = SteadyCriterion::default().steady_from(&trained.greedy_success, 0);
    let first_fault_episode = trained
        .injections
        .events
        .first()
        .map(|e| e.clock.episode as usize);
    let episodes_to_converge_after_fault =
        first_fault_episode.and_then(|k| converged_from(&trained.greedy_success, k).map(|e| e - k));
    let last = &trained.episode_rewards[trained.episode_rewards.len().saturating_sub(100)..];
    Ok(TrainedAgent {
        bits: trained.policy.bit_statistics(),
        caps: agent.caps(world),
        goal_rate_last_100_episodes: last.iter().filter(|&&r| r > 0.0).count() as f64
            / last.len().max(1) as f64,
        episode_rewards: trained.episode_rewards,
        greedy_success: trained.greedy_success,
        steps: trained.steps,
        injections: trained.injections,
        evaluation,
        converged_at,
        steady_at,
        first_fault_episode,
        episodes_to_converge_after_fault,
        policy: trained.policy,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::campaign::{Campaign, System};

    fn campaign(stage: &str) -> Campaign {
        let text = format!(
            "[campaign]\nname = \"t\"\nseed = 1\nrepetitions = 1\n[system]\nenv = \"gridworld\"\nmap = \"low\"\nepisodes = 20\n[evaluation]\nstage = \"{stage}\"\n[[sweep]]\nmodel = \"flip\"\nber = 0.01\nformat = [\"q1.0.7\", \"q1.2.5\"]\n"
        );
        Campaign::parse(&text, "t.toml", |p| Err(format!("no {p}"))).unwrap()
    }

    fn experiment_of(campaign: &Campaign) -> GridWorldExperiment<'_> {
        let System::GridWorld(grid) = &campaign.system else {
            unreachable!()
        };
        GridWorldExperiment::new(
            grid,
            &campaign.evaluation,
            campaign.seed,
            campaign.seeding,
            &campaign.points,
        )
    }

    #[test]
    fn prepare_trains_every_formats_inference_policy_and_nothing_for_training() {
        let inference = campaign("inference");
        let experiment = experiment_of(&inference);
        assert_eq!(experiment.slots.len(), 2);
        assert!(
            experiment
                .slots
                .iter()
                .all(|s| s.trained[0].policy.get().is_none())
        );
        experiment.prepare().unwrap();
        assert!(
            experiment
                .slots
                .iter()
                .all(|s| matches!(s.trained[0].policy.get(), Some(Ok(_))))
        );

        let training = campaign("training");
        let experiment = experiment_of(&training);
        experiment.prepare().unwrap();
        assert!(
            experiment
                .slots
                .iter()
                .all(|s| s.trained[0].policy.get().is_none())
        );
    }
}
