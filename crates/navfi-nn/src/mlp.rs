//! Multi-layer perceptrons (linear layers with ReLU between them) on fault sites.
//!
//! Every layer `fcK` (K from 1) holds its weights (`fcK.weights`, outputs x inputs, row
//! major) and bias (`fcK.bias`) in buffers of the weight format. Inference of one input goes
//! through buffers too: `input`, `fcK.activation` after each hidden layer's ReLU, and
//! `output`, in the activation format, each written, then handed to a hook (where dynamic
//! faults are injected), then read by the next layer. Training passes on batches compute in
//! f32 scratch space from the weights' views: faults in training strike the weights.

use crate::error::{Error, Result};
use crate::kernels::{affine, affine_backward, relu, relu_backward};
use crate::optim::{Optimizer, OptimizerState, Touched};
use navfi_core::{Buffer, Format};
use rand::{Rng, RngExt};

/// Layer widths: inputs, hidden layers, outputs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Shape {
    /// Input features.
    pub inputs: usize,
    /// Widths of the hidden layers.
    pub hidden: Vec<usize>,
    /// Outputs.
    pub outputs: usize,
}

impl Shape {
    /// Every site of an [`Mlp`] of this shape with its length in words, as [`Mlp::new`]
    /// names them (`fcK.weights`, `fcK.bias`, `input`, `fcK.activation`, `output`), without
    /// building one: what a campaign checks counts against before any trial.
    pub fn site_words(&self) -> Vec<(String, usize)> {
        let widths: Vec<usize> = std::iter::once(self.inputs)
            .chain(self.hidden.iter().copied())
            .chain(std::iter::once(self.outputs))
            .collect();
        let mut sites = Vec::new();
        for (k, pair) in widths.windows(2).enumerate() {
            sites.push((
                format!("fc{}.weights", k + 1),
                pair[0].saturating_mul(pair[1]),
            ));
            sites.push((format!("fc{}.bias", k + 1), pair[1]));
        }
        sites.push(("input".into(), self.inputs));
        for (k, &width) in self.hidden.iter().enumerate() {
            sites.push((format!("fc{}.activation", k + 1), width));
        }
        sites.push(("output".into(), self.outputs));
        sites
    }
}

/// The formats of a network's buffers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Formats {
    /// Weights and biases.
    pub weights: Format,
    /// Input, activations and output of inference.
    pub activations: Format,
}

impl Formats {
    /// One format for every buffer.
    pub fn uniform(format: Format) -> Self {
        Self {
            weights: format,
            activations: format,
        }
    }
}

/// One linear layer.
#[derive(Debug, Clone, PartialEq)]
pub struct Linear {
    /// Outputs x inputs, row major.
    pub weights: Buffer,
    /// One per output.
    pub bias: Buffer,
}

impl Linear {
    /// Number of inputs.
    pub fn inputs(&self) -> usize {
        self.weights.len() / self.bias.len()
    }

    /// Number of outputs.
    pub fn outputs(&self) -> usize {
        self.bias.len()
    }
}

/// An MLP; see the [module docs](self).
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    layers: Vec<Linear>,
    input: Buffer,
    activations: Vec<Buffer>,
    output: Buffer,
    scratch: Vec<f32>,
}

/// What a batch forward pass keeps for the backward pass: the values entering each layer,
/// then the output. After a one-hot pass the input is kept as its hot indices only.
#[derive(Debug, Clone, Default)]
pub struct Cache {
    values: Vec<Vec<f32>>,
    batch: usize,
    /// The hot input index of each row, after [`Mlp::forward_batch_one_hot`]; empty after
    /// [`Mlp::forward_batch`].
    hot: Vec<u32>,
    /// A one-hot pass's distinct hot indices in first-seen order, each row's place among
    /// them, and scratch marking the indices seen (every entry `u32::MAX` between passes).
    distinct: Vec<u32>,
    row_of: Vec<u32>,
    seen: Vec<u32>,
}

