//! C3F2 training: batched passes that keep what the backward pass needs, gradients of every
//! parameter (or of fc1/fc2 alone, on cached conv features), and optimizer steps that write
//! back through the buffers.

use super::*;

/// What a training pass keeps for the backward pass, per sample of the batch, and how many
/// threads the passes that use it run on.
#[derive(Debug, Clone, Default)]
pub struct C3f2Cache {
    threads: usize,
    batch: usize,
    columns: [Vec<f32>; 3],
    conv: [Vec<f32>; 3],
    pool: [Vec<f32>; 2],
    argmax: [Vec<u32>; 2],
    hidden: Vec<f32>,
    output: Vec<f32>,
}

impl C3f2Cache {
    /// A cache whose passes ([`C3f2::forward_batch`], [`C3f2::backward`]) split the batch's
    /// convolutions over `threads` threads (0 counts as 1, as [`Default`]'s). Each sample is
    /// computed as on one thread and every gradient is summed over the samples in their
    /// order, so the numbers are the same to the bit whatever the count; fc1 and fc2, batched
    /// products, stay on the calling thread.
    pub fn with_threads(threads: usize) -> Self {
        Self {
            threads,
            ..Self::default()
        }
    }

    /// Sets the threads its passes run on (0 counts as 1): the numbers stay the same.
    pub fn set_threads(&mut self, threads: usize) {
        self.threads = threads;
    }

    /// The threads its passes run on, at least 1.
    pub fn threads(&self) -> usize {
        self.threads.max(1)
    }

    /// The outputs of the last training pass (batch x 25).
    pub fn output(&self) -> &[f32] {
        &self.output
    }
}

/// The forward pass's per-sample arrays of a run of consecutive samples, to fill.
struct ForwardRun<'c> {
    columns: [&'c mut [f32]; 3],
    conv: [&'c mut [f32]; 3],
    pool: [&'c mut [f32]; 2],
    argmax: [&'c mut [u32]; 2],
}

/// Splits the first `len` values off `slot`.
fn take_front<'c, T>(slot: &mut &'c mut [T], len: usize) -> &'c mut [T] {
    let (head, tail) = std::mem::take(slot).split_at_mut(len);
    *slot = tail;
    head
}

impl<'c> ForwardRun<'c> {
    /// Every sample's arrays of `cache` (sized for its batch).
    fn of(cache: &'c mut C3f2Cache) -> Self {
        let [c0, c1, c2] = &mut cache.columns;
        let [v0, v1, v2] = &mut cache.conv;
        let [p0, p1] = &mut cache.pool;
        let [a0, a1] = &mut cache.argmax;
        Self {
            columns: [c0, c1, c2],
            conv: [v0, v1, v2],
            pool: [p0, p1],
            argmax: [a0, a1],
        }
    }

    /// The arrays of the first `samples` samples, split off.
    fn split_front(&mut self, samples: usize) -> ForwardRun<'c> {
        ForwardRun {
            columns: std::array::from_fn(|k| {
                take_front(&mut self.columns[k], samples * CONVS[k].columns())
            }),
            conv: std::array::from_fn(|k| {
                take_front(&mut self.conv[k], samples * CONVS[k].outputs())
            }),
            pool: std::array::from_fn(|k| {
                take_front(&mut self.pool[k], samples * POOLS[k].outputs())
            }),
            argmax: std::array::from_fn(|k| {
                take_front(&mut self.argmax[k], samples * POOLS[k].outputs())
            }),
        }
    }
}

/// `values[b]` of a per-sample array of `len` values, to write.
fn sample_mut(values: &mut [f32], b: usize, len: usize) -> &mut [f32] {
    &mut values[b * len..(b + 1) * len]
}

/// The batch `0..batch` in runs of consecutive samples, one a thread of `threads` (at most
/// `batch` runs): `(first sample, samples)`, in order.
fn runs(batch: usize, threads: usize) -> impl Iterator<Item = (usize, usize)> {
    let per = batch.div_ceil(threads.clamp(1, batch.max(1))).max(1);
    (0..batch)
        .step_by(per)
        .map(move |first| (first, per.min(batch - first)))
}

