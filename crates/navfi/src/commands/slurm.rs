//! `navfi slurm` and `navfi status`: a campaign as a Slurm job array of shards and a merge
//! job (the scripts and state: `navfi_lab::slurm`), submitted with `sbatch`.

use super::campaign::{lab_error, load_campaign};
use crate::exit::input;
use crate::output;
use anyhow::Context;
use navfi_lab::plan::time_trials;
use navfi_lab::slurm::{
    JobSettings, MANIFEST, Manifest, QueuedJob, ShardProgress, ShardState, check_folder,
    parse_queue, time_limit,
};
use std::path::{Path, PathBuf};
use std::process::Command;

/// Arguments of `navfi slurm`.
#[derive(clap::Args)]
pub struct SlurmArgs {
    /// The campaign file.
    campaign: PathBuf,
    /// Array tasks: the campaign's trials split into this many shards, one store each.
    #[arg(long)]
    shards: u64,
    /// The folder of scripts, shard stores, logs, merged store and report (default: the
    /// campaign file's name with -slurm, in the current directory). No whitespace, quotes or %.
    #[arg(long)]
    dir: Option<PathBuf>,
    /// Slurm partition.
    #[arg(long)]
    partition: Option<String>,
    /// Slurm account.
    #[arg(long)]
    account: Option<String>,
    /// Time limit of each shard, [D-]HH:MM:SS (default: twice `navfi plan`'s estimate for the
    /// largest shard, plus 10 minutes; required for a Gymnasium campaign, whose trials this
    /// binary cannot time).
    #[arg(long)]
    time: Option<String>,
    /// CPUs of each shard (its worker threads).
    #[arg(long, default_value_t = 1)]
    cpus_per_task: u32,
    /// Memory of each shard, as Slurm takes it (e.g. 4G; default: the cluster's).
    #[arg(long)]
    mem: Option<String>,
    /// Repetitions per point instead of the file's.
    #[arg(long)]
    repetitions: Option<u64>,
    /// Submit with sbatch: the shards that are not complete, then the merge job after them.
    #[arg(long)]
    submit: bool,
}