impl Cache {
    /// The network's outputs of the last pass (batch x outputs).
    pub fn output(&self) -> &[f32] {
        self.values.last().map_or(&[], |v| &v[..])
    }
}

/// Gradients of every layer's weights and bias.
#[derive(Debug, Clone, Default)]
pub struct Gradients {
    layers: Vec<(Vec<f32>, Vec<f32>)>,
    scratch: Vec<Vec<f32>>,
    /// After a backward pass of a one-hot batch: the first layer's input columns it touched
    /// (sorted, distinct); the first layer's weight gradient is zero outside them.
    touched: Vec<u32>,
    /// Whether the first layer's weight gradient is known zero outside `touched` (so the
    /// next one-hot pass clears those columns only, not the whole matrix).
    first_layer_sparse: bool,
    /// The first layer's weight gradient of a one-hot pass, inputs x outputs: each row's
    /// output gradient adds to one contiguous row here instead of a strided column.
    transposed: Vec<f32>,
}

impl Gradients {
    /// Where the gradient of parameter buffer `index` (weights, bias of each layer, in
    /// order) may be non-zero.
    pub fn touched(&self, index: usize) -> Touched<'_> {
        match (index, self.first_layer_sparse, self.layers.first()) {
            (0, true, Some((weights, bias))) => Touched::Columns {
                row_length: weights.len() / bias.len(),
                columns: &self.touched,
            },
            _ => Touched::All,
        }
    }
}

impl Mlp {
    /// A network of `shape` with weights drawn uniformly in +-sqrt(6 / (inputs + outputs))
    /// (Glorot) and zero biases, rounded to the weight format.
    pub fn new<R: Rng + ?Sized>(shape: &Shape, formats: Formats, rng: &mut R) -> Result<Self> {
        let widths: Vec<usize> = std::iter::once(shape.inputs)
            .chain(shape.hidden.iter().copied())
            .chain(std::iter::once(shape.outputs))
            .collect();
        if let Some(layer) = widths.iter().position(|&w| w == 0) {
            return Err(Error::EmptyLayer { layer });
        }
        let mut layers = Vec::new();
        for (k, pair) in widths.windows(2).enumerate() {
            let (inputs, outputs) = (pair[0], pair[1]);
            let limit = (6.0 / (inputs + outputs) as f64).sqrt();
            let values: Vec<f32> = (0..inputs * outputs)
                .map(|_| rng.random_range(-limit..limit) as f32)
                .collect();
            layers.push(Linear {
                weights: Buffer::from_values(
                    format!("fc{}.weights", k + 1),
                    formats.weights,
                    &values,
                )?,
                bias: Buffer::new(format!("fc{}.bias", k + 1), formats.weights, outputs)?,
            });
        }
        let activations = shape
            .hidden
            .iter()
            .enumerate()
            .map(|(k, &width)| {
                Buffer::new(
                    format!("fc{}.activation", k + 1),
                    formats.activations,
                    width,
                )
            })
            .collect::<std::result::Result<_, _>>()?;
        Ok(Self {
            layers,
            input: Buffer::new("input", formats.activations, shape.inputs)?,
            activations,
            output: Buffer::new("output", formats.activations, shape.outputs)?,
            scratch: Vec::new(),
        })
    }

    /// The layers.
    pub fn layers(&self) -> &[Linear] {
        &self.layers
    }

    /// Number of outputs.
    pub fn outputs(&self) -> usize {
        self.output.len()
    }

    /// Number of inputs.
    pub fn inputs(&self) -> usize {
        self.input.len()
    }

    /// Every fault site: weights and biases of each layer, then input, activations, output.
    pub fn sites_mut(&mut self) -> Vec<&mut Buffer> {
        let mut sites: Vec<&mut Buffer> = Vec::new();
        for layer in &mut self.layers {
            sites.push(&mut layer.weights);
            sites.push(&mut layer.bias);
        }
        sites.push(&mut self.input);
        sites.extend(self.activations.iter_mut());
        sites.push(&mut self.output);
        sites
    }

