//! The C3F2 policy network of the drone (../shared/spec/drone.md): three convolutions, two
//! max-pools, two fully connected layers; 103x103x3 in, 25 Q-values out, about 1.28 M
//! parameters and 20.3 M multiply-accumulates a pass.
//!
//! Fault sites: `conv1.weights` ... `conv3.weights`, `convK.bias`, `fc1.weights`,
//! `fc2.weights`, `fcK.bias`, and for inference `input`, `convK.activation` (after ReLU),
//! `pool1.output`, `pool2.output`, `fc1.activation`, `output`, each handed to a hook between
//! its write and its read, as in [`crate::Mlp`].

use crate::conv::{ConvShape, Padding, PoolShape, conv_forward, max_pool};
use crate::error::Result;
use crate::kernels::{affine, relu};
use crate::mlp::Formats;
use navfi_core::Buffer;
use rand::{Rng, RngExt};

/// Input side (the camera image is 103 x 103 x 3, channel major).
pub const INPUT_SIDE: usize = 103;
/// Input values.
pub const INPUTS: usize = 3 * INPUT_SIDE * INPUT_SIDE;
/// Output Q-values (the 25 perception-based actions).
pub const OUTPUTS: usize = 25;
/// Features: conv3's outputs after ReLU, fc1's inputs (what fine-tuning caches).
pub const FEATURES: usize = FCS[0].0;
/// Where fc1 and fc2 begin in [`C3f2::parameters`] (after each convolution's weights and
/// bias): the buffers a fine-tuning of the head trains.
pub const HEAD_PARAMETERS: usize = 2 * CONVS.len();

const CONVS: [ConvShape; 3] = [
    ConvShape {
        channels: 3,
        height: 103,
        width: 103,
        filters: 96,
        kernel: 7,
        stride: 4,
        padding: Padding::Valid,
    },
    ConvShape {
        channels: 96,
        height: 12,
        width: 12,
        filters: 64,
        kernel: 5,
        stride: 1,
        padding: Padding::Valid,
    },
    ConvShape {
        channels: 64,
        height: 4,
        width: 4,
        filters: 64,
        kernel: 3,
        stride: 1,
        padding: Padding::Same,
    },
];
const POOLS: [PoolShape; 2] = [
    PoolShape {
        channels: 96,
        height: 25,
        width: 25,
        size: 3,
        stride: 2,
    },
    PoolShape {
        channels: 64,
        height: 8,
        width: 8,
        size: 2,
        stride: 2,
    },
];
const FCS: [(usize, usize); 2] = [(1024, 1024), (1024, OUTPUTS)];

/// A weight layer: weights and bias buffers.
#[derive(Debug, Clone, PartialEq)]
pub struct Parameters {
    /// Weights, row major (filters x patch, or outputs x inputs).
    pub weights: Buffer,
    /// Bias, one per filter or output.
    pub bias: Buffer,
}

/// The C3F2 network; see the [module docs](self).
#[derive(Debug, Clone, PartialEq)]
pub struct C3f2 {
    convs: Vec<Parameters>,
    fcs: Vec<Parameters>,
    input: Buffer,
    conv_activations: Vec<Buffer>,
    pool_outputs: Vec<Buffer>,
    fc1_activation: Buffer,
    output: Buffer,
    columns: Vec<f32>,
    scratch: Vec<f32>,
    argmax: Vec<u32>,
}

