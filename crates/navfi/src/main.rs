//! The `navfi` command line: argument parsing and glue only; the work is in the libraries.

mod commands;
mod exit;
mod output;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Inject hardware faults into the memory of learning-based navigation systems.
#[derive(Parser)]
#[command(name = "navfi", version, about, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List the built-in number formats with their width, range and resolution.
    Formats(commands::formats::Args),
    /// Show how values are held in a format: word (hex, binary), fields, decoded value.
    Bits(commands::bits::Args),
    /// Grid World: train and evaluate an agent under faults.
    Gridworld(commands::gridworld::Args),
    /// Benchmarks of whole trials.
    Bench(commands::bench::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Formats(args) => commands::formats::run(&args),
        Command::Bits(args) => commands::bits::run(&args),
        Command::Gridworld(args) => commands::gridworld::run(&args),
        Command::Bench(args) => commands::bench::run(&args),
    };
    exit::report(result)
}
