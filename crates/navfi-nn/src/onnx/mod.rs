//! Feed-forward ONNX models (opset 13 and later) as navfi networks: every float initializer
//! a parameter buffer named as in the model (`fc1.weight`, ...), in the weight format, and
//! every node's output an inference buffer named as the node output (`relu1`, `q`, ...), in
//! the activation format, so faults, `site=` patterns and the range guard work on them as on
//! navfi's own networks.
//!
//! Operators: Gemm (transA 0), MatMul (2-D), Add (numpy broadcasting), Conv (2-D, any pads
//! and strides, dilations 1, group 1), Relu, LeakyRelu, Tanh, Sigmoid, MaxPool and
//! AveragePool (2-D, ceil_mode 0), Flatten, Reshape (to a constant shape), Identity,
//! Softmax. A model with another operator is refused, naming every one it lacks
//! ([`Error::UnsupportedOperators`]). Inference is of one sample: a batch dimension given by
//! name (`batch`) is 1. Computation is in f32 from the buffers' decoded values, each layer's
//! result rounded into its buffer's format.

pub(crate) mod export;
pub mod imported;
mod ops;
pub mod proto;

use crate::Formats;
use crate::error::{Error, Result};
use crate::network::Network;
use navfi_core::Buffer;
use ops::Op;
use prost::Message;

/// Where a node input comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Source {
    /// The graph input.
    Input,
    /// A parameter buffer (a float initializer).
    Parameter(usize),
    /// The output buffer of an earlier node.
    Activation(usize),
    /// An integer constant (Reshape's shape): not a fault site.
    Constant(usize),
}

/// One node, ready to run.
#[derive(Debug, Clone, PartialEq)]
struct Node {
    op: Op,
    inputs: Vec<(Source, Vec<usize>)>,
    shape: Vec<usize>,
}

/// An imported ONNX model; see the [module docs](self).
#[derive(Debug, Clone, PartialEq)]
pub struct OnnxNetwork {
    parameters: Vec<Buffer>,
    parameter_shapes: Vec<Vec<usize>>,
    input: Buffer,
    input_shape: Vec<usize>,
    activations: Vec<Buffer>,
    nodes: Vec<Node>,
    scratch: Vec<f32>,
    columns: Vec<f32>,
    /// The model without its float initializers' values (they are the parameters' words):
    /// what an imported policy file stores as its graph.
    graph: std::sync::Arc<[u8]>,
}

/// An ONNX error naming `what`.
fn bad(reason: impl Into<String>) -> Error {
    Error::Onnx {
        reason: reason.into(),
    }
}

/// The most values one tensor of an imported model may hold (an initializer, the input, a
/// node's output, a convolution's unfolded input): 2^25, 128 MiB of `f32`. A model asking
/// for more is refused before anything is allocated.
pub const MAX_TENSOR_ELEMENTS: usize = 1 << 25;

/// The most values all of a model's buffers together may hold (parameters, input and every
/// node's output): 2^26, about 512 MiB with each buffer's words and decoded view.
pub const MAX_MODEL_ELEMENTS: usize = 1 << 26;

/// The largest kernel size, stride or pad a window may have (far above any real model's:
/// a pad of 2^62 would otherwise make a loop run for as long as one waits).
pub const MAX_WINDOW: usize = 1 << 16;

/// The most multiply-adds one node may cost a forward pass (2^30, under a second; the C3F2
/// network's largest node is about 30 times less).
pub const MAX_NODE_OPERATIONS: u64 = 1 << 30;

/// The most multiply-adds all of a model's nodes together may cost a pass (2^30 too).
pub const MAX_MODEL_OPERATIONS: u64 = 1 << 30;

/// The number of values of a tensor of `shape`, by checked arithmetic, refused past
/// [`MAX_TENSOR_ELEMENTS`] (naming `what` and the limit).
pub(crate) fn elements(shape: &[usize], what: &str) -> Result<usize> {
    let count = shape
        .iter()
        .try_fold(1usize, |n, &d| n.checked_mul(d))
        .filter(|&n| n <= MAX_TENSOR_ELEMENTS);
    count.ok_or_else(|| {
        bad(format!(
            "{what}: shape {shape:?} holds more than {MAX_TENSOR_ELEMENTS} values, navfi's limit for one tensor (navfi_nn::onnx::MAX_TENSOR_ELEMENTS)"
        ))
    })
}

/// Dimensions of a tensor in the file: each non-negative, their product within
/// [`MAX_TENSOR_ELEMENTS`].
fn dimensions(dims: &[i64], what: &str) -> Result<Vec<usize>> {
    let shape = dims
        .iter()
        .map(|&d| {
            usize::try_from(d).map_err(|_| bad(format!("{what}: dims {dims:?}: a negative size")))
        })
        .collect::<Result<Vec<_>>>()?;
    elements(&shape, what)?;
    Ok(shape)
}

