//! Campaigns on a Slurm cluster: one job-array task a shard (`navfi run --shard K/N` into
//! its own store), then a merge job that depends on the array and writes the merged store
//! and its report. This module writes the scripts and the folder's manifest and reads what
//! the shards' stores hold; `navfi slurm` and `navfi status` submit and ask the scheduler.
//!
//! The folder holds `navfi-slurm.json` (the manifest), `array.sh`, `merge.sh`,
//! `shard-K.sqlite` (one store a shard: two tasks never share one), `logs/` and, once merged,
//! `merged.sqlite` and `report/`.

use crate::campaign::{Campaign, Repetitions};
use crate::error::{Error, Result};
use crate::runner::Shard;
use crate::store::Store;
use serde::{Deserialize, Serialize};
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// The manifest's file name in a Slurm folder.
pub const MANIFEST: &str = "navfi-slurm.json";

/// What a Slurm folder was made for: the campaign, its sharding and the navfi that runs it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// The campaign file, absolute.
    pub campaign: PathBuf,
    /// The campaign's name.
    pub campaign_name: String,
    /// The campaign's digest (see [`Campaign::digest`]): the shards' stores must hold it.
    pub campaign_digest: String,
    /// Repetitions a point.
    pub repetitions: u64,
    /// Shards (array tasks).
    pub shards: u64,
    /// Trials of each shard, by shard index.
    pub shard_trials: Vec<u64>,
    /// The array's job name (the merge job's is this with `-merge`): what `squeue --name`
    /// finds this folder's jobs by.
    pub job_name: String,
    /// The navfi executable the jobs run, absolute.
    pub navfi: PathBuf,
    /// The campaign steps a Gymnasium environment: its shards run `python -m navfi run`
    /// (the Python of `$NAVFI_PYTHON`, default `python3`, with navfi installed). Left out
    /// of the manifest when false, so older manifests read as before.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub python: bool,
}

/// What the jobs ask of the scheduler.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct JobSettings {
    /// `--partition`.
    pub partition: Option<String>,
    /// `--account`.
    pub account: Option<String>,
    /// `--time` of each array task, as Slurm writes it (`[D-]HH:MM:SS`).
    pub time: String,
    /// `--cpus-per-task`: also the shard's `--threads`.
    pub cpus_per_task: u32,
    /// `--mem` (e.g. `4G`); the cluster's default when `None`.
    pub mem: Option<String>,
}

impl JobSettings {
    /// Errors unless every value can be written into an `#SBATCH` line as Slurm reads it
    /// (those lines take no quoting, so a value is checked against Slurm's own syntax, never
    /// escaped): `--partition` a comma-separated list of names, `--account` a name (names:
    /// ASCII letters, digits, `_`, `-`, `.`), `--time` as [`check_time`], `--mem` digits
    /// with an optional `K`, `M`, `G` or `T`, `--cpus-per-task` at least 1. The error names
    /// the option, the value and what Slurm takes.
    pub fn check(&self) -> Result<()> {
        if let Some(partition) = &self.partition
            && !partition.split(',').all(is_slurm_name)
        {
            return Err(refused_value(
                "--partition",
                partition,
                "partition names (ASCII letters, digits, _ - .) separated by commas",
            ));
        }
        if let Some(account) = &self.account
            && !is_slurm_name(account)
        {
            return Err(refused_value(
                "--account",
                account,
                "an account name (ASCII letters, digits, _ - .)",
            ));
        }
        check_time(&self.time)?;
        if let Some(mem) = &self.mem {
            let digits = mem.trim_end_matches(['K', 'M', 'G', 'T', 'k', 'm', 'g', 't']);
            let suffix = mem.len() - digits.len();
            if digits.is_empty()
                || digits.len() > 12
                || suffix > 1
                || !digits.bytes().all(|b| b.is_ascii_digit())
            {
                return Err(refused_value(
                    "--mem",
                    mem,
                    "a size in digits with an optional unit K, M, G or T (e.g. 4G, 500M)",
                ));
            }
        }
        if self.cpus_per_task == 0 {
            return Err(Error::Usage("--cpus-per-task 0: must be at least 1".into()));
        }
        Ok(())
    }
}

