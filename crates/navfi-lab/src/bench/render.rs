//! Camera frames a second, from poses along random flights on both drone maps.

use crate::error::Result;
use crate::runner::thread_pool;
use navfi_core::TrialSeed;
use navfi_rl::drone::maps::DroneMap;
use navfi_rl::drone::{ACTIONS, camera, step};
use rand::RngExt;
use rayon::prelude::*;
use serde::Serialize;
use std::time::Instant;

/// What `navfi bench render` measured.
#[derive(Debug, Clone, Serialize)]
pub struct RenderReport {
    /// Frames rendered in all.
    pub frames: f64,
    /// Worker threads.
    pub threads: usize,
    /// Wall seconds.
    pub seconds: f64,
    /// Frames a second over all threads.
    pub frames_per_second: f64,
    /// Milliseconds a frame on one thread.
    pub ms_per_frame_per_thread: f64,
    /// Image side, pixels.
    pub image: [usize; 2],
    /// Sum of the centre pixel's depth over every frame (the same whatever the speed).
    pub centre_depth_sum: f64,
}

/// Renders `frames` frames (at least 1) on each of `threads` threads. The poses come from
/// random flights (restarting at the next spawn after a collision), so frames look where a
/// policy in training looks; worlds are built before the clock starts.
pub fn bench_render(frames: u64, threads: usize) -> Result<RenderReport> {
    let maps = [DroneMap::named("long"), DroneMap::named("vanleer")].map(|m| m.expect("shipped"));
    let worlds: Vec<_> = maps.iter().map(|m| m.world()).collect();
    let per_thread = frames.max(1) as usize;
    let mut poses = Vec::new();
    let mut rng = TrialSeed::derive(0, "bench/render", 0).stream("poses");
    for (map, world) in maps.iter().zip(&worlds) {
        let mut spawn = 0;
        let mut pose = map.spawns[0];
        for _ in 0..per_thread {
            poses.push((world, pose));
            let next = step(world, &pose, rng.random_range(0..ACTIONS), &mut rng);
            pose = if next.collided {
                spawn = (spawn + 1) % map.spawns.len();
                map.spawns[spawn]
            } else {
                next.pose
            };
        }
    }
    let pool = thread_pool(threads)?;
    let threads = pool.current_num_threads();
    let start = Instant::now();
    let checksum: f64 = pool.install(|| {
        (0..threads)
            .into_par_iter()
            .map(|t| {
                (0..per_thread)
                    .map(|i| {
                        let (world, pose) = poses[(t * 7919 + i) % poses.len()];
                        let frame = camera::render(world, &pose);
                        frame.depth[frame.depth.len() / 2] as f64
                    })
                    .sum::<f64>()
            })
            .sum()
    });
    let seconds = start.elapsed().as_secs_f64();
    let frames = (threads * per_thread) as f64;
    Ok(RenderReport {
        frames,
        threads,
        seconds,
        frames_per_second: frames / seconds,
        ms_per_frame_per_thread: seconds * 1000.0 * threads as f64 / frames,
        image: [camera::SIDE, camera::SIDE],
        centre_depth_sum: checksum,
    })
}
