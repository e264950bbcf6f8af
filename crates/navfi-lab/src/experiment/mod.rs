//! Trials: what one repetition of one point does, as a pure function of (campaign, point,
//! repetition). One experiment per system: [`gridworld`] trains or evaluates a Grid World
//! agent, `drone` flies (or fine-tunes, then flies) the drone's policy; [`flights`] flies a
//! policy outside a campaign (`navfi drone fly`).

mod drone;
pub mod flights;
mod forking;
pub mod gridworld;
pub mod gymnasium;

pub use flights::{FlightReport, FlightRequest, FlyPolicy, fly_flights};
pub use gridworld::{Policy, TrainedAgent, train_and_evaluate};
pub use gymnasium::{EpisodeStepper, GymnasiumTrial};

use crate::campaign::{Campaign, Evaluation, Mitigation, Point, Seeding, System};
use crate::error::{Error, Result};
use crate::record::{TrialRecord, fault_digest};
use drone::DroneExperiment;
use gridworld::GridWorldExperiment;
use navfi_core::TrialSeed;
use navfi_core::{Buffer, Format, SitePattern};
use navfi_nn::guard::{GuardMode, RangeGuard, RangeProfile};
use navfi_rl::drone::{Flight, Pose};
use navfi_rl::{FaultSchedule, InjectionLog, Safeguard};
use std::collections::BTreeMap;

/// The seed key of the fault-free point, which a paired campaign's every point takes.
const FAULT_FREE_SEED_KEY: &str = "none";

/// Runs trials of one campaign; holds what trials share (the world, and for Grid World
/// inference the one fault-free policy, trained on first use).
pub struct Experiment<'a> {
    campaign: &'a Campaign,
    system: SystemExperiment<'a>,
}

