//! `navfi plan`, `navfi run`, `navfi export`, `navfi report`: campaigns from file to report.

use crate::exit::input;
use crate::output;
use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use navfi_lab::stats::leveugle_sample_size;
use navfi_lab::{Campaign, Progress, RunOptions, Shard, Store, report};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Loads a campaign file (see `Campaign::load`), its errors as input errors.
pub fn load_campaign(path: &Path) -> anyhow::Result<Campaign> {
    Campaign::load(path).map_err(lab_error)
}

/// A lab error, as an input error (exit 2) when the user's input is at fault.
pub fn lab_error(error: navfi_lab::Error) -> anyhow::Error {
    if error.is_input_error() {
        input(error.to_string())
    } else {
        anyhow::Error::new(error)
    }
}

/// Arguments of `navfi plan`.
#[derive(clap::Args)]
pub struct PlanArgs {
    /// The campaign file (omit with --margin to size a campaign).
    campaign: Option<PathBuf>,
    /// Print the sample size for this margin of error (e.g. 0.01 for +-1%) instead.
    #[arg(long)]
    margin: Option<f64>,
    /// Confidence level of --margin.
    #[arg(long, default_value_t = 0.95)]
    confidence: f64,
    /// Size of the fault population (default: infinite).
    #[arg(long)]
    population: Option<u64>,
    /// Worker threads the run-time estimate assumes (default: one per core).
    #[arg(long)]
    threads: Option<usize>,
    /// Repetitions per point instead of the file's, as `navfi run --repetitions` would run
    /// them (the estimate for the paper's 1000 of a campaign shipped at fewer, say).
    #[arg(long)]
    repetitions: Option<u64>,
}

/// Runs `navfi plan`.
pub fn plan(args: &PlanArgs) -> anyhow::Result<()> {
    if let Some(margin) = args.margin {
        if !(margin > 0.0 && margin < 0.5) {
            return Err(input(format!("--margin {margin}: must be in (0, 0.5)")));
        }
        if !(args.confidence > 0.0 && args.confidence < 1.0) {
            return Err(input(format!(
                "--confidence {}: must be in (0, 1)",
                args.confidence
            )));
        }
        let n = leveugle_sample_size(margin, args.confidence, args.population);
        let population = args
            .population
            .map_or("infinite".to_string(), |p| p.to_string());
        println!(
            "{n} trials per point for a margin of +-{margin} at {} confidence (worst case p = 0.5, population {population}; Leveugle et al., DATE 2009)",
            args.confidence
        );
        return Ok(());
    }
    let Some(path) = &args.campaign else {
        return Err(input("give a CAMPAIGN file, or --margin E to size one"));
    };
    let mut campaign = load_campaign(path)?;
    if let Some(repetitions) = args.repetitions {
        campaign = campaign.with_repetitions(repetitions).map_err(lab_error)?;
    }
    let threads = args.threads.unwrap_or_else(default_threads);
    navfi_lab::runner::check_threads(threads).map_err(lab_error)?;
    println!(
        "campaign {} ({}), seed {}, digest {}",
        campaign.name,
        path.display(),
        campaign.seed,
        campaign.digest()
    );
    let episodes = match &campaign.system {
        navfi_lab::campaign::System::GridWorld(grid) if grid.agent.learns() => {
            format!("{} training episodes, ", grid.agent.episodes())
        }
        _ => String::new(),
    };
    let system = match &campaign.system {
        // Its storage line names the environment and the policy.
        navfi_lab::campaign::System::Gymnasium(_) => String::new(),
        system => format!(
            "{} map {}, {} agent, ",
            system.env_name(),
            system.map_name(),
            system.agent_name()
        ),
    };
    println!(
        "system: {system}{episodes}{}; faults in {}",
        campaign.system.storage(),
        match campaign.evaluation.stage {
            navfi_lab::Stage::Training => "training",
            navfi_lab::Stage::Inference => "inference",
        }
    );
    println!("{} points:", campaign.points.len());
    for point in &campaign.points {
        println!("  {}", point.key);
    }
    let trials = campaign.max_trials();
    println!("trials: {trials} ({})", campaign.repetitions);
    if let navfi_lab::campaign::System::Gymnasium(gym) = &campaign.system {
        // Its trials step the environment from Python: this binary cannot time them.
        println!(
            "run time: not estimated here (each trial runs {} of at most {} steps in Python's environment); run it with `python -m navfi run {}`",
            super::counted(gym.settings.episodes as usize, "episode"),
            gym.settings.step_cap,
            path.display()
        );
        return Ok(());
    }
    let timing = navfi_lab::plan::time_trials(&campaign, 4).map_err(|e| input(e.to_string()))?;
    println!(
        "estimated run time: {} on {} ({:.2} ms a trial, timed on {} spread over the points{}{})",
        super::duration_words(timing.seconds_for(trials, threads)),
        super::counted(threads, "thread"),
        timing.seconds_per_trial * 1e3,
        super::counted(timing.timed, "trial"),
        forked_words(timing.forked),
        setup_words(timing.setup_seconds)
    );
    Ok(())
}

