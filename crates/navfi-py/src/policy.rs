//! `Policy`: a network navfi can run (a user's ONNX model, a policy file of `navfi import`,
//! or navfi's own C3F2 drone policy file) as a faulted policy a Python loop drives step by
//! step.

use crate::faults::{FaultList, FaultSpec, check_reached, fault_stream};
use crate::format::Format;
use crate::value_error;
use navfi_core::Buffer;
use navfi_nn::c3f2::C3f2;
use navfi_nn::onnx::imported::{self, ImportedModel};
use navfi_nn::policy_file::PolicyFile;
use navfi_nn::{Formats, Network, OnnxNetwork};
use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1, PyReadonlyArray3};
use pyo3::prelude::*;

/// The network a [`Policy`] runs: its sites are the ones campaigns name.
enum PolicyNetwork {
    Onnx(Box<OnnxNetwork>),
    C3f2(Box<C3f2>),
}

impl PolicyNetwork {
    fn network(&mut self) -> &mut (dyn Network + Send) {
        match self {
            Self::Onnx(n) => n.as_mut(),
            Self::C3f2(n) => n.as_mut(),
        }
    }

    fn input_shape(&self) -> Vec<usize> {
        match self {
            Self::Onnx(n) => n.input_shape().to_vec(),
            Self::C3f2(_) => vec![1, 3, navfi_nn::c3f2::INPUT_SIDE, navfi_nn::c3f2::INPUT_SIDE],
        }
    }

    fn site_shapes(&self) -> Vec<(&Buffer, Vec<usize>)> {
        match self {
            Self::Onnx(n) => n.site_shapes(),
            Self::C3f2(n) => n.site_shapes(),
        }
    }

    fn parameter_count(&self) -> usize {
        match self {
            Self::Onnx(n) => n.parameters().len(),
            Self::C3f2(n) => n.parameters().len(),
        }
    }
}

/// A policy whose weights and inference buffers are fault sites.
#[pyclass(module = "navfi._navfi")]
pub struct Policy {
    network: PolicyNetwork,
    /// The injections since the last undo, in order.
    injected: Vec<navfi_core::FaultList>,
}

impl Policy {
    /// The outputs of one pass of `x` (checked against the input's size).
    fn pass(&mut self, py: Python<'_>, x: &[f32]) -> PyResult<Vec<f32>> {
        let shape = self.network.input_shape();
        let inputs: usize = shape.iter().product();
        if x.len() != inputs {
            return Err(value_error(format!(
                "observation of {} values; the policy's input {shape:?} takes {inputs}",
                x.len(),
            )));
        }
        let network = self.network.network();
        Ok(py.detach(|| network.forward(x, &mut |_| {}).to_vec()))
    }
}

/// The drone policy's input (3 x 103 x 103, channel major, standardised per image: what
/// navfi's flights feed C3F2) of a Drone-v0 frame (103 x 103 x 3 uint8, height x width x
/// channel); ValueError for another shape.
#[pyfunction]
pub fn drone_observation<'py>(
    py: Python<'py>,
    frame: PyReadonlyArray3<'py, u8>,
) -> PyResult<Bound<'py, PyArray1<f32>>> {
    let array = frame.as_array();
    let shape = array.shape().to_vec();
    let side = navfi_nn::c3f2::INPUT_SIDE;
    if shape != [side, side, 3] {
        return Err(value_error(format!(
            "a frame of shape {shape:?}: Drone-v0's frames are ({side}, {side}, 3) uint8"
        )));
    }
    // In logical order, so a strided view reads as its array.
    let pixels: Vec<u8> = array.iter().copied().collect();
    let mut out = vec![0.0f32; pixels.len()];
    navfi_rl::drone::agent::observe_image(&pixels, &mut out).map_err(value_error)?;
    Ok(out.into_pyarray(py))
}

#[pymethods]
impl Policy {
    /// Loads the ONNX model at `path` with its buffers in the given formats, or a policy file
    /// navfi wrote in its own formats: an imported model's (`navfi import`) or a C3F2 drone
    /// policy's (`navfi drone train`, `models/drone-long.navfi`).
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
        let c3f2 = bytes.starts_with(b"NAVFI-POLICY")
            && PolicyFile::from_bytes(&bytes)
                .map_err(|e| value_error(format!("{path}: {e}")))?
                .network
                != imported::NETWORK;
        let network = if c3f2 {
            let (network, _, _) = navfi_rl::drone::agent::load_policy_and_profile(&bytes)
                .map_err(|e| value_error(format!("{path}: {e}")))?;
            PolicyNetwork::C3f2(Box::new(network))
        } else {
            PolicyNetwork::Onnx(Box::new(
                py.detach(|| ImportedModel::read(&bytes, formats))
                    .map_err(|e| value_error(format!("{path}: {e}")))?
                    .network,
            ))
        };
        Ok(Self {
            network,
            injected: Vec::new(),
        })
    }

    /// The input's shape (a named batch dimension is 1).
    #[getter]
    fn input_shape(&self) -> Vec<usize> {
        self.network.input_shape()
    }

    /// Every site: (name, "parameter" or "inference", shape, format, words).
    fn sites(&self) -> Vec<(String, &'static str, Vec<usize>, String, usize)> {
        let parameters = self.network.parameter_count();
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
        let network = self.network.network();
        let names: Vec<String> = network
            .sites()
            .iter()
            .map(|b| b.name().to_string())
            .collect();
        check_reached(
            &spec.spec,
            &names.iter().map(String::as_str).collect::<Vec<_>>(),
        )?;
        let formats = network
            .sites()
            .iter()
            .map(|b| (b.name().to_string(), b.format()))
            .collect();
        let mut list = navfi_core::FaultList::new();
        spec.spec
            .inject(network.sites_mut(), &mut fault_stream(seed), &mut list)
            .map_err(|e| value_error(format!("fault `{}`: {e}", spec.spec)))?;
        self.injected.push(list.clone());
        Ok(FaultList::new(list, formats))
    }

    /// Ends every fault: stuck bits and one-read faults cleared, then every stored word a
    /// memory or permanent fault changed given its word from before (last first), so the
    /// policy is fault-free again.
    fn undo(&mut self) -> PyResult<()> {
        let mut sites = self.network.network().sites_mut();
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