/// Whether `text` is a Slurm partition or account name as navfi writes it unquoted.
fn is_slurm_name(text: &str) -> bool {
    !text.is_empty()
        && text.len() <= 64
        && text
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'-' | b'.'))
}

/// A value refused for a script: the option, the value as Rust writes it (so a newline or
/// a control character shows) and what is taken instead.
fn refused_value(option: &str, value: &str, takes: &str) -> Error {
    Error::Usage(format!(
        "{option} {value:?}: cannot go into a job script; Slurm takes {takes}"
    ))
}

/// `text` for a `#` comment line of a script: every control character (a newline would end
/// the comment and start a command) written as `?`.
fn comment_text(text: &str) -> String {
    text.chars()
        .map(|c| if c.is_control() { '?' } else { c })
        .collect()
}

/// How far a shard's store is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ShardProgress {
    /// Every trial of the shard is stored.
    Complete,
    /// Some are.
    Partial,
    /// No store yet.
    Missing,
}

/// A shard's store: how many of its trials it holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct ShardState {
    /// The shard index.
    pub shard: u64,
    /// Trials stored.
    pub stored: u64,
    /// Trials the shard has.
    pub expected: u64,
    /// Complete, partial or missing.
    pub progress: ShardProgress,
}

impl Manifest {
    /// The manifest of `campaign` (file `campaign_file`, absolute) in `shards` shards, run by
    /// `navfi`. Errors: a target-margin campaign (its repetitions depend on all results, so
    /// it cannot be sharded), no shards, or more shards than trials.
    pub fn new(
        campaign: &Campaign,
        campaign_file: &Path,
        shards: u64,
        navfi: &Path,
        folder: &Path,
    ) -> Result<Self> {
        let Repetitions::Fixed(repetitions) = campaign.repetitions else {
            return Err(Error::Usage(
                "a target-margin campaign decides its repetitions from all its results, so it cannot be sharded over a cluster; give it fixed repetitions".into(),
            ));
        };
        let trials = campaign.max_trials();
        if shards == 0 || shards > trials {
            return Err(Error::Usage(format!(
                "--shards {shards}: must be 1 to the campaign's {trials} trials"
            )));
        }
        let mut shard_trials = vec![0u64; shards as usize];
        for point in &campaign.points {
            for repetition in 0..repetitions {
                let key = Shard::trial_key(campaign.seeding, point);
                shard_trials[Shard::of(key, repetition, shards) as usize] += 1;
            }
        }
        Ok(Self {
            campaign: campaign_file.to_path_buf(),
            campaign_name: campaign.name.clone(),
            campaign_digest: campaign.digest(),
            repetitions,
            shards,
            shard_trials,
            job_name: job_name(&campaign.name, folder),
            navfi: navfi.to_path_buf(),
            python: matches!(campaign.system, crate::campaign::System::Gymnasium(_)),
        })
    }

    /// Reads the manifest of the Slurm folder `folder` (errors name the file).
    pub fn read(folder: &Path) -> Result<Self> {
        let path = folder.join(MANIFEST);
        let text = std::fs::read_to_string(&path).map_err(|e| {
            Error::Usage(format!(
                "{}: cannot read it ({e}): is {} a folder `navfi slurm` wrote?",
                path.display(),
                folder.display()
            ))
        })?;
        serde_json::from_str(&text).map_err(|e| {
            Error::Usage(format!(
                "{}: not a navfi Slurm manifest: {e}",
                path.display()
            ))
        })
    }

