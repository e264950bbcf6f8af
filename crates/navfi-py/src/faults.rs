//! Fault specs, buffers that keep stuck bits across writes, injection into flat arrays and
//! buffers, and the list of what was applied.

use crate::format::Format;
use crate::value_error;
use navfi_core::{Persistence, TrialSeed};
use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::collections::BTreeMap;

/// A fault specification in navfi's grammar (`flip:ber=1e-3:bits=sign|integer`, ...).
#[pyclass(module = "navfi._navfi", frozen, str)]
#[derive(Clone)]
pub struct FaultSpec {
    pub(crate) spec: navfi_core::FaultSpec,
}

impl std::fmt::Display for FaultSpec {
    fn fmt(&self, out: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.spec.fmt(out)
    }
}

#[pymethods]
impl FaultSpec {
    #[new]
    fn new(text: &str) -> PyResult<Self> {
        text.parse()
            .map(|spec| Self { spec })
            .map_err(|e: navfi_core::Error| value_error(format!("fault `{text}`: {e}")))
    }

    fn __repr__(&self) -> String {
        format!("FaultSpec('{}')", self.spec)
    }
}

/// Words of one format that a program reads and writes: stuck bits stay forced across
/// writes, one-read faults show in `values` until cleared.
#[pyclass(module = "navfi._navfi")]
pub struct Buffer {
    pub(crate) buffer: navfi_core::Buffer,
}

#[pymethods]
impl Buffer {
    #[new]
    fn new(name: String, format: &Format, values: PyReadonlyArray1<'_, f32>) -> PyResult<Self> {
        let values = values.as_slice().map_err(value_error)?;
        navfi_core::Buffer::from_values(name, format.format, values)
            .map(|buffer| Self { buffer })
            .map_err(value_error)
    }

    /// The buffer's name (what `site=` patterns match).
    #[getter]
    fn name(&self) -> String {
        self.buffer.name().to_string()
    }

    /// Its format.
    #[getter]
    fn format(&self) -> Format {
        Format {
            format: self.buffer.format(),
        }
    }

    fn __len__(&self) -> usize {
        self.buffer.len()
    }

    /// A copy of the values reads see (float32): the words decoded, with armed one-read
    /// faults.
    #[getter]
    fn values<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        self.buffer.values().to_vec().into_pyarray(py)
    }

    /// A copy of the stored words (uint32).
    #[getter]
    fn words<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u32>> {
        self.buffer.words().to_vec().into_pyarray(py)
    }

    /// Writes `values` from index `start`, rounded to nearest; stuck bits are forced again.
    #[pyo3(signature = (values, start = 0))]
    fn write(&mut self, values: PyReadonlyArray1<'_, f32>, start: usize) -> PyResult<()> {
        let values = values.as_slice().map_err(value_error)?;
        if start
            .checked_add(values.len())
            .is_none_or(|end| end > self.buffer.len())
        {
            return Err(value_error(format!(
                "buffer {}: {} values from {start} do not fit its {} words",
                self.buffer.name(),
                values.len(),
                self.buffer.len()
            )));
        }
        self.buffer.write(start, values);
        Ok(())
    }

    /// Bits held by permanent (stuck-at) faults.
    #[getter]
    fn stuck_bits(&self) -> u64 {
        self.buffer.stuck_bit_count()
    }

    /// Ends every permanent fault (the words keep their current bits).
    fn clear_stuck(&mut self) {
        self.buffer.clear_stuck();
    }

    /// Ends the armed one-read faults; returns how many there were.
    fn clear_read_faults(&mut self) -> usize {
        self.buffer.clear_read_faults()
    }

    fn __repr__(&self) -> String {
        format!(
            "Buffer('{}', {}, {} words, {} stuck bits)",
            self.buffer.name(),
            self.buffer.format(),
            self.buffer.len(),
            self.buffer.stuck_bit_count()
        )
    }
}