/// The operators navfi runs.
const SUPPORTED: [&str; 14] = [
    "Gemm",
    "MatMul",
    "Add",
    "Conv",
    "Relu",
    "LeakyRelu",
    "Tanh",
    "Sigmoid",
    "MaxPool",
    "AveragePool",
    "Flatten",
    "Reshape",
    "Identity",
    "Softmax",
];

/// The values of a float or int64 tensor.
enum TensorData {
    Float(Vec<f32>),
    Int(Vec<i64>),
}

fn tensor_data(tensor: &proto::TensorProto) -> Result<TensorData> {
    let name = &tensor.name;
    let count = elements(
        &dimensions(&tensor.dims, &format!("initializer `{name}`"))?,
        &format!("initializer `{name}`"),
    )?;
    let data = match tensor.data_type {
        1 => TensorData::Float(if !tensor.raw_data.is_empty() {
            tensor
                .raw_data
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect()
        } else {
            tensor.float_data.clone()
        }),
        7 => TensorData::Int(if !tensor.raw_data.is_empty() {
            tensor
                .raw_data
                .chunks_exact(8)
                .map(|b| i64::from_le_bytes(b.try_into().expect("8 bytes")))
                .collect()
        } else {
            tensor.int64_data.clone()
        }),
        other => {
            return Err(bad(format!(
                "initializer `{name}` has data type {other}; navfi reads float (1) and int64 (7)"
            )));
        }
    };
    let len = match &data {
        TensorData::Float(v) => v.len(),
        TensorData::Int(v) => v.len(),
    };
    if len != count {
        return Err(bad(format!(
            "initializer `{name}`: {len} values for dims {:?}",
            tensor.dims
        )));
    }
    Ok(data)
}

impl OnnxNetwork {
    /// Imports the ONNX model in `bytes` with its buffers in `formats`. Errors: a file that
    /// is not an ONNX model, an opset before 13, operators navfi lacks (all named), an
    /// attribute or shape it does not support (naming the node).
    pub fn from_bytes(bytes: &[u8], formats: Formats) -> Result<Self> {
        if bytes.is_empty() {
            return Err(bad("an empty file, not an ONNX model"));
        }
        let model = proto::ModelProto::decode(bytes)
            .map_err(|e| bad(format!("not an ONNX model (protobuf: {e})")))?;
        Self::from_model(model, formats)
    }