    /// Every fault site, to read (the same order as [`sites_mut`](Self::sites_mut)).
    pub fn sites(&self) -> Vec<&Buffer> {
        let mut sites: Vec<&Buffer> = Vec::new();
        for layer in &self.layers {
            sites.push(&layer.weights);
            sites.push(&layer.bias);
        }
        sites.push(&self.input);
        sites.extend(self.activations.iter());
        sites.push(&self.output);
        sites
    }

    /// The parameter buffers (weights, bias of each layer, in order), to read.
    pub fn parameters(&self) -> Vec<&Buffer> {
        self.layers
            .iter()
            .flat_map(|l| [&l.weights, &l.bias])
            .collect()
    }

    /// The parameter buffers (weights, bias of each layer, in order).
    pub fn parameters_mut(&mut self) -> Vec<&mut Buffer> {
        self.layers
            .iter_mut()
            .flat_map(|l| [&mut l.weights, &mut l.bias])
            .collect()
    }

    /// Copies every parameter value of `other` (same shape) into this network's buffers,
    /// rounded to nearest (a target network's sync). Its own stuck bits stay forced.
    pub fn copy_parameters_from(&mut self, other: &Mlp) {
        for (mine, theirs) in self.layers.iter_mut().zip(&other.layers) {
            mine.weights.write(0, theirs.weights.values());
            mine.bias.write(0, theirs.bias.values());
        }
    }

    /// Inference of one input through the fault sites: `input` is written into the `input`
    /// buffer, each layer's result into its activation buffer (after ReLU) or the `output`
    /// buffer, and `hook` gets each of these buffers right after it is written and before it
    /// is read, to inject dynamic faults. Returns the output buffer's values. One-read faults
    /// armed by the hook end when the next pass writes the buffer.
    pub fn forward(&mut self, input: &[f32], hook: &mut dyn FnMut(&mut Buffer)) -> &[f32] {
        self.input.write(0, input);
        hook(&mut self.input);
        let last = self.layers.len() - 1;
        for k in 0..self.layers.len() {
            let layer = &self.layers[k];
            let source = if k == 0 {
                self.input.values()
            } else {
                self.activations[k - 1].values()
            };
            self.scratch.resize(layer.outputs(), 0.0);
            affine(
                source,
                layer.weights.values(),
                layer.bias.values(),
                &mut self.scratch,
                1,
            );
            let target = if k == last {
                &mut self.output
            } else {
                relu(&mut self.scratch);
                &mut self.activations[k]
            };
            target.write(0, &self.scratch);
            hook(target);
        }
        self.output.values()
    }

    /// A training pass on `batch` inputs (batch x inputs, row major) in f32 scratch, from
    /// the weights' current values; `cache` keeps what [`backward`](Self::backward) needs.
    pub fn forward_batch(&self, input: &[f32], batch: usize, cache: &mut Cache) {
        cache.values.resize(self.layers.len() + 1, Vec::new());
        cache.batch = batch;
        cache.hot.clear();
        cache.values[0].clear();
        cache.values[0].extend_from_slice(&input[..batch * self.inputs()]);
        self.forward_layers(0, cache);
    }

