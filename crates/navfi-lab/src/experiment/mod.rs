//! Trials: what one repetition of one point does, as a pure function of (campaign, point,
//! repetition).

use crate::campaign::{AgentSettings, Campaign, Mitigation, Point, Stage};
use crate::error::{Error, Result};
use navfi_core::TrialSeed;
use navfi_nn::c3f2::C3f2;
use navfi_nn::guard::{GuardMode, RangeGuard, RangeProfile};
use navfi_rl::drone::Flight;
use navfi_rl::drone::Pose;
use navfi_rl::drone::maps::DroneMap;
use navfi_rl::drone::world::VoxelWorld;
use navfi_rl::drone_dqn::{
    fly_under_faults, load_policy_and_profile, stored_profile, train_under_faults,
};
use navfi_rl::inference::InferenceFaults;
use navfi_rl::{
    AdaptiveSettings, BitStatistics, DqnPolicy, DqnSettings, Evaluation, FaultSchedule, GridMap,
    GridWorld, InjectionLog, QTable, Rollout, TabularSettings, converged_from, evaluate_dqn,
    evaluate_guarded, greedy_rollout, greedy_rollout_dqn, train, train_dqn,
};
use crate::record::{Metrics, TrialRecord, fault_digest};
use std::sync::OnceLock;

/// Runs trials of one campaign; holds what trials share (the world, and for inference the
/// one fault-free policy, trained on first use).
pub struct Experiment<'a> {
    campaign: &'a Campaign,
    /// The Grid World (`None` for a drone campaign).
    world: Option<GridWorld>,
    policy: OnceLock<std::result::Result<Policy, String>>,
    /// The trained policy's range-guard profile, taken once after training and kept with it.
    profile: OnceLock<RangeProfile>,
    drone: Option<DroneExperiment>,
}

/// What a drone campaign's trials share: the world, the policy, and (for the guard) its
/// fault-free profile: the one its file stores, or for a file without one, the one
/// `navfi drone train` would store, from the campaign seed.
struct DroneExperiment {
    world: VoxelWorld,
    spawns: Vec<Pose>,
    network: C3f2,
    cap: u32,
    profile: RangeProfile,
}

/// A trained, fault-free policy of either agent.
#[derive(Debug, Clone)]
pub enum Policy {
    /// A Q-table.
    Table(QTable),
    /// A DQN's online network (boxed: it is much larger than a table handle).
    Network(Box<DqnPolicy>),
}

impl Policy {
    /// The range guard's profile of the policy (taken fault-free, once, after training).
    pub fn profile(&self) -> RangeProfile {
        match self {
            Self::Table(table) => table.profile(),
            Self::Network(network) => network.profile(),
        }
    }