/// The plan's words for the timed trials that forked (none: nothing).
fn forked_words(forked: u64) -> String {
    if forked == 0 {
        String::new()
    } else {
        format!(", {forked} of them forked from their repetition's fault-free run")
    }
}

/// The plan's words for a one-time setup (none where it took under a millisecond).
pub(crate) fn setup_words(seconds: f64) -> String {
    if seconds < 1e-3 {
        String::new()
    } else {
        format!(", after {seconds:.2} s of one-time setup: the fault-free policy or policies")
    }
}

fn default_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Arguments of `navfi run`.
#[derive(clap::Args)]
pub struct RunArgs {
    /// The campaign file.
    campaign: PathBuf,
    /// The store (default: the campaign file's name with .sqlite, in the current directory).
    #[arg(long)]
    store: Option<PathBuf>,
    /// Worker threads (default: one per core).
    #[arg(long)]
    threads: Option<usize>,
    /// Delete the store at --store, with all its trials, whatever campaign it holds, and
    /// start this campaign's anew (refused while another run writes it). Without it a run
    /// resumes a store of the same campaign and refuses one of another.
    #[arg(long)]
    delete_store: bool,
    /// Removed: it deleted finished trials without saying so (see --delete-store).
    #[arg(long, hide = true)]
    new_store: bool,
    /// Also write the report into this directory when done.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Run only shard K of N (K from 0), e.g. --shard $SLURM_ARRAY_TASK_ID/8 with one store
    /// per shard; `navfi merge` joins the stores.
    #[arg(long, value_parser = parse_shard)]
    shard: Option<Shard>,
    /// Repetitions per point instead of the file's (a cheap look at a long campaign); the
    /// store records the campaign as run, so a store of the file's count refuses it.
    #[arg(long)]
    repetitions: Option<u64>,
    /// Progress lines on stderr even when it is not a terminal (a line every 10 s: trials,
    /// pace, time left); a terminal always gets one updating line.
    #[arg(long)]
    progress: bool,
    /// Stop after storing this many trials (to test resumption).
    #[arg(long, hide = true)]
    stop_after: Option<u64>,
}

fn parse_shard(text: &str) -> Result<Shard, String> {
    Shard::parse(text).ok_or_else(|| format!("`{text}` is not K/N with 0 <= K < N"))
}

/// The default store of a campaign file.
pub fn default_store(campaign: &Path) -> PathBuf {
    super::named_after(campaign, "campaign", ".sqlite")
}

/// Runs `navfi run`.
pub fn run(args: &RunArgs) -> anyhow::Result<()> {
    let mut campaign = load_campaign(&args.campaign)?;
    if let navfi_lab::campaign::System::Gymnasium(gym) = &campaign.system {
        return Err(lab_error(navfi_lab::Error::NeedsPython {
            file: args.campaign.display().to_string(),
            id: gym.settings.id.clone(),
        }));
    }
    if let Some(repetitions) = args.repetitions {
        campaign = campaign.with_repetitions(repetitions).map_err(lab_error)?;
    }
    let store_path = args
        .store
        .clone()
        .unwrap_or_else(|| default_store(&args.campaign));
    if args.new_store {
        return Err(input(format!(
            "--new-store is gone: it deleted the trials of the store it replaced without saying so; give --delete-store to delete {} and every trial in it, or another --store",
            store_path.display()
        )));
    }
    let read = campaign.input_files(args.campaign.parent());
    let mut inputs: Vec<(&str, &Path)> = vec![("campaign", &args.campaign)];
    inputs.extend(
        read.iter()
            .map(|p| ("file the campaign reads", p.as_path())),
    );
    output::refuse_overwriting_inputs("--store", &store_path, &inputs)?;
    let options = RunOptions {
        threads: args.threads.unwrap_or_else(default_threads),
        stop_after: args.stop_after,
        shard: args.shard,
        ..RunOptions::default()
    };
    run_campaign(
        &campaign,
        &store_path,
        options,
        args.delete_store,
        args.progress,
    )?;
    if let Some(directory) = &args.report {
        write_report(
            &store_path,
            directory,
            Some(&campaign),
            Some(&args.campaign),
        )?;
    }
    Ok(())
}