    /// [`from_bytes`](Self::from_bytes) of a decoded model.
    fn from_model(model: proto::ModelProto, formats: Formats) -> Result<Self> {
        if model.graph.is_none() && model.opset_import.is_empty() {
            // Protobuf reads most bytes as some message: one with neither is not a model.
            return Err(bad(
                "no graph and no opset: not an ONNX model (protobuf read the bytes as an empty message)",
            ));
        }
        let graph_bytes = imported::stripped(&model);
        let opset = model
            .opset_import
            .iter()
            .find(|o| o.domain.is_empty() || o.domain == "ai.onnx")
            .map_or(0, |o| o.version);
        if opset < 13 {
            return Err(bad(format!(
                "opset {opset}: navfi reads opset 13 and later (export with opset_version=13 or newer)"
            )));
        }
        let graph = model.graph.ok_or_else(|| bad("the model has no graph"))?;
        let mut missing: Vec<String> = Vec::new();
        for node in &graph.node {
            let op = &node.op_type;
            if !(node.domain.is_empty() || node.domain == "ai.onnx")
                || !SUPPORTED.contains(&op.as_str())
            {
                let name = if node.domain.is_empty() || node.domain == "ai.onnx" {
                    op.clone()
                } else {
                    format!("{}.{op}", node.domain)
                };
                if !missing.contains(&name) {
                    missing.push(name);
                }
            }
        }
        if !missing.is_empty() {
            return Err(Error::UnsupportedOperators { operators: missing });
        }
        let mut names: std::collections::HashMap<String, (Source, Vec<usize>)> =
            std::collections::HashMap::new();
        let (mut parameters, mut parameter_shapes, mut constants) =
            (Vec::new(), Vec::new(), Vec::new());
        // Every buffer's values, summed as they are made, within MAX_MODEL_ELEMENTS.
        let mut total = 0usize;
        let mut add = |count: usize, what: &str| -> Result<()> {
            total = total
                .checked_add(count)
                .filter(|&t| t <= MAX_MODEL_ELEMENTS)
                .ok_or_else(|| {
                    bad(format!(
                        "{what}: the model's buffers would hold more than {MAX_MODEL_ELEMENTS} values, navfi's limit for one model (navfi_nn::onnx::MAX_MODEL_ELEMENTS)"
                    ))
                })?;
            Ok(())
        };
        for tensor in &graph.initializer {
            let what = format!("initializer `{}`", tensor.name);
            let shape = dimensions(&tensor.dims, &what)?;
            add(elements(&shape, &what)?, &what)?;
            let source = match tensor_data(tensor)? {
                TensorData::Float(values) => {
                    parameters.push(Buffer::from_values(
                        tensor.name.clone(),
                        formats.weights,
                        &values,
                    )?);
                    parameter_shapes.push(shape.clone());
                    Source::Parameter(parameters.len() - 1)
                }
                TensorData::Int(values) => {
                    constants.push(values);
                    Source::Constant(constants.len() - 1)
                }
            };
            names.insert(tensor.name.clone(), (source, shape));
        }
        let inputs: Vec<&proto::ValueInfoProto> = graph
            .input
            .iter()
            .filter(|i| !names.contains_key(&i.name))
            .collect();
        let [input] = inputs[..] else {
            return Err(bad(format!(
                "{} graph inputs besides initializers; navfi runs models of one input",
                inputs.len()
            )));
        };
        let input_shape = value_shape(input)?;
        add(
            elements(&input_shape, &format!("input `{}`", input.name))?,
            &format!("input `{}`", input.name),
        )?;
        names.insert(input.name.clone(), (Source::Input, input_shape.clone()));
        let mut nodes = Vec::new();
        let mut activations = Vec::new();
        // The pass's multiply-adds, summed node by node, within MAX_MODEL_OPERATIONS.
        let mut work = 0u64;
        for node in &graph.node {
            let what = if node.name.is_empty() {
                format!("{} node", node.op_type)
            } else {
                format!("{} node `{}`", node.op_type, node.name)
            };
            let node_inputs = node
                .input
                .iter()
                .filter(|name| !name.is_empty())
                .map(|name| {
                    names
                        .get(name)
                        .cloned()
                        .ok_or_else(|| bad(format!("{what}: input `{name}` is not computed before it (nodes must be in topological order)")))
                })
                .collect::<Result<Vec<_>>>()?;
            let [output] = &node.output[..] else {
                return Err(bad(format!(
                    "{what}: {} outputs; navfi's operators have one",
                    node.output.len()
                )));
            };
            let mut op = Op::parse(node, &what)?;
            let shape = op.output_shape(&node_inputs, &constants, &what)?;
            if shape.contains(&0) {
                return Err(bad(format!("{what}: an empty output of shape {shape:?}")));
            }
            let count = elements(&shape, &what)?;
            add(count, &what)?;
            work = work
                .checked_add(op.cost(&node_inputs, &shape))
                .filter(|&w| w <= MAX_MODEL_OPERATIONS)
                .ok_or_else(|| {
                    bad(format!(
                        "{what}: the model's nodes would cost more than {MAX_MODEL_OPERATIONS} multiply-adds a pass, navfi's limit for one model (navfi_nn::onnx::MAX_MODEL_OPERATIONS)"
                    ))
                })?;
            activations.push(Buffer::new(output.clone(), formats.activations, count)?);
            names.insert(
                output.clone(),
                (Source::Activation(activations.len() - 1), shape.clone()),
            );
            nodes.push(Node {
                op,
                inputs: node_inputs,
                shape,
            });
        }
        let outputs: Vec<&str> = graph.output.iter().map(|o| o.name.as_str()).collect();
        let [output] = outputs[..] else {
            return Err(bad(format!(
                "{} graph outputs; navfi runs models of one output",
                outputs.len()
            )));
        };
        if activations.last().is_none_or(|last| last.name() != output) {
            return Err(bad(format!(
                "the graph output `{output}` is not the last node's output"
            )));
        }
        // Parameters no node reads are still sites (they are in the model), but a name must
        // be unique across sites.
        let mut seen = std::collections::HashSet::new();
        let input_buffer = Buffer::new(
            input.name.clone(),
            formats.activations,
            input_shape.iter().product(),
        )?;
        for name in parameters
            .iter()
            .chain(std::iter::once(&input_buffer))
            .chain(&activations)
            .map(Buffer::name)
        {
            if !seen.insert(name.to_string()) {
                return Err(bad(format!("two tensors are named `{name}`")));
            }
        }
        Ok(Self {
            parameters,
            parameter_shapes,
            input: input_buffer,
            input_shape,
            activations,
            nodes,
            scratch: Vec::new(),
            columns: Vec::new(),
            graph: graph_bytes.into(),
        })
    }

    /// The formats of the parameters and of the inference buffers (the input's format; the
    /// weights' is the input's too for a model without parameters).
    pub fn formats(&self) -> Formats {
        let activations = self.input.format();
        Formats {
            weights: self.parameters.first().map_or(activations, Buffer::format),
            activations,
        }
    }

    /// The input's shape (a named batch dimension is 1).
    pub fn input_shape(&self) -> &[usize] {
        &self.input_shape
    }

