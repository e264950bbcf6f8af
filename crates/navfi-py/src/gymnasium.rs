//! Gymnasium campaigns from Python (`python -m navfi run FILE`): the campaign's settings for
//! the driver, a trial the driver steps ([`GymTrial`]), and a run into a store whose every
//! trial calls the driver's `step_trial(trial)` (navfi_lab's runner, one thread: a worker is
//! a process, each a run of its own sharing the store's claims).

use crate::value_error;
use navfi_lab::experiment::{EpisodeStepper, GymnasiumTrial};
use navfi_lab::{Campaign, RunOptions, Shard};
use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

/// Loads the Gymnasium campaign at `path`, with `repetitions` instead of the file's when
/// given; another system is a ValueError saying to use `navfi run`.
fn load(path: &str, repetitions: Option<u64>) -> PyResult<Campaign> {
    let campaign = crate::campaign::load(path, repetitions)?;
    if !matches!(campaign.system, navfi_lab::campaign::System::Gymnasium(_)) {
        return Err(value_error(format!(
            "{path} is a {} campaign, not a Gymnasium one: run it with `navfi run {path}`",
            campaign.system.env_name()
        )));
    }
    Ok(campaign)
}

/// The Gymnasium campaign at `path` as JSON for the driver: its name, digest, points,
/// repetitions, the system's settings, and the model's input shape and outputs.
#[pyfunction]
#[pyo3(signature = (path, repetitions = None))]
pub fn gymnasium_campaign(path: &str, repetitions: Option<u64>) -> PyResult<String> {
    let campaign = load(path, repetitions)?;
    let navfi_lab::campaign::System::Gymnasium(gym) = &campaign.system else {
        unreachable!("load checked it")
    };
    let described = serde_json::json!({
        "name": campaign.name,
        "digest": campaign.digest(),
        "seed": campaign.seed,
        "points": campaign.points.iter().map(|p| p.key.clone()).collect::<Vec<_>>(),
        "repetitions": campaign.repetitions.per_point(),
        "trials": campaign.max_trials(),
        "settings": gym.settings,
        "input_shape": gym.network.input_shape(),
        "outputs": gym.network.outputs(),
        "storage": gym.settings.storage(),
    });
    Ok(described.to_string())
}

/// One trial's episodes as the driver steps them (see navfi_lab's `GymnasiumTrial`): for
/// each episode `start_episode()` (its reset seed), `act(x)` or `outputs(x)` a step, then
/// `end_episode(...)`.
#[pyclass(module = "navfi._navfi")]
pub struct GymTrial {
    trial: Option<GymnasiumTrial>,
}

impl GymTrial {
    fn inner(&mut self) -> PyResult<&mut GymnasiumTrial> {
        self.trial
            .as_mut()
            .ok_or_else(|| value_error("this trial has ended: it was handed back to navfi"))
    }
}

#[pymethods]
impl GymTrial {
    /// Episodes the trial runs.
    #[getter]
    fn episodes(&mut self) -> PyResult<u32> {
        Ok(self.inner()?.episodes())
    }

    /// Steps an episode may take at most.
    #[getter]
    fn step_cap(&mut self) -> PyResult<u32> {
        Ok(self.inner()?.step_cap())
    }

    /// Opens the next episode: its reset seed.
    fn start_episode(&mut self) -> PyResult<u64> {
        self.inner()?.start_episode().map_err(value_error)
    }

    /// One step's pass of `x` (float32, flat) through the faulty policy: the action under
    /// `argmax` (the largest output, ties to the lowest index, NaN never chosen).
    fn act(&mut self, py: Python<'_>, x: PyReadonlyArray1<'_, f32>) -> PyResult<usize> {
        let input = x.as_slice().map_err(value_error)?;
        let trial = self.inner()?;
        py.detach(|| trial.decide(input).map(|_| ()))
            .map_err(value_error)?;
        trial
            .action()
            .ok_or_else(|| value_error("act: the campaign's action rule is clip: call outputs"))
    }

    /// One step's pass of `x` (float32, flat): the outputs (a Box action before clipping).
    fn outputs<'py>(
        &mut self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, f32>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let input = x.as_slice().map_err(value_error)?;
        let trial = self.inner()?;
        let outputs = py
            .detach(|| trial.decide(input).map(<[f32]>::to_vec))
            .map_err(value_error)?;
        Ok(outputs.into_pyarray(py))
    }

    /// Ends the open episode: its return (sum of rewards), whether the environment
    /// terminated or truncated it, and the numeric info values the campaign reads. Returns
    /// whether it succeeded by the campaign's rule.
    fn end_episode(
        &mut self,
        episode_return: f64,
        terminated: bool,
        truncated: bool,
        info: BTreeMap<String, f64>,
    ) -> PyResult<bool> {
        self.inner()?
            .end_episode(episode_return, terminated, truncated, info)
            .map_err(value_error)
    }
}

/// The driver's `step_trial(trial)`, called for every trial with the GIL held.
struct PythonStepper {
    step_trial: Py<PyAny>,
}

impl EpisodeStepper for PythonStepper {
    fn run(&self, trial: GymnasiumTrial) -> Result<GymnasiumTrial, String> {
        Python::attach(|py| {
            let cell = Py::new(py, GymTrial { trial: Some(trial) }).map_err(|e| e.to_string())?;
            let called = self.step_trial.call1(py, (cell.clone_ref(py),));
            let trial = cell.borrow_mut(py).trial.take();
            if let Err(error) = called {
                let traceback = error
                    .traceback(py)
                    .and_then(|t| t.format().ok())
                    .unwrap_or_default();
                return Err(format!("{traceback}{error}"));
            }
            trial.ok_or_else(|| "the trial was lost".to_string())
        })
    }
}

/// Runs (or resumes) the Gymnasium campaign at `path` into `store`, each trial stepped by
/// `step_trial(trial)`; returns (trials run, trials already there, seconds, stopped early).
#[pyfunction]
#[pyo3(signature = (path, store, step_trial, repetitions = None, shard = None, stop_after = None, progress = true))]
#[allow(clippy::too_many_arguments)]
pub fn run_gymnasium(
    py: Python<'_>,
    path: &str,
    store: &str,
    step_trial: Py<PyAny>,
    repetitions: Option<u64>,
    shard: Option<&str>,
    stop_after: Option<u64>,
    progress: bool,
) -> PyResult<(u64, u64, f64, bool)> {
    let campaign = load(path, repetitions)?;
    let shard = shard
        .map(|text| {
            Shard::parse(text).ok_or_else(|| {
                value_error(format!(
                    "--shard {text}: give K/N with 0 <= K < N (this run takes part K of N, counted from 0)"
                ))
            })
        })
        .transpose()?;
    let options = RunOptions {
        threads: 1,
        shard,
        stop_after,
        ..RunOptions::default()
    };
    let store_path = PathBuf::from(store);
    let stepper: Arc<dyn EpisodeStepper> = Arc::new(PythonStepper { step_trial });
    crate::campaign::run_into_store(
        py,
        &campaign,
        &store_path,
        &options,
        progress,
        Some(stepper),
    )
}
