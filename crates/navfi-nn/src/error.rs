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
    /// A policy file that does not start with the navfi policy magic line.
    #[error("not a navfi policy file (it does not start with `NAVFI-POLICY`)")]
    NotAPolicyFile,
    /// A policy file of a version this navfi cannot read.
    #[error("policy file version {version}: this navfi reads versions 1 to 3")]
    UnsupportedVersion {
        /// The file's version.
        version: String,
    },
    /// A header line that does not parse.
    #[error("policy file header, line {line}: {reason}")]
    MalformedHeader {
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// A header whose site lines' word counts (and graph length) do not add up to its
    /// payload line: the header itself is damaged.
    #[error(
        "policy file header: its site lines' word counts (and graph) come to {from_sites} bytes, its payload line says {payload_line}: the header is damaged (edited or corrupted); use the file as navfi wrote it"
    )]
    HeaderDisagrees {
        /// Bytes the site lines and graph length add up to (`None`: more than a machine holds).
        from_sites: String,
        /// Bytes the payload line says.
        payload_line: usize,
    },
    /// Fewer payload bytes than the header promises (or more).
    #[error("policy file payload: {found} bytes where the header says {expected} ({})", if found < expected { "cut short?" } else { "bytes added after it?" })]
    PayloadLength {
        /// Bytes the header promises.
        expected: usize,
        /// Bytes present.
        found: usize,
    },
    /// The payload's checksum is not the header's: the file is corrupt.
    #[error("policy file checksum mismatch: header {expected}, payload {found} (corrupt file)")]
    ChecksumMismatch {
        /// The header's FNV-1a 64 of the payload.
        expected: String,
        /// The payload's.
        found: String,
    },
    /// The file's network does not fit the one it is loaded into.
    #[error("policy file does not fit this network: {reason}")]
    WrongShape {
        /// What differs (a site's name, format or length).
        reason: String,
    },
    /// A range-guard profile buffer that is not one.
    #[error("guard profile `{site}`: {reason}")]
    BadProfile {
        /// The buffer's name.
        site: String,
        /// What is wrong.
        reason: String,
    },
    /// An ONNX model navfi cannot read or run (a malformed file, an opset before 13, an
    /// attribute or shape outside what navfi supports).
    #[error("ONNX model: {reason}")]
    Onnx {
        /// What is wrong, naming the node or tensor.
        reason: String,
    },
    /// An ONNX model with operators navfi does not implement.
    #[error(
        "ONNX model: navfi does not implement the operators {operators:?} (it runs Gemm, MatMul, Add, Conv, Relu, LeakyRelu, Tanh, Sigmoid, MaxPool, AveragePool, Flatten, Reshape, Identity, Softmax)"
    )]
    UnsupportedOperators {
        /// The model's operators navfi lacks, each once, in the model's order.
        operators: Vec<String>,
    },
    /// A buffer could not be made (navfi-core said why).
    #[error(transparent)]
    Core(#[from] navfi_core::Error),
}

/// Shorthand for results of navfi-nn.
pub type Result<T, E = Error> = std::result::Result<T, E>;
