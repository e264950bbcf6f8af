//! Drone trials: flights of the campaign's C3F2 policy under inference faults, or its
//! fine-tuning under the faults and then flights.

use super::{TracedFlights, TracedTrial};
use super::{safeguard, struck_fields};
use crate::campaign::{DroneNetwork, DroneSystem, Evaluation, Point, Stage};
use crate::record::{GoldenComparison, Metrics, OutcomeClass};
use navfi_core::TrialSeed;
use navfi_nn::Network;
use navfi_nn::guard::RangeProfile;
use navfi_rl::drone::agent::{
    FaultyTraining, fly_under_faults_traced, stored_profile, train_under_faults,
};
use navfi_rl::drone::world::VoxelWorld;
use navfi_rl::drone::{Flight, Pose};
use navfi_rl::faults::InferenceFaults;
use navfi_rl::greedy::Decision;
use navfi_rl::{FaultSchedule, InjectionLog};

/// What a drone campaign's trials share: the world, the policies, and (for the guard) each
/// one's fault-free profile: the one its file stores, or for a file without one, the one
/// `navfi drone train` would store, from the campaign seed.
pub(super) struct DroneExperiment<'a> {
    system: &'a DroneSystem,
    evaluation: &'a Evaluation,
    world: VoxelWorld,
    spawns: Vec<Pose>,
    /// A profile a policy, as `Point::policy` indexes them.
    profiles: Vec<RangeProfile>,
}

impl<'a> DroneExperiment<'a> {
    /// The experiment of a drone campaign with this system, evaluation and seed.
    pub(super) fn new(system: &'a DroneSystem, evaluation: &'a Evaluation, seed: u64) -> Self {
        let profiles = (0..system.policy_count())
            .map(
                |k| match (system.stored_profile_of(k), system.network_of(k)) {
                    (Some(profile), _) => RangeProfile::clone(profile),
                    (None, DroneNetwork::C3f2(network)) => {
                        stored_profile(&**network, &system.map, seed)
                    }
                    (None, DroneNetwork::Onnx(network)) => {
                        stored_profile(&**network, &system.map, seed)
                    }
                },
            )
            .collect();
        Self {
            system,
            evaluation,
            world: system.map.world(),
            spawns: system.map.spawns.clone(),
            profiles,
        }
    }

    /// One trial: flights under the point's faults (inference), or fine-tuning under them
    /// and then flights (training).
    pub(super) fn trial(
        &self,
        point: &Point,
        repetition: u64,
        schedule: &FaultSchedule,
        seed: TrialSeed,
    ) -> navfi_rl::Result<(Metrics, InjectionLog)> {
        let (metrics, log, _) = match self.evaluation.stage {
            Stage::Inference => self.inference_trial(point, repetition, schedule, seed, None)?,
            Stage::Training => self.training_trial(point, repetition, schedule, seed, None)?,
        };
        Ok((metrics, log))
    }

    /// The trial's evaluation flights with their poses, and those of its fault-free twin:
    /// the same trial (seed, spawns, action noise, mitigation) without faults, so the two
    /// fly the same path until a fault changes an action. Costs two trials.
    pub(super) fn traced(
        &self,
        point: &Point,
        repetition: u64,
        schedule: &FaultSchedule,
        seed: TrialSeed,
    ) -> navfi_rl::Result<TracedTrial> {
        let fly = |schedule: &FaultSchedule| -> navfi_rl::Result<TracedFlights> {
            let mut paths = Vec::new();
            let flights = match self.evaluation.stage {
                Stage::Inference => {
                    self.inference_trial(point, repetition, schedule, seed, Some(&mut paths))?
                }
                Stage::Training => {
                    self.training_trial(point, repetition, schedule, seed, Some(&mut paths))?
                }
            }
            .2;
            Ok(TracedFlights { flights, paths })
        };
        Ok(TracedTrial {
            faulty: fly(schedule)?,
            fault_free: fly(&FaultSchedule::default())?,
        })
    }

    /// `rollouts` flights of the policy, from spawns that rotate with the repetition, under
    /// the point's inference faults.
    fn inference_trial(
        &self,
        point: &Point,
        repetition: u64,
        schedule: &FaultSchedule,
        seed: TrialSeed,
        paths: Option<&mut Vec<Vec<Pose>>>,
    ) -> navfi_rl::Result<(Metrics, InjectionLog, Vec<Flight>)> {
        let mut faults = self.inference_faults(point, schedule, seed)?;
        let golden = self.evaluation.golden;
        let mut decisions = Vec::new();
        let flights = self.network_flights(
            point,
            repetition,
            &mut faults,
            seed,
            paths,
            golden.then_some(&mut decisions),
        )?;
        let (log, alarms) = faults.finish();
        let mut metrics = flight_metrics(&flights);
        metrics.alarms = point.mitigation.raises_alarms().then_some(alarms);
        if golden {
            let twin = self.twin(point, repetition, seed)?;
            let mut comparison = compare_flights(&flights, &decisions, &twin, alarms > 0);
            let network = self.system.network_of(point.policy).as_network();
            (comparison.struck, comparison.truncated) = struck_fields(&log, &network.sites(), &[]);
            metrics.golden = Some(comparison);
        }
        Ok((metrics, log, flights))
    }

