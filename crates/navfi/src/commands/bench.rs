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
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// Runs `navfi bench`.
pub fn run(args: &Args) -> anyhow::Result<()> {
    match &args.command {
        Command::Gridworld(gridworld) => bench_gridworld(gridworld),
    }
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
    }
    Ok(())
}
