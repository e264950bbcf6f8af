//! Whole-workload benchmarks behind `navfi bench`: trials as a campaign runs them
//! ([`gridworld`], [`dqn`]), forward passes and learning steps of the drone's network ([`c3f2`]), and
//! camera frames ([`render`]). Each returns a report whose fields are the figures (keys
//! ending in `_per_second` are throughputs); timings vary run to run, the digests and
//! checksums do not.

pub mod c3f2;
pub mod dqn;
pub mod gridworld;
pub mod render;

use crate::error::Error;

/// A failure inside a benchmark's workload, named after the benchmark.
fn failed(bench: &str, source: navfi_rl::Error) -> Error {
    Error::Trial {
        point: format!("bench {bench}"),
        repetition: 0,
        source: Box::new(source),
    }
}

/// The median of `values` (which must not be empty) by total order.
fn median(values: &[f64]) -> f64 {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    sorted[sorted.len() / 2]
}