    /// `schedule` prepared for the point's policy network, under the point's mitigation.
    fn inference_faults(
        &self,
        point: &Point,
        schedule: &FaultSchedule,
        seed: TrialSeed,
    ) -> navfi_rl::Result<InferenceFaults> {
        schedule.check_inference(self.system.cap)?;
        let safeguard = safeguard(point.mitigation, self.evaluation, || {
            self.profiles[point.policy].clone()
        });
        let network = self.system.network_of(point.policy).as_network();
        InferenceFaults::safeguarded(
            schedule,
            &network.sites(),
            network.parameters().len(),
            safeguard,
            seed,
        )
    }

    /// The flights of the point's policy network under `faults`, recording each flight's
    /// decisions onto `decisions` if given.
    fn network_flights(
        &self,
        point: &Point,
        repetition: u64,
        faults: &mut InferenceFaults,
        seed: TrialSeed,
        paths: Option<&mut Vec<Vec<Pose>>>,
        decisions: Option<&mut Vec<Vec<Decision>>>,
    ) -> navfi_rl::Result<Vec<Flight>> {
        match self.system.network_of(point.policy) {
            DroneNetwork::C3f2(network) => {
                self.flights(&**network, repetition, faults, seed, paths, decisions)
            }
            DroneNetwork::Onnx(network) => {
                self.flights(&**network, repetition, faults, seed, paths, decisions)
            }
        }
    }

    /// The trial's golden run: its flights without faults (the same seed, spawns, action
    /// noise and mitigation), with their decisions.
    fn twin(
        &self,
        point: &Point,
        repetition: u64,
        seed: TrialSeed,
    ) -> navfi_rl::Result<Vec<(Flight, Vec<Decision>)>> {
        let mut faults = self.inference_faults(point, &FaultSchedule::default(), seed)?;
        let mut decisions = Vec::new();
        let flights = self.network_flights(
            point,
            repetition,
            &mut faults,
            seed,
            None,
            Some(&mut decisions),
        )?;
        Ok(flights.into_iter().zip(decisions).collect())
    }

    /// The policy fine-tuned (fc1 and fc2; see [`crate::campaign::FineTuning`]) under the
    /// point's faults, then flown fault-free (stuck bits stay stuck) as an inference trial
    /// flies.
    fn training_trial(
        &self,
        point: &Point,
        repetition: u64,
        schedule: &FaultSchedule,
        seed: TrialSeed,
        paths: Option<&mut Vec<Vec<Pose>>>,
    ) -> navfi_rl::Result<(Metrics, InjectionLog, Vec<Flight>)> {
        let settings = self
            .system
            .fine_tuning_settings(point.policy)
            .expect("training campaigns fine-tune (checked when parsed)");
        let DroneNetwork::C3f2(network) = self.system.network_of(point.policy) else {
            unreachable!("an ONNX policy's campaign cannot fine-tune (refused when parsed)");
        };
        let golden = self.evaluation.golden;
        let mut decisions = Vec::new();
        let fine_tune_and_fly = |schedule: &FaultSchedule,
                                 paths: Option<&mut Vec<Vec<Pose>>>,
                                 decisions: Option<&mut Vec<Vec<Decision>>>|
         -> navfi_rl::Result<(FaultyTraining, Vec<Flight>)> {
            let run = train_under_faults(settings.clone(), seed, Some(network), schedule)?;
            let none = FaultSchedule::default();
            let mut faults = InferenceFaults::new(
                &none,
                &run.network.sites(),
                run.network.parameters().len(),
                None,
                seed.stream("faults"),
            )?;
            let flights = self.flights(
                &run.network,
                repetition,
                &mut faults,
                seed,
                paths,
                decisions,
            )?;
            Ok((run, flights))
        };
        let (run, flights) = fine_tune_and_fly(schedule, paths, golden.then_some(&mut decisions))?;
        let mut metrics = flight_metrics(&flights);
        if golden {
            // The golden run: the same fine-tuning without faults, flown the same way.
            let mut twin_decisions = Vec::new();
            let (_, twin) =
                fine_tune_and_fly(&FaultSchedule::default(), None, Some(&mut twin_decisions))?;
            let twin: Vec<_> = twin.into_iter().zip(twin_decisions).collect();
            let mut comparison = compare_flights(&flights, &decisions, &twin, false);
            let learner = navfi_rl::drone::agent::learner_site_formats(&settings)?;
            (comparison.struck, comparison.truncated) =
                struck_fields(&run.injections, &run.network.sites(), &learner);
            metrics.golden = Some(comparison);
        }
        metrics.steps += run.iterations;
        metrics.injection_step = run.drawn_steps.first().copied();
        metrics.replay_rejected = run.replay_rejected;
        metrics.mean_reward = Some(
            run.episodes.iter().map(|e| e.reward as f64).sum::<f64>()
                / run.episodes.len().max(1) as f64,
        );
        Ok((metrics, run.injections, flights))
    }