    /// Bit statistics of the stored policy (the table, or the weights and biases).
    pub fn bit_statistics(&self) -> BitStatistics {
        match self {
            Self::Table(table) => BitStatistics::of(table.buffer(), 32),
            Self::Network(network) => network.bit_statistics(32),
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
}

impl<'a> Experiment<'a> {
    /// The experiment of `campaign`.
    pub fn new(campaign: &'a Campaign) -> Self {
        let (world, drone) = match &campaign.system.settings {
            AgentSettings::Drone(system) => {
                let map = DroneMap::named(&campaign.system.map).expect("checked when parsed");
                let (network, _, stored) =
                    load_policy_and_profile(&system.bytes).expect("checked when parsed");
                let profile =
                    stored.unwrap_or_else(|| stored_profile(&network, &map, campaign.seed));
                let drone = DroneExperiment {
                    world: map.world(),
                    spawns: map.spawns.clone(),
                    network,
                    cap: system.cap,
                    profile,
                };
                (None, Some(drone))
            }
            _ => {
                let map = GridMap::parse(&campaign.system.map_text, &campaign.system.map)
                    .expect("checked when the campaign was parsed");
                (Some(GridWorld::new(map)), None)
            }
        };
        Self {
            campaign,
            world,
            policy: OnceLock::new(),
            profile: OnceLock::new(),
            drone,
        }
    }

    /// The Grid World of a Grid World campaign.
    fn grid(&self) -> &GridWorld {
        self.world
            .as_ref()
            .expect("Grid World trials run only in Grid World campaigns")
    }

    /// A drone trial: `rollouts` flights of the policy, from spawns that rotate with the
    /// repetition, under the point's inference faults.
    fn drone_trial(
        &self,
        drone: &DroneExperiment,
        point: &Point,
        repetition: u64,
        schedule: &FaultSchedule,
        seed: TrialSeed,
    ) -> navfi_rl::Result<(Metrics, InjectionLog)> {
        let guard_mode = guard_mode(point.mitigation);
        let guard = guard_mode.map(|mode| RangeGuard::new(drone.profile.clone(), mode));
        let network = &drone.network;
        let mut faults = InferenceFaults::new(
            schedule,
            &network.sites(),
            network.parameters().len(),
            guard,
            seed.stream("faults"),
        )?;
        let flights = self.flights(drone, network, repetition, &mut faults, seed)?;
        let (log, alarms) = faults.finish();
        let mut metrics = flight_metrics(&flights);
        metrics.alarms = guard_mode.map(|_| alarms);
        Ok((metrics, log))
    }

    /// A drone training trial: the policy fine-tuned (fc1 and fc2; see
    /// [`crate::campaign::FineTuning`]) under the point's faults, then flown fault-free
    /// (stuck bits stay stuck) as an inference trial flies.
    fn drone_training_trial(
        &self,
        drone: &DroneExperiment,
        repetition: u64,
        schedule: &FaultSchedule,
        seed: TrialSeed,
    ) -> navfi_rl::Result<(Metrics, InjectionLog)> {
        let AgentSettings::Drone(system) = &self.campaign.system.settings else {
            unreachable!("a drone experiment has a drone system")
        };
        let settings = system
            .fine_tuning_settings()
            .expect("training campaigns fine-tune (checked when parsed)");
        let run = train_under_faults(settings, seed, Some(&drone.network), schedule)?;
        let none = FaultSchedule::default();
        let mut faults = InferenceFaults::new(
            &none,
            &run.network.sites(),
            run.network.parameters().len(),
            None,
            seed.stream("faults"),
        )?;
        let flights = self.flights(drone, &run.network, repetition, &mut faults, seed)?;
        let mut metrics = flight_metrics(&flights);
        metrics.steps += run.iterations;
        metrics.mean_reward = Some(
            run.episodes.iter().map(|e| e.reward as f64).sum::<f64>()
                / run.episodes.len().max(1) as f64,
        );
        Ok((metrics, run.injections))
    }

    /// The evaluation flights of a drone trial: `rollouts` of them, from spawns that rotate
    /// with the repetition, each with its own noise stream.
    fn flights(
        &self,
        drone: &DroneExperiment,
        network: &C3f2,
        repetition: u64,
        faults: &mut InferenceFaults,
        seed: TrialSeed,
    ) -> navfi_rl::Result<Vec<Flight>> {
        let rollouts = self.campaign.evaluation.rollouts as usize;
        (0..rollouts)
            .map(|k| {
                let spawn = drone.spawns[(repetition as usize + k) % drone.spawns.len()];
                let mut noise = seed.stream(&format!("noise/{k}"));
                fly_under_faults(
                    &drone.world,
                    network,
                    spawn,
                    drone.cap,
                    faults,
                    k as u64,
                    &mut noise,
                )
            })
            .collect()
    }

    /// The seed of a trial: see `navfi_core::seed`.
    pub fn seed(&self, point: &Point, repetition: u64) -> TrialSeed {
        TrialSeed::derive(self.campaign.seed, &point.seed_key, repetition)
    }

    /// The fault-free policy inference trials evaluate: trained once, from the campaign
    /// seed's `"policy"` point.
    pub fn policy(&self) -> Result<&Policy> {
        let result = self.policy.get_or_init(|| {
            let seed = TrialSeed::derive(self.campaign.seed, "policy", 0);
            let none = FaultSchedule::default();
            match &self.campaign.system.settings {
                AgentSettings::Tabular(settings) => {
                    train(self.grid(), settings, &none, seed).map(|run| Policy::Table(run.table))
                }
                AgentSettings::Dqn(settings) => train_dqn(self.grid(), settings, &none, seed)
                    .map(|run| Policy::Network(Box::new(run.policy))),
                AgentSettings::Drone(_) => unreachable!("drone trials fly their loaded policy"),
            }
            .map_err(|e| e.to_string())
        });
        result.as_ref().map_err(|message| Error::Trial {
            point: "policy".into(),
            repetition: 0,
            source: Box::new(navfi_rl::Error::BadSetting {
                name: "policy",
                value: message.clone(),
                reason: "training the policy failed",
            }),
        })
    }

    /// Trains with `schedule`'s faults for the training stage.
    fn train(
        &self,
        point: &Point,
        schedule: &FaultSchedule,
        seed: TrialSeed,
    ) -> navfi_rl::Result<Trained> {
        let extra = self.campaign.evaluation.extra_episodes;
        let adaptive = point.mitigation == Mitigation::AdaptiveExploration;
        let world = self.grid();
        Ok(match &self.campaign.system.settings {
            AgentSettings::Tabular(base) => {
                let settings = TabularSettings {
                    episodes: base.episodes + extra,
                    track_greedy: true,
                    adaptive: adaptive.then(AdaptiveSettings::default),
                    ..base.clone()
                };
                let run = train(world, &settings, schedule, seed)?;
                Trained {
                    rollout: greedy_rollout(world, &run.table, settings.eval_cap(world)),
                    detections: adaptive.then_some(run.exploration_events.len() as u32),
                    episode_rewards: run.episode_rewards,
                    greedy_success: run.greedy_success,
                    steps: run.steps,
                    injections: run.injections,
                    exploration_rates: run.exploration_rates,
                    policy: Policy::Table(run.table),
                }
            }
            AgentSettings::Drone(_) => {
                unreachable!("drone trials fine-tune in drone_training_trial")
            }
            AgentSettings::Dqn(base) => {
                let settings = DqnSettings {
                    episodes: base.episodes + extra,
                    track_greedy: true,
                    adaptive: adaptive.then(AdaptiveSettings::neural),
                    ..base.clone()
                };
                let mut run = train_dqn(world, &settings, schedule, seed)?;
                Trained {
                    rollout: greedy_rollout_dqn(world, &mut run.policy, settings.eval_cap(world)),
                    detections: adaptive.then_some(run.exploration_events.len() as u32),
                    episode_rewards: run.episode_rewards,
                    greedy_success: run.greedy_success,
                    steps: run.steps,
                    injections: run.injections,
                    exploration_rates: run.exploration_rates,
                    policy: Policy::Network(Box::new(run.policy)),
                }
            }
        })
    }

    /// Evaluates the fault-free policy under `schedule`'s inference faults.
    fn evaluate(
        &self,
        point: &Point,
        repetition: u64,
        schedule: &FaultSchedule,
        seed: TrialSeed,
    ) -> Result<(Evaluation, &Policy)> {
        let policy = self.policy()?;
        let guard = guard_mode(point.mitigation).map(|mode| {
            let profile = self.profile.get_or_init(|| policy.profile());
            RangeGuard::new(profile.clone(), mode)
        });
        let rollouts = self.campaign.evaluation.rollouts;
        let world = self.grid();
        let result = match (&self.campaign.system.settings, policy) {
            (AgentSettings::Tabular(settings), Policy::Table(table)) => {
                evaluate_guarded(world, table, settings, schedule, seed, rollouts, guard)
            }
            (AgentSettings::Dqn(settings), Policy::Network(network)) => {
                evaluate_dqn(world, network, settings, schedule, seed, rollouts, guard)
            }
            _ => unreachable!("the policy is trained from these settings"),
        };
        let evaluation = result.map_err(|source| Error::Trial {
            point: point.key.clone(),
            repetition,
            source: Box::new(source),
        })?;
        Ok((evaluation, policy))
    }

    /// Runs repetition `repetition` of `point`.
    pub fn run(&self, point: &Point, repetition: u64) -> Result<TrialRecord> {
        let start = std::time::Instant::now();
        let seed = self.seed(point, repetition);
        let schedule = FaultSchedule::new(point.fault.iter().cloned().collect());
        let fail = |source| Error::Trial {
            point: point.key.clone(),
            repetition,
            source: Box::new(source),
        };
        let evaluation = &self.campaign.evaluation;
        let episodes = self.campaign.system.settings.episodes();
        let (metrics, log) = match (&self.drone, evaluation.stage) {
            (Some(drone), Stage::Inference) => self
                .drone_trial(drone, point, repetition, &schedule, seed)
                .map_err(fail)?,
            (Some(drone), Stage::Training) => self
                .drone_training_trial(drone, repetition, &schedule, seed)
                .map_err(fail)?,
            (None, Stage::Training) => {
                let run = self.train(point, &schedule, seed).map_err(fail)?;
                let rollout = &run.rollout;
                // From the injection episode of a training transient, else from the start.
                let from = match point.fault.as_ref().map(|f| f.timing()) {
                    Some(navfi_core::Timing::AtEpisode(k)) => k as usize,
                    _ => 0,
                };
                let episodes_to_converge =
                    converged_from(&run.greedy_success, from).map(|e| (e - from) as u64);
                let success_before_extra = (evaluation.extra_episodes > 0)
                    .then(|| run.greedy_success[episodes as usize - 1]);
                let mean_reward = run.episode_rewards.iter().map(|&r| r as f64).sum::<f64>()
                    / run.episode_rewards.len().max(1) as f64;
                let (bits, histogram) = bit_statistics(evaluation.bit_statistics, &run.policy);
                let steady = self.campaign.system.settings.epsilon().decay_episodes as usize;
                let metrics = Metrics {
                    success: rollout.success,
                    success_rate: rollout.success as u8 as f64,
                    steps_to_goal: rollout.success.then_some(rollout.steps),
                    mean_reward: Some(mean_reward),
                    episodes_to_converge,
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
                };
                (metrics, run.injections)
            }
            (None, Stage::Inference) => {
                let (result, policy) = self.evaluate(point, repetition, &schedule, seed)?;
                let first = &result.rollouts[0];
                let (bits, histogram) = bit_statistics(evaluation.bit_statistics, policy);
                let guarded = matches!(
                    point.mitigation,
                    Mitigation::RangeGuard | Mitigation::RangeClip
                );
                let metrics = Metrics {
                    success: result.success_rate() >= 0.5,
                    success_rate: result.success_rate(),
                    steps_to_goal: first.success.then_some(first.steps),
                    mean_reward: None,
                    episodes_to_converge: None,
                    success_before_extra: None,
                    reward_curve: None,
                    bits,
                    histogram,
                    steps: result.rollouts.iter().map(|r| r.steps as u64).sum(),
                    detections: None,
                    mean_exploration: None,
                    max_late_exploration: None,
                    alarms: guarded.then_some(result.alarms),
                    distance: None,
                };
                (metrics, result.injections)
            }
        };
        Ok(TrialRecord {
            point: point.key.clone(),
            repetition,
            seed: seed.value(),
            metrics,
            faults_applied: log.applied,
            faults_digest: fault_digest(&log),
            duration_us: start.elapsed().as_micros() as u64,
        })
    }
}

/// The guard a mitigation switches on, if any.
fn guard_mode(mitigation: Mitigation) -> Option<GuardMode> {
    match mitigation {
        Mitigation::RangeGuard => Some(GuardMode::Zero),
        Mitigation::RangeClip => Some(GuardMode::Clip),
        Mitigation::None | Mitigation::AdaptiveExploration => None,
    }
}

/// What a drone trial's flights measured: their mean distance, and success as every flight
/// reaching the step cap safely.
fn flight_metrics(flights: &[Flight]) -> Metrics {
    let capped = flights.iter().filter(|f| f.capped).count();
    Metrics {
        success: capped == flights.len(),
        success_rate: capped as f64 / flights.len() as f64,
        steps_to_goal: None,
        mean_reward: None,
        episodes_to_converge: None,
        success_before_extra: None,
        reward_curve: None,
        bits: None,
        histogram: None,
        steps: flights.iter().map(|f| f.steps as u64).sum(),
        detections: None,
        mean_exploration: None,
        max_late_exploration: None,
        alarms: None,
        distance: Some(
            flights.iter().map(|f| f.distance as f64).sum::<f64>() / flights.len() as f64,
        ),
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

