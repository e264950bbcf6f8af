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

#[cfg(test)]
mod tests {
    use super::*;
    use navfi_core::{FaultModel, Format, TrialSeed};

    fn network() -> C3f2 {
        let formats = Formats {
            weights: Format::fixed(1, 4, 11),
            activations: Format::fixed(1, 7, 8),
        };
        C3f2::new(formats, &mut TrialSeed::from_value(1).stream("init")).unwrap()
    }

    #[test]
    fn the_layers_come_out_as_the_spec_says() {
        let sides: Vec<usize> = CONVS.iter().map(|c| c.out_height()).collect();
        assert_eq!(sides, [25, 8, 4]);
        assert!(CONVS.iter().all(|c| c.out_height() == c.out_width()));
        let pools: Vec<usize> = POOLS.iter().map(|p| p.out_height()).collect();
        assert_eq!(pools, [12, 4]);
        // Each layer's input is the previous layer's output.
        assert_eq!(
            (CONVS[1].height, CONVS[1].channels),
            (POOLS[0].out_height(), POOLS[0].channels)
        );
        assert_eq!(
            (CONVS[2].height, CONVS[2].channels),
            (POOLS[1].out_height(), POOLS[1].channels)
        );
        assert_eq!(
            (POOLS[0].height, POOLS[1].height),
            (CONVS[0].out_height(), CONVS[1].out_height())
        );
        assert_eq!(
            CONVS[2].filters * CONVS[2].positions(),
            FCS[0].0,
            "flatten 1024"
        );
    }

    #[test]
    fn it_has_the_specs_size_and_names() {
        let net = network();
        // conv1 14,208 + conv2 153,664 + conv3 36,928 + fc1 1,049,600 + fc2 25,625
        assert_eq!(net.parameter_count(), 1_280_025);
        let names: Vec<&str> = net.sites().iter().map(|b| b.name()).collect();
        assert_eq!(
            &names[..4],
            ["conv1.weights", "conv1.bias", "conv2.weights", "conv2.bias"]
        );
        assert!(names.contains(&"pool2.output") && names.contains(&"fc1.activation"));
    }

    #[test]
    fn a_pass_gives_25_finite_values_and_is_deterministic() {
        let mut net = network();
        let image: Vec<f32> = (0..INPUTS)
            .map(|i| ((i * 31) % 255) as f32 / 255.0)
            .collect();
        let a = net.forward(&image, &mut |_| {}).to_vec();
        assert_eq!(a.len(), OUTPUTS);
        assert!(a.iter().all(|v| v.is_finite()));
        assert_eq!(net.forward(&image, &mut |_| {}), &a[..]);
    }

    #[test]
    fn a_conv1_weight_changes_only_its_filters_receptive_outputs() {
        // Filter 5's weight at channel 0, (0, 0): only conv1 outputs of filter 5 change, and
        // only at positions whose patch's corner pixel is not zero.
        let mut net = network();
        let mut image = vec![0.0f32; INPUTS];
        image[8 * 103 + 12] = 1.0; // one lit pixel of channel 0, row 8, column 12
        let mut seen = Vec::new();
        let mut grab = |b: &mut Buffer| {
            if b.name() == "conv1.activation" {
                seen = b.values().to_vec();
            }
        };
        net.forward(&image, &mut grab);
        let clean = seen.clone();
        let filter = 5;
        let index = filter * CONVS[0].patch(); // channel 0, ky 0, kx 0
        // Make the weight large and positive, so the (ReLU) output must grow: a small positive
        // weight gains 8 from bit 14, a small negative one becomes about +16 from the sign bit.
        let bit = if net.sites()[0].get(index) < 0.0 {
            15
        } else {
            14
        };
        net.sites_mut()[0].fault_memory(index, bit, FaultModel::BitFlip);
        let mut seen2 = Vec::new();
        net.forward(&image, &mut |b: &mut Buffer| {
            if b.name() == "conv1.activation" {
                seen2 = b.values().to_vec();
            }
        });
        let positions = CONVS[0].positions();
        for (i, (a, b)) in seen2.iter().zip(&clean).enumerate() {
            let (f, p) = (i / positions, i % positions);
            let (y, x) = (p / 25, p % 25);
            // The corner weight sees pixel (4y, 4x): only (8, 12) is lit, so y = 2, x = 3.
            if f != filter || (y, x) != (2, 3) {
                assert_eq!(a, b, "output {f}/{y},{x} changed");
            }
        }
        assert_ne!(
            seen2[filter * positions + 2 * 25 + 3],
            clean[filter * positions + 2 * 25 + 3]
        );
    }
}

