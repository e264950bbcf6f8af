//! The optimizer's moments as fault sites: `adam.m.<site>` and `adam.v.<site>` (Adam's
//! and LazyAdam's first and second moment of each parameter buffer it updates, fp32 as the
//! optimizer keeps them: every online parameter of the Grid World DQN, fc1's and fc2's of
//! the drone fine-tuning), apart buffers. The optimizer computes in its own vectors; in a
//! run whose faults reach these sites the buffers are the memory: copied into the optimizer
//! after every injection, and each step's result written back through them (so stuck bits
//! survive every update) and read again. A run no fault reaches never touches them.

use navfi_core::{Buffer, FloatFormat, Format};
use navfi_nn::OptimizerState;

/// The prefix of the first moments' sites.
pub const FIRST_MOMENT_PREFIX: &str = "adam.m.";
/// The prefix of the second moments' sites.
pub const SECOND_MOMENT_PREFIX: &str = "adam.v.";
/// The moments' stored format.
pub const MOMENT_FORMAT: Format = Format::Float(FloatFormat::Fp32);

/// The moments of a network's parameters (`names` and `lengths`, in parameter order) as
/// buffers: every first moment, then every second.
#[derive(Debug, Clone)]
pub struct MomentSites {
    buffers: Vec<Buffer>,
}

impl MomentSites {
    /// Zeroed moments of `parameters` (name and words of each, in the optimizer's order).
    pub fn new<'a>(parameters: impl Iterator<Item = (&'a str, usize)> + Clone) -> Self {
        let buffers = [FIRST_MOMENT_PREFIX, SECOND_MOMENT_PREFIX]
            .iter()
            .flat_map(|prefix| {
                parameters.clone().map(move |(name, length)| {
                    let mut buffer = Buffer::new(format!("{prefix}{name}"), MOMENT_FORMAT, length)
                        .expect("a parameter's length fits a buffer");
                    buffer.set_apart();
                    buffer
                })
            })
            .collect();
        Self { buffers }
    }

    /// No sites (an optimizer without moments).
    pub fn none() -> Self {
        Self {
            buffers: Vec::new(),
        }
    }

    /// The buffers, first moments first.
    pub fn sites(&self) -> impl Iterator<Item = &Buffer> {
        self.buffers.iter()
    }

    /// The buffers, to inject into.
    pub fn sites_mut(&mut self) -> impl Iterator<Item = &mut Buffer> {
        self.buffers.iter_mut()
    }

    /// The buffers' values (faults included) into `optimizer`'s moments.
    pub fn load_into(&self, optimizer: &mut OptimizerState) {
        let (first, second) = optimizer.moments_mut();
        for (moment, buffer) in first.iter_mut().chain(second.iter_mut()).zip(&self.buffers) {
            moment.copy_from_slice(buffer.values());
        }
    }

    /// `optimizer`'s moments written through the buffers (stuck bits forced), then read back
    /// into it: what the next step computes from.
    pub fn store_from(&mut self, optimizer: &mut OptimizerState) {
        let (_, first, second) = optimizer.moments();
        for (buffer, moment) in self.buffers.iter_mut().zip(first.iter().chain(second)) {
            buffer.write(0, moment);
        }
        self.load_into(optimizer);
    }
}
