//! `navfi bench`: throughput of whole trials, as a campaign runs them.

use navfi_core::seed::fnv1a;
use navfi_core::{FaultSpec, TrialSeed};
use navfi_rl::gridworld::shipped_map;
use navfi_rl::{FaultSchedule, GridWorld, TabularSettings, greedy_rollout, train};
use rayon::prelude::*;
use serde_json::json;
use std::time::Instant;

/// Arguments of `navfi bench`.
#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Subcommand)]
enum Command {
    /// Independent 1000-episode tabular training trials on the middle map, each with one
    /// transient fault (BER 1e-2 at an episode that varies by trial), then a greedy rollout.
    Gridworld(GridworldArgs),
    /// Forward passes per second of the drone's C3F2 network (103x103x3 in, 25 out, random
    /// weights in Q(1,4,11), activations in Q(1,7,8)): fault-free, and with a fresh BER 1e-3
    /// flip fault in every weight buffer before each pass (injected, then undone).
    C3f2(C3f2Args),
    /// Rendered camera frames per second (103 x 103 colour and depth, one ray a pixel) from
    /// poses along random flights on both drone maps.
    Render(RenderArgs),
}

/// Arguments of `navfi bench render`.
#[derive(clap::Args)]
pub struct RenderArgs {
    /// Frames per thread.
    #[arg(long, default_value_t = 500)]
    frames: u64,
    /// Worker threads (default: one per core).
    #[arg(long)]
    threads: Option<usize>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// Arguments of `navfi bench c3f2`.
#[derive(clap::Args)]
pub struct C3f2Args {
    /// Images per thread (each a batch-1 pass).
    #[arg(long, default_value_t = 200)]
    passes: u64,
    /// Images per training step (inference runs image by image).
    #[arg(long, default_value_t = 32)]
    batch: u64,
    /// Training steps to time (single thread: batch forward, Huber loss, backward, Adam).
    #[arg(long, default_value_t = 3)]
    train_steps: u64,
    /// Worker threads, each with its own copy of the network (default: one per core).
    #[arg(long)]
    threads: Option<usize>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// Arguments of `navfi bench gridworld`.
#[derive(clap::Args)]
pub struct GridworldArgs {
    /// Number of trials.
    #[arg(long, default_value_t = 2000)]
    trials: u64,
    /// Worker threads (default: one per core).
    #[arg(long)]
    threads: Option<usize>,
    /// Greedy rollouts a side of each round of the range guard's timing (one thread: a
    /// trained table fault-free and under BER 0.5% flips, with and without the guard, in
    /// alternating order; 7 rounds after a warm-up). 0 skips it.
    #[arg(long, default_value_t = 20_000)]
    guard_rollouts: u32,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// Runs `navfi bench`.
pub fn run(args: &Args) -> anyhow::Result<()> {
    match &args.command {
        Command::Gridworld(gridworld) => bench_gridworld(gridworld),
        Command::C3f2(c3f2) => bench_c3f2(c3f2),
        Command::Render(render) => bench_render(render),
    }
}

fn bench_render(args: &RenderArgs) -> anyhow::Result<()> {
    use navfi_rl::drone::{ACTIONS, camera, maps::DroneMap, step};
    use rand::RngExt;
    let threads = args
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    // The poses: random flights (restarting at the next spawn after a collision), so frames
    // look where a policy in training looks. Worlds are built before the clock starts.
    let maps = [DroneMap::named("long"), DroneMap::named("vanleer")].map(|m| m.expect("shipped"));
    let worlds: Vec<_> = maps.iter().map(|m| m.world()).collect();
    let mut poses = Vec::new();
    let mut rng = TrialSeed::derive(0, "bench/render", 0).stream("poses");
    for (map, world) in maps.iter().zip(&worlds) {
        let mut spawn = 0;
        let mut pose = map.spawns[0];
        for _ in 0..args.frames.max(1) {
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
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    let per_thread = args.frames.max(1) as usize;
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
    let side = camera::SIDE;
    let report = json!({
        "frames": frames,
        "threads": threads,
        "seconds": seconds,
        "frames_per_second": frames / seconds,
        "ms_per_frame_per_thread": seconds * 1000.0 * threads as f64 / frames,
        "image": [camera::SIDE, camera::SIDE],
        "centre_depth_sum": checksum,
    });
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "render: {frames} frames of {side}x{side} on {threads} threads in {seconds:.2} s: {:.0} frames/s ({:.2} ms a frame a thread)",
            frames / seconds,
            seconds * 1000.0 * threads as f64 / frames
        );
    }
    Ok(())
}

/// What one bench trial gives: goal reached, rollout steps, training steps.
type Outcome = (bool, u32, u64);

fn bench_gridworld(args: &GridworldArgs) -> anyhow::Result<()> {
    let world = GridWorld::new(shipped_map("middle").expect("shipped"));
    let settings = TabularSettings::default();
    let threads = args
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    let trial = |index: u64| -> anyhow::Result<Outcome> {
        let episode = 100 + (index * 7919) % 900;
        let fault: FaultSpec = format!("flip:ber=0.01:episode={episode}").parse()?;
        let seed = TrialSeed::derive(0, "bench/gridworld", index);
        let run = train(&world, &settings, &FaultSchedule::new(vec![fault]), seed)?;
        let rollout = greedy_rollout(&world, &run.table, settings.eval_cap(&world));
        Ok((rollout.success, rollout.steps, run.steps))
    };
    let start = Instant::now();
    let outcomes: Vec<Outcome> = pool.install(|| {
        (0..args.trials)
            .into_par_iter()
            .map(trial)
            .collect::<anyhow::Result<_>>()
    })?;
    let seconds = start.elapsed().as_secs_f64();
    let steps: u64 = outcomes.iter().map(|o| o.2).sum();
    let successes = outcomes.iter().filter(|o| o.0).count();
    // Independent of threads and order: the outcomes in trial order.
    let digest = outcomes
        .iter()
        .fold(String::new(), |mut text, (ok, steps, train_steps)| {
            text.push_str(&format!("{ok}:{steps}:{train_steps};"));
            text
        });
    // The guard on one trained table: fault-free, and under BER 0.5% flips.
    let guard = if args.guard_rollouts == 0 {
        None
    } else {
        let seed = TrialSeed::derive(0, "bench/guard", 0);
        let table = train(&world, &settings, &FaultSchedule::default(), seed)?.table;
        let flips = FaultSchedule::new(vec!["flip:ber=0.005".parse()?]);
        Some((
            guard_overhead(
                &world,
                &settings,
                &table,
                &FaultSchedule::default(),
                args.guard_rollouts,
            )?,
            guard_overhead(&world, &settings, &table, &flips, args.guard_rollouts)?,
        ))
    };
    let report = json!({
        "benchmark": "gridworld",
        "map": "maps/middle.txt",
        "agent": "tabular",
        "episodes": settings.episodes,
        "fault": "flip:ber=0.01:episode=100+(7919*trial mod 900)",
        "trials": args.trials,
        "threads": threads,
        "seconds": seconds,
        "trials_per_second": args.trials as f64 / seconds,
        "environment_steps_per_second": steps as f64 / seconds,
        "nanoseconds_per_step_per_thread": seconds * 1e9 * threads as f64 / steps.max(1) as f64,
        "success_rate": successes as f64 / args.trials.max(1) as f64,
        "results_digest": format!("{:016x}", fnv1a(&digest)),
        "guard_rollouts": args.guard_rollouts,
        "guard_overhead_fault_free": guard.as_ref().map(|g| g.0.0),
        "guard_overhead_fault_free_rounds": guard.as_ref().map(|g| g.0.1.clone()),
        "guard_overhead_flips": guard.as_ref().map(|g| g.1.0),
        "guard_overhead_flips_rounds": guard.as_ref().map(|g| g.1.1.clone()),
    });
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "gridworld: {} trials on {threads} threads in {seconds:.2} s: {:.0} trials/s, {:.1} M steps/s, success {:.3} (digest {})",
            args.trials,
            args.trials as f64 / seconds,
            steps as f64 / seconds / 1e6,
            successes as f64 / args.trials.max(1) as f64,
            report["results_digest"].as_str().unwrap_or_default(),
        );
        if let Some(((fault_free, _), (flips, _))) = &guard {
            println!(
                "range guard on the table: {:+.2}% time a rollout fault-free, {:+.2}% under BER 0.5% flips (medians of 7 rounds of {} rollouts a side, one thread)",
                fault_free * 100.0,
                flips * 100.0,
                args.guard_rollouts
            );
        }
    }
    Ok(())
}

/// The range guard's cost on tabular inference under `faults`: the median over 7 rounds of
/// (guarded time / unguarded time - 1), each side `rollouts` greedy rollouts of the same
/// trained table under the same faults, the two sides' order alternating by round, after
/// one warm-up round. Returns the median and the rounds.
fn guard_overhead(
    world: &GridWorld,
    settings: &TabularSettings,
    table: &navfi_rl::QTable,
    faults: &FaultSchedule,
    rollouts: u32,
) -> anyhow::Result<(f64, Vec<f64>)> {
    use navfi_nn::guard::{GuardMode, RangeGuard};
    let seed = TrialSeed::derive(0, "bench/guard", 1);
    let profile = table.profile();
    let time = |guarded: bool| -> anyhow::Result<f64> {
        let guard = guarded.then(|| RangeGuard::new(profile.clone(), GuardMode::Zero));
        let start = Instant::now();
        let evaluation =
            navfi_rl::evaluate_guarded(world, table, settings, faults, seed, rollouts, guard)?;
        std::hint::black_box(evaluation.success_rate());
        Ok(start.elapsed().as_secs_f64())
    };
    time(false)?;
    time(true)?;
    let mut rounds = Vec::new();
    for round in 0..7 {
        let (plain, guarded) = if round % 2 == 0 {
            let plain = time(false)?;
            (plain, time(true)?)
        } else {
            let guarded = time(true)?;
            (time(false)?, guarded)
        };
        rounds.push(guarded / plain - 1.0);
    }
    let mut sorted = rounds.clone();
    sorted.sort_by(f64::total_cmp);
    Ok((sorted[3], rounds))
}

fn bench_c3f2(args: &C3f2Args) -> anyhow::Result<()> {
    use navfi_core::{FaultList, Format};
    use navfi_nn::c3f2::{C3f2, INPUTS};
    let threads = args
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let formats = navfi_nn::Formats {
        weights: Format::fixed(1, 4, 11),
        activations: Format::fixed(1, 7, 8),
    };
    let base = C3f2::new(formats, &mut TrialSeed::from_value(1).stream("init"))?;
    let fault: FaultSpec = "flip:ber=0.001:site=*.weights".parse()?;
    let image: Vec<f32> = (0..INPUTS)
        .map(|i| ((i * 31) % 255) as f32 / 255.0)
        .collect();
    let passes = args.passes.max(args.batch);
    // Runs `passes` images on every thread at once; wall seconds and a checksum of outputs.
    let run = |faulty: bool| -> anyhow::Result<(f64, f64)> {
        let start = Instant::now();
        let sums = std::thread::scope(|scope| {
            let workers: Vec<_> = (0..threads)
                .map(|t| {
                    let (mut net, image, fault) = (base.clone(), &image, &fault);
                    scope.spawn(move || -> anyhow::Result<f64> {
                        let mut rng = TrialSeed::derive(1, "bench/c3f2", t as u64).stream("faults");
                        let prepared = fault.prepare(&net.sites())?;
                        let mut list = FaultList::new();
                        let mut sum = 0.0f64;
                        for _ in 0..passes {
                            if faulty {
                                list.clear();
                                prepared.inject(&mut net.sites_mut(), &mut rng, &mut list)?;
                            }
                            sum += net
                                .forward(image, &mut |_| {})
                                .iter()
                                .map(|&v| v as f64)
                                .sum::<f64>();
                            if faulty {
                                list.undo(net.sites_mut())?;
                            }
                        }
                        Ok(sum)
                    })
                })
                .collect();
            workers
                .into_iter()
                .map(|w| w.join().expect("bench threads do not panic"))
                .collect::<anyhow::Result<Vec<f64>>>()
        })?;
        Ok((start.elapsed().as_secs_f64(), sums.iter().sum()))
    };
    let (clean_seconds, _) = run(false)?;
    let (faulty_seconds, _) = run(true)?;
    // The range guard's overhead: fault-free passes with and without it, back to back on one
    // thread, profiled on the bench image itself (so it raises no alarm).
    let (plain_seconds, guarded_seconds) = {
        use navfi_nn::guard::{GuardMode, RangeGuard, RangeProfile};
        let mut net = base.clone();
        let mut profile = RangeProfile::default();
        net.forward(&image, &mut |b| profile.observe(b));
        let mut guard = RangeGuard::new(profile, GuardMode::Zero);
        let time = |net: &mut C3f2, guard: Option<&mut RangeGuard>| {
            let mut guard = guard;
            let start = Instant::now();
            for _ in 0..passes.div_ceil(7) {
                net.forward(&image, &mut |b| {
                    if let Some(g) = guard.as_deref_mut() {
                        g.check(b);
                    }
                });
            }
            start.elapsed().as_secs_f64()
        };
        // Alternate short rounds and keep the median ratio: this machine's speed drifts.
        let mut ratios: Vec<(f64, f64)> = (0..7)
            .map(|_| (time(&mut net, None), time(&mut net, Some(&mut guard))))
            .collect();
        ratios.sort_by(|a, b| (a.1 / a.0).total_cmp(&(b.1 / b.0)));
        ratios[3]
    };
    // Training steps, one thread.
    let train_seconds = {
        use navfi_nn::c3f2::{C3f2Cache, C3f2Gradients, OUTPUTS};
        let mut net = base.clone();
        let batch = args.batch.max(1) as usize;
        let inputs: Vec<f32> = (0..batch)
            .flat_map(|b| image.iter().map(move |v| (v + b as f32 * 0.01) % 1.0))
            .collect();
        let targets = vec![0.5f32; batch * OUTPUTS];
        let (mut cache, mut grads) = (C3f2Cache::default(), C3f2Gradients::default());
        let mut state = net.optimizer(navfi_nn::Optimizer::adam(1e-4));
        let mut rng = TrialSeed::from_value(2).stream("train");
        let mut grad = vec![0.0f32; batch * OUTPUTS];
        let start = Instant::now();
        for _ in 0..args.train_steps.max(1) {
            net.forward_batch(&inputs, batch, &mut cache);
            navfi_nn::loss::huber(cache.output(), &targets, 1.0, &mut grad);
            net.backward(&cache, &grad, &mut grads);
            net.apply(&mut state, &grads, &mut rng);
        }
        start.elapsed().as_secs_f64() / args.train_steps.max(1) as f64
    };
    let images = (passes * threads as u64) as f64;
    let report = json!({
        "benchmark": "c3f2",
        "parameters": base.parameter_count(),
        "weight_format": formats.weights,
        "activation_format": formats.activations,
        "batch": args.batch,
        "threads": threads,
        "passes_per_thread": passes,
        "fault": fault.to_string(),
        "fault_free_per_second": images / clean_seconds,
        "faulty_per_second": images / faulty_seconds,
        "faulty_ratio": clean_seconds / faulty_seconds,
        "gflops": images * 40.6e-3 / clean_seconds,
        "guard_overhead": guarded_seconds / plain_seconds - 1.0,
        "train_steps_per_second": 1.0 / train_seconds,
        "train_step_batch": args.batch,
    });
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "c3f2: {:.0} passes/s fault-free, {:.0} with a BER 1e-3 weight fault each pass ({:.0}%), {:.1} GFLOP/s, {threads} threads; range guard overhead {:+.1}%; {:.2} training steps/s at batch {} (1 thread)",
            images / clean_seconds,
            images / faulty_seconds,
            100.0 * clean_seconds / faulty_seconds,
            images * 40.6e-3 / clean_seconds,
            100.0 * (guarded_seconds / plain_seconds - 1.0),
            1.0 / train_seconds,
            args.batch
        );
    }
    Ok(())
}