    /// Number of input values.
    pub fn inputs(&self) -> usize {
        self.input.len()
    }

    /// Number of output values.
    pub fn outputs(&self) -> usize {
        self.activations.last().map_or(0, Buffer::len)
    }

    /// Every site with its tensor shape, in [`sites`](Self::sites) order.
    pub fn site_shapes(&self) -> Vec<(&Buffer, Vec<usize>)> {
        let parameters = self
            .parameters
            .iter()
            .zip(self.parameter_shapes.iter().cloned());
        let inference = std::iter::once((&self.input, self.input_shape.clone())).chain(
            self.activations
                .iter()
                .zip(self.nodes.iter().map(|n| n.shape.clone())),
        );
        parameters.chain(inference).collect()
    }

    /// Every fault site: the parameters in the model's initializer order, then the input and
    /// each node's output in graph order.
    pub fn sites(&self) -> Vec<&Buffer> {
        self.parameters
            .iter()
            .chain(std::iter::once(&self.input))
            .chain(&self.activations)
            .collect()
    }

    /// Every fault site, to write or inject into (the same order).
    pub fn sites_mut(&mut self) -> Vec<&mut Buffer> {
        self.parameters
            .iter_mut()
            .chain(std::iter::once(&mut self.input))
            .chain(&mut self.activations)
            .collect()
    }

    /// The parameter buffers.
    pub fn parameters(&self) -> Vec<&Buffer> {
        self.parameters.iter().collect()
    }

    /// The parameter buffers, to write or inject into.
    pub fn parameters_mut(&mut self) -> Vec<&mut Buffer> {
        self.parameters.iter_mut().collect()
    }

    /// One pass of `input` (its values in the input's row-major order; panics unless it
    /// holds [`inputs`](Self::inputs) values): written into the input buffer, each node's
    /// result into its buffer, `hook` given each right after it is written.
    pub fn forward(&mut self, input: &[f32], hook: &mut dyn FnMut(&mut Buffer)) -> &[f32] {
        assert_eq!(input.len(), self.input.len(), "ONNX network input length");
        self.input.write(0, input);
        hook(&mut self.input);
        for k in 0..self.nodes.len() {
            let node = &self.nodes[k];
            let (done, rest) = self.activations.split_at_mut(k);
            // At most three inputs (checked when parsed): no allocation a node a pass.
            let (mut values, mut shapes): ([&[f32]; 3], [&[usize]; 3]) = ([&[]; 3], [&[]; 3]);
            for (k, (source, shape)) in node.inputs.iter().enumerate() {
                values[k] = match *source {
                    Source::Input => self.input.values(),
                    Source::Parameter(p) => self.parameters[p].values(),
                    Source::Activation(a) => done[a].values(),
                    Source::Constant(_) => &[],
                };
                shapes[k] = shape;
            }
            let n = node.inputs.len();
            self.scratch.resize(node.shape.iter().product(), 0.0);
            node.op.run(
                &values[..n],
                &shapes[..n],
                &node.shape,
                &mut self.scratch,
                &mut self.columns,
            );
            let target = &mut rest[0];
            target.write(0, &self.scratch);
            hook(target);
        }
        self.activations.last().map_or(&[][..], |b| b.values())
    }
}

/// The static shape of a value; a dimension given by name (a batch) is 1.
fn value_shape(value: &proto::ValueInfoProto) -> Result<Vec<usize>> {
    let shape = value
        .r#type
        .as_ref()
        .and_then(|t| match &t.value {
            Some(proto::type_proto::Value::TensorType(tensor)) => tensor.shape.as_ref(),
            _ => None,
        })
        .ok_or_else(|| bad(format!("input `{}` has no tensor shape", value.name)))?;
    shape
        .dim
        .iter()
        .map(|d| match &d.value {
            Some(proto::tensor_shape_proto::dimension::Value::DimValue(v)) if *v > 0 => {
                Ok(*v as usize)
            }
            Some(proto::tensor_shape_proto::dimension::Value::DimParam(_)) => Ok(1),
            _ => Err(bad(format!(
                "input `{}`: a dimension without a size",
                value.name
            ))),
        })
        .collect()
}

impl Network for OnnxNetwork {
    fn sites(&self) -> Vec<&Buffer> {
        OnnxNetwork::sites(self)
    }
    fn sites_mut(&mut self) -> Vec<&mut Buffer> {
        OnnxNetwork::sites_mut(self)
    }
    fn parameters(&self) -> Vec<&Buffer> {
        OnnxNetwork::parameters(self)
    }
    fn parameters_mut(&mut self) -> Vec<&mut Buffer> {
        OnnxNetwork::parameters_mut(self)
    }
    fn forward(&mut self, input: &[f32], hook: &mut dyn FnMut(&mut Buffer)) -> &[f32] {
        OnnxNetwork::forward(self, input, hook)
    }
}