/// Gradients of every parameter buffer, in [`C3f2::parameters_mut`] order, and scratch.
#[derive(Debug, Clone, Default)]
pub struct C3f2Gradients {
    parameters: Vec<Vec<f32>>,
    hidden: Vec<f32>,
    features: Vec<f32>,
    /// The gradients of conv1's and conv2's outputs (after their ReLU), every sample.
    conv_outputs: [Vec<f32>; 2],
    /// Scratch of each thread of a backward pass.
    scratch: Vec<ConvScratch>,
}

/// A thread's scratch for the convolutions' input gradients.
#[derive(Debug, Clone, Default)]
struct ConvScratch {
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
            cache.columns[k].resize(batch * s.columns(), 0.0);
            cache.conv[k].resize(batch * s.outputs(), 0.0);
        }
        for (k, pool) in POOLS.iter().enumerate() {
            cache.pool[k].resize(batch * pool.outputs(), 0.0);
            cache.argmax[k].resize(batch * pool.outputs(), 0);
        }
        // Runs of samples on threads of their own (the last on this one): each sample's
        // convolutions read only its own arrays.
        let threads = cache.threads();
        let mut rest = ForwardRun::of(cache);
        std::thread::scope(|scope| {
            for (first, samples) in runs(batch, threads) {
                let run = rest.split_front(samples);
                let input = &inputs[first * INPUTS..(first + samples) * INPUTS];
                if first + samples < batch {
                    scope.spawn(move || self.forward_run(input, run, samples));
                } else {
                    self.forward_run(input, run, samples);
                }
            }
        });
        self.head_pass(cache);
    }

    /// The convolutions of a run of `samples` samples (`inputs` theirs alone) into `run`.
    fn forward_run(&self, inputs: &[f32], run: ForwardRun<'_>, samples: usize) {
        let ForwardRun {
            columns: [c0, c1, c2],
            conv: [v0, v1, v2],
            pool: [p0, p1],
            argmax: [a0, a1],
        } = run;
        let [(c0n, v0n), (c1n, v1n), (c2n, v2n)] = CONVS.map(|s| (s.columns(), s.outputs()));
        let (p0n, p1n) = (POOLS[0].outputs(), POOLS[1].outputs());
        for b in 0..samples {
            self.conv_sample(
                0,
                sample(inputs, b, INPUTS),
                sample_mut(c0, b, c0n),
                sample_mut(v0, b, v0n),
                Some((sample_mut(p0, b, p0n), &mut a0[b * p0n..(b + 1) * p0n])),
            );
            self.conv_sample(
                1,
                sample(p0, b, p0n),
                sample_mut(c1, b, c1n),
                sample_mut(v1, b, v1n),
                Some((sample_mut(p1, b, p1n), &mut a1[b * p1n..(b + 1) * p1n])),
            );
            self.conv_sample(
                2,
                sample(p1, b, p1n),
                sample_mut(c2, b, c2n),
                sample_mut(v2, b, v2n),
                None,
            );
        }
    }

    /// Convolution `k` of one sample from `source`, its ReLU, and for conv1 and conv2 the
    /// max-pool after it.
    fn conv_sample(
        &self,
        k: usize,
        source: &[f32],
        columns: &mut [f32],
        conv: &mut [f32],
        pooled: Option<(&mut [f32], &mut [u32])>,
    ) {
        let p = &self.convs[k];
        conv_forward(
            source,
            p.weights.values(),
            p.bias.values(),
            &CONVS[k],
            columns,
            conv,
        );
        relu(conv);
        if let Some((pool, argmax)) = pooled {
            max_pool(conv, &POOLS[k], pool, argmax);
        }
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
        let threads = cache.threads();
        // The gradients of conv1's and conv2's outputs, sample by sample (each reads only
        // its own numbers), on runs of samples a thread.
        let below = [CONVS[0].outputs(), CONVS[1].outputs()];
        let C3f2Gradients {
            parameters,
            features: grad_features,
            conv_outputs,
            scratch,
            ..
        } = grads;
        for (outputs, &n) in conv_outputs.iter_mut().zip(&below) {
            outputs.resize(batch * n, 0.0);
        }
        scratch.resize(threads, ConvScratch::default());
        let grad_features = &grad_features[..];
        {
            let [out0, out1] = conv_outputs;
            let (mut rest0, mut rest1) = (&mut out0[..], &mut out1[..]);
            let mut scratches = scratch.iter_mut();
            std::thread::scope(|scope| {
                for (first, samples) in runs(batch, threads) {
                    let g0 = take_front(&mut rest0, samples * below[0]);
                    let g1 = take_front(&mut rest1, samples * below[1]);
                    let scratch = scratches.next().expect("a scratch a thread");
                    let mut work = move || {
                        self.conv_output_gradients(
                            cache,
                            grad_features,
                            (first, samples),
                            [g0, g1],
                            scratch,
                        )
                    };
                    if first + samples < batch {
                        scope.spawn(work);
                    } else {
                        work();
                    }
                }
            });
        }
        // The weight gradients: each convolution's summed over the samples in order, the
        // convolutions on threads of their own.
        let [w0, b0, w1, b1, w2, b2, ..] = &mut parameters[..] else {
            unreachable!("ten parameter buffers")
        };
        let [out0, out1] = &*conv_outputs;
        let layers: [(&[f32], &mut [f32], &mut [f32]); 3] = [
            (&out0[..], &mut w0[..], &mut b0[..]),
            (&out1[..], &mut w1[..], &mut b1[..]),
            (grad_features, &mut w2[..], &mut b2[..]),
        ];
        let sum = |k: usize, (outputs, gw, gb): (&[f32], &mut [f32], &mut [f32])| {
            let s = &CONVS[k];
            for b in 0..batch {
                crate::conv::conv_weight_gradients(
                    sample(&cache.columns[k], b, s.columns()),
                    sample(outputs, b, s.outputs()),
                    s,
                    gw,
                    gb,
                );
            }
        };
        let [conv1, conv2, conv3] = layers;
        match threads {
            1 => {
                sum(0, conv1);
                sum(1, conv2);
                sum(2, conv3);
            }
            // conv1's and conv2's sums cost about the same (8.8 and 9.8 M multiply-adds a
            // sample), conv3's a fifteenth of either.
            2 => std::thread::scope(|scope| {
                scope.spawn(|| sum(0, conv1));
                sum(1, conv2);
                sum(2, conv3);
            }),
            _ => std::thread::scope(|scope| {
                scope.spawn(|| sum(0, conv1));
                scope.spawn(|| sum(2, conv3));
                sum(1, conv2);
            }),
        }
    }

    /// The gradients of conv1's and conv2's outputs (after their ReLU) for the samples
    /// `first..first + samples`, from conv3's (`grad_features`, every sample), into
    /// `outputs` (those samples' alone).
    fn conv_output_gradients(
        &self,
        cache: &C3f2Cache,
        grad_features: &[f32],
        (first, samples): (usize, usize),
        outputs: [&mut [f32]; 2],
        scratch: &mut ConvScratch,
    ) {
        let [out0, out1] = outputs;
        for i in 0..samples {
            let b = first + i;
            let mut grad_output = sample(grad_features, b, FCS[0].0);
            for (k, out) in [(2, &mut *out1), (1, &mut *out0)] {
                let s = &CONVS[k];
                let pool = &POOLS[k - 1];
                scratch.pool.resize(pool.outputs(), 0.0);
                scratch.columns.resize(s.columns(), 0.0);
                crate::conv::conv_input_gradient(
                    self.convs[k].weights.values(),
                    grad_output,
                    s,
                    &mut scratch.pool,
                    &mut scratch.columns,
                );
                let n = CONVS[k - 1].outputs();
                let grad = sample_mut(out, i, n);
                crate::conv::max_pool_backward(
                    &scratch.pool,
                    sample_u32(&cache.argmax[k - 1], b, pool.outputs()),
                    grad,
                );
                crate::kernels::relu_backward(sample(&cache.conv[k - 1], b, n), grad);
                grad_output = grad;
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
