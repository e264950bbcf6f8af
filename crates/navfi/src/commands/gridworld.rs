//! `navfi gridworld train`: train one agent on a map, evaluate it, report.

use crate::commands::{parse_fault, parse_format};
use crate::exit::input;
use crate::output;
use anyhow::Context;
use navfi_core::{FaultSpec, Format, TrialSeed};
use navfi_rl::gridworld::shipped_map;
use navfi_rl::{
    BitStatistics, FaultSchedule, GridMap, GridWorld, Rounding, TabularSettings, converged_from,
    evaluate, train,
};
use serde_json::json;
use std::path::PathBuf;

/// Arguments of `navfi gridworld`.
#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Subcommand)]
enum Command {
    /// Train one agent on a map (with faults, if given), then evaluate its greedy policy.
    Train(TrainArgs),
}

/// Arguments of `navfi gridworld train`.
#[derive(clap::Args)]
pub struct TrainArgs {
    /// A map file (S source, G goal, H hell, F or . free), or a shipped map: low, middle,
    /// high.
    #[arg(long)]
    map: String,
    /// The agent (tabular Q-learning; the DQN agent comes with the NN engine).
    #[arg(long, default_value = "tabular", value_parser = ["tabular"])]
    agent: String,
    /// Training episodes.
    #[arg(long, default_value_t = 1000)]
    episodes: u32,
    /// Trial seed: every random number of the run derives from it.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Format of the Q-table's words.
    #[arg(long, default_value = "q1.0.7", value_parser = parse_format)]
    format: Format,
    /// Learning rate alpha, in (0, 1].
    #[arg(long, default_value_t = 0.3)]
    learning_rate: f32,
    /// Discount gamma, in [0, 1].
    #[arg(long, default_value_t = 0.9)]
    discount: f32,
    /// How table writes round.
    #[arg(long, default_value = "stochastic", value_parser = ["stochastic", "nearest"])]
    rounding: String,
    /// A fault during training, MODEL[:key=value]... (repeatable), e.g.
    /// flip:ber=0.01:episode=900 or stuck1:ber=0.002.
    #[arg(long = "fault", value_parser = parse_fault)]
    faults: Vec<FaultSpec>,
    /// A fault during evaluation (repeatable): static ones hit the table before each
    /// rollout, step=every ones each step (e.g. flip:ber=0.01:mode=transient-1:step=every).
    #[arg(long = "eval-fault", value_parser = parse_fault)]
    eval_faults: Vec<FaultSpec>,
    /// Evaluation rollouts (each with fresh evaluation faults).
    #[arg(long, default_value_t = 1)]
    rollouts: u32,
    /// Write the training curve (episode, cumulative reward, greedy success) as CSV here.
    #[arg(long)]
    curve: Option<PathBuf>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// Runs `navfi gridworld`.
pub fn run(args: &Args) -> anyhow::Result<()> {
    match &args.command {
        Command::Train(train_args) => train_command(train_args),
    }
}

/// A map from a file, or a shipped map by name.
pub fn load_map(map: &str) -> anyhow::Result<GridMap> {
    let path = std::path::Path::new(map);
    if !path.exists()
        && let Some(shipped) = shipped_map(map)
    {
        return Ok(shipped);
    }
    let text = std::fs::read_to_string(path)
        .map_err(|e| input(format!("--map {map}: cannot read it: {e}")))?;
    GridMap::parse(&text, map).map_err(|e| input(e.to_string()))
}

fn train_command(args: &TrainArgs) -> anyhow::Result<()> {
    let world = GridWorld::new(load_map(&args.map)?);
    let settings = TabularSettings {
        episodes: args.episodes,
        learning_rate: args.learning_rate,
        discount: args.discount,
        format: args.format,
        rounding: if args.rounding == "nearest" {
            Rounding::Nearest
        } else {
            Rounding::Stochastic
        },
        track_greedy: true,
        ..TabularSettings::default()
    };
    settings.validate().map_err(|e| input(e.to_string()))?;
    let seed = TrialSeed::from_value(args.seed);
    let training = FaultSchedule::new(args.faults.clone());
    let run = train(&world, &settings, &training, seed).map_err(|e| input(e.to_string()))?;
    let inference = FaultSchedule::new(args.eval_faults.clone());
    let evaluation = evaluate(
        &world,
        &run.table,
        &settings,
        &inference,
        seed,
        args.rollouts.max(1),
    )
    .map_err(|e| input(e.to_string()))?;
    let first = &evaluation.rollouts[0];
    let first_fault_episode = run
        .injections
        .events
        .first()
        .map(|e| e.clock.episode as usize);
    let converged_at = converged_from(&run.greedy_success, 0);
    let after_fault =
        first_fault_episode.and_then(|k| converged_from(&run.greedy_success, k).map(|e| e - k));
    let bits = BitStatistics::of(run.table.buffer(), 32);
    if let Some(path) = &args.curve {
        let mut csv = String::from("episode,cumulative_reward,greedy_success\n");
        for (episode, (reward, success)) in run
            .episode_rewards
            .iter()
            .zip(&run.greedy_success)
            .enumerate()
        {
            csv.push_str(&format!("{episode},{reward},{}\n", *success as u8));
        }
        output::write_atomically(path, csv.as_bytes())
            .with_context(|| format!("writing --curve {}", path.display()))?;
    }
    let map = world.map();
    let report = json!({
        "success": first.success,
        "steps_to_goal": first.success.then_some(first.steps),
        "outcome": first.outcome,
        "path": first.path,
        "faults_applied": run.injections.applied + evaluation.injections.applied,
        "training": {
            "steps": run.steps,
            "faults_applied": run.injections.applied,
            "injections": run.injections.events.len(),
            "converged_at_episode": converged_at,
            "first_fault_episode": first_fault_episode,
            "episodes_to_converge_after_fault": after_fault,
            "goal_rate_last_100_episodes": goal_rate(&run.episode_rewards),
        },
        "evaluation": {
            "rollouts": evaluation.rollouts.len(),
            "success_rate": evaluation.success_rate(),
            "faults_applied": evaluation.injections.applied,
        },
        "bit_statistics": bits,
        "settings": {
            "map": map.name(),
            "rows": map.rows(),
            "cols": map.cols(),
            "hell_cells": map.hell_count(),
            "shortest_path": map.shortest_path_length(),
            "agent": args.agent,
            "seed": args.seed,
            "episodes": settings.episodes,
            "format": settings.format,
            "rounding": settings.rounding,
            "learning_rate": settings.learning_rate,
            "discount": settings.discount,
            "epsilon": settings.epsilon,
            "train_step_cap": settings.train_cap(&world),
            "eval_step_cap": settings.eval_cap(&world),
            "faults": args.faults,
            "eval_faults": args.eval_faults,
            "navfi_version": env!("CARGO_PKG_VERSION"),
        },
    });
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    println!(
        "Grid World {} ({}x{}, {} hell cells), tabular Q-learning, {} episodes, seed {}",
        map.name(),
        map.rows(),
        map.cols(),
        map.hell_count(),
        settings.episodes,
        args.seed
    );
    println!(
        "  table {} with {} rounding, alpha {}, gamma {}, epsilon {} -> {} over {} episodes",
        settings.format,
        args.rounding,
        settings.learning_rate,
        settings.discount,
        settings.epsilon.start,
        settings.epsilon.end,
        settings.epsilon.decay_episodes
    );
    for spec in &args.faults {
        println!("  training fault: {spec}");
    }
    for spec in &args.eval_faults {
        println!("  evaluation fault: {spec}");
    }
    println!(
        "  faults applied: {} in training, {} in evaluation",
        run.injections.applied, evaluation.injections.applied
    );
    match converged_at {
        Some(episode) => println!("  greedy policy reaches the goal from episode {episode} on"),
        None => println!("  greedy policy does not reach the goal at the end of training"),
    }
    if let (Some(k), Some(n)) = (first_fault_episode, after_fault) {
        println!("  converged again {n} episodes after the fault at episode {k}");
    }
    println!(
        "  stored table: {} zero bits, {} one bits (ratio {:.2})",
        bits.zeros, bits.ones, bits.zero_to_one_ratio
    );
    let verdict = if first.success {
        format!(
            "reached the goal in {} steps (shortest {})",
            first.steps,
            map.shortest_path_length().unwrap_or(0)
        )
    } else {
        format!("failed ({:?} after {} steps)", first.outcome, first.steps)
    };
    println!(
        "  evaluation: {verdict}; success rate {:.3} over {} rollouts",
        evaluation.success_rate(),
        evaluation.rollouts.len()
    );
    print!("{}", draw_path(map, &first.path));
    Ok(())
}

/// Fraction of the last 100 training episodes that reached the goal.
fn goal_rate(rewards: &[f32]) -> f64 {
    let last = &rewards[rewards.len().saturating_sub(100)..];
    last.iter().filter(|&&r| r > 0.0).count() as f64 / last.len().max(1) as f64
}

/// The map with the path marked `*`.
fn draw_path(map: &GridMap, path: &[[usize; 2]]) -> String {
    let mut rows: Vec<Vec<char>> = map.to_text().lines().map(|l| l.chars().collect()).collect();
    for &[row, col] in &path[1..path.len().saturating_sub(1).max(1)] {
        if rows[row][col] == 'F' {
            rows[row][col] = '*';
        }
    }
    rows.iter()
        .map(|r| format!("    {}\n", r.iter().collect::<String>()))
        .collect()
}
