//! Flights outside a campaign (`navfi drone fly`): a policy file's network, straight ahead or
//! uniformly random actions, flown from the map's spawns in turn, with faults and the range
//! guard for a network, and Mean Safe Flight with its interval.

use crate::error::{Error, Result};
use crate::stats::{Interval, bootstrap_mean_interval};
use navfi_core::TrialRng;
use navfi_core::{FaultSpec, ProtectedMemory, Protection, TrialSeed};
use navfi_nn::c3f2::C3f2;
use navfi_nn::guard::{GuardComparison, GuardMode, RangeGuard, RangeProfile};
use navfi_nn::{Network, OnnxNetwork};
use navfi_rl::FaultSchedule;
use navfi_rl::drone::Pose;
use navfi_rl::drone::agent::{check_drone_network, fly_under_faults_traced, stored_profile};
use navfi_rl::drone::maps::DroneMap;
use navfi_rl::drone::world::VoxelWorld;
use navfi_rl::drone::{ACTIONS, Flight, fly_traced};
use navfi_rl::faults::InferenceFaults;
use rand::RngExt;

/// The action a flown policy takes straight ahead.
const STRAIGHT: usize = 12;

/// What flies.
#[derive(Debug, Clone)]
pub enum FlyPolicy {
    /// Uniformly random actions.
    Random,
    /// Straight ahead at every step.
    Straight,
    /// A trained C3F2 network, with the guard profile its file stores (if any).
    Network {
        /// The network (boxed: it is large).
        network: Box<C3f2>,
        /// The stored guard profile.
        profile: Option<RangeProfile>,
    },
    /// A user's ONNX network taking the C3F2's observation (1 x 3 x 103 x 103, each channel
    /// standardised as `navfi_rl::drone::agent::observe` does) to 25 action values, with the
    /// guard profile its imported policy file stores (if any; `navfi import`).
    Onnx {
        /// The network.
        network: Box<OnnxNetwork>,
        /// The stored guard profile.
        profile: Option<RangeProfile>,
    },
}

impl FlyPolicy {
    /// The network that flies, with its stored guard profile, if the policy has one.
    fn network(&self) -> Option<(&dyn Network, Option<&RangeProfile>)> {
        match self {
            Self::Network { network, profile } => Some((network.as_ref(), profile.as_ref())),
            Self::Onnx { network, profile } => Some((network.as_ref(), profile.as_ref())),
            Self::Random | Self::Straight => None,
        }
    }

    /// Episode `episode`'s flight of the policy's network under `faults` (see
    /// `navfi_rl::drone::agent::fly_under_faults`); panics for a policy without one.
    #[allow(clippy::too_many_arguments)]
    fn fly_under_faults(
        &self,
        world: &VoxelWorld,
        spawn: Pose,
        cap: u32,
        faults: &mut InferenceFaults,
        episode: u32,
        noise: &mut TrialRng,
        path: Option<&mut Vec<Pose>>,
    ) -> navfi_rl::Result<Flight> {
        let episode = episode as u64;
        match self {
            Self::Network { network, .. } => fly_under_faults_traced(
                world,
                network.as_ref(),
                spawn,
                cap,
                faults,
                episode,
                noise,
                path,
                None,
            ),
            Self::Onnx { network, .. } => fly_under_faults_traced(
                world,
                network.as_ref(),
                spawn,
                cap,
                faults,
                episode,
                noise,
                path,
                None,
            ),
            Self::Random | Self::Straight => unreachable!("faults are only made for networks"),
        }
    }
}

/// A request for flights.
#[derive(Debug, Clone)]
pub struct FlightRequest {
    /// The map.
    pub map: DroneMap,
    /// What flies.
    pub policy: FlyPolicy,
    /// Flights (at least 1), cycling through the map's spawns.
    pub episodes: u32,
    /// Steps of a flight before it counts as safe for good (at least 1).
    pub cap: u32,
    /// Seed of the action noise, the random policy and the faults.
    pub seed: u64,
    /// Faults in the network (static ones strike a clean copy before each flight).
    pub faults: Vec<FaultSpec>,
    /// The range guard on the network, with the profile its file stores.
    pub guard: Option<GuardMode>,
    /// What the guard compares of a fixed-point value (the paper's sign and integer bits,
    /// or the whole value).
    pub guard_compares: GuardComparison,
    /// The network's memory under a redundancy code instead (bit flips at a BER only).
    pub code: Option<Protection>,
    /// Keep every flight's poses ([`FlightReport::paths`]).
    pub trace: bool,
}