/// Runs (or resumes) `campaign` into the store at `store_path`, with progress on stderr;
/// `delete_store`: delete an existing store there first (see `Store::open`).
pub fn run_campaign(
    campaign: &Campaign,
    store_path: &Path,
    options: RunOptions,
    delete_store: bool,
    progress_lines: bool,
) -> anyhow::Result<()> {
    // Before the store exists: a run that cannot start leaves no file behind.
    navfi_lab::runner::check_threads(options.threads).map_err(lab_error)?;
    let mut store = Store::open(store_path, campaign, delete_store).map_err(lab_error)?;
    let mut progress = Reporter::new(&campaign.name, progress_lines);
    let summary =
        navfi_lab::run(campaign, &mut store, &options, &mut progress).map_err(lab_error)?;
    eprintln!(
        "{}: {} trials run, {} already in {} ({:.1} s, {:.0} trials/s on {} threads){}{}",
        campaign.name,
        summary.ran,
        summary.skipped,
        store_path.display(),
        summary.seconds,
        summary.ran as f64 / summary.seconds.max(1e-9),
        options.threads,
        if summary.forked > 0 {
            format!(
                "; {} runs forked from their repetition's fault-free run",
                summary.forked
            )
        } else {
            String::new()
        },
        if summary.stopped {
            "; stopped early, run again to resume"
        } else {
            ""
        }
    );
    Ok(())
}

/// Writes the report of a store and says where; given the store's campaign (and its file),
/// a drone report's pictures too (see `navfi_lab::report::write_report_with`). A folder
/// that is or holds the store or the campaign file, under any name, is refused (exit 2).
pub fn write_report(
    store_path: &Path,
    directory: &Path,
    campaign: Option<&Campaign>,
    campaign_file: Option<&Path>,
) -> anyhow::Result<report::ReportFiles> {
    let mut inputs: Vec<(&str, &Path)> = Vec::new();
    let store_files = navfi_lab::files::store_files(store_path);
    inputs.extend(store_files.iter().map(|p| ("store", p.as_path())));
    let read: Vec<PathBuf> = match (campaign, campaign_file) {
        (Some(campaign), Some(file)) => campaign.input_files(file.parent()),
        _ => Vec::new(),
    };
    if let Some(file) = campaign_file {
        inputs.push(("campaign file", file));
    }
    inputs.extend(
        read.iter()
            .map(|p| ("file the campaign reads", p.as_path())),
    );
    output::refuse_folder_holding_inputs("-o", directory, &inputs)?;
    let store = Store::open_read_only(store_path).map_err(lab_error)?;
    let files = report::write_report_with(&store, directory, campaign).map_err(lab_error)?;
    eprintln!(
        "report: {} ({}{})",
        files.index.display(),
        super::counted(files.figures.len(), "figure"),
        match files.pictures.len() {
            0 => String::new(),
            n => format!(", {} of flights", super::counted(n, "picture")),
        }
    );
    Ok(files)
}

/// Progress on stderr: one updating line on a terminal (trials done, the pace and the time
/// left); elsewhere nothing, unless asked for (`--progress`: a line every 10 seconds).
struct Reporter {
    name: String,
    bar: Option<ProgressBar>,
    lines: bool,
    total: u64,
    done: u64,
    ran: u64,
    started: Instant,
    last_line: Instant,
}

impl Reporter {
    fn new(name: &str, lines: bool) -> Self {
        Self {
            name: name.to_string(),
            bar: None,
            lines,
            total: 0,
            done: 0,
            ran: 0,
            started: Instant::now(),
            last_line: Instant::now(),
        }
    }

    fn pace(&self) -> navfi_lab::Pace {
        navfi_lab::Pace {
            ran: self.ran,
            seconds: self.started.elapsed().as_secs_f64(),
            remaining: self.total - self.done,
        }
    }
}