    /// Errors unless `other` (a manifest for the same folder, made now) asks for the same
    /// sharding of the same campaign: changing either would leave stores of two shardings.
    pub fn check_same_sharding(&self, other: &Manifest, folder: &Path) -> Result<()> {
        if (&self.campaign_digest, self.repetitions, self.shards)
            != (&other.campaign_digest, other.repetitions, other.shards)
        {
            return Err(Error::Usage(format!(
                "{} holds campaign `{}` (digest {}) with {} repetitions in {} shards; this asks for `{}` (digest {}) with {} repetitions in {} shards: use another --dir",
                folder.display(),
                self.campaign_name,
                self.campaign_digest,
                self.repetitions,
                self.shards,
                other.campaign_name,
                other.campaign_digest,
                other.repetitions,
                other.shards
            )));
        }
        Ok(())
    }

    /// The store of shard `shard`.
    pub fn shard_store(folder: &Path, shard: u64) -> PathBuf {
        folder.join(format!("shard-{shard}.sqlite"))
    }

    /// The merged store.
    pub fn merged_store(folder: &Path) -> PathBuf {
        folder.join("merged.sqlite")
    }

    /// Every shard's state, read from its store (a store of another campaign is an error).
    pub fn shard_states(&self, folder: &Path) -> Result<Vec<ShardState>> {
        (0..self.shards)
            .map(|shard| {
                let expected = self.shard_trials[shard as usize];
                let path = Self::shard_store(folder, shard);
                if !path.exists() {
                    return Ok(ShardState {
                        shard,
                        stored: 0,
                        expected,
                        progress: ShardProgress::Missing,
                    });
                }
                if crate::store::being_created(&path) {
                    // Its task is making it at this moment.
                    return Ok(ShardState {
                        shard,
                        stored: 0,
                        expected,
                        progress: ShardProgress::Partial,
                    });
                }
                let store = Store::open_read_only(&path)?;
                let digest = store.meta("campaign_digest")?;
                if digest != self.campaign_digest {
                    return Err(Error::Usage(format!(
                        "{}: holds campaign digest {digest}, not this folder's {}",
                        path.display(),
                        self.campaign_digest
                    )));
                }
                let stored = store.count()?;
                Ok(ShardState {
                    shard,
                    stored,
                    expected,
                    progress: if stored >= expected {
                        ShardProgress::Complete
                    } else {
                        ShardProgress::Partial
                    },
                })
            })
            .collect()
    }

    /// The job-array script: one task a shard of `tasks` (the shards to run), each running
    /// (or resuming: a requeued or resubmitted task picks its store up where it stopped) its
    /// shard into its own store.
    ///
    /// Errors: settings [`JobSettings::check`] refuses, a folder [`check_folder`] refuses.
    /// Every other value (the navfi and campaign paths) is quoted as one shell word.
    pub fn array_script(
        &self,
        folder: &Path,
        settings: &JobSettings,
        tasks: &[u64],
    ) -> Result<String> {
        settings.check()?;
        check_folder(folder)?;
        let mut script = self.header(
            &format!(
                "one array task a shard of {} (`navfi run --shard K/{}` into shard-K.sqlite)",
                self.campaign_name, self.shards
            ),
            &self.job_name,
        );
        writeln!(script, "#SBATCH --array={}", task_list(tasks)).ok();
        writeln!(script, "#SBATCH --cpus-per-task={}", settings.cpus_per_task).ok();
        writeln!(script, "#SBATCH --time={}", settings.time).ok();
        // Preempted or failed nodes: the task starts again and resumes its store.
        script.push_str("#SBATCH --requeue\n#SBATCH --open-mode=append\n");
        writeln!(
            script,
            "#SBATCH --output={}/logs/shard-%a.log",
            folder.display()
        )
        .ok();
        push_common(&mut script, settings);
        script.push_str("set -euo pipefail\n");
        script.push_str(
            "shard=\"${SLURM_ARRAY_TASK_ID:?submit this script with sbatch, as a job array}\"\n",
        );
        // A Gymnasium campaign's workers are processes of Python's driver.
        let runner = if self.python {
            "\"${NAVFI_PYTHON:-python3}\" -m navfi".to_string()
        } else {
            shell_quote(&self.navfi.display().to_string())
        };
        writeln!(
            script,
            "exec {runner} run {} --repetitions {} --shard \"$shard/{}\" --store {}\"/shard-$shard.sqlite\" --threads \"${{SLURM_CPUS_PER_TASK:-1}}\" --progress",
            shell_quote(&self.campaign.display().to_string()),
            self.repetitions,
            self.shards,
            shell_quote(&folder.display().to_string()),
        )
        .ok();
        Ok(script)
    }

