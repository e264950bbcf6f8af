//! `Policy`: a user's own ONNX network as a faulted policy a Python loop drives step by step.

use crate::faults::{FaultList, FaultSpec, check_reached, fault_stream};
use crate::format::Format;
use crate::value_error;
use navfi_nn::onnx::imported::ImportedModel;
use navfi_nn::{Formats, OnnxNetwork};
use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;

/// An imported ONNX policy whose weights and inference buffers are fault sites.
#[pyclass(module = "navfi._navfi")]
pub struct Policy {
    network: OnnxNetwork,
    /// The injections since the last undo, in order.
    injected: Vec<navfi_core::FaultList>,
}

impl Policy {
    /// The outputs of one pass of `x` (checked against the input's size).
    fn pass(&mut self, py: Python<'_>, x: &[f32]) -> PyResult<Vec<f32>> {
        if x.len() != self.network.inputs() {
            return Err(value_error(format!(
                "observation of {} values; the policy's input {:?} takes {}",
                x.len(),
                self.network.input_shape(),
                self.network.inputs()
            )));
        }
        let network = &mut self.network;
        Ok(py.detach(|| network.forward(x, &mut |_| {}).to_vec()))
    }
}

#[pymethods]
impl Policy {
    /// Loads the ONNX model at `path` with its buffers in the given formats, or a policy file
    /// of an imported model (`navfi import`) in its own formats.
    #[staticmethod]
    fn load(
        py: Python<'_>,
        path: &str,
        weight_format: &Format,
        activation_format: &Format,
    ) -> PyResult<Self> {
        let bytes =
            std::fs::read(path).map_err(|e| value_error(format!("{path}: cannot read it: {e}")))?;
        let formats = Formats {
            weights: weight_format.format,
            activations: activation_format.format,
        };
        let network = py
            .detach(|| ImportedModel::read(&bytes, formats))
            .map_err(|e| value_error(format!("{path}: {e}")))?
            .network;
        Ok(Self {
            network,
            injected: Vec::new(),
        })
    }

    /// The input's shape (a named batch dimension is 1).
    #[getter]
    fn input_shape(&self) -> Vec<usize> {
        self.network.input_shape().to_vec()
    }

    /// Every site: (name, "parameter" or "inference", shape, format, words).
    fn sites(&self) -> Vec<(String, &'static str, Vec<usize>, String, usize)> {
        let parameters = self.network.parameters().len();
        self.network
            .site_shapes()
            .into_iter()
            .enumerate()
            .map(|(k, (b, shape))| {
                let kind = if k < parameters {
                    "parameter"
                } else {
                    "inference"
                };
                (
                    b.name().to_string(),
                    kind,
                    shape,
                    b.format().to_string(),
                    b.len(),
                )
            })
            .collect()
    }

    /// One pass of `observation` (flat, the input's values in row-major order) through the
    /// sites: the output values (Q-values, logits, ...).
    fn q_values<'py>(
        &mut self,
        py: Python<'py>,
        observation: PyReadonlyArray1<'py, f32>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let x = observation.as_slice().map_err(value_error)?;
        Ok(self.pass(py, x)?.into_pyarray(py))
    }

    /// The greedy action of `observation`: the largest output, ties to the lowest index, NaN
    /// never chosen (navfi's agents' rule).
    fn act(&mut self, py: Python<'_>, observation: PyReadonlyArray1<'_, f32>) -> PyResult<usize> {
        let x = observation.as_slice().map_err(value_error)?;
        Ok(navfi_rl::greedy::greedy_lowest_ties(&self.pass(py, x)?))
    }

    /// Injects `spec` into the sites its pattern matches, from seed `seed`: parameters keep
    /// memory faults until `undo`; stuck bits stay forced on every pass's writes.
    fn inject(&mut self, spec: &FaultSpec, seed: u64) -> PyResult<FaultList> {
        let names: Vec<String> = self
            .network
            .sites()
            .iter()
            .map(|b| b.name().to_string())
            .collect();
        check_reached(
            &spec.spec,
            &names.iter().map(String::as_str).collect::<Vec<_>>(),
        )?;
        let formats = self
            .network
            .sites()
            .iter()
            .map(|b| (b.name().to_string(), b.format()))
            .collect();
        let mut list = navfi_core::FaultList::new();
        spec.spec
            .inject(self.network.sites_mut(), &mut fault_stream(seed), &mut list)
            .map_err(|e| value_error(format!("fault `{}`: {e}", spec.spec)))?;
        self.injected.push(list.clone());
        Ok(FaultList::new(list, formats))
    }

    /// Ends every fault: stuck bits and one-read faults cleared, then every stored word a
    /// memory or permanent fault changed given its word from before (last first), so the
    /// policy is fault-free again.
    fn undo(&mut self) -> PyResult<()> {
        let mut sites = self.network.sites_mut();
        for site in sites.iter_mut() {
            site.clear_stuck();
            site.clear_read_faults();
        }
        for list in self.injected.drain(..).rev() {
            for fault in list.faults.iter().rev() {
                if fault.persistence == navfi_core::Persistence::OneRead {
                    continue;
                }
                let name = list.site_name(fault);
                let site = sites
                    .iter_mut()
                    .find(|b| b.name() == name)
                    .ok_or_else(|| value_error(format!("no site {name}")))?;
                site.set_word(fault.index as usize, fault.before);
            }
        }
        Ok(())
    }
}