    /// As [`forward_batch`](Self::forward_batch) on one-hot inputs, row `b` all zeros but a
    /// 1.0 at `hot[b]`, with the same results to the bit: the first layer gathers a weight
    /// column a row (the input matrix is never built), and each distinct index is passed
    /// once, its rows copies. Panics if an index is not below [`inputs`](Self::inputs).
    pub fn forward_batch_one_hot(&self, hot: &[u32], cache: &mut Cache) {
        let batch = hot.len();
        let first = &self.layers[0];
        let (inputs, outputs) = (first.inputs(), first.outputs());
        // Rows of one state are the same numbers: each distinct state is passed once, in
        // first-seen order, and its rows copied (a batch of 64 on a 5 x 5 map holds at most
        // 25 states).
        cache.seen.resize(inputs, u32::MAX);
        cache.distinct.clear();
        cache.row_of.clear();
        for &i in hot {
            assert!((i as usize) < inputs, "hot index {i} of {inputs} inputs");
            let seen = &mut cache.seen[i as usize];
            if *seen == u32::MAX {
                *seen = cache.distinct.len() as u32;
                cache.distinct.push(i);
            }
            cache.row_of.push(*seen);
        }
        for &i in &cache.distinct {
            cache.seen[i as usize] = u32::MAX;
        }
        cache.values.resize(self.layers.len() + 1, Vec::new());
        cache.batch = cache.distinct.len();
        cache.hot.clear();
        cache.hot.extend_from_slice(hot);
        cache.values[0].clear();
        let (weights, bias) = (first.weights.values(), first.bias.values());
        let out = &mut cache.values[1];
        out.resize(cache.distinct.len() * outputs, 0.0);
        for (y, &i) in out.chunks_exact_mut(outputs).zip(&cache.distinct) {
            let i = i as usize;
            // `bias + weight * 1.0`, as the sparse path of `affine` computes it.
            for (o, (y, &b)) in y.iter_mut().zip(bias).enumerate() {
                *y = b + weights[o * inputs + i];
            }
        }
        if self.layers.len() > 1 {
            relu(out);
        }
        self.forward_layers(1, cache);
        // Every row from its state's: row b's state was first seen at or before b, so
        // filling from the last row down never overwrites a row still to be read.
        for values in &mut cache.values[1..] {
            let width = values.len() / cache.distinct.len().max(1);
            values.resize(batch * width, 0.0);
            for (b, &from) in cache.row_of.iter().enumerate().rev() {
                let from = from as usize;
                if from != b {
                    values.copy_within(from * width..(from + 1) * width, b * width);
                }
            }
        }
        cache.batch = batch;
    }

    /// The batch pass from layer `from` on: `cache.values[from]` holds that layer's input.
    fn forward_layers(&self, from: usize, cache: &mut Cache) {
        let batch = cache.batch;
        let last = self.layers.len() - 1;
        for (k, layer) in self.layers.iter().enumerate().skip(from) {
            let (before, after) = cache.values.split_at_mut(k + 1);
            let out = &mut after[0];
            out.resize(batch * layer.outputs(), 0.0);
            affine(
                &before[k],
                layer.weights.values(),
                layer.bias.values(),
                out,
                batch,
            );
            if k != last {
                relu(out);
            }
        }
    }

    /// Gradients of a loss whose gradient with respect to the last pass's outputs is
    /// `grad_output` (batch x outputs), into `gradients`.
    pub fn backward(&self, cache: &Cache, grad_output: &[f32], gradients: &mut Gradients) {
        let batch = cache.batch;
        let count = self.layers.len();
        gradients.layers.resize(count, (Vec::new(), Vec::new()));
        gradients.scratch.resize(count + 1, Vec::new());
        gradients.scratch[count].clear();
        gradients.scratch[count].extend_from_slice(grad_output);
        for k in (0..count).rev() {
            let layer = &self.layers[k];
            let (gw, gb) = &mut gradients.layers[k];
            gw.resize(layer.weights.len(), 0.0);
            gb.resize(layer.bias.len(), 0.0);
            let (below, above) = gradients.scratch.split_at_mut(k + 1);
            let grad_here = &above[0];
            if k == 0 && !cache.hot.is_empty() {
                one_hot_backward(
                    cache,
                    grad_here,
                    layer.inputs(),
                    gw,
                    gb,
                    &mut gradients.touched,
                    gradients.first_layer_sparse,
                    &mut gradients.transposed,
                );
                gradients.first_layer_sparse = true;
                continue;
            }
            let grad_input = if k > 0 {
                below[k].resize(batch * layer.inputs(), 0.0);
                Some(&mut below[k][..])
            } else {
                None
            };
            affine_backward(
                &cache.values[k],
                layer.weights.values(),
                grad_here,
                gw,
                gb,
                grad_input,
                batch,
            );
            if k > 0 {
                relu_backward(&cache.values[k], &mut below[k]);
            } else {
                gradients.first_layer_sparse = false;
            }
        }
    }