    /// The merge job's script: every shard's store into `merged.sqlite`, then its report in
    /// `report/`. Submitted to depend on the array (`afterok`), so it runs once every shard
    /// is complete. Errors as [`array_script`](Self::array_script).
    pub fn merge_script(&self, folder: &Path, settings: &JobSettings) -> Result<String> {
        settings.check()?;
        check_folder(folder)?;
        let mut script = self.header(
            &format!(
                "the {} shards of {} into merged.sqlite, then its report",
                self.shards, self.campaign_name
            ),
            &format!("{}-merge", self.job_name),
        );
        script.push_str("#SBATCH --cpus-per-task=1\n#SBATCH --time=01:00:00\n");
        writeln!(
            script,
            "#SBATCH --output={}/logs/merge.log",
            folder.display()
        )
        .ok();
        push_common(&mut script, settings);
        script.push_str("set -euo pipefail\n");
        let navfi = shell_quote(&self.navfi.display().to_string());
        let merged = shell_quote(&Self::merged_store(folder).display().to_string());
        let shards: Vec<String> = (0..self.shards)
            .map(|k| shell_quote(&Self::shard_store(folder, k).display().to_string()))
            .collect();
        writeln!(script, "{navfi} merge {merged} {}", shards.join(" ")).ok();
        writeln!(
            script,
            "{navfi} report {merged} -o {}",
            shell_quote(&folder.join("report").display().to_string())
        )
        .ok();
        Ok(script)
    }

    fn header(&self, what: &str, job_name: &str) -> String {
        format!(
            "#!/bin/bash\n# navfi: {}.\n# Campaign {} (digest {}), {} repetitions a point. Written by `navfi slurm`;\n# run that again to submit what is not complete, `navfi status` to see where it is.\n#SBATCH --job-name={}\n",
            comment_text(what),
            comment_text(&self.campaign.display().to_string()),
            self.campaign_digest,
            self.repetitions,
            comment_text(job_name),
        )
    }
}

/// Errors unless `folder` can be written in `#SBATCH` lines, which take no quoting: no
/// whitespace or other control characters, quotes, backslashes or `%` (Slurm's file-name
/// patterns).
pub fn check_folder(folder: &Path) -> Result<()> {
    let text = folder.display().to_string();
    match text
        .chars()
        .find(|c| c.is_whitespace() || c.is_control() || matches!(c, '\'' | '"' | '\\' | '%'))
    {
        Some(c) => Err(Error::Usage(format!(
            "--dir {text:?}: {c:?} cannot be written in an #SBATCH line; choose a folder without whitespace, control characters, quotes, backslashes or %"
        ))),
        None => Ok(()),
    }
}

/// The `#SBATCH` lines both jobs share.
fn push_common(script: &mut String, settings: &JobSettings) {
    for (flag, value) in [
        ("partition", &settings.partition),
        ("account", &settings.account),
        ("mem", &settings.mem),
    ] {
        if let Some(value) = value {
            writeln!(script, "#SBATCH --{flag}={value}").ok();
        }
    }
}

/// The job name of a campaign's folder: the campaign's name and a digest of the folder's
/// absolute path, so two folders of one campaign are told apart by `squeue --name`.
pub fn job_name(campaign: &str, folder: &Path) -> String {
    let name: String = campaign
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .take(40)
        .collect();
    let digest = navfi_core::seed::fnv1a(&folder.display().to_string());
    format!("navfi-{name}-{:08x}", digest as u32)
}

