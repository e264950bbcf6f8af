//! The one error type of navfi-nn.

use thiserror::Error;

/// Everything that can go wrong in navfi-nn.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum Error {
    /// A network shape with a zero-sized layer.
    #[error("layer {layer} has no units")]
    EmptyLayer {
        /// The layer's index (0: the input).
        layer: usize,
    },
    /// A buffer could not be made (navfi-core said why).
    #[error(transparent)]
    Core(#[from] navfi_core::Error),
}

/// Shorthand for results of navfi-nn.
pub type Result<T, E = Error> = std::result::Result<T, E>;
