//! Flights of a trained policy under faults, and the range guard's profile of a policy.

use super::observe;
use crate::drone::camera;
use crate::drone::world::VoxelWorld;
use crate::drone::{ACTIONS, Flight, Pose, fly_traced, step};
use crate::error::Result;
use crate::faults::Clock;
use crate::faults::InferenceFaults;
use crate::greedy::{Decision, decide};
use navfi_core::{TrialRng, TrialSeed};
use navfi_nn::Network;
use navfi_nn::c3f2::INPUTS;
use navfi_nn::guard::RangeProfile;
use rand::RngExt;

/// The fault-free value range of every site of `network`: the parameters as stored, and each
/// inference buffer over passes on the frames seen from `poses`.
pub fn profile<N: Network + Clone>(
    network: &N,
    world: &VoxelWorld,
    poses: &[Pose],
) -> RangeProfile {
    let mut observation = vec![0.0; INPUTS];
    let frames = poses.iter().map(|pose| {
        observe(&camera::render(world, pose), &mut observation);
        observation.clone()
    });
    RangeProfile::of_passes(network, frames)
}

/// Poses for a profile: `count` steps of a seeded random flight from each spawn (restarting
/// at the spawn after a collision), so the profile sees the views a policy meets.
pub fn profile_poses(
    world: &VoxelWorld,
    spawns: &[Pose],
    count: usize,
    seed: TrialSeed,
) -> Vec<Pose> {
    let mut rng = seed.stream("profile");
    let mut poses = Vec::new();
    for &spawn in spawns {
        let mut pose = spawn;
        for _ in 0..count {
            poses.push(pose);
            let moved = step(world, &pose, rng.random_range(0..ACTIONS), &mut rng);
            pose = if moved.collided { spawn } else { moved.pose };
        }
    }
    poses
}

/// One evaluation flight of `network` from `spawn` (stopping only on a collision, or at
/// `cap` steps) under `faults` (see [`crate::faults::inference`]): a fresh copy of the network takes
/// the episode's static faults, every step its step faults, every pass its dynamic ones.
/// `noise` is the action noise's stream.
pub fn fly_under_faults<N: Network + Clone>(
    world: &VoxelWorld,
    network: &N,
    spawn: Pose,
    cap: u32,
    faults: &mut InferenceFaults,
    episode: u64,
    noise: &mut TrialRng,
) -> Result<Flight> {
    fly_under_faults_traced(
        world, network, spawn, cap, faults, episode, noise, None, None,
    )
}

/// [`fly_under_faults`], also pushing the flight's poses onto `path` (see
/// [`crate::drone::fly_traced`]) and every step's decision (its action and margin: what a
/// golden-run comparison reads) onto `decisions`, each if given.
#[allow(clippy::too_many_arguments)]
pub fn fly_under_faults_traced<N: Network + Clone>(
    world: &VoxelWorld,
    network: &N,
    spawn: Pose,
    cap: u32,
    faults: &mut InferenceFaults,
    episode: u64,
    noise: &mut TrialRng,
    path: Option<&mut Vec<Pose>>,
    mut decisions: Option<&mut Vec<Decision>>,
) -> Result<Flight> {
    let mut copy = network.clone();
    faults.start_episode(&mut copy.sites_mut(), episode)?;
    let mut observation = vec![0.0; INPUTS];
    let mut step = 0u64;
    let mut failure = Ok(());
    let flight = fly_traced(world, spawn, cap, false, noise, path, |frame| {
        let clock = Clock { episode, step };
        step += 1;
        if faults.has_step_faults()
            && let Err(error) = faults.before_step(&mut copy.sites_mut(), clock)
        {
            failure = Err(error);
        }
        observe(frame, &mut observation);
        let decision = decide(copy.forward(&observation, &mut |b| faults.on_write(b, clock)));
        if let Err(error) = faults.take_failure() {
            failure = Err(error);
        }
        if let Some(decisions) = decisions.as_deref_mut() {
            decisions.push(decision);
        }
        decision.action
    });
    failure.map(|()| flight)
}