impl C3f2 {
    /// A network with weights drawn from a normal of sigma 0.05 truncated at 2 sigma (the
    /// original's initialisation) and zero biases, rounded to the weight format.
    pub fn new<R: Rng + ?Sized>(formats: Formats, rng: &mut R) -> Result<Self> {
        let mut normal = || loop {
            // Box-Muller, redrawn past 2 sigma.
            let (u, v): (f64, f64) = (rng.random::<f64>().max(1e-300), rng.random());
            let z = (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos();
            if z.abs() <= 2.0 {
                return (0.05 * z) as f32;
            }
        };
        let mut layer = |name: &str, weights: usize, outputs: usize| -> Result<Parameters> {
            let values: Vec<f32> = (0..weights).map(|_| normal()).collect();
            Ok(Parameters {
                weights: Buffer::from_values(format!("{name}.weights"), formats.weights, &values)?,
                bias: Buffer::new(format!("{name}.bias"), formats.weights, outputs)?,
            })
        };
        let convs = CONVS
            .iter()
            .enumerate()
            .map(|(k, s)| layer(&format!("conv{}", k + 1), s.filters * s.patch(), s.filters))
            .collect::<Result<Vec<_>>>()?;
        let fcs = FCS
            .iter()
            .enumerate()
            .map(|(k, &(inputs, outputs))| {
                layer(&format!("fc{}", k + 1), inputs * outputs, outputs)
            })
            .collect::<Result<Vec<_>>>()?;
        let activation = |name: String, len: usize| Buffer::new(name, formats.activations, len);
        Ok(Self {
            convs,
            fcs,
            input: activation("input".into(), INPUTS)?,
            conv_activations: CONVS
                .iter()
                .enumerate()
                .map(|(k, s)| {
                    activation(
                        format!("conv{}.activation", k + 1),
                        s.filters * s.positions(),
                    )
                })
                .collect::<std::result::Result<_, _>>()?,
            pool_outputs: POOLS
                .iter()
                .enumerate()
                .map(|(k, p)| activation(format!("pool{}.output", k + 1), p.outputs()))
                .collect::<std::result::Result<_, _>>()?,
            fc1_activation: activation("fc1.activation".into(), FCS[0].1)?,
            output: activation("output".into(), OUTPUTS)?,
            columns: Vec::new(),
            scratch: Vec::new(),
            argmax: Vec::new(),
        })
    }

    /// Number of parameters (weights and biases).
    pub fn parameter_count(&self) -> usize {
        self.convs
            .iter()
            .chain(&self.fcs)
            .map(|p| p.weights.len() + p.bias.len())
            .sum()
    }

    /// Every fault site, parameters first (conv1..3, fc1, fc2; weights then bias), then the
    /// inference buffers in the order a pass writes them.
    pub fn sites_mut(&mut self) -> Vec<&mut Buffer> {
        let mut sites: Vec<&mut Buffer> = Vec::new();
        for p in self.convs.iter_mut().chain(self.fcs.iter_mut()) {
            sites.push(&mut p.weights);
            sites.push(&mut p.bias);
        }
        sites.push(&mut self.input);
        let (c, pools) = (&mut self.conv_activations, &mut self.pool_outputs);
        let [c1, c2, c3] = c.as_mut_slice() else {
            unreachable!("three convolutions")
        };
        let [p1, p2] = pools.as_mut_slice() else {
            unreachable!("two pools")
        };
        sites.extend([c1, p1, c2, p2, c3]);
        sites.push(&mut self.fc1_activation);
        sites.push(&mut self.output);
        sites
    }

    /// Every fault site with its shape, in the order of [`sites`](Self::sites): weights
    /// filters x channels x kernel x kernel (convolutions) or outputs x inputs (fc), biases
    /// and fc1's activation one axis, the input and the conv and pool outputs channels x
    /// height x width (row major, as ONNX lays them out without the batch axis).
    pub fn site_shapes(&self) -> Vec<(&Buffer, Vec<usize>)> {
        let mut shapes: Vec<Vec<usize>> = Vec::new();
        for s in &CONVS {
            shapes.push(vec![s.filters, s.channels, s.kernel, s.kernel]);
            shapes.push(vec![s.filters]);
        }
        for &(inputs, outputs) in &FCS {
            shapes.push(vec![outputs, inputs]);
            shapes.push(vec![outputs]);
        }
        shapes.push(vec![3, INPUT_SIDE, INPUT_SIDE]);
        let conv = |s: &ConvShape| vec![s.filters, s.out_height(), s.out_width()];
        let pool = |p: &PoolShape| vec![p.channels, p.out_height(), p.out_width()];
        shapes.extend([
            conv(&CONVS[0]),
            pool(&POOLS[0]),
            conv(&CONVS[1]),
            pool(&POOLS[1]),
            conv(&CONVS[2]),
        ]);
        shapes.push(vec![FCS[0].1]);
        shapes.push(vec![OUTPUTS]);
        self.sites().into_iter().zip(shapes).collect()
    }

    /// Every fault site, to read, in the order of [`sites_mut`](Self::sites_mut).
    pub fn sites(&self) -> Vec<&Buffer> {
        let mut sites: Vec<&Buffer> = Vec::new();
        for p in self.convs.iter().chain(&self.fcs) {
            sites.push(&p.weights);
            sites.push(&p.bias);
        }
        sites.push(&self.input);
        let (c, p) = (&self.conv_activations, &self.pool_outputs);
        sites.extend([&c[0], &p[0], &c[1], &p[1], &c[2]]);
        sites.push(&self.fc1_activation);
        sites.push(&self.output);
        sites
    }

    /// One inference pass of `input` (3 x 103 x 103, channel major) through the fault sites;
    /// `hook` gets each inference buffer after it is written. Returns the 25 Q-values.
    pub fn forward(&mut self, input: &[f32], hook: &mut dyn FnMut(&mut Buffer)) -> &[f32] {
        self.input.write(0, input);
        hook(&mut self.input);
        for k in 0..3 {
            let shape = &CONVS[k];
            self.columns.resize(shape.patch() * shape.positions(), 0.0);
            self.scratch.resize(shape.filters * shape.positions(), 0.0);
            let source = match k {
                0 => self.input.values(),
                _ => self.pool_outputs[k - 1].values(),
            };
            let params = &self.convs[k];
            conv_forward(
                source,
                params.weights.values(),
                params.bias.values(),
                shape,
                &mut self.columns,
                &mut self.scratch,
            );
            relu(&mut self.scratch);
            self.conv_activations[k].write(0, &self.scratch);
            hook(&mut self.conv_activations[k]);
            if k < 2 {
                let pool = &POOLS[k];
                self.scratch.resize(pool.outputs(), 0.0);
                self.argmax.resize(pool.outputs(), 0);
                max_pool(
                    self.conv_activations[k].values(),
                    pool,
                    &mut self.scratch,
                    &mut self.argmax,
                );
                self.pool_outputs[k].write(0, &self.scratch);
                hook(&mut self.pool_outputs[k]);
            }
        }
        for (k, &(inputs, outputs)) in FCS.iter().enumerate() {
            let source = if k == 0 {
                self.conv_activations[2].values()
            } else {
                self.fc1_activation.values()
            };
            let params = &self.fcs[k];
            self.scratch.resize(outputs, 0.0);
            debug_assert_eq!(source.len(), inputs);
            // A matrix-vector product: dot products beat a GEMM call, which would pack the
            // whole 4 MB weight matrix for one row.
            affine(
                source,
                params.weights.values(),
                params.bias.values(),
                &mut self.scratch,
                1,
            );
            let target = if k == 0 {
                relu(&mut self.scratch);
                &mut self.fc1_activation
            } else {
                &mut self.output
            };
            target.write(0, &self.scratch);
            hook(target);
        }
        self.output.values()
    }
}

mod onnx;
#[cfg(test)]
mod tests;
mod training;

pub use training::{C3f2Cache, C3f2Gradients};
