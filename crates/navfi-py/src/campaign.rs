//! Campaigns from Python: plan, run into a store (the same store and records as `navfi
//! run`), read a store's trials and point summaries, write its report.

use crate::{lab_error, value_error};
use navfi_lab::{Campaign, Progress, RunOptions};
use pyo3::prelude::*;
use std::path::PathBuf;
use std::time::Instant;

/// Loads the campaign at `path`, with `repetitions` instead of the file's when given.
pub(crate) fn load(path: &str, repetitions: Option<u64>) -> PyResult<Campaign> {
    let campaign = Campaign::load(std::path::Path::new(path)).map_err(lab_error)?;
    match repetitions {
        Some(repetitions) => campaign.with_repetitions(repetitions).map_err(lab_error),
        None => Ok(campaign),
    }
}

/// The campaign's points, trials and estimated run time (timed on a few trials spread over
/// its points, as `navfi plan`), as a JSON object.
#[pyfunction]
#[pyo3(signature = (path, threads = None, repetitions = None))]
pub fn plan(
    py: Python<'_>,
    path: &str,
    threads: Option<usize>,
    repetitions: Option<u64>,
) -> PyResult<String> {
    let campaign = load(path, repetitions)?;
    let threads = threads.unwrap_or_else(|| RunOptions::default().threads);
    navfi_lab::runner::check_threads(threads).map_err(lab_error)?;
    let trials = campaign.max_trials();
    let mut plan = serde_json::json!({
        "name": campaign.name,
        "digest": campaign.digest(),
        "seed": campaign.seed,
        "points": campaign.points.iter().map(|p| p.key.clone()).collect::<Vec<_>>(),
        "repetitions": campaign.repetitions.per_point(),
        "trials": trials,
        "threads": threads,
    });
    let fields = plan.as_object_mut().expect("an object");
    if is_gymnasium(&campaign) {
        // Its trials step Python's environment: this module does not time them.
        fields.insert("estimated_seconds".into(), serde_json::Value::Null);
        fields.insert(
            "run_with".into(),
            format!("python -m navfi run {path}").into(),
        );
    } else {
        let timing = py
            .detach(|| navfi_lab::plan::time_trials(&campaign, 4))
            .map_err(lab_error)?;
        fields.insert("seconds_per_trial".into(), timing.seconds_per_trial.into());
        fields.insert("setup_seconds".into(), timing.setup_seconds.into());
        fields.insert("timed_trials".into(), timing.timed.into());
        fields.insert(
            "estimated_seconds".into(),
            timing.seconds_for(trials, threads).into(),
        );
    }
    Ok(plan.to_string())
}

/// Whether `campaign` steps a Gymnasium environment (from Python's driver, not from here).
fn is_gymnasium(campaign: &Campaign) -> bool {
    matches!(campaign.system, navfi_lab::campaign::System::Gymnasium(_))
}

/// Progress lines on stderr, at most one every 2 s.
struct Lines {
    name: String,
    total: u64,
    done: u64,
    last: Instant,
}

impl Lines {
    /// Lines for the campaign `name`.
    fn new(name: &str) -> Self {
        Self {
            name: name.to_string(),
            total: 0,
            done: 0,
            last: Instant::now(),
        }
    }
}

impl Progress for Lines {
    fn start(&mut self, total: u64, done: u64) {
        (self.total, self.done) = (total, done);
        eprintln!("{}: {done} of {total} trials in the store", self.name);
    }

    fn advance(&mut self, count: u64) {
        self.done += count;
        if self.last.elapsed().as_secs_f64() >= 2.0 {
            self.last = Instant::now();
            eprintln!("{}: {} of {} trials", self.name, self.done, self.total);
        }
    }

    fn finish(&mut self) {
        eprintln!(
            "{}: {} of {} trials, done",
            self.name, self.done, self.total
        );
    }
}