/// The faults an injection applied, in order, with the format of each site.
#[pyclass(module = "navfi._navfi")]
pub struct FaultList {
    list: navfi_core::FaultList,
    formats: BTreeMap<String, navfi_core::Format>,
}

/// Indices and values, one pair a site: what to write into flat arrays.
type Writes<'py> = Vec<(String, Bound<'py, PyArray1<u64>>, Bound<'py, PyArray1<f32>>)>;

impl FaultList {
    /// The list of `list`, whose sites have `formats`.
    pub(crate) fn new(
        list: navfi_core::FaultList,
        formats: BTreeMap<String, navfi_core::Format>,
    ) -> Self {
        Self { list, formats }
    }

    /// The last value each touched word gets when `faults` are written in order, taking
    /// each fault's `word(fault)`, by site.
    fn writes_of<'py, 'a>(
        &self,
        py: Python<'py>,
        faults: impl Iterator<Item = &'a navfi_core::AppliedFault>,
        word: impl Fn(&navfi_core::AppliedFault) -> u32,
    ) -> Writes<'py> {
        let mut by_site: BTreeMap<&str, BTreeMap<u64, f32>> = BTreeMap::new();
        for fault in faults {
            let site = self.list.site_name(fault);
            let value = self.formats[site].decode(word(fault));
            by_site
                .entry(site)
                .or_default()
                .insert(fault.index as u64, value);
        }
        by_site
            .into_iter()
            .map(|(site, values)| {
                let (indices, values): (Vec<u64>, Vec<f32>) = values.into_iter().unzip();
                (
                    site.to_string(),
                    indices.into_pyarray(py),
                    values.into_pyarray(py),
                )
            })
            .collect()
    }
}

#[pymethods]
impl FaultList {
    fn __len__(&self) -> usize {
        self.list.len()
    }

    /// One dict a fault: site, index, bit, model, persistence, before and after (words),
    /// value_before and value_after (decoded).
    fn rows<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.list
            .faults
            .iter()
            .map(|fault| {
                let site = self.list.site_name(fault);
                let format = self.formats[site];
                let row = PyDict::new(py);
                row.set_item("site", site)?;
                row.set_item("index", fault.index)?;
                row.set_item("bit", fault.bit)?;
                row.set_item("model", fault.model.to_string())?;
                row.set_item("persistence", fault.persistence.to_string())?;
                row.set_item("before", fault.before)?;
                row.set_item("after", fault.after)?;
                row.set_item("value_before", format.decode(fault.before))?;
                row.set_item("value_after", format.decode(fault.after))?;
                Ok(row)
            })
            .collect()
    }

    /// What restores flat arrays to before the faults: (site, indices, values) a site.
    fn undo_writes<'py>(&self, py: Python<'py>) -> Writes<'py> {
        self.writes_of(py, self.list.faults.iter().rev(), |f| f.before)
    }

    /// What applies the faults to flat arrays again: (site, indices, values) a site.
    fn replay_writes<'py>(&self, py: Python<'py>) -> Writes<'py> {
        self.writes_of(py, self.list.faults.iter(), |f| f.after)
    }

    /// Undoes the memory (transient-M) faults in `buffers` (found by name), last first;
    /// permanent faults end with `Buffer.clear_stuck`, one-read ones with
    /// `clear_read_faults`. ValueError if a word no longer holds its fault.
    fn undo(&self, mut buffers: Vec<PyRefMut<'_, Buffer>>) -> PyResult<()> {
        self.list
            .undo(buffers.iter_mut().map(|b| &mut b.buffer))
            .map_err(value_error)
    }

    /// Applies the same faults again to `buffers` (found by name).
    fn replay(&self, mut buffers: Vec<PyRefMut<'_, Buffer>>) -> PyResult<()> {
        self.list
            .replay(buffers.iter_mut().map(|b| &mut b.buffer))
            .map_err(value_error)
    }
}

/// The stream an injection draws from: seed `seed`, purpose "faults".
pub(crate) fn fault_stream(seed: u64) -> navfi_core::TrialRng {
    TrialSeed::from_value(seed).stream("faults")
}