/// What a training pass keeps for the backward pass, per sample of the batch.
#[derive(Debug, Clone, Default)]
pub struct C3f2Cache {
    batch: usize,
    columns: [Vec<f32>; 3],
    conv: [Vec<f32>; 3],
    pool: [Vec<f32>; 2],
    argmax: [Vec<u32>; 2],
    hidden: Vec<f32>,
    output: Vec<f32>,
}

impl C3f2Cache {
    /// The outputs of the last training pass (batch x 25).
    pub fn output(&self) -> &[f32] {
        &self.output
    }
}

/// Gradients of every parameter buffer, in [`C3f2::parameters_mut`] order, and scratch.
#[derive(Debug, Clone, Default)]
pub struct C3f2Gradients {
    parameters: Vec<Vec<f32>>,
    hidden: Vec<f32>,
    features: Vec<f32>,
    conv: Vec<f32>,
    pool: Vec<f32>,
    columns: Vec<f32>,
}

impl C3f2Gradients {
    /// The gradient of parameter buffer `k` (conv1 weights, conv1 bias, ..., fc2 bias).
    pub fn parameter(&self, k: usize) -> &[f32] {
        &self.parameters[k]
    }
}

/// `slot[b]` of a per-sample array of `len` values.
fn sample(values: &[f32], b: usize, len: usize) -> &[f32] {
    &values[b * len..(b + 1) * len]
}

impl C3f2 {
    /// The parameter buffers, to read (the order of [`parameters_mut`](Self::parameters_mut)).
    pub fn parameters(&self) -> Vec<&Buffer> {
        self.convs
            .iter()
            .chain(self.fcs.iter())
            .flat_map(|p| [&p.weights, &p.bias])
            .collect()
    }

    /// The parameter buffers: weights then bias of conv1, conv2, conv3, fc1, fc2.
    pub fn parameters_mut(&mut self) -> Vec<&mut Buffer> {
        self.convs
            .iter_mut()
            .chain(self.fcs.iter_mut())
            .flat_map(|p| [&mut p.weights, &mut p.bias])
            .collect()
    }

    /// A training pass on `batch` images (batch x 3 x 103 x 103) in f32 scratch, from the
    /// weights' values; `cache` keeps what [`backward`](Self::backward) needs.
    pub fn forward_batch(&self, inputs: &[f32], batch: usize, cache: &mut C3f2Cache) {
        cache.batch = batch;
        for (k, s) in CONVS.iter().enumerate() {
            cache.columns[k].resize(batch * s.patch() * s.positions(), 0.0);
            cache.conv[k].resize(batch * s.filters * s.positions(), 0.0);
        }
        for (k, pool) in POOLS.iter().enumerate() {
            cache.pool[k].resize(batch * pool.outputs(), 0.0);
            cache.argmax[k].resize(batch * pool.outputs(), 0);
        }
        for b in 0..batch {
            for k in 0..3 {
                let s = &CONVS[k];
                let (columns, out) = (s.patch() * s.positions(), s.filters * s.positions());
                let source = match k {
                    0 => sample(inputs, b, INPUTS),
                    _ => sample(&cache.pool[k - 1], b, POOLS[k - 1].outputs()),
                };
                let p = &self.convs[k];
                let (cols, conv) = (
                    &mut cache.columns[k][b * columns..(b + 1) * columns],
                    &mut cache.conv[k][b * out..(b + 1) * out],
                );
                conv_forward(source, p.weights.values(), p.bias.values(), s, cols, conv);
                relu(conv);
                if k < 2 {
                    let n = POOLS[k].outputs();
                    max_pool(
                        &cache.conv[k][b * out..(b + 1) * out],
                        &POOLS[k],
                        &mut cache.pool[k][b * n..(b + 1) * n],
                        &mut cache.argmax[k][b * n..(b + 1) * n],
                    );
                }
            }
        }
        self.head_pass(cache);
    }