/// Runs (or resumes) the campaign at `path` into `store` with the GIL released; returns
/// (trials run, trials already there, seconds, stopped early).
#[pyfunction]
#[pyo3(signature = (path, store, threads = None, progress = true, repetitions = None))]
pub fn run(
    py: Python<'_>,
    path: &str,
    store: &str,
    threads: Option<usize>,
    progress: bool,
    repetitions: Option<u64>,
) -> PyResult<(u64, u64, f64, bool)> {
    let campaign = load(path, repetitions)?;
    if is_gymnasium(&campaign) {
        return Err(value_error(format!(
            "{path} steps a Gymnasium environment from Python: run it with `python -m navfi run {path}` (or navfi.gym_campaign.run)"
        )));
    }
    let options = RunOptions {
        threads: threads.unwrap_or_else(|| RunOptions::default().threads),
        ..RunOptions::default()
    };
    navfi_lab::runner::check_threads(options.threads).map_err(lab_error)?;
    let store_path = PathBuf::from(store);
    if std::fs::canonicalize(&store_path).ok() == std::fs::canonicalize(path).ok()
        && store_path.exists()
    {
        return Err(value_error(format!(
            "store {store} is the campaign file: give another store"
        )));
    }
    run_into_store(py, &campaign, &store_path, &options, progress, None)
}

/// Runs `campaign` into the store at `store_path` with the GIL released (episodes stepped by
/// `stepper` for a Gymnasium campaign), progress lines on stderr when asked; returns (trials
/// run, trials already there, seconds, stopped early).
pub(crate) fn run_into_store(
    py: Python<'_>,
    campaign: &Campaign,
    store_path: &std::path::Path,
    options: &RunOptions,
    progress: bool,
    stepper: Option<std::sync::Arc<dyn navfi_lab::experiment::EpisodeStepper>>,
) -> PyResult<(u64, u64, f64, bool)> {
    let summary = py
        .detach(|| {
            let mut opened = navfi_lab::Store::open(store_path, campaign, false)?;
            let mut lines = Lines::new(&campaign.name);
            let mut silent = navfi_lab::Silent;
            let progress: &mut dyn Progress = if progress { &mut lines } else { &mut silent };
            navfi_lab::run_stepped(campaign, &mut opened, options, progress, stepper)
        })
        .map_err(lab_error)?;
    Ok((
        summary.ran,
        summary.skipped,
        summary.seconds,
        summary.stopped,
    ))
}

/// Writes the report of the store at `store` into `directory`; returns its index.html.
#[pyfunction]
pub fn report(py: Python<'_>, store: &str, directory: &str) -> PyResult<String> {
    let files = py
        .detach(|| {
            let store = navfi_lab::Store::open_read_only(std::path::Path::new(store))?;
            navfi_lab::report::write_report(&store, std::path::Path::new(directory))
        })
        .map_err(lab_error)?;
    Ok(files.index.display().to_string())
}

/// A store, opened to read.
#[pyclass(module = "navfi._navfi", unsendable)]
pub struct Store {
    store: navfi_lab::Store,
}

#[pymethods]
impl Store {
    #[new]
    fn new(path: &str) -> PyResult<Self> {
        navfi_lab::Store::open_read_only(std::path::Path::new(path))
            .map(|store| Self { store })
            .map_err(lab_error)
    }

    /// Every trial record as JSON (a list of objects, as `navfi export --json`).
    fn trials_json(&self) -> PyResult<String> {
        let records = self.store.records().map_err(lab_error)?;
        serde_json::to_string(&records).map_err(value_error)
    }

    /// Every point's summary (estimates with 95% intervals) as JSON.
    fn points_json(&self) -> PyResult<String> {
        let summaries = self.store.summaries().map_err(lab_error)?;
        serde_json::to_string(&summaries).map_err(value_error)
    }

    /// The campaign the store was made from, as JSON.
    fn campaign_json(&self) -> PyResult<String> {
        self.store.meta("campaign").map_err(lab_error)
    }

    fn __len__(&self) -> PyResult<usize> {
        self.store.count().map(|n| n as usize).map_err(lab_error)
    }
}