    /// The evaluation flights of a trial: `rollouts` of them, from spawns that rotate with
    /// the repetition, each with its own noise stream; each one's poses pushed onto
    /// `paths`, if given.
    fn flights<N: Network + Clone>(
        &self,
        network: &N,
        repetition: u64,
        faults: &mut InferenceFaults,
        seed: TrialSeed,
        mut paths: Option<&mut Vec<Vec<Pose>>>,
        mut decisions: Option<&mut Vec<Vec<Decision>>>,
    ) -> navfi_rl::Result<Vec<Flight>> {
        let rollouts = self.evaluation.rollouts as usize;
        (0..rollouts)
            .map(|k| {
                let spawn = self.spawns[(repetition as usize + k) % self.spawns.len()];
                let mut noise = seed.stream(&format!("noise/{k}"));
                let mut path = Vec::new();
                let mut flown = Vec::new();
                let flight = fly_under_faults_traced(
                    &self.world,
                    network,
                    spawn,
                    self.system.cap,
                    faults,
                    k as u64,
                    &mut noise,
                    paths.is_some().then_some(&mut path),
                    decisions.is_some().then_some(&mut flown),
                )?;
                if let Some(paths) = paths.as_deref_mut() {
                    paths.push(path);
                }
                if let Some(decisions) = decisions.as_deref_mut() {
                    decisions.push(flown);
                }
                Ok(flight)
            })
            .collect()
    }
}

/// A trial's flights (`flights`, with their `decisions`) against its twin's, in lockstep:
/// step `j` of a flight against step `j` of its twin.
fn compare_flights(
    flights: &[Flight],
    decisions: &[Vec<Decision>],
    twin: &[(Flight, Vec<Decision>)],
    alarmed: bool,
) -> GoldenComparison {
    let mut first_divergence: Option<u32> = None;
    let (mut steps, mut differing) = (0u64, 0u64);
    let mut min_margin: Option<f32> = None;
    let (mut failed, mut diverged) = (false, false);
    let mut non_finite_decisions = 0u64;
    for ((flight, flown), (twin_flight, twin_flown)) in flights.iter().zip(decisions).zip(twin) {
        for (j, decision) in flown.iter().enumerate() {
            if twin_flown
                .get(j)
                .is_none_or(|t| t.action != decision.action)
            {
                differing += 1;
                first_divergence = Some(first_divergence.map_or(j as u32, |f| f.min(j as u32)));
            }
            match decision.margin {
                Some(m) => min_margin = Some(min_margin.map_or(m, |least| least.min(m))),
                None => non_finite_decisions += 1,
            }
        }
        steps += flown.len() as u64;
        diverged |= flown.len() != twin_flown.len()
            || flown
                .iter()
                .zip(twin_flown)
                .any(|(a, b)| a.action != b.action);
        failed |= flight.collided && flight.steps < twin_flight.steps;
    }
    GoldenComparison {
        class: OutcomeClass::of(non_finite_decisions > 0, failed, alarmed, diverged),
        first_divergence,
        differing_fraction: differing as f64 / steps.max(1) as f64,
        min_margin: min_margin.map(f64::from),
        non_finite_decisions,
        struck: Default::default(),
        truncated: false,
    }
}

/// What a trial's flights measured: their mean distance, and success as every flight
/// reaching the step cap safely.
fn flight_metrics(flights: &[Flight]) -> Metrics {
    let capped = flights.iter().filter(|f| f.capped).count();
    Metrics {
        success: capped == flights.len(),
        success_rate: capped as f64 / flights.len() as f64,
        steps_to_goal: None,
        mean_reward: None,
        episodes_to_converge: None,
        episodes_to_steady: None,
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
        non_finite: Default::default(),
        injection_step: None,
        replay_rejected: 0,
        golden: None,
        mean_return: None,
        info: Default::default(),
    }
}
