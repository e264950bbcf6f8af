//! `Format`: a number format, encoding and decoding flat float32 and uint32 arrays.

use crate::value_error;
use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;

/// A number format (`q1.4.11`, `Q(1,7,8)`, sign-magnitude `sm1.4.11`, `fp16`, ...), as the
/// command line takes it.
#[pyclass(module = "navfi._navfi", frozen, eq, hash, str)]
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Format {
    pub(crate) format: navfi_core::Format,
}

impl std::fmt::Display for Format {
    fn fmt(&self, out: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.format.fmt(out)
    }
}

#[pymethods]
impl Format {
    #[new]
    fn new(text: &str) -> PyResult<Self> {
        text.parse()
            .map(|format| Self { format })
            .map_err(value_error)
    }

    /// Words (uint32, the format's bits in the low bits) of `values`, rounded to nearest.
    fn encode<'py>(
        &self,
        py: Python<'py>,
        values: PyReadonlyArray1<'py, f32>,
    ) -> PyResult<Bound<'py, PyArray1<u32>>> {
        let values = values.as_slice().map_err(value_error)?;
        let mut words = vec![0u32; values.len()];
        self.format.encode_slice(values, &mut words);
        Ok(words.into_pyarray(py))
    }

    /// The values (float32) of `words`; bits above the format's width are ignored.
    fn decode<'py>(
        &self,
        py: Python<'py>,
        words: PyReadonlyArray1<'py, u32>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let words = words.as_slice().map_err(value_error)?;
        let mut values = vec![0f32; words.len()];
        self.format.decode_slice(words, &mut values);
        Ok(values.into_pyarray(py))
    }

    /// Bits a word holds.
    #[getter]
    fn bits(&self) -> u32 {
        self.format.bits()
    }

    /// Smallest finite value.
    #[getter]
    fn min(&self) -> f64 {
        self.format.min_value()
    }

    /// Largest finite value.
    #[getter]
    fn max(&self) -> f64 {
        self.format.max_value()
    }

    /// Smallest positive step (fixed point) or subnormal (floats).
    #[getter]
    fn resolution(&self) -> f64 {
        self.format.resolution()
    }

    /// The fields from the most significant down: (name, lowest bit, width).
    #[getter]
    fn fields(&self) -> Vec<(&'static str, u32, u32)> {
        self.format
            .fields()
            .iter()
            .map(|f| (f.kind.name(), f.low, f.width))
            .collect()
    }

    fn __repr__(&self) -> String {
        format!("Format('{}')", self.format)
    }
}