    /// The features (conv3's 1024 outputs after ReLU) of the last [`forward`](Self::forward),
    /// as the inference buffer holds them: what a frozen-convolution fine-tuning caches.
    pub fn features(&self) -> &[f32] {
        self.conv_activations[2].values()
    }

    /// A training pass of fc1 and fc2 alone on `batch` cached feature vectors (batch x
    /// 1024); [`head_backward`](Self::head_backward) then gives their gradients.
    pub fn head_batch(&self, features: &[f32], batch: usize, cache: &mut C3f2Cache) {
        cache.batch = batch;
        cache.conv[2].clear();
        cache.conv[2].extend_from_slice(&features[..batch * FCS[0].0]);
        self.head_pass(cache);
    }

    /// fc1 and fc2 of a training pass, from `cache.conv[2]`.
    fn head_pass(&self, cache: &mut C3f2Cache) {
        let batch = cache.batch;
        let (features, hidden) = FCS[0];
        cache.hidden.resize(batch * hidden, 0.0);
        dense_batch(
            &cache.conv[2],
            &self.fcs[0],
            batch,
            features,
            &mut cache.hidden,
        );
        relu(&mut cache.hidden);
        cache.output.resize(batch * OUTPUTS, 0.0);
        dense_batch(
            &cache.hidden,
            &self.fcs[1],
            batch,
            hidden,
            &mut cache.output,
        );
    }

    /// Gradients of fc1 and fc2 alone (conv1-conv3 frozen) for the last pass, into
    /// `grads` (the convolutions' gradients are left zero).
    pub fn head_backward(&self, cache: &C3f2Cache, grad_output: &[f32], grads: &mut C3f2Gradients) {
        self.backward_layers(cache, grad_output, grads, false);
    }

    /// Gradients of a loss whose gradient with respect to the last pass's outputs is
    /// `grad_output` (batch x 25).
    pub fn backward(&self, cache: &C3f2Cache, grad_output: &[f32], grads: &mut C3f2Gradients) {
        self.backward_layers(cache, grad_output, grads, true);
    }

    fn backward_layers(
        &self,
        cache: &C3f2Cache,
        grad_output: &[f32],
        grads: &mut C3f2Gradients,
        convolutions: bool,
    ) {
        let batch = cache.batch;
        let lengths: Vec<usize> = self
            .convs
            .iter()
            .chain(&self.fcs)
            .flat_map(|p| [p.weights.len(), p.bias.len()])
            .collect();
        grads.parameters.resize(lengths.len(), Vec::new());
        for (g, &n) in grads.parameters.iter_mut().zip(&lengths) {
            g.clear();
            g.resize(n, 0.0);
        }
        let (features, hidden) = FCS[0];
        grads.hidden.resize(batch * hidden, 0.0);
        dense_batch_backward(
            &cache.hidden,
            &self.fcs[1],
            grad_output,
            batch,
            hidden,
            &mut grads.parameters[8..10],
            &mut grads.hidden,
        );
        crate::kernels::relu_backward(&cache.hidden, &mut grads.hidden);
        grads.features.resize(batch * features, 0.0);
        dense_batch_backward(
            &cache.conv[2],
            &self.fcs[0],
            &grads.hidden,
            batch,
            features,
            &mut grads.parameters[6..8],
            &mut grads.features,
        );
        if !convolutions {
            return;
        }
        crate::kernels::relu_backward(&cache.conv[2], &mut grads.features);
        for b in 0..batch {
            // Gradient of conv3's output for this sample, then down through the pools.
            grads.conv.clear();
            grads
                .conv
                .extend_from_slice(sample(&grads.features, b, features));
            for k in (0..3).rev() {
                let s = &CONVS[k];
                let cols = sample(&cache.columns[k], b, s.patch() * s.positions());
                let (front, back) = grads.parameters.split_at_mut(2 * k + 1);
                let (gw, gb) = (&mut front[2 * k], &mut back[0]);
                // conv1's input is the image: no gradient to pass further down.
                let grad_input = (k > 0).then(|| {
                    grads.pool.resize(POOLS[k - 1].outputs(), 0.0);
                    grads.columns.resize(s.patch() * s.positions(), 0.0);
                    (&mut grads.pool[..], &mut grads.columns[..])
                });
                crate::conv::conv_backward(
                    cols,
                    self.convs[k].weights.values(),
                    &grads.conv,
                    s,
                    gw,
                    gb,
                    grad_input,
                );
                if k == 0 {
                    break;
                }
                let pool = &POOLS[k - 1];
                let below = CONVS[k - 1].filters * CONVS[k - 1].positions();
                grads.conv.resize(below, 0.0);
                crate::conv::max_pool_backward(
                    &grads.pool,
                    sample_u32(&cache.argmax[k - 1], b, pool.outputs()),
                    &mut grads.conv,
                );
                crate::kernels::relu_backward(
                    sample(&cache.conv[k - 1], b, below),
                    &mut grads.conv,
                );
            }
        }
    }

