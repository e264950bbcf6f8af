//! ONNX import: fault-free outputs against onnxruntime's (fixtures made by
//! tests/onnx/make_fixtures.py), sites named from the model, faults on them, refusals.

use navfi_core::{FaultList, FaultSpec, Format, TrialSeed};
use navfi_nn::onnx::proto;
use navfi_nn::{Error, Formats, Mlp, OnnxNetwork, Shape};
use prost::Message;

const FP32: Formats = Formats {
    weights: Format::Float(navfi_core::FloatFormat::Fp32),
    activations: Format::Float(navfi_core::FloatFormat::Fp32),
};

fn fixture(name: &str) -> (Vec<u8>, Vec<Vec<f32>>, Vec<Vec<f32>>) {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/onnx/");
    let model = std::fs::read(format!("{dir}{name}.onnx")).unwrap();
    let expected: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(format!("{dir}{name}.json")).unwrap())
            .unwrap();
    let rows = |key: &str| -> Vec<Vec<f32>> {
        expected[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|row| {
                row.as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_f64().unwrap() as f32)
                    .collect()
            })
            .collect()
    };
    (model, rows("inputs"), rows("outputs"))
}

/// How far the outputs are from onnxruntime's: the largest absolute error, and the largest
/// relative error over the reference values of at least 1e-2 (nearer zero, relative error
/// measures f32 rounding of a sum, not the model).
fn errors(network: &mut OnnxNetwork, inputs: &[Vec<f32>], outputs: &[Vec<f32>]) -> (f32, f32) {
    let (mut absolute, mut relative) = (0.0f32, 0.0f32);
    for (x, expected) in inputs.iter().zip(outputs) {
        let y = network.forward(x, &mut |_| {});
        assert_eq!(y.len(), expected.len());
        for (&a, &b) in y.iter().zip(expected) {
            absolute = absolute.max((a - b).abs());
            if b.abs() >= 1e-2 {
                relative = relative.max((a - b).abs() / b.abs());
            }
        }
    }
    (absolute, relative)
}

#[test]
fn fp32_outputs_equal_onnxruntimes() {
    for name in ["mlp", "cnn", "matmul"] {
        let (model, inputs, outputs) = fixture(name);
        let mut network = OnnxNetwork::from_bytes(&model, FP32).unwrap();
        let (absolute, relative) = errors(&mut network, &inputs, &outputs);
        eprintln!(
            "{name}: against onnxruntime, largest error {absolute:.2e} absolute, {relative:.2e} relative"
        );
        // numpy's allclose with rtol 1e-5, atol 1e-6, and the relative bound on its own.
        assert!(
            relative < 1e-5 && absolute < 1e-6,
            "{name}: {absolute} absolute, {relative} relative"
        );
    }
}

#[test]
fn sites_are_named_from_the_model_with_their_shapes() {
    let (model, ..) = fixture("cnn");
    let network = OnnxNetwork::from_bytes(&model, FP32).unwrap();
    let sites: Vec<(String, Vec<usize>)> = network
        .site_shapes()
        .into_iter()
        .map(|(b, s)| (b.name().to_string(), s))
        .collect();
    let names: Vec<&str> = sites.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        [
            "conv1.weight",
            "conv1.bias",
            "conv2.weight",
            "conv2.bias",
            "fc1.weight",
            "fc1.bias",
            "fc2.weight",
            "fc2.bias",
            "image",
            "conv1",
            "relu1",
            "pool1",
            "conv2",
            "leaky2",
            "pool2",
            "flat",
            "fc1",
            "tanh1",
            "fc2",
            "actions"
        ]
    );
    let shape = |name: &str| sites.iter().find(|(n, _)| n == name).unwrap().1.clone();
    assert_eq!(shape("conv2.weight"), [6, 4, 3, 3]);
    assert_eq!(shape("pool1"), [1, 4, 10, 10]);
    assert_eq!(shape("conv2"), [1, 6, 5, 5]);
    assert_eq!(shape("flat"), [1, 96]);
    assert_eq!(network.input_shape(), [1, 3, 20, 20]);
    assert_eq!(network.outputs(), 5);
}

#[test]
fn in_fixed_point_an_imported_mlp_is_navfis_own_mlp() {
    // The MLP fixture's Gemm layers (transB: outputs x inputs, row major) are navfi's
    // Linear layers; the same words in give the same words out, layer by layer.
    let (model, inputs, _) = fixture("mlp");
    let formats = Formats {
        weights: Format::fixed(1, 4, 11),
        activations: Format::fixed(1, 7, 8),
    };
    let mut imported = OnnxNetwork::from_bytes(&model, formats).unwrap();
    let shape = Shape {
        inputs: 6,
        hidden: vec![16],
        outputs: 4,
    };
    let mut own = Mlp::new(
        &shape,
        formats,
        &mut TrialSeed::from_value(1).stream("init"),
    )
    .unwrap();
    let values: Vec<Vec<f32>> = imported
        .parameters()
        .iter()
        .map(|b| b.values().to_vec())
        .collect();
    for (buffer, values) in own.parameters_mut().into_iter().zip(&values) {
        buffer.write(0, values);
    }
    for x in &inputs {
        let a = imported.forward(x, &mut |_| {}).to_vec();
        let b = own.forward(x, &mut |_| {}).to_vec();
        assert_eq!(a, b);
    }
}

