//! C3F2 as an ONNX model (`navfi export-onnx`): the network's decoded weights as fp32
//! initializers named as its sites, and its layers as Conv, Relu, MaxPool, Flatten and Gemm
//! nodes. Imported back ([`crate::OnnxNetwork`]) in the same formats it computes the same
//! outputs to the bit (the tests check it).

use super::{C3f2, CONVS, FCS, INPUT_SIDE, OUTPUTS, POOLS};
use crate::conv::Padding;
use crate::onnx::export::{dense_layers, initializer, int, ints, model, node};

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
        let layers: Vec<_> = FCS
            .iter()
            .zip(&self.fcs)
            .map(|(&(inputs, outputs), params)| (&params.weights, &params.bias, outputs, inputs))
            .collect();
        dense_layers(&layers, "flatten".into(), &mut nodes, &mut initializers);
        model(
            "c3f2",
            nodes,
            initializers,
            &[1, 3, INPUT_SIDE, INPUT_SIDE],
            &[1, OUTPUTS],
        )
    }
}