    /// A fresh optimizer state for this network's parameters.
    pub fn optimizer(&self, optimizer: Optimizer) -> OptimizerState {
        let lengths: Vec<usize> = self
            .layers
            .iter()
            .flat_map(|l| [l.weights.len(), l.bias.len()])
            .collect();
        OptimizerState::new(optimizer, &lengths)
    }

    /// Applies `gradients` with `state`'s optimizer, writing the new weights with stochastic
    /// rounding from `rng` (buffers in [`parameters`](Self::parameters) order; after a
    /// one-hot pass [`Optimizer::LazyAdam`] updates the first layer's touched columns only).
    pub fn apply<R: Rng + ?Sized>(
        &mut self,
        state: &mut OptimizerState,
        gradients: &Gradients,
        rng: &mut R,
    ) {
        state.begin_step();
        for (k, layer) in self.layers.iter_mut().enumerate() {
            let (w, b) = &gradients.layers[k];
            state.update(2 * k, &mut layer.weights, w, gradients.touched(2 * k), rng);
            state.update(
                2 * k + 1,
                &mut layer.bias,
                b,
                gradients.touched(2 * k + 1),
                rng,
            );
        }
    }

    /// The gradient of layer `k`'s weights and bias from the last backward pass (after a
    /// one-hot pass the first layer's weight gradient is zero outside the touched columns).
    pub fn gradient(gradients: &Gradients, k: usize) -> (&[f32], &[f32]) {
        let (w, b) = &gradients.layers[k];
        (w, b)
    }
}

/// The first layer's gradients on one-hot inputs, as [`affine_backward`] computes them on the
/// full input (each row adds its output gradient to its hot column, rows in order), writing
/// only the columns the batch touches: the columns of the last such pass are cleared first
/// (`was_sparse`; else the whole matrix). `touched` becomes the pass's distinct columns
/// (found by the forward pass, `cache.distinct`), sorted.
/// The sums run in `transposed` (inputs x outputs, contiguous a column), each entry from 0.0
/// in row order as in place, then are copied into their columns.
#[allow(clippy::too_many_arguments)]
fn one_hot_backward(
    cache: &Cache,
    grad_output: &[f32],
    inputs: usize,
    grad_weights: &mut [f32],
    grad_bias: &mut [f32],
    touched: &mut Vec<u32>,
    was_sparse: bool,
    transposed: &mut Vec<f32>,
) {
    let outputs = grad_bias.len();
    if was_sparse {
        for o in 0..outputs {
            let row = &mut grad_weights[o * inputs..(o + 1) * inputs];
            touched.iter().for_each(|&i| row[i as usize] = 0.0);
        }
    } else {
        grad_weights.fill(0.0);
    }
    // The pass's distinct states, sorted (the forward pass found them).
    touched.clear();
    touched.extend_from_slice(&cache.distinct);
    touched.sort_unstable();
    transposed.resize(inputs * outputs, 0.0);
    for &i in touched.iter() {
        let i = i as usize;
        transposed[i * outputs..(i + 1) * outputs].fill(0.0);
    }
    grad_bias.fill(0.0);
    for (&i, g) in cache.hot.iter().zip(grad_output.chunks_exact(outputs)) {
        grad_bias.iter_mut().zip(g).for_each(|(gb, &go)| *gb += go);
        let i = i as usize;
        transposed[i * outputs..(i + 1) * outputs]
            .iter_mut()
            .zip(g)
            .for_each(|(gw, &go)| *gw += go);
    }
    for &i in touched.iter() {
        let i = i as usize;
        for (o, &g) in transposed[i * outputs..(i + 1) * outputs]
            .iter()
            .enumerate()
        {
            grad_weights[o * inputs + i] = g;
        }
    }
}