#[test]
fn faults_strike_the_named_sites() {
    let (model, inputs, outputs) = fixture("mlp");
    let mut network = OnnxNetwork::from_bytes(&model, FP32).unwrap();
    let spec: FaultSpec = "stuck1:count=3:bits=30:site=*.weight".parse().unwrap();
    let mut list = FaultList::new();
    let applied = spec
        .inject(
            network.parameters_mut(),
            &mut TrialSeed::from_value(5).stream("faults"),
            &mut list,
        )
        .unwrap();
    assert_eq!(applied, 3);
    assert!(
        list.sites.iter().all(|s| s.ends_with(".weight")),
        "{:?}",
        list.sites
    );
    // Bit 30 of an fp32 weight below 2 makes it about 2^128 times larger: the output moves.
    let y = network.forward(&inputs[0], &mut |_| {}).to_vec();
    assert_ne!(y, outputs[0]);
    // A dynamic fault in a node's output, through the hook.
    let mut hooked = Vec::new();
    network.forward(&inputs[0], &mut |b| hooked.push(b.name().to_string()));
    assert_eq!(hooked, ["obs", "fc1", "relu1", "q"]);
}

#[test]
fn unsupported_operators_are_refused_by_name() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/onnx/");
    let model = std::fs::read(format!("{dir}unsupported.onnx")).unwrap();
    let error = OnnxNetwork::from_bytes(&model, FP32).unwrap_err();
    assert_eq!(
        error,
        Error::UnsupportedOperators {
            operators: vec!["Erf".into(), "Selu".into()]
        }
    );
    assert!(error.to_string().contains("[\"Erf\", \"Selu\"]"), "{error}");
}

#[test]
fn malformed_models_and_old_opsets_are_refused() {
    let error = OnnxNetwork::from_bytes(b"not a model at all \xff\xff", FP32).unwrap_err();
    assert!(matches!(error, Error::Onnx { .. }), "{error}");
    let (model, ..) = fixture("mlp");
    let mut decoded = proto::ModelProto::decode(&model[..]).unwrap();
    decoded.opset_import[0].version = 11;
    let error = OnnxNetwork::from_bytes(&decoded.encode_to_vec(), FP32).unwrap_err();
    assert!(error.to_string().contains("opset 11"), "{error}");
    // A node whose input comes later: not topological.
    let mut decoded = proto::ModelProto::decode(&model[..]).unwrap();
    let graph = decoded.graph.as_mut().unwrap();
    graph.node.swap(0, 1);
    let error = OnnxNetwork::from_bytes(&decoded.encode_to_vec(), FP32).unwrap_err();
    assert!(error.to_string().contains("topological"), "{error}");
}

#[test]
fn c3f2_exported_to_onnx_and_imported_back_computes_the_same_words() {
    use navfi_nn::c3f2::{C3f2, INPUTS};
    use rand::RngExt;
    let formats = Formats {
        weights: Format::fixed(1, 4, 11),
        activations: Format::fixed(1, 7, 8),
    };
    let mut rng = TrialSeed::from_value(8).stream("init");
    let mut c3f2 = C3f2::new(formats, &mut rng).unwrap();
    // Biases start at zero: give them values, so the round trip carries them too.
    for site in c3f2.parameters_mut() {
        if site.name().ends_with(".bias") {
            let values: Vec<f32> = (0..site.len())
                .map(|_| rng.random_range(-0.1..0.1))
                .collect();
            site.write(0, &values);
        }
    }
    let mut imported = OnnxNetwork::from_bytes(&c3f2.to_onnx(), formats).unwrap();
    let own: Vec<(String, Vec<u32>)> = c3f2
        .parameters()
        .iter()
        .map(|b| (b.name().to_string(), b.words().to_vec()))
        .collect();
    let back: Vec<(String, Vec<u32>)> = imported
        .parameters()
        .iter()
        .map(|b| (b.name().to_string(), b.words().to_vec()))
        .collect();
    assert_eq!(own, back);
    for _ in 0..2 {
        let x: Vec<f32> = (0..INPUTS).map(|_| rng.random_range(-1.5..1.5)).collect();
        let a = c3f2.forward(&x, &mut |_| {}).to_vec();
        let b = imported.forward(&x, &mut |_| {}).to_vec();
        assert_eq!(a, b);
        assert!(a.iter().any(|&v| v != 0.0));
        // Every inference site of C3F2 is a site of the import, with the same words.
        for site in c3f2.sites().into_iter().skip(c3f2.parameters().len()) {
            let other = imported
                .sites()
                .into_iter()
                .find(|b| b.name() == site.name())
                .unwrap();
            assert_eq!(site.words(), other.words(), "{}", site.name());
        }
    }
}

/// The fixture `name` with `change` made to its decoded model, encoded again.
fn altered(name: &str, change: impl FnOnce(&mut proto::GraphProto)) -> Vec<u8> {
    let (model, ..) = fixture(name);
    let mut decoded = proto::ModelProto::decode(&model[..]).unwrap();
    change(decoded.graph.as_mut().unwrap());
    decoded.encode_to_vec()
}

