//! The `navfi` command line: argument parsing and glue only; the work is in the libraries.

mod commands;
mod exit;
mod npy;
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
    /// The fault grammar of --fault and campaign sweeps, with examples.
    Faults(commands::faults::Args),
    /// The fault sites of an ONNX model or a navfi policy file: names, shapes, formats, words.
    Sites(commands::sites::Args),
    /// Import an ONNX model as a navfi policy file, in chosen formats, with the range
    /// guard's profile taken over given inputs.
    Import(commands::import::Args),
    /// Grid World: train and evaluate an agent under faults.
    Gridworld(commands::gridworld::Args),
    /// Benchmarks of whole trials.
    Bench(commands::bench::Args),
    /// Show a campaign's points, trial count and estimated run time; or size a campaign.
    Plan(commands::campaign::PlanArgs),
    /// Run (or resume) a campaign into a store.
    Run(commands::campaign::RunArgs),
    /// Write a store's raw trials as CSV or JSON.
    Export(commands::campaign::ExportArgs),
    /// Write a store's report: HTML, SVG figures, CSV.
    Report(commands::campaign::ReportArgs),
    /// Run every shipped campaign (the paper's figures) and write one page with them all.
    Reproduce(commands::reproduce::Args),
    /// Merge the stores of a sharded campaign into one.
    Merge(commands::campaign::MergeArgs),
    /// Run a campaign on a Slurm cluster: write (and with --submit, submit) a job array of
    /// shards and a merge job after it; again after a failure, only what is not complete.
    Slurm(commands::slurm::SlurmArgs),
    /// Where a `navfi slurm` folder stands: shards complete, partial, missing, queued.
    Status(commands::slurm::StatusArgs),
    /// The drone: render what the camera sees, draw a map, train and fine-tune the C3F2
    /// policy, fly it (with faults, if given).
    Drone(commands::drone::Args),
}

/// A closed pipe (`navfi sites f | head`) ends navfi quietly, as it ends Unix tools, instead
/// of a panic in `println!` (Rust ignores SIGPIPE by default).
#[cfg(unix)]
#[allow(unsafe_code)]
fn die_on_closed_pipes() {
    // SAFETY: called first thing in main, before any thread exists; SIG_DFL is a valid
    // disposition for SIGPIPE.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

fn main() -> ExitCode {
    #[cfg(unix)]
    die_on_closed_pipes();
    let missing = navfi_core::cpu::missing_features();
    if !missing.is_empty() {
        eprintln!(
            "navfi: {}",
            navfi_core::cpu::missing_features_message(&missing)
        );
        return ExitCode::FAILURE;
    }
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Formats(args) => commands::formats::run(&args),
        Command::Bits(args) => commands::bits::run(&args),
        Command::Faults(args) => commands::faults::run(&args),
        Command::Sites(args) => commands::sites::run(&args),
        Command::Import(args) => commands::import::run(&args),
        Command::Gridworld(args) => commands::gridworld::run(&args),
        Command::Bench(args) => commands::bench::run(&args),
        Command::Plan(args) => commands::campaign::plan(&args),
        Command::Run(args) => commands::campaign::run(&args),
        Command::Export(args) => commands::campaign::export(&args),
        Command::Report(args) => commands::campaign::report_command(&args),
        Command::Reproduce(args) => commands::reproduce::run(&args),
        Command::Merge(args) => commands::campaign::merge(&args),
        Command::Slurm(args) => commands::slurm::slurm(&args),
        Command::Status(args) => commands::slurm::status(&args),
        Command::Drone(args) => commands::drone::run(&args),
    };
    exit::report(result)
}