/// The experiment of each system (Grid World's boxed: it holds the trained policy's slot).
enum SystemExperiment<'a> {
    GridWorld(Box<GridWorldExperiment<'a>>),
    Drone(DroneExperiment<'a>),
    Gymnasium(gymnasium::GymnasiumExperiment<'a>),
}

impl<'a> Experiment<'a> {
    /// The experiment of `campaign`. A Gymnasium campaign's trials need a stepper
    /// ([`with_stepper`](Self::with_stepper)): without one each is
    /// [`Error::NeedsPython`].
    pub fn new(campaign: &'a Campaign) -> Self {
        Self::with_stepper(campaign, None)
    }

    /// The experiment of `campaign`, a Gymnasium campaign's episodes stepped by `stepper`
    /// (the other systems do not use it).
    pub fn with_stepper(
        campaign: &'a Campaign,
        stepper: Option<std::sync::Arc<dyn EpisodeStepper>>,
    ) -> Self {
        let (evaluation, seed) = (&campaign.evaluation, campaign.seed);
        let system = match &campaign.system {
            System::GridWorld(grid) => {
                SystemExperiment::GridWorld(Box::new(GridWorldExperiment::new(
                    grid,
                    evaluation,
                    seed,
                    campaign.seeding,
                    &campaign.points,
                )))
            }
            System::Drone(drone) => {
                SystemExperiment::Drone(DroneExperiment::new(drone, evaluation, seed))
            }
            System::Gymnasium(gym) => SystemExperiment::Gymnasium(
                gymnasium::GymnasiumExperiment::new(gym, seed, evaluation, stepper),
            ),
        };
        Self { campaign, system }
    }

    /// The seed of a trial: see `navfi_core::seed`. Per point, from the point's seed key;
    /// paired, every point's repetition `repetition` on the fault-free point's seed.
    pub fn seed(&self, point: &Point, repetition: u64) -> TrialSeed {
        let key = match self.campaign.seeding {
            Seeding::PerPoint => point.seed_key.as_str(),
            Seeding::Paired => FAULT_FREE_SEED_KEY,
        };
        TrialSeed::derive(self.campaign.seed, key, repetition)
    }

    /// Repetition `repetition` of `point` flown again with every flight's poses, beside its
    /// fault-free twin (the same seed without faults); `None` for a Grid World campaign.
    /// A trial is a function of its seed, so the faulty flights are the stored trial's.
    pub fn trace(&self, point: &Point, repetition: u64) -> Result<Option<TracedTrial>> {
        let SystemExperiment::Drone(drone) = &self.system else {
            return Ok(None);
        };
        let schedule = schedule_of(point, repetition);
        drone
            .traced(point, repetition, &schedule, self.seed(point, repetition))
            .map(Some)
            .map_err(|source| Error::Trial {
                point: point.key.clone(),
                repetition,
                source: Box::new(source),
            })
    }

    /// Makes the state every trial of the campaign shares (a Grid World inference
    /// campaign's fault-free policy, trained once); a trial makes it on first use, so
    /// calling this only moves the cost to the caller's time (`plan` reports it apart).
    /// Errors as the first trial would.
    pub fn prepare(&self) -> Result<()> {
        match &self.system {
            SystemExperiment::GridWorld(grid) => grid.prepare(),
            SystemExperiment::Drone(_) | SystemExperiment::Gymnasium(_) => Ok(()),
        }
    }

    /// How many trials (or golden twins) so far went on from their repetition's fault-free
    /// run instead of running whole: a paired Grid World DQN training campaign's points
    /// whose fault comes at an episode, and its fault-free point (see `forking`). Their
    /// records are those of running whole.
    pub fn forked_runs(&self) -> u64 {
        match &self.system {
            SystemExperiment::GridWorld(grid) => grid.forks(),
            SystemExperiment::Drone(_) | SystemExperiment::Gymnasium(_) => 0,
        }
    }

    /// Runs repetition `repetition` of `point`.
    pub fn run(&self, point: &Point, repetition: u64) -> Result<TrialRecord> {
        let start = std::time::Instant::now();
        let seed = self.seed(point, repetition);
        let schedule = schedule_of(point, repetition);
        let (mut metrics, log) = match &self.system {
            SystemExperiment::GridWorld(grid) => grid.trial(point, repetition, &schedule, seed)?,
            SystemExperiment::Drone(drone) => drone
                .trial(point, repetition, &schedule, seed)
                .map_err(|source| Error::Trial {
                    point: point.key.clone(),
                    repetition,
                    source: Box::new(source),
                })?,
            SystemExperiment::Gymnasium(gym) => gym.trial(point, repetition, &schedule, seed)?,
        };
        metrics.non_finite.clone_from(&log.non_finite);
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

/// A trial's evaluation flights, each with its poses (the spawn first).
#[derive(Debug, Clone)]
pub struct TracedFlights {
    /// The flights, in order.
    pub flights: Vec<Flight>,
    /// Each flight's poses (see `navfi_rl::drone::fly_traced`).
    pub paths: Vec<Vec<Pose>>,
}

/// A drone trial's flights and its fault-free twin's (see [`Experiment::trace`]).
#[derive(Debug, Clone)]
pub struct TracedTrial {
    /// The trial as run, with its faults.
    pub faulty: TracedFlights,
    /// The same trial without faults.
    pub fault_free: TracedFlights,
}

/// The fault plan of repetition `repetition` of a point: its fault, if any (a chip of each
/// repetition named: chip `repetition + 1`).
fn schedule_of(point: &Point, repetition: u64) -> FaultSchedule {
    FaultSchedule::new(
        point
            .fault
            .iter()
            .map(|fault| fault.on_repetition(repetition))
            .collect(),
    )
}

/// The guard a mitigation switches on, if any.
fn guard_mode(mitigation: Mitigation) -> Option<GuardMode> {
    match mitigation {
        Mitigation::RangeGuard
        | Mitigation::RangeGuardSecded
        | Mitigation::RangeGuardParity
        | Mitigation::RangeGuardTmr => Some(GuardMode::Zero),
        Mitigation::RangeClip => Some(GuardMode::Clip),
        Mitigation::None
        | Mitigation::AdaptiveExploration
        | Mitigation::Secded
        | Mitigation::Parity
        | Mitigation::Tmr => None,
    }
}

/// The bits `log`'s kept faults changed, by `site:field` of the site's format among
/// `sites` or, for the learner's own memory in training, `learner` (a site among neither by
/// its name alone), and whether the list was cut.
fn struck_fields(
    log: &InjectionLog,
    sites: &[&Buffer],
    learner: &[(String, Format)],
) -> (BTreeMap<String, u64>, bool) {
    let mut struck = BTreeMap::new();
    for fault in log.faults.faults.iter().filter(|f| f.before != f.after) {
        let name = log.faults.site_name(fault);
        let format = sites
            .iter()
            .find(|b| b.name() == name)
            .map(|b| b.format())
            .or_else(|| learner.iter().find(|(n, _)| n == name).map(|(_, f)| *f));
        let field = format.and_then(|format| {
            format
                .fields()
                .into_iter()
                .find(|f| f.mask() & (1 << fault.bit) != 0)
        });
        let key = match field {
            Some(field) => format!("{name}:{}", field.kind.name()),
            None => name.to_string(),
        };
        *struck.entry(key).or_insert(0) += 1;
    }
    (struck, log.truncated)
}

/// What stands between the policy's memory and a point's inference faults under
/// `mitigation`: the guard over `profile` (asked for only then) comparing what
/// `evaluation.guard_compares` says, a code over the sites `evaluation.code_sites` matches
/// (every site when `None`), or nothing.
fn safeguard(
    mitigation: Mitigation,
    evaluation: &Evaluation,
    profile: impl FnOnce() -> RangeProfile,
) -> Option<Safeguard> {
    let sites = || {
        evaluation
            .code_sites
            .as_deref()
            .map_or_else(SitePattern::any, SitePattern::new)
    };
    match (guard_mode(mitigation), mitigation.code()) {
        (Some(mode), code) => {
            let guard = RangeGuard::new(profile(), mode).comparing(evaluation.guard_compares);
            Some(match code {
                None => Safeguard::Guard(guard),
                Some(code) => Safeguard::GuardedCode {
                    guard,
                    code,
                    sites: sites(),
                },
            })
        }
        (None, Some(code)) => Some(Safeguard::Code {
            code,
            sites: sites(),
        }),
        (None, None) => None,
    }
}