/// What the flights gave.
#[derive(Debug, Clone)]
pub struct FlightReport {
    /// Every flight, in order.
    pub flights: Vec<Flight>,
    /// Faults applied over all flights.
    pub faults_applied: u64,
    /// Values the guard flagged, or reads the code detected, over all flights (0 without
    /// either).
    pub alarms: u64,
    /// Mean Safe Flight (metres) with its 95% BCa bootstrap interval over the flights.
    pub msf: Interval,
    /// Flights that reached the cap without a collision.
    pub capped: usize,
    /// Each flight's poses, the spawn first (see `navfi_rl::drone::fly_traced`), if the
    /// request asked to trace; empty otherwise.
    pub paths: Vec<Vec<Pose>>,
}

/// Flies `request`. Input errors ([`Error::Usage`], exit 2 at the command line): no flights
/// or a zero cap, faults, a guard or a code for a policy without a network, a guard and a
/// code together, a guard for a file that stores no profile, a fault that does not fit the
/// network or that the code's model does not cover.
pub fn fly_flights(request: FlightRequest) -> Result<FlightReport> {
    if request.episodes == 0 || request.episodes > navfi_rl::limits::MAX_ROLLOUTS {
        return Err(Error::Usage(format!(
            "--episodes {}: give 1 to {} flights (navfi_rl::limits::MAX_ROLLOUTS)",
            request.episodes,
            navfi_rl::limits::MAX_ROLLOUTS
        )));
    }
    if request.cap == 0 {
        return Err(Error::Usage("--cap: must be at least 1".into()));
    }
    if request.guard.is_some() && request.code.is_some() {
        return Err(Error::Usage(
            "--guard and --code: one safeguard at a time".into(),
        ));
    }
    if let Some(code) = request.code {
        for fault in &request.faults {
            if let Some(reason) = ProtectedMemory::uncovered(fault) {
                return Err(Error::Usage(format!(
                    "--fault {fault} under --code {}: {reason}",
                    code.name()
                )));
            }
        }
    }
    let FlightRequest {
        map, mut policy, ..
    } = request;
    let world = map.world();
    if let FlyPolicy::Onnx { network, .. } = &policy {
        check_drone_network(network).map_err(|e| Error::Usage(format!("--policy: {e}")))?;
    }
    // An ONNX model (or an imported one stored without a profile) has none: the guard's is
    // taken from its own fault-free passes, as `navfi drone train` takes a policy file's (50
    // steps from each spawn, from the seed).
    let computed_profile = match (&policy, request.guard) {
        (
            FlyPolicy::Onnx {
                network,
                profile: None,
            },
            Some(_),
        ) => Some(stored_profile(network.as_ref(), &map, request.seed)),
        _ => None,
    };
    let mut faults = match policy.network() {
        Some((network, profile)) => {
            let guard = match (request.guard, profile.or(computed_profile.as_ref())) {
                (None, _) => None,
                (Some(mode), Some(profile)) => {
                    Some(RangeGuard::new(profile.clone(), mode).comparing(request.guard_compares))
                }
                (Some(_), None) => {
                    return Err(Error::Usage(
                        "--guard: the policy file stores no guard profile (a version 1 file); add one with navfi drone convert".into(),
                    ));
                }
            };
            let schedule = FaultSchedule::new(request.faults.clone());
            schedule
                .check_inference(request.cap)
                .map_err(|e| Error::Usage(format!("--fault: {e}")))?;
            let seed = TrialSeed::derive(request.seed, "drone/fly/faults", 0);
            let faults = InferenceFaults::new(
                &schedule,
                &network.sites(),
                network.parameters().len(),
                guard,
                seed.stream("faults"),
            )
            .map_err(|e| Error::Usage(format!("--fault: {e}")))?;
            Some(match request.code {
                Some(code) => {
                    faults.with_code(ProtectedMemory::new(code), seed.stream("faults/code"))
                }
                None => faults,
            })
        }
        _ if request.code.is_some() => {
            return Err(Error::Usage(
                "--code: this policy has no memory to protect; give a policy file".into(),
            ));
        }
        _ if request.guard.is_some() => {
            return Err(Error::Usage(
                "--guard: this policy has no network to guard; give a policy file".into(),
            ));
        }
        _ if !request.faults.is_empty() => {
            return Err(Error::Usage(
                "--fault: this policy has no memory to inject into; give a policy file".into(),
            ));
        }
        _ => None,
    };
    let mut flights = Vec::with_capacity(request.episodes as usize);
    let mut paths = Vec::new();
    for episode in 0..request.episodes {
        let mut path = Vec::new();
        let traced = request.trace.then_some(&mut path);
        let seed = TrialSeed::derive(request.seed, "drone/fly", episode as u64);
        let (mut noise, mut choices) = (seed.stream("flight"), seed.stream("policy"));
        let spawn = map.spawns[episode as usize % map.spawns.len()];
        // Evaluation: stop only on a collision, or at the cap.
        let flight = match (&mut policy, faults.as_mut()) {
            (FlyPolicy::Network { .. } | FlyPolicy::Onnx { .. }, Some(faults)) => policy
                .fly_under_faults(
                    &world,
                    spawn,
                    request.cap,
                    faults,
                    episode,
                    &mut noise,
                    traced,
                )
                .map_err(|source| Error::Trial {
                    point: "drone fly".into(),
                    repetition: episode as u64,
                    source: Box::new(source),
                })?,
            (FlyPolicy::Random, _) => fly_traced(
                &world,
                spawn,
                request.cap,
                false,
                &mut noise,
                traced,
                |_| choices.random_range(0..ACTIONS),
            ),
            _ => fly_traced(
                &world,
                spawn,
                request.cap,
                false,
                &mut noise,
                traced,
                |_| STRAIGHT,
            ),
        };
        flights.push(flight);
        if request.trace {
            paths.push(path);
        }
    }
    let (faults_applied, alarms) = faults.map_or((0, 0), |f| {
        let (log, alarms) = f.finish();
        (log.applied, alarms)
    });
    let distances: Vec<f64> = flights.iter().map(|f| f.distance as f64).collect();
    Ok(FlightReport {
        msf: bootstrap_mean_interval(&distances, 0.95),
        capped: flights.iter().filter(|f| f.capped).count(),
        flights,
        faults_applied,
        alarms,
        paths,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(policy: FlyPolicy) -> FlightRequest {
        FlightRequest {
            map: DroneMap::named("long").unwrap(),
            policy,
            episodes: 3,
            cap: 20,
            seed: 5,
            faults: Vec::new(),
            guard: None,
            guard_compares: GuardComparison::IntegerBits,
            code: None,
            trace: false,
        }
    }

    #[test]
    fn flights_cycle_the_spawns_and_repeat_with_the_seed() {
        let first = fly_flights(request(FlyPolicy::Random)).unwrap();
        let again = fly_flights(request(FlyPolicy::Random)).unwrap();
        assert_eq!(first.flights, again.flights);
        assert_eq!(first.flights.len(), 3);
        assert!(first.flights.iter().all(|f| f.steps <= 20));
        let mean = first.flights.iter().map(|f| f.distance as f64).sum::<f64>() / 3.0;
        assert!((first.msf.estimate - mean).abs() < 1e-9);
        assert_eq!(
            first.capped,
            first.flights.iter().filter(|f| f.capped).count()
        );
        assert_eq!((first.faults_applied, first.alarms), (0, 0));
        assert!(first.paths.is_empty());
        let traced = fly_flights(FlightRequest {
            trace: true,
            ..request(FlyPolicy::Random)
        })
        .unwrap();
        assert_eq!(traced.flights, first.flights, "tracing changes no flight");
        for (path, flight) in traced.paths.iter().zip(&traced.flights) {
            assert_eq!(path.len(), flight.steps as usize + 1);
        }
    }

    #[test]
    fn what_cannot_be_flown_is_a_usage_error() {
        let none = FlightRequest {
            episodes: 0,
            ..request(FlyPolicy::Straight)
        };
        let uncapped = FlightRequest {
            cap: 0,
            ..request(FlyPolicy::Straight)
        };
        let guarded = FlightRequest {
            guard: Some(GuardMode::Zero),
            ..request(FlyPolicy::Random)
        };
        let faulty = FlightRequest {
            faults: vec!["flip:count=1".parse().unwrap()],
            ..request(FlyPolicy::Straight)
        };
        let coded = FlightRequest {
            code: Some(Protection::Tmr),
            ..request(FlyPolicy::Random)
        };
        let both = FlightRequest {
            guard: Some(GuardMode::Zero),
            code: Some(Protection::Secded),
            ..request(FlyPolicy::Random)
        };
        let counted = FlightRequest {
            faults: vec!["flip:count=1".parse().unwrap()],
            code: Some(Protection::Secded),
            ..request(FlyPolicy::Random)
        };
        for (bad, why) in [
            (none, "--episodes"),
            (uncapped, "--cap"),
            (guarded, "no network to guard"),
            (faulty, "no memory"),
            (coded, "no memory to protect"),
            (both, "one safeguard at a time"),
            (counted, "an exact count"),
        ] {
            match fly_flights(bad) {
                Err(Error::Usage(message)) => assert!(message.contains(why), "{message}"),
                other => panic!("{why}: {other:?}"),
            }
        }
    }
}
