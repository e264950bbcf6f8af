//! navfi-nn: a small neural network engine whose every tensor of state is a fault site.
//!
//! - [`kernels`]: the dense arithmetic (affine maps, ReLU and their gradients) on `f32` slices.
//! - [`mlp`]: [`Mlp`], linear layers with ReLU whose weights, biases, input, activations and
//!   output are [`navfi_core::Buffer`]s named `fcK.weights`, `fcK.bias`, `input`,
//!   `fcK.activation`, `output`.
//! - [`loss`]: MSE and Huber; [`optim`]: SGD and Adam writing back with stochastic rounding.
//! - [`gemm`] (the one audited unsafe call), [`conv`] (im2col convolution, max-pool) and
//!   [`c3f2`], the drone policy's network; [`guard`], the range guard of inference.
//! - [`network`]: [`Network`], the contract both networks keep (sites with names, parameters,
//!   forward).
//! - [`policy_file`]: a trained network's words in a versioned, checksummed file.
//! - [`onnx`]: [`OnnxNetwork`], a user's feed-forward ONNX model as a network of sites.

pub mod c3f2;
pub mod conv;
pub mod error;
pub mod gemm;
pub mod guard;
pub mod kernels;
pub mod loss;
pub mod mlp;
pub mod network;
pub mod onnx;
pub mod optim;
pub mod policy_file;

pub use error::{Error, Result};
pub use mlp::{Cache, Formats, Gradients, Linear, Mlp, Shape};
pub use network::Network;
pub use onnx::OnnxNetwork;
pub use optim::{Optimizer, OptimizerState, Touched};
pub use policy_file::PolicyFile;
