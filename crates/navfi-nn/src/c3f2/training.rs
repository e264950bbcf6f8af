//! C3F2 training: batched passes that keep what the backward pass needs, gradients of every
//! parameter (or of fc1/fc2 alone, on cached conv features), and optimizer steps that write
//! back through the buffers.

use super::*;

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
        let gradients: Vec<&[f32]> = grads.parameters[HEAD_PARAMETERS..]
            .iter()
            .map(|g| &g[..])
            .collect();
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
