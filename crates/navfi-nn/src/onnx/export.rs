//! Writing navfi's own networks as ONNX models (opset 13, IR 8): each parameter buffer's
//! decoded values an fp32 initializer named as its site, each layer a node. Imported back
//! ([`crate::OnnxNetwork`]) in the formats they were written from, they compute the same
//! outputs to the bit (the tests check both networks): `navfi drone export-onnx` (C3F2,
//! `crate::c3f2`'s `to_onnx`) and `navfi gridworld export-onnx` ([`Mlp::to_onnx`]).

use super::proto;
use crate::mlp::Mlp;
use navfi_core::Buffer;
use prost::Message;

pub(crate) fn initializer(buffer: &Buffer, dims: &[usize]) -> proto::TensorProto {
    proto::TensorProto {
        name: buffer.name().to_string(),
        dims: dims.iter().map(|&d| d as i64).collect(),
        data_type: 1,
        raw_data: buffer
            .values()
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect(),
        ..Default::default()
    }
}

pub(crate) fn ints(name: &str, values: &[usize]) -> proto::AttributeProto {
    proto::AttributeProto {
        name: name.into(),
        r#type: 7,
        ints: values.iter().map(|&v| v as i64).collect(),
        ..Default::default()
    }
}

pub(crate) fn int(name: &str, value: i64) -> proto::AttributeProto {
    proto::AttributeProto {
        name: name.into(),
        r#type: 2,
        i: value,
        ..Default::default()
    }
}

pub(crate) fn node(
    op: &str,
    inputs: &[&str],
    output: &str,
    attribute: Vec<proto::AttributeProto>,
) -> proto::NodeProto {
    proto::NodeProto {
        op_type: op.into(),
        name: output.into(),
        input: inputs.iter().map(|s| s.to_string()).collect(),
        output: vec![output.into()],
        attribute,
        ..Default::default()
    }
}

fn tensor_value(name: &str, dims: &[usize]) -> proto::ValueInfoProto {
    use proto::tensor_shape_proto::{Dimension, dimension};
    proto::ValueInfoProto {
        name: name.into(),
        r#type: Some(proto::TypeProto {
            value: Some(proto::type_proto::Value::TensorType(
                proto::type_proto::Tensor {
                    elem_type: 1,
                    shape: Some(proto::TensorShapeProto {
                        dim: dims
                            .iter()
                            .map(|&d| Dimension {
                                value: Some(dimension::Value::DimValue(d as i64)),
                                ..Default::default()
                            })
                            .collect(),
                    }),
                },
            )),
            ..Default::default()
        }),
        ..Default::default()
    }
}

/// A model of one graph named `name`: `nodes` over `initializers`, its input `input` of
/// `input_dims` and its output `output` of `output_dims`, encoded.
pub(crate) fn model(
    name: &str,
    nodes: Vec<proto::NodeProto>,
    initializers: Vec<proto::TensorProto>,
    input_dims: &[usize],
    output_dims: &[usize],
) -> Vec<u8> {
    let model = proto::ModelProto {
        ir_version: 8,
        producer_name: "navfi".into(),
        producer_version: env!("CARGO_PKG_VERSION").into(),
        opset_import: vec![proto::OperatorSetIdProto {
            domain: String::new(),
            version: 13,
        }],
        graph: Some(proto::GraphProto {
            name: name.into(),
            node: nodes,
            initializer: initializers,
            input: vec![tensor_value("input", input_dims)],
            output: vec![tensor_value("output", output_dims)],
            ..Default::default()
        }),
        ..Default::default()
    };
    model.encode_to_vec()
}

/// Dense layers (weights, bias, outputs, inputs: weights outputs x inputs, row major) as
/// Gemm nodes (`transB`) from the value `source`: each named `fcK`, a Relu
/// `fcK.activation` after each but the last, the last named `output`.
pub(crate) fn dense_layers(
    layers: &[(&Buffer, &Buffer, usize, usize)],
    mut source: String,
    nodes: &mut Vec<proto::NodeProto>,
    initializers: &mut Vec<proto::TensorProto>,
) {
    for (k, &(weights, bias, outputs, inputs)) in layers.iter().enumerate() {
        initializers.push(initializer(weights, &[outputs, inputs]));
        initializers.push(initializer(bias, &[outputs]));
        let last = k + 1 == layers.len();
        let gemm = if last {
            "output".to_string()
        } else {
            format!("fc{}", k + 1)
        };
        nodes.push(node(
            "Gemm",
            &[&source, weights.name(), bias.name()],
            &gemm,
            vec![int("transB", 1)],
        ));
        source = gemm;
        if !last {
            let activation = format!("fc{}.activation", k + 1);
            nodes.push(node("Relu", &[&source], &activation, vec![]));
            source = activation;
        }
    }
}

impl Mlp {
    /// The network as an ONNX model, its weights as they decode now: input `input` of
    /// `1 x inputs`, each layer a Gemm (`transB`, weights outputs x inputs as stored) named
    /// `fcK`, a Relu `fcK.activation` after each hidden one, the last Gemm `output`.
    pub fn to_onnx(&self) -> Vec<u8> {
        let layers: Vec<(&Buffer, &Buffer, usize, usize)> = self
            .layers()
            .iter()
            .map(|layer| {
                let outputs = layer.bias.len();
                (
                    &layer.weights,
                    &layer.bias,
                    outputs,
                    layer.weights.len() / outputs,
                )
            })
            .collect();
        let (mut nodes, mut initializers) = (Vec::new(), Vec::new());
        dense_layers(&layers, "input".into(), &mut nodes, &mut initializers);
        model(
            "mlp",
            nodes,
            initializers,
            &[1, layers[0].3],
            &[1, self.outputs()],
        )
    }
}
