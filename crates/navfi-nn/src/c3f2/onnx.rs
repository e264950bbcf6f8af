//! C3F2 as an ONNX model (`navfi export-onnx`): the network's decoded weights as fp32
//! initializers named as its sites, and its layers as Conv, Relu, MaxPool, Flatten and Gemm
//! nodes. Imported back ([`crate::OnnxNetwork`]) in the same formats it computes the same
//! outputs to the bit (the tests check it).

use super::{C3f2, CONVS, FCS, INPUT_SIDE, OUTPUTS, POOLS};
use crate::conv::Padding;
use crate::onnx::proto;
use navfi_core::Buffer;
use prost::Message;

fn initializer(buffer: &Buffer, dims: &[usize]) -> proto::TensorProto {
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

fn ints(name: &str, values: &[usize]) -> proto::AttributeProto {
    proto::AttributeProto {
        name: name.into(),
        r#type: 7,
        ints: values.iter().map(|&v| v as i64).collect(),
        ..Default::default()
    }
}

fn int(name: &str, value: i64) -> proto::AttributeProto {
    proto::AttributeProto {
        name: name.into(),
        r#type: 2,
        i: value,
        ..Default::default()
    }
}

fn node(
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

impl C3f2 {
    /// The network as an ONNX model (opset 13, IR 8), its weights as they decode now.
    pub fn to_onnx(&self) -> Vec<u8> {
        let mut initializers = Vec::new();
        let mut nodes = Vec::new();
        let mut source = "input".to_string();
        for (k, (shape, params)) in CONVS.iter().zip(&self.convs).enumerate() {
            let n = k + 1;
            initializers.push(initializer(
                &params.weights,
                &[shape.filters, shape.channels, shape.kernel, shape.kernel],
            ));
            initializers.push(initializer(&params.bias, &[shape.filters]));
            let pad = match shape.padding {
                Padding::Valid => 0,
                Padding::Same => (shape.kernel - 1) / 2,
            };
            let conv = format!("conv{n}");
            nodes.push(node(
                "Conv",
                &[&source, params.weights.name(), params.bias.name()],
                &conv,
                vec![
                    ints("kernel_shape", &[shape.kernel, shape.kernel]),
                    ints("strides", &[shape.stride, shape.stride]),
                    ints("pads", &[pad; 4]),
                ],
            ));
            source = format!("conv{n}.activation");
            nodes.push(node("Relu", &[&conv], &source, vec![]));
            if let Some(pool) = POOLS.get(k) {
                let output = format!("pool{n}.output");
                nodes.push(node(
                    "MaxPool",
                    &[&source],
                    &output,
                    vec![
                        ints("kernel_shape", &[pool.size, pool.size]),
                        ints("strides", &[pool.stride, pool.stride]),
                    ],
                ));
                source = output;
            }
        }
        nodes.push(node("Flatten", &[&source], "flatten", vec![int("axis", 1)]));
        source = "flatten".into();
        for (k, (&(inputs, outputs), params)) in FCS.iter().zip(&self.fcs).enumerate() {
            initializers.push(initializer(&params.weights, &[outputs, inputs]));
            initializers.push(initializer(&params.bias, &[outputs]));
            let gemm = if k + 1 == FCS.len() {
                "output".to_string()
            } else {
                format!("fc{}", k + 1)
            };
            nodes.push(node(
                "Gemm",
                &[&source, params.weights.name(), params.bias.name()],
                &gemm,
                vec![int("transB", 1)],
            ));
            source = gemm;
            if k + 1 < FCS.len() {
                let activation = format!("fc{}.activation", k + 1);
                nodes.push(node("Relu", &[&source], &activation, vec![]));
                source = activation;
            }
        }
        let model = proto::ModelProto {
            ir_version: 8,
            producer_name: "navfi".into(),
            producer_version: env!("CARGO_PKG_VERSION").into(),
            opset_import: vec![proto::OperatorSetIdProto {
                domain: String::new(),
                version: 13,
            }],
            graph: Some(proto::GraphProto {
                name: "c3f2".into(),
                node: nodes,
                initializer: initializers,
                input: vec![tensor_value("input", &[1, 3, INPUT_SIDE, INPUT_SIDE])],
                output: vec![tensor_value("output", &[1, OUTPUTS])],
                ..Default::default()
            }),
            ..Default::default()
        };
        model.encode_to_vec()
    }
}
