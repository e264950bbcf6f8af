//! The native module `navfi._navfi` of the Python package (python/navfi): thin wrappers over
//! the libraries, each error a Python exception carrying navfi's message (never a panic
//! across the boundary: inputs are checked before the libraries see them). Long work
//! (campaign runs, plans, drone steps) releases the GIL.
//!
//! The Python package (python/navfi/__init__.py) takes numpy arrays of any float dtype and
//! shape and hands this module flat float32 arrays; this module never sees Python objects
//! but those.

mod campaign;
mod envs;
mod faults;
mod format;
mod gymnasium;
mod policy;

use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;

/// A library error as Python's ValueError (bad input) or OSError (the machine).
fn value_error(error: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(error.to_string())
}

/// A lab error: ValueError for input errors (a campaign file, a store of another campaign),
/// OSError otherwise.
fn lab_error(error: navfi_lab::Error) -> PyErr {
    if error.is_input_error() {
        PyValueError::new_err(error.to_string())
    } else {
        PyOSError::new_err(error.to_string())
    }
}

#[pymodule]
fn _navfi(module: &Bound<'_, PyModule>) -> PyResult<()> {
    let missing = navfi_core::cpu::missing_features();
    if !missing.is_empty() {
        return Err(pyo3::exceptions::PyImportError::new_err(
            navfi_core::cpu::missing_features_message(&missing),
        ));
    }
    module.add("__version__", env!("CARGO_PKG_VERSION"))?;
    module.add_class::<format::Format>()?;
    module.add_class::<faults::FaultSpec>()?;
    module.add_class::<faults::Buffer>()?;
    module.add_class::<faults::FaultList>()?;
    module.add_function(wrap_pyfunction!(faults::inject_arrays, module)?)?;
    module.add_function(wrap_pyfunction!(faults::inject_buffers, module)?)?;
    module.add_function(wrap_pyfunction!(campaign::plan, module)?)?;
    module.add_function(wrap_pyfunction!(campaign::run, module)?)?;
    module.add_function(wrap_pyfunction!(campaign::report, module)?)?;
    module.add_class::<campaign::Store>()?;
    module.add_function(wrap_pyfunction!(gymnasium::gymnasium_campaign, module)?)?;
    module.add_function(wrap_pyfunction!(gymnasium::run_gymnasium, module)?)?;
    module.add_class::<gymnasium::GymTrial>()?;
    module.add_class::<policy::Policy>()?;
    module.add_function(wrap_pyfunction!(policy::drone_observation, module)?)?;
    module.add_class::<envs::GridWorldCore>()?;
    module.add_class::<envs::DroneCore>()?;
    Ok(())
}