    /// Copies the parameter values of `other` into this network (a target network's sync):
    /// every layer, or fc1 and fc2 alone with `head_only`. Rounded to nearest; stuck bits
    /// stay forced.
    pub fn copy_parameters_from(&mut self, other: &C3f2, head_only: bool) {
        let skip = if head_only { self.convs.len() } else { 0 };
        let mine = self.convs.iter_mut().chain(self.fcs.iter_mut()).skip(skip);
        let theirs = other.convs.iter().chain(&other.fcs).skip(skip);
        for (mine, theirs) in mine.zip(theirs) {
            mine.weights.write(0, theirs.weights.values());
            mine.bias.write(0, theirs.bias.values());
        }
    }

    /// A fresh optimizer state for fc1 and fc2 alone (fine-tuning).
    pub fn head_optimizer(&self, optimizer: crate::Optimizer) -> crate::OptimizerState {
        let lengths: Vec<usize> = self
            .fcs
            .iter()
            .flat_map(|p| [p.weights.len(), p.bias.len()])
            .collect();
        crate::OptimizerState::new(optimizer, &lengths)
    }

    /// Applies the fc1 and fc2 part of `grads` with a [`head_optimizer`](Self::head_optimizer)
    /// state, writing back with stochastic rounding from `rng`.
    pub fn apply_head<R: Rng + ?Sized>(
        &mut self,
        state: &mut crate::OptimizerState,
        grads: &C3f2Gradients,
        rng: &mut R,
    ) {
        let gradients: Vec<&[f32]> = grads.parameters[6..].iter().map(|g| &g[..]).collect();
        let mut parameters: Vec<&mut Buffer> = self
            .fcs
            .iter_mut()
            .flat_map(|p| [&mut p.weights, &mut p.bias])
            .collect();
        state.step(&mut parameters, &gradients, rng);
    }

    /// A fresh optimizer state for this network's parameters.
    pub fn optimizer(&self, optimizer: crate::Optimizer) -> crate::OptimizerState {
        let lengths: Vec<usize> = self
            .convs
            .iter()
            .chain(&self.fcs)
            .flat_map(|p| [p.weights.len(), p.bias.len()])
            .collect();
        crate::OptimizerState::new(optimizer, &lengths)
    }

    /// Applies `grads` with `state`'s optimizer, writing the weights back with stochastic
    /// rounding from `rng`.
    pub fn apply<R: Rng + ?Sized>(
        &mut self,
        state: &mut crate::OptimizerState,
        grads: &C3f2Gradients,
        rng: &mut R,
    ) {
        let gradients: Vec<&[f32]> = grads.parameters.iter().map(|g| &g[..]).collect();
        state.step(&mut self.parameters_mut(), &gradients, rng);
    }
}

fn sample_u32(values: &[u32], b: usize, len: usize) -> &[u32] {
    &values[b * len..(b + 1) * len]
}