/// Arguments of `navfi status`.
#[derive(clap::Args)]
pub struct StatusArgs {
    /// A folder `navfi slurm` wrote.
    dir: PathBuf,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// Runs `navfi slurm`.
pub fn slurm(args: &SlurmArgs) -> anyhow::Result<()> {
    let mut campaign = load_campaign(&args.campaign)?;
    if let Some(repetitions) = args.repetitions {
        campaign = campaign.with_repetitions(repetitions).map_err(lab_error)?;
    }
    campaign.check_size().map_err(lab_error)?;
    // Every value a script will hold, before anything is timed or written.
    JobSettings {
        partition: args.partition.clone(),
        account: args.account.clone(),
        time: args.time.clone().unwrap_or_else(|| "1".into()),
        cpus_per_task: args.cpus_per_task,
        mem: args.mem.clone(),
    }
    .check()
    .map_err(lab_error)?;
    let folder = absolute(
        &args
            .dir
            .clone()
            .unwrap_or_else(|| super::named_after(&args.campaign, "campaign", "-slurm")),
    )?;
    check_folder(&folder).map_err(lab_error)?;
    let navfi = std::env::current_exe().context("finding this navfi executable")?;
    let manifest = Manifest::new(
        &campaign,
        &absolute(&args.campaign)?,
        args.shards,
        &navfi,
        &folder,
    )
    .map_err(lab_error)?;
    if folder.join(MANIFEST).exists() {
        Manifest::read(&folder)
            .and_then(|old| old.check_same_sharding(&manifest, &folder))
            .map_err(lab_error)?;
    }
    let states = manifest.shard_states(&folder).map_err(lab_error)?;
    let to_run: Vec<u64> = states
        .iter()
        .filter(|s| s.progress != ShardProgress::Complete)
        .map(|s| s.shard)
        .collect();
    let time = match &args.time {
        Some(time) => time.clone(),
        // Its trials step Python's environment: this binary cannot time them.
        None if manifest.python => {
            return Err(input(format!(
                "{} steps a Gymnasium environment from Python, whose trials navfi slurm cannot time: give --time (a shard's limit, [D-]HH:MM:SS; `python -m navfi run FILE --repetitions 1` times a few)",
                args.campaign.display()
            )));
        }
        None => {
            let timing = time_trials(&campaign, 4).map_err(|e| input(e.to_string()))?;
            let largest = manifest.shard_trials.iter().copied().max().unwrap_or(0);
            let seconds = timing.seconds_for(largest, args.cpus_per_task as usize);
            eprintln!(
                "estimate: {:.2} ms a trial (timed on {} trials{}), largest shard {largest} trials, {seconds:.0} s on {} CPUs",
                timing.seconds_per_trial * 1e3,
                timing.timed,
                super::campaign::setup_words(timing.setup_seconds),
                args.cpus_per_task
            );
            time_limit(seconds)
        }
    };
    let settings = JobSettings {
        partition: args.partition.clone(),
        account: args.account.clone(),
        time,
        cpus_per_task: args.cpus_per_task,
        mem: args.mem.clone(),
    };
    std::fs::create_dir_all(folder.join("logs"))
        .with_context(|| format!("creating {}", folder.join("logs").display()))?;
    // The folder's own files never replace the campaign file, whatever links lead there.
    for name in [MANIFEST, "array.sh", "merge.sh"] {
        output::check_output_file(
            "--dir",
            &folder.join(name),
            &[("campaign", args.campaign.as_path())],
        )?;
    }
    let write = |name: &str, text: &str| -> anyhow::Result<PathBuf> {
        let path = folder.join(name);
        output::write_atomically(&path, text.as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(path)
    };
    let manifest_json = serde_json::to_string_pretty(&manifest)? + "\n";
    write(MANIFEST, &manifest_json)?;
    let array = (!to_run.is_empty())
        .then(|| {
            write(
                "array.sh",
                &manifest
                    .array_script(&folder, &settings, &to_run)
                    .map_err(lab_error)?,
            )
        })
        .transpose()?;
    let merge = write(
        "merge.sh",
        &manifest
            .merge_script(&folder, &settings)
            .map_err(lab_error)?,
    )?;
    println!(
        "{}: {} trials in {} shards ({} complete, {} to run), {} a shard, scripts in {}",
        campaign.name,
        campaign.max_trials(),
        manifest.shards,
        manifest.shards - to_run.len() as u64,
        to_run.len(),
        settings.time,
        folder.display()
    );
    if !args.submit {
        match &array {
            Some(array) => println!(
                "submit: job=$(sbatch --parsable {}) && sbatch --dependency=afterok:${{job%%;*}} --kill-on-invalid-dep=yes {}",
                array.display(),
                merge.display()
            ),
            None => println!("every shard is complete: sbatch {}", merge.display()),
        }
        return Ok(());
    }
    // A shard still queued or running would be written by two tasks if submitted again.
    let active = queue(&manifest)?;
    if !active.is_empty() {
        let jobs: Vec<String> = active
            .iter()
            .map(|j| format!("{} {}", j.id, j.state))
            .collect();
        return Err(input(format!(
            "jobs of {} are still in the queue ({}): wait for them (navfi status {}) or scancel them, then submit again",
            folder.display(),
            jobs.join(", "),
            folder.display()
        )));
    }
    let mut merge_args = vec!["--parsable".to_string()];
    if let Some(array) = &array {
        let job = sbatch(&["--parsable".to_string(), array.display().to_string()])?;
        println!(
            "submitted shards {}: job {job}",
            navfi_lab::slurm::task_list(&to_run)
        );
        merge_args.push(format!("--dependency=afterok:{job}"));
        // A shard that fails leaves the merge unrunnable: Slurm cancels it rather than
        // keeping it pending; submitting again makes a new one.
        merge_args.push("--kill-on-invalid-dep=yes".to_string());
    }
    merge_args.push(merge.display().to_string());
    let job = sbatch(&merge_args)?;
    println!(
        "submitted the merge: job {job} (writes {} and {})",
        Manifest::merged_store(&folder).display(),
        folder.join("report").display()
    );
    Ok(())
}

/// Runs `navfi status`.
pub fn status(args: &StatusArgs) -> anyhow::Result<()> {
    let folder = absolute(&args.dir)?;
    let manifest = Manifest::read(&folder).map_err(lab_error)?;
    let states = manifest.shard_states(&folder).map_err(lab_error)?;
    // The scheduler's view where there is one; the stores say the rest.
    let jobs = queue(&manifest).ok();
    let merged_path = Manifest::merged_store(&folder);
    let merged = merged_path
        .exists()
        .then(|| navfi_lab::Store::open_read_only(&merged_path).and_then(|s| s.count()))
        .transpose()
        .map_err(lab_error)?;
    let total: u64 = manifest.shard_trials.iter().sum();
    let stored: u64 = states.iter().map(|s| s.stored).sum();
    let done = states
        .iter()
        .filter(|s| s.progress == ShardProgress::Complete)
        .count();
    let task_state = |state: &ShardState| -> Option<&QueuedJob> {
        jobs.as_ref()?
            .iter()
            .find(|j| j.name == manifest.job_name && j.task == Some(state.shard))
    };
    if args.json {
        let shards: Vec<serde_json::Value> = states
            .iter()
            .map(|s| {
                serde_json::json!({
                    "shard": s.shard,
                    "stored": s.stored,
                    "expected": s.expected,
                    "progress": s.progress,
                    "job": task_state(s),
                })
            })
            .collect();
        let report = serde_json::json!({
            "campaign": manifest.campaign_name,
            "campaign_digest": manifest.campaign_digest,
            "shards": shards,
            "shards_complete": done,
            "trials": total,
            "stored": stored,
            "merged": merged,
            "queue": jobs,
        });
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    println!(
        "{} ({}), {} shards in {}",
        manifest.campaign_name,
        manifest.campaign.display(),
        manifest.shards,
        folder.display()
    );
    for state in &states {
        let job = task_state(state)
            .map(|j| format!(", job {} {}", j.id, j.state))
            .unwrap_or_default();
        let progress = match state.progress {
            ShardProgress::Complete => "complete",
            ShardProgress::Partial => "partial",
            ShardProgress::Missing => "missing",
        };
        println!(
            "  shard {}: {progress}, {} of {} trials{job}",
            state.shard, state.stored, state.expected
        );
    }
    println!(
        "shards complete {done} of {}; trials stored {stored} of {total}",
        manifest.shards
    );
    match merged {
        Some(count) => println!("merged: {} ({count} trials)", merged_path.display()),
        None => println!("merged: not yet"),
    }
    match &jobs {
        Some(jobs) => {
            if let Some(merge) = jobs.iter().find(|j| j.name != manifest.job_name) {
                println!("merge job {} {}", merge.id, merge.state);
            }
        }
        None => println!("(squeue is not available here: states from the stores only)"),
    }
    Ok(())
}

/// The folder's jobs in Slurm's queue (array tasks one by one, and the merge job).
fn queue(manifest: &Manifest) -> anyhow::Result<Vec<QueuedJob>> {
    let names = format!("{0},{0}-merge", manifest.job_name);
    let output = Command::new("squeue")
        .args(["-h", "-r", "-o", "%i|%K|%T|%j", "-n", &names])
        .output()
        .context("running squeue (is Slurm installed and on PATH?)")?;
    if !output.status.success() {
        anyhow::bail!(
            "squeue failed: {}",
            String::from_utf8_lossy(&output.stderr).trim()
        );
    }
    Ok(parse_queue(&String::from_utf8_lossy(&output.stdout)))
}

/// Submits with sbatch; returns the job id.
fn sbatch(args: &[String]) -> anyhow::Result<String> {
    let output = Command::new("sbatch")
        .args(args)
        .output()
        .context("running sbatch (is Slurm installed and on PATH?)")?;
    if !output.status.success() {
        anyhow::bail!(
            "sbatch {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&output.stderr).trim()
        );
    }
    // `--parsable` prints `id` or `id;cluster`.
    let text = String::from_utf8_lossy(&output.stdout);
    Ok(text
        .trim()
        .split(';')
        .next()
        .unwrap_or_default()
        .to_string())
}

/// `path` made absolute against the current directory (jobs run elsewhere).
fn absolute(path: &Path) -> anyhow::Result<PathBuf> {
    std::path::absolute(path).with_context(|| format!("resolving {}", path.display()))
}