/// Errors (ValueError) unless `spec`'s site pattern matches one of `names`: a pattern that
/// matches nothing would inject nothing, silently; the command line refuses it the same way
/// and lists the sites.
pub(crate) fn check_reached(spec: &navfi_core::FaultSpec, names: &[&str]) -> PyResult<()> {
    if names.iter().any(|name| spec.sites().matches(name)) {
        return Ok(());
    }
    Err(value_error(format!(
        "fault `{spec}`: site `{}` matches none of the sites ({}); give one of them, or a pattern such as `*` or `fc*`",
        spec.sites().as_str(),
        names.join(", ")
    )))
}

/// Errors unless the names are distinct (faults name their site).
fn check_distinct<'a>(names: impl Iterator<Item = &'a str>) -> PyResult<()> {
    let mut seen = std::collections::BTreeSet::new();
    for name in names {
        if !seen.insert(name) {
            return Err(value_error(format!("two sites are named `{name}`")));
        }
    }
    Ok(())
}

/// Injects `spec` into flat float32 arrays named `names`, read as words of `format`
/// (each value rounded to nearest); returns the faults and, a site, the indices and new
/// values of the words they changed. One-read faults need reads to end them: refused.
#[pyfunction]
pub fn inject_arrays<'py>(
    py: Python<'py>,
    names: Vec<String>,
    arrays: Vec<PyReadonlyArray1<'py, f32>>,
    format: &Format,
    spec: &FaultSpec,
    seed: u64,
) -> PyResult<(FaultList, Writes<'py>)> {
    if spec.spec.persistence() == Persistence::OneRead {
        return Err(value_error(format!(
            "fault `{}`: a one-read (transient-1) fault lasts until the next read, which a numpy array does not have: use navfi.Buffer",
            spec.spec
        )));
    }
    if names.len() != arrays.len() {
        return Err(value_error("one name an array"));
    }
    check_distinct(names.iter().map(String::as_str))?;
    check_reached(
        &spec.spec,
        &names.iter().map(String::as_str).collect::<Vec<_>>(),
    )?;
    let mut buffers = names
        .iter()
        .zip(&arrays)
        .map(|(name, array)| {
            let values = array.as_slice().map_err(value_error)?;
            navfi_core::Buffer::from_values(name.clone(), format.format, values)
                .map_err(value_error)
        })
        .collect::<PyResult<Vec<_>>>()?;
    let mut list = navfi_core::FaultList::new();
    spec.spec
        .inject(buffers.iter_mut(), &mut fault_stream(seed), &mut list)
        .map_err(|e| value_error(format!("fault `{}`: {e}", spec.spec)))?;
    let faults = FaultList {
        list,
        formats: names.iter().map(|n| (n.clone(), format.format)).collect(),
    };
    let writes = faults.replay_writes(py);
    Ok((faults, writes))
}

/// Injects `spec` into `buffers` (distinct names), drawing from seed `seed`.
#[pyfunction]
pub fn inject_buffers(
    mut buffers: Vec<PyRefMut<'_, Buffer>>,
    spec: &FaultSpec,
    seed: u64,
) -> PyResult<FaultList> {
    check_distinct(buffers.iter().map(|b| b.buffer.name()))?;
    check_reached(
        &spec.spec,
        &buffers.iter().map(|b| b.buffer.name()).collect::<Vec<_>>(),
    )?;
    let formats = buffers
        .iter()
        .map(|b| (b.buffer.name().to_string(), b.buffer.format()))
        .collect();
    let mut list = navfi_core::FaultList::new();
    spec.spec
        .inject(
            buffers.iter_mut().map(|b| &mut b.buffer),
            &mut fault_stream(seed),
            &mut list,
        )
        .map_err(|e| value_error(format!("fault `{}`: {e}", spec.spec)))?;
    Ok(FaultList { list, formats })
}