/// Slurm's `--array` list of `tasks` (sorted, distinct): runs as ranges, e.g. `0-3,5,7-8`.
pub fn task_list(tasks: &[u64]) -> String {
    let mut parts = Vec::new();
    let mut k = 0;
    while k < tasks.len() {
        let start = tasks[k];
        while k + 1 < tasks.len() && tasks[k + 1] == tasks[k] + 1 {
            k += 1;
        }
        parts.push(if tasks[k] == start {
            start.to_string()
        } else {
            format!("{start}-{}", tasks[k])
        });
        k += 1;
    }
    parts.join(",")
}

/// A time limit as Slurm takes it: `[D-]HH:MM:SS`, `MM:SS` or minutes, digits only
/// otherwise; an error names what is wrong.
pub fn check_time(text: &str) -> Result<()> {
    let bad = || {
        Error::Usage(format!(
            "--time {text}: give [D-]HH:MM:SS, MM:SS or minutes (e.g. 02:30:00 or 1-12:00:00)"
        ))
    };
    let (days, clock) = match text.split_once('-') {
        Some((days, clock)) => (Some(days), clock),
        None => (None, text),
    };
    let digits = |s: &str| !s.is_empty() && s.len() <= 6 && s.bytes().all(|b| b.is_ascii_digit());
    if days.is_some_and(|d| !digits(d)) {
        return Err(bad());
    }
    let fields: Vec<&str> = clock.split(':').collect();
    if fields.len() > 3 || !fields.iter().all(|f| digits(f)) {
        return Err(bad());
    }
    if fields.len() > 1
        && fields[1..]
            .iter()
            .any(|f| f.parse::<u32>().unwrap_or(60) >= 60)
    {
        return Err(bad());
    }
    Ok(())
}

/// A time limit for a shard of `seconds` estimated work: twice the estimate (estimates time
/// a few trials; nodes differ) plus 10 minutes for start-up, rounded up to the minute, as
/// `[D-]HH:MM:SS`.
pub fn time_limit(seconds: f64) -> String {
    let minutes = ((2.0 * seconds.max(0.0) + 600.0) / 60.0).ceil() as u64;
    let (days, hours, minutes) = (minutes / 1440, minutes / 60 % 24, minutes % 60);
    if days > 0 {
        format!("{days}-{hours:02}:{minutes:02}:00")
    } else {
        format!("{hours:02}:{minutes:02}:00")
    }
}

/// `text` as one word of a POSIX shell: in single quotes, each `'` written `'\''`.
pub fn shell_quote(text: &str) -> String {
    format!("'{}'", text.replace('\'', r"'\''"))
}

/// One job or array task of `squeue -h -r -o '%i|%K|%T|%j'`: job id, array task (None for
/// a job that is not an array task), state, name.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct QueuedJob {
    /// The job id as squeue prints it (`123_4` for an array task).
    pub id: String,
    /// The array task id, for array tasks.
    pub task: Option<u64>,
    /// Slurm's state (PENDING, RUNNING, ...).
    pub state: String,
    /// The job's name.
    pub name: String,
}