impl Progress for Reporter {
    fn start(&mut self, total: u64, done: u64) {
        (self.total, self.done, self.ran) = (total, done, 0);
        self.started = Instant::now();
        if std::io::stderr().is_terminal() {
            let bar = ProgressBar::new(total);
            bar.set_style(
                ProgressStyle::with_template("{prefix} [{bar:40}] {pos}/{len} trials, {msg}")
                    .expect("a valid template")
                    .progress_chars("=> "),
            );
            bar.set_prefix(self.name.clone());
            bar.set_position(done);
            bar.set_message(self.pace().to_string());
            self.bar = Some(bar);
        } else if self.lines {
            eprintln!("{}: {done}/{total} trials already stored", self.name);
        }
    }

    fn advance(&mut self, count: u64) {
        self.done += count;
        self.ran += count;
        if let Some(bar) = &self.bar {
            bar.inc(count);
            bar.set_message(self.pace().to_string());
        } else if self.lines
            && (self.last_line.elapsed() >= Duration::from_secs(10) || self.done == self.total)
        {
            eprintln!(
                "{}: {}/{} trials, {}",
                self.name,
                self.done,
                self.total,
                self.pace()
            );
            self.last_line = Instant::now();
        }
    }

    fn finish(&mut self) {
        if let Some(bar) = self.bar.take() {
            bar.finish();
        }
    }
}

/// Arguments of `navfi export`.
#[derive(clap::Args)]
pub struct ExportArgs {
    /// The store.
    store: PathBuf,
    /// Write CSV, one row per trial (the default).
    #[arg(long, conflicts_with = "json")]
    csv: bool,
    /// Write JSON (an array of trial records).
    #[arg(long)]
    json: bool,
    /// Write here instead of standard output.
    #[arg(short, long)]
    output: Option<PathBuf>,
}

/// Runs `navfi export`.
pub fn export(args: &ExportArgs) -> anyhow::Result<()> {
    if let Some(path) = &args.output {
        output::check_output_file("-o", path, &[("store", &args.store)])?;
    }
    let store = Store::open_read_only(&args.store).map_err(lab_error)?;
    let records = store.records().map_err(lab_error)?;
    let text = if args.json {
        serde_json::to_string_pretty(&records)? + "\n"
    } else {
        let mut csv = String::from(navfi_lab::record::CSV_HEADER);
        for record in &records {
            csv.push_str(&navfi_lab::record::csv_row(record));
        }
        csv
    };
    match &args.output {
        Some(path) => output::write_atomically(path, text.as_bytes())
            .with_context(|| format!("writing {}", path.display()))?,
        None => output::write_stdout(text.as_bytes())?,
    }
    Ok(())
}

/// Arguments of `navfi report`.
#[derive(clap::Args)]
pub struct ReportArgs {
    /// The store.
    store: PathBuf,
    /// The directory to write (default: the store's name with -report).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// The campaign file the store was run from: a drone report then also pictures one
    /// trial a fault location from above, flown again from its seed with the campaign's
    /// policy (the store keeps metrics, not paths).
    #[arg(long)]
    campaign: Option<PathBuf>,
}

/// Runs `navfi report`.
pub fn report_command(args: &ReportArgs) -> anyhow::Result<()> {
    let directory = args
        .output
        .clone()
        .unwrap_or_else(|| super::named_after(&args.store, "store", "-report"));
    let campaign = args.campaign.as_deref().map(load_campaign).transpose()?;
    write_report(
        &args.store,
        &directory,
        campaign.as_ref(),
        args.campaign.as_deref(),
    )?;
    Ok(())
}

/// Arguments of `navfi merge`.
#[derive(clap::Args)]
pub struct MergeArgs {
    /// The store to write (created if missing).
    output: PathBuf,
    /// The stores to merge: shards of one campaign.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
}

/// Runs `navfi merge`.
pub fn merge(args: &MergeArgs) -> anyhow::Result<()> {
    let inputs: Vec<&Path> = args.inputs.iter().map(PathBuf::as_path).collect();
    let named: Vec<(&str, &Path)> = inputs.iter().map(|&path| ("input store", path)).collect();
    output::check_output_file("output store", &args.output, &named)?;
    let total = Store::merge(&args.output, &inputs).map_err(lab_error)?;
    eprintln!(
        "{}: {total} trials from {} stores",
        args.output.display(),
        inputs.len()
    );
    Ok(())
}