/// `out (batch x outputs) = x (batch x inputs) W^T + bias` through GEMM.
fn dense_batch(x: &[f32], layer: &Parameters, batch: usize, inputs: usize, out: &mut [f32]) {
    let outputs = layer.bias.len();
    for row in out.chunks_exact_mut(outputs) {
        row.copy_from_slice(layer.bias.values());
    }
    crate::gemm::gemm(
        crate::gemm::View::new(x, batch, inputs),
        crate::gemm::View::new(layer.weights.values(), outputs, inputs).t(),
        out,
        1.0,
    );
}

/// Gradients of [`dense_batch`]: weights `g^T x`, bias the column sums, input `g W`.
fn dense_batch_backward(
    x: &[f32],
    layer: &Parameters,
    g: &[f32],
    batch: usize,
    inputs: usize,
    parameters: &mut [Vec<f32>],
    grad_x: &mut [f32],
) {
    use crate::gemm::{View, gemm};
    let outputs = layer.bias.len();
    let [gw, gb] = parameters else {
        unreachable!("weights and bias")
    };
    gemm(
        View::new(g, batch, outputs).t(),
        View::new(x, batch, inputs),
        gw,
        0.0,
    );
    gb.fill(0.0);
    for row in g.chunks_exact(outputs) {
        gb.iter_mut().zip(row).for_each(|(s, v)| *s += v);
    }
    gemm(
        View::new(g, batch, outputs),
        View::new(layer.weights.values(), outputs, inputs),
        grad_x,
        0.0,
    );
}

#[cfg(test)]
mod training_tests {
    use super::*;
    use navfi_core::{FloatFormat, Format, TrialSeed};

    #[test]
    fn batch_outputs_match_inference_and_gradients_match_finite_differences() {
        let fp32 = Format::Float(FloatFormat::Fp32);
        let mut net = C3f2::new(
            Formats {
                weights: fp32,
                activations: fp32,
            },
            &mut TrialSeed::from_value(3).stream("init"),
        )
        .unwrap();
        let mut rng = TrialSeed::from_value(4).stream("data");
        let batch = 2;
        let inputs: Vec<f32> = (0..batch * INPUTS)
            .map(|_| rng.random_range(0.0..1.0))
            .collect();
        let mut cache = C3f2Cache::default();
        net.forward_batch(&inputs, batch, &mut cache);
        let batch_out = cache.output().to_vec();
        let single = net.forward(&inputs[INPUTS..], &mut |_| {}).to_vec();
        for (a, b) in batch_out[OUTPUTS..].iter().zip(&single) {
            assert!((a - b).abs() < 1e-4, "{a} vs {b}");
        }
        // Loss = sum(probe * output).
        let probe: Vec<f32> = (0..batch * OUTPUTS)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let mut grads = C3f2Gradients::default();
        net.backward(&cache, &probe, &mut grads);
        let loss = |net: &C3f2| {
            let mut c = C3f2Cache::default();
            net.forward_batch(&inputs, batch, &mut c);
            c.output()
                .iter()
                .zip(&probe)
                .map(|(o, p)| (*o as f64) * (*p as f64))
                .sum::<f64>()
        };
        let h = 2e-3f32;
        for (k, index) in [
            (0, 5),
            (1, 3),
            (2, 1000),
            (4, 77),
            (6, 123_456),
            (7, 9),
            (8, 500),
            (9, 24),
        ] {
            let analytic = grads.parameter(k)[index] as f64;
            let v = net.parameters_mut()[k].get(index);
            net.parameters_mut()[k].set(index, v + h);
            let up = loss(&net);
            net.parameters_mut()[k].set(index, v - h);
            let down = loss(&net);
            net.parameters_mut()[k].set(index, v);
            let numeric = (up - down) / (2.0 * h as f64);
            // ReLU and max-pool kinks make finite differences inexact near them: 5% slack.
            assert!(
                (numeric - analytic).abs() <= 2e-3 + 5e-2 * analytic.abs(),
                "parameter {k}[{index}]: analytic {analytic}, numeric {numeric}"
            );
        }
    }
}