/// Sets the dimensions of the graph's input (the first input that is no initializer).
fn input_dims(graph: &mut proto::GraphProto, dims: &[i64]) {
    use proto::tensor_shape_proto::{Dimension, dimension::Value};
    let initializers: Vec<String> = graph.initializer.iter().map(|t| t.name.clone()).collect();
    let input = graph
        .input
        .iter_mut()
        .find(|i| !initializers.contains(&i.name))
        .unwrap();
    let Some(proto::type_proto::Value::TensorType(tensor)) =
        input.r#type.as_mut().unwrap().value.as_mut()
    else {
        panic!("a tensor input")
    };
    tensor.shape.as_mut().unwrap().dim = dims
        .iter()
        .map(|&d| Dimension {
            value: Some(Value::DimValue(d)),
            ..Default::default()
        })
        .collect();
}

#[test]
fn sizes_a_small_file_claims_are_checked_before_anything_is_allocated() {
    let refused = |bytes: Vec<u8>, says: &str| {
        let error = OnnxNetwork::from_bytes(&bytes, FP32).unwrap_err();
        assert!(error.to_string().contains(says), "{says}: {error}");
    };
    // An input of 4e9 values, and one whose product wraps a 64-bit count to 0.
    refused(
        altered("mlp", |g| input_dims(g, &[1, 4_000_000_000])),
        "MAX_TENSOR_ELEMENTS",
    );
    refused(
        altered("mlp", |g| input_dims(g, &[1 << 32, 1 << 32])),
        "MAX_TENSOR_ELEMENTS",
    );
    // Initializer dims that are negative or claim more values than the file holds.
    refused(
        altered("mlp", |g| g.initializer[0].dims = vec![-1, 4]),
        "negative",
    );
    refused(
        altered("mlp", |g| g.initializer[0].dims = vec![1 << 31, 1 << 31]),
        "MAX_TENSOR_ELEMENTS",
    );
    refused(
        altered("mlp", |g| g.initializer[0].dims = vec![1000, 1000]),
        "values for dims",
    );
    // A convolution's pads, strides and kernel past any real model's.
    let attribute = |graph: &mut proto::GraphProto, name: &str, values: Vec<i64>| {
        let conv = graph.node.iter_mut().find(|n| n.op_type == "Conv").unwrap();
        conv.attribute.retain(|a| a.name != name);
        conv.attribute.push(proto::AttributeProto {
            name: name.into(),
            ints: values,
            r#type: 7,
            ..Default::default()
        });
    };
    refused(
        altered("cnn", |g| attribute(g, "pads", vec![1 << 62; 4])),
        "pads",
    );
    refused(
        altered("cnn", |g| attribute(g, "strides", vec![1 << 40, 1])),
        "strides",
    );
    // Many buffers each within the limit, together past the model's.
    refused(
        altered("mlp", |g| {
            let first = g.initializer[0].clone();
            for k in 0..5 {
                let mut big = first.clone();
                big.name = format!("big{k}");
                big.dims = vec![1 << 24];
                big.raw_data = vec![0; 4 << 24];
                big.float_data.clear();
                g.initializer.push(big);
            }
        }),
        "MAX_MODEL_ELEMENTS",
    );
}

#[test]
fn an_empty_or_foreign_file_is_said_to_be_no_model() {
    let error = OnnxNetwork::from_bytes(b"", FP32).unwrap_err().to_string();
    assert!(
        error.contains("empty file") && !error.contains("opset 0"),
        "{error}"
    );
    // Bytes protobuf reads as an empty message (a field it skips).
    let error = OnnxNetwork::from_bytes(&[0x78, 0x01], FP32)
        .unwrap_err()
        .to_string();
    assert!(
        error.contains("not an ONNX model") && !error.contains("opset 0"),
        "{error}"
    );
}

#[test]
fn an_mlp_exported_to_onnx_and_imported_back_computes_the_same_words() {
    let formats = Formats {
        weights: Format::fixed(1, 4, 11),
        activations: Format::fixed(1, 3, 12),
    };
    let shape = Shape {
        inputs: 25,
        hidden: vec![64],
        outputs: 4,
    };
    let mut own = Mlp::new(
        &shape,
        formats,
        &mut TrialSeed::from_value(3).stream("init"),
    )
    .unwrap();
    let mut imported = OnnxNetwork::from_bytes(&own.to_onnx(), formats).unwrap();
    // The parameters are the same words, under the same names.
    for (a, b) in own.parameters().iter().zip(imported.parameters()) {
        assert_eq!((a.name(), a.words()), (b.name(), b.words()));
    }
    assert_eq!(imported.input_shape(), [1, 25]);
    for state in 0..25 {
        let mut x = vec![0.0; 25];
        x[state] = 1.0;
        let a = own.forward(&x, &mut |_| {}).to_vec();
        let b = imported.forward(&x, &mut |_| {}).to_vec();
        assert_eq!(
            a.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            b.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            "state {state}"
        );
    }
}