/// The jobs of `squeue -h -r -o '%i|%K|%T|%j'` output; lines of another shape are skipped.
pub fn parse_queue(text: &str) -> Vec<QueuedJob> {
    text.lines()
        .filter_map(|line| {
            let mut fields = line.trim().splitn(4, '|');
            let (id, task, state, name) = (
                fields.next()?,
                fields.next()?,
                fields.next()?,
                fields.next()?,
            );
            Some(QueuedJob {
                id: id.to_string(),
                task: task.parse().ok(),
                state: state.to_string(),
                name: name.to_string(),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn campaign() -> Campaign {
        let text = "[campaign]\nname = \"fig x\"\nseed = 1\nrepetitions = 25\n[system]\nenv = \"gridworld\"\nmap = \"low\"\nepisodes = 50\n[[sweep]]\nmodel = \"flip\"\nber = [0.01, 0.02]\n[[sweep]]\nmodel = \"none\"\n";
        Campaign::parse(text, "c.toml", |p| Err(format!("no {p}"))).unwrap()
    }

    #[test]
    fn the_shards_split_every_trial_once() {
        let c = campaign();
        let m = Manifest::new(
            &c,
            Path::new("/c.toml"),
            4,
            Path::new("/bin/navfi"),
            Path::new("/d"),
        )
        .unwrap();
        assert_eq!(m.shard_trials.iter().sum::<u64>(), 75);
        assert_eq!(m.shard_trials.len(), 4);
        assert!(
            m.shard_trials.iter().all(|&n| n > 5),
            "{:?}",
            m.shard_trials
        );
        assert!(
            Manifest::new(
                &c,
                Path::new("/c.toml"),
                0,
                Path::new("/n"),
                Path::new("/d")
            )
            .is_err()
        );
        assert!(
            Manifest::new(
                &c,
                Path::new("/c.toml"),
                76,
                Path::new("/n"),
                Path::new("/d")
            )
            .is_err()
        );
    }

    #[test]
    fn the_scripts_run_each_shard_into_its_store_and_merge_them_all() {
        let c = campaign();
        let folder = Path::new("/scratch/run");
        let m = Manifest::new(
            &c,
            Path::new("/home/me/it's c.toml"),
            4,
            Path::new("/opt/navfi"),
            folder,
        )
        .unwrap();
        let settings = JobSettings {
            partition: Some("short".into()),
            account: None,
            time: "01:10:00".into(),
            cpus_per_task: 2,
            mem: Some("2G".into()),
        };
        let array = m.array_script(folder, &settings, &[0, 2, 3]).unwrap();
        assert!(array.starts_with("#!/bin/bash\n"));
        for line in [
            "#SBATCH --array=0,2-3\n",
            "#SBATCH --cpus-per-task=2\n",
            "#SBATCH --time=01:10:00\n",
            "#SBATCH --requeue\n",
            "#SBATCH --partition=short\n",
            "#SBATCH --mem=2G\n",
            &format!("#SBATCH --job-name={}\n", m.job_name),
            "exec '/opt/navfi' run '/home/me/it'\\''s c.toml' --repetitions 25 --shard \"$shard/4\" --store '/scratch/run'\"/shard-$shard.sqlite\"",
            "#SBATCH --output=/scratch/run/logs/shard-%a.log\n",
        ] {
            assert!(array.contains(line), "{line} in\n{array}");
        }
        assert!(!array.contains("--account"));
        let merge = m.merge_script(folder, &settings).unwrap();
        assert!(merge.contains(&format!("#SBATCH --job-name={}-merge\n", m.job_name)));
        assert!(merge.contains("'/opt/navfi' merge '/scratch/run/merged.sqlite' '/scratch/run/shard-0.sqlite' '/scratch/run/shard-1.sqlite' '/scratch/run/shard-2.sqlite' '/scratch/run/shard-3.sqlite'\n"), "{merge}");
        assert!(merge.contains(
            "'/opt/navfi' report '/scratch/run/merged.sqlite' -o '/scratch/run/report'\n"
        ));
        assert!(check_folder(folder).is_ok());
        for bad in ["/a b", "/it's", "/100%", "/a\tb"] {
            assert!(check_folder(Path::new(bad)).is_err(), "{bad}");
        }
    }

    /// Job settings a user may give, all of them plain.
    fn plain_settings() -> JobSettings {
        JobSettings {
            partition: Some("short,long.gpu".into()),
            account: Some("proj-42_a".into()),
            time: "1-02:00:00".into(),
            cpus_per_task: 2,
            mem: Some("500M".into()),
        }
    }

    #[test]
    fn a_value_slurm_would_not_take_never_reaches_a_script() {
        let c = campaign();
        let folder = Path::new("/scratch/run");
        let m = Manifest::new(&c, Path::new("/c.toml"), 2, Path::new("/n"), folder).unwrap();
        assert!(m.array_script(folder, &plain_settings(), &[0, 1]).is_ok());
        let hostile = [
            "a\necho INJECTED > f",
            "a;touch f",
            "$(touch f)",
            "a b",
            "`id`",
            "",
            "a\rb",
            "a,,b",
        ];
        for value in hostile {
            let cases = [
                JobSettings {
                    partition: Some(value.into()),
                    ..plain_settings()
                },
                JobSettings {
                    account: Some(value.into()),
                    ..plain_settings()
                },
                JobSettings {
                    mem: Some(value.into()),
                    ..plain_settings()
                },
                JobSettings {
                    time: value.into(),
                    ..plain_settings()
                },
            ];
            for (option, settings) in ["--partition", "--account", "--mem", "--time"]
                .iter()
                .zip(cases)
            {
                let error = m.array_script(folder, &settings, &[0]).unwrap_err();
                assert!(
                    error.to_string().contains(option),
                    "{option} {value:?}: {error}"
                );
                assert!(m.merge_script(folder, &settings).is_err(), "{value:?}");
            }
        }
        for mem in ["4G", "0", "123", "16g", "2T"] {
            let settings = JobSettings {
                mem: Some(mem.into()),
                ..plain_settings()
            };
            assert!(settings.check().is_ok(), "{mem}");
        }
        for mem in ["4GB", "G", "-1", "4G ", "1.5G"] {
            let settings = JobSettings {
                mem: Some(mem.into()),
                ..plain_settings()
            };
            assert!(settings.check().is_err(), "{mem}");
        }
        for folder in ["/a\nb", "/a\u{7}b", "/a$(x)\n"] {
            assert!(
                m.array_script(Path::new(folder), &plain_settings(), &[0])
                    .is_err(),
                "{folder:?}"
            );
        }
    }

    #[test]
    fn hostile_paths_in_a_script_reach_navfi_as_one_word_each_and_run_nothing_else() {
        let dir = tempfile::tempdir().unwrap();
        let folder = dir.path().join("run");
        std::fs::create_dir_all(&folder).unwrap();
        // A stub navfi that writes its arguments, each ended by a NUL, and nothing else.
        let stub_folder = dir
            .path()
            .join("bin $(touch STUB_PWNED) '\"q\"'\necho INJECTED");
        std::fs::create_dir_all(&stub_folder).unwrap();
        let stub = stub_folder.join("navfi");
        let argv = dir.path().join("argv");
        std::fs::write(
            &stub,
            format!(
                "#!/bin/bash\nprintf '%s\\0' \"$@\" >> {}\n",
                shell_quote(&argv.display().to_string())
            ),
        )
        .unwrap();
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&stub, std::fs::Permissions::from_mode(0o755)).unwrap();
        let campaign_file = dir
            .path()
            .join("it's \"a\"\necho INJECTED > f\n$(touch PWNED) `touch PWNED2`.toml");
        let text = "[campaign]\nname = \"x\\necho INJECTED > f\"\nseed = 1\nrepetitions = 2\n[system]\nenv = \"gridworld\"\nmap = \"low\"\nepisodes = 5\n[[sweep]]\nmodel = \"none\"\n";
        let c = Campaign::parse(text, "c.toml", |p| Err(format!("no {p}"))).unwrap();
        let m = Manifest::new(&c, &campaign_file, 2, &stub, &folder).unwrap();
        let array = m.array_script(&folder, &plain_settings(), &[0, 1]).unwrap();
        let merge = m.merge_script(&folder, &plain_settings()).unwrap();
        for (name, script) in [("array.sh", &array), ("merge.sh", &merge)] {
            // The paths' own newlines and quotes stay inside their quoted words: bash
            // reads the script (-n), and running it calls the stub with the words below.
            let path = dir.path().join(name);
            std::fs::write(&path, script).unwrap();
            let syntax = std::process::Command::new("bash")
                .arg("-n")
                .arg(&path)
                .output()
                .unwrap();
            assert!(syntax.status.success(), "{name}: {syntax:?}");
            let ran = std::process::Command::new("bash")
                .arg(&path)
                .current_dir(dir.path())
                .env("SLURM_ARRAY_TASK_ID", "1")
                .output()
                .unwrap();
            assert!(ran.status.success(), "{name}: {ran:?}");
        }
        let mut left: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        // Only the scripts, the folders made here and the stub's record: no file a hostile
        // word would have made.
        assert_eq!(left.len(), 5, "{left:?}");
        assert!(!dir.path().join("f").exists() && !dir.path().join("PWNED").exists());
        let record = std::fs::read_to_string(&argv).unwrap();
        let words: Vec<&str> = record.split_terminator('\0').collect();
        let (campaign_word, store) = (
            campaign_file.display().to_string(),
            folder.join("shard-1.sqlite").display().to_string(),
        );
        let shards: Vec<String> = (0..2)
            .map(|k| Manifest::shard_store(&folder, k).display().to_string())
            .collect();
        let (merged, report) = (
            Manifest::merged_store(&folder).display().to_string(),
            folder.join("report").display().to_string(),
        );
        let expected = [
            "run",
            &campaign_word,
            "--repetitions",
            "2",
            "--shard",
            "1/2",
            "--store",
            &store,
            "--threads",
            "1",
            "--progress",
            "merge",
            &merged,
            &shards[0],
            &shards[1],
            "report",
            &merged,
            "-o",
            &report,
        ];
        assert_eq!(words, expected);
    }

    #[test]
    fn another_sharding_of_a_folder_is_refused() {
        let c = campaign();
        let d = Path::new("/d");
        let four = Manifest::new(&c, Path::new("/c.toml"), 4, Path::new("/n"), d).unwrap();
        let five = Manifest::new(&c, Path::new("/c.toml"), 5, Path::new("/n"), d).unwrap();
        assert!(four.check_same_sharding(&four.clone(), d).is_ok());
        let error = four.check_same_sharding(&five, d).unwrap_err().to_string();
        assert!(
            error.contains("in 4 shards") && error.contains("in 5 shards"),
            "{error}"
        );
    }

    #[test]
    fn task_lists_times_and_queues_are_written_and_read_as_slurm_does() {
        assert_eq!(task_list(&[0, 1, 2, 3]), "0-3");
        assert_eq!(task_list(&[1, 3, 4, 7]), "1,3-4,7");
        assert_eq!(task_list(&[5]), "5");
        for good in ["30", "10:00", "02:30:00", "1-12:00:00"] {
            assert!(check_time(good).is_ok(), "{good}");
        }
        for bad in ["", "2h", "1:60:00", "1:2:3:4", "-1:00:00", "01:00:0x"] {
            assert!(check_time(bad).is_err(), "{bad}");
        }
        assert_eq!(time_limit(0.0), "00:10:00");
        assert_eq!(time_limit(1800.0), "01:10:00");
        assert_eq!(time_limit(86_400.0), "2-00:10:00");
        let queue = parse_queue("12_3|3|RUNNING|navfi-x\n13|N/A|PENDING|navfi-x-merge\nnoise\n");
        assert_eq!(queue.len(), 2);
        assert_eq!((queue[0].task, queue[1].task), (Some(3), None));
        assert_eq!(queue[1].state, "PENDING");
        assert_eq!(
            job_name("fig x", Path::new("/d")),
            job_name("fig x", Path::new("/d"))
        );
        assert_ne!(
            job_name("fig x", Path::new("/d")),
            job_name("fig x", Path::new("/e"))
        );
        assert!(job_name("fig x", Path::new("/d")).starts_with("navfi-fig_x-"));
    }
}
