//! The `navfi` command line: argument parsing and glue only; the work is in the libraries.

mod commands;
#[cfg(test)]
mod docs;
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
    #[command(after_help = "Examples:
  navfi sites my-policy.onnx                   # what it holds: its sites, shapes, formats
  navfi import my-policy.onnx -o my-policy.navfi --weight-format q1.4.11 --activation-format q1.7.8
  navfi import my-policy.onnx -o my-policy.navfi --guard-profile inputs.npy   # the range guard's bounds")]
    Import(commands::import::Args),
    /// Grid World: train and evaluate an agent under faults.
    Gridworld(commands::gridworld::Args),
    /// Benchmarks of whole trials.
    Bench(commands::bench::Args),
    /// Show a campaign's points, trial count and estimated run time; or size a campaign.
    #[command(after_help = "Examples:
  navfi plan campaigns/fig4a.toml                      # points, trials, estimated run time
  navfi plan campaigns/fig4c.toml --repetitions 1000   # the estimate at the paper's repetitions
  navfi plan --margin 0.01                             # trials for a +-1% interval at 95%")]
    Plan(commands::campaign::PlanArgs),
    /// Run (or resume) a campaign into a store.
    #[command(after_help = "Examples:
  navfi run campaigns/quickstart.toml --report quickstart-report   # run, then write the report
  navfi run campaigns/fig4c.toml --repetitions 10       # a cheap look; the same store grows later
  navfi run campaigns/fig4a.toml --shard 0/4 --store shard-0.sqlite   # one shard of four
Running again on the same store resumes it: finished trials are kept, the rest run.
Gymnasium campaigns (env = \"gymnasium\") run with: python -m navfi run FILE")]
    Run(commands::campaign::RunArgs),
    /// Write a store's raw trials as CSV or JSON.
    Export(commands::campaign::ExportArgs),
    /// Write a store's report: HTML, SVG figures, CSV.
    #[command(after_help = "Examples:
  navfi report quickstart.sqlite                   # writes quickstart-report/index.html
  navfi report fig12b.sqlite -o fig12b-report --campaign campaigns/fig12b.toml   # with flights")]
    Report(commands::campaign::ReportArgs),
    /// Run every shipped campaign (the paper's figures) and write one page with them all.
    Reproduce(commands::reproduce::Args),
    /// Merge the stores of a sharded campaign into one.
    Merge(commands::campaign::MergeArgs),
    /// Run a campaign on a Slurm cluster: write (and with --submit, submit) a job array of
    /// shards and a merge job after it; again after a failure, only what is not complete.
    #[command(after_help = "Examples:
  navfi slurm campaigns/fig4c.toml --shards 64 --partition short --dir fig4c-slurm   # print the sbatch lines
  navfi slurm campaigns/fig4c.toml --shards 64 --partition short --dir fig4c-slurm --submit
  navfi status fig4c-slurm                         # shards complete, partial, missing, queued")]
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

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    /// The `navfi ...` lines of every command's Examples section, comments cut off.
    fn examples(command: &clap::Command, found: &mut Vec<String>) {
        if let Some(help) = command.get_after_help() {
            for line in help.to_string().lines() {
                let line = line.trim_start();
                if let Some(example) = line.strip_prefix("navfi ") {
                    let example = example.split(" #").next().unwrap_or(example).trim();
                    found.push(example.to_string());
                }
            }
        }
        for sub in command.get_subcommands() {
            examples(sub, found);
        }
    }

    #[test]
    fn every_example_in_the_help_parses() {
        let mut found = Vec::new();
        examples(&Cli::command(), &mut found);
        // run, plan, report, import, slurm, gridworld train, drone fly.
        assert!(found.len() >= 7 * 2, "{found:?}");
        for example in found {
            let words = std::iter::once("navfi").chain(example.split_whitespace());
            if let Err(e) = Cli::try_parse_from(words) {
                panic!("navfi {example}: {e}");
            }
        }
    }
}
