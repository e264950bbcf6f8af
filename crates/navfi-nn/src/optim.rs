//! Optimizers. The parameters' words are their only copy, so every update is written back
//! into the weight buffers in their format (stochastic rounding: an update smaller than half a
//! step still moves the weight in expectation) and stuck bits are forced again.

use navfi_core::Buffer;
use rand::Rng;

/// An optimizer and its settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Optimizer {
    /// `w -= learning_rate * g`.
    Sgd {
        /// Step size.
        learning_rate: f32,
    },
    /// Adam (Kingma & Ba) with bias correction; moments are kept in f32, not as fault sites.
    Adam {
        /// Step size.
        learning_rate: f32,
        /// First-moment decay.
        beta1: f32,
        /// Second-moment decay.
        beta2: f32,
        /// Added to the root of the second moment.
        epsilon: f32,
    },
    /// TensorFlow's LazyAdam: in a buffer whose gradient touched only some columns (the
    /// first layer of a network on one-hot inputs: the states in the batch), the moments and
    /// weights of those columns only move; untouched weights keep their words and moments
    /// (no momentum drift, and no stochastic rounding draw, for a state the batch did not
    /// visit). Every buffer uses TensorFlow's form of the step, with the bias corrections
    /// folded into the step size, `w -= lr * sqrt(1 - beta2^t) / (1 - beta1^t) * m /
    /// (sqrt(v) + epsilon)`: one division and one root an entry where Adam's form has three
    /// divisions. Its results are not Adam's, even where every column is touched.
    LazyAdam {
        /// Step size.
        learning_rate: f32,
        /// First-moment decay.
        beta1: f32,
        /// Second-moment decay.
        beta2: f32,
        /// Added to the root of the second moment.
        epsilon: f32,
    },
}

/// Which entries of a parameter buffer a gradient touched: what lets [`Optimizer::LazyAdam`]
/// skip the rest.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Touched<'a> {
    /// Every entry (a dense gradient).
    All,
    /// A row-major matrix of rows of `row_length` whose gradient is zero outside `columns`
    /// (sorted, distinct, each below `row_length`).
    Columns {
        /// Entries a row.
        row_length: usize,
        /// The touched columns.
        columns: &'a [u32],
    },
}

impl Optimizer {
    /// Adam with the usual constants and this step size.
    pub fn adam(learning_rate: f32) -> Self {
        Self::Adam {
            learning_rate,
            beta1: 0.9,
            beta2: 0.999,
            epsilon: 1e-8,
        }
    }

    /// [`Optimizer::LazyAdam`] with the usual constants (those of [`adam`](Self::adam)) and
    /// this step size.
    pub fn lazy_adam(learning_rate: f32) -> Self {
        let Self::Adam {
            beta1,
            beta2,
            epsilon,
            ..
        } = Self::adam(learning_rate)
        else {
            unreachable!("adam() is Adam")
        };
        Self::LazyAdam {
            learning_rate,
            beta1,
            beta2,
            epsilon,
        }
    }
}

/// Zero for magnitudes below 1e-30. Moments of parameters whose gradient stays zero (the
/// first layer's columns of states a batch did not visit) decay geometrically into subnormal
/// floats, which cost about 100 cycles an operation here: Adam on the Grid World network took
/// 27 ns a parameter before this flush. The update such a moment makes is far below any
/// format's step.
#[inline]
fn flush_tiny(value: f32) -> f32 {
    if value.abs() < 1e-30 { 0.0 } else { value }
}

/// The optimizer's running state for one set of parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct OptimizerState {
    optimizer: Optimizer,
    step: i32,
    /// Adam's bias corrections `1 - beta^step` for the current step (0 for SGD), worked out
    /// once a step rather than once a buffer.
    corrections: (f32, f32),
    first: Vec<Vec<f32>>,
    second: Vec<Vec<f32>>,
    scratch: Vec<f32>,
    /// The touched entries of a lazy update.
    indices: Vec<u32>,
}

impl OptimizerState {
    /// State for parameters of these lengths.
    pub fn new(optimizer: Optimizer, lengths: &[usize]) -> Self {
        Self {
            optimizer,
            step: 0,
            corrections: corrections(optimizer, 0),
            first: lengths.iter().map(|&n| vec![0.0; n]).collect(),
            second: lengths.iter().map(|&n| vec![0.0; n]).collect(),
            scratch: Vec::new(),
            indices: Vec::new(),
        }
    }

    /// Steps taken and the moments (first, second) of every parameter buffer: what a
    /// checkpoint must keep for a resumed run to continue exactly.
    pub fn moments(&self) -> (i32, &[Vec<f32>], &[Vec<f32>]) {
        (self.step, &self.first, &self.second)
    }

    /// The moments (first, second) of every parameter buffer, to change in place: a
    /// learner whose moments are fault sites keeps them in buffers and copies them here
    /// before each step (lengths are fixed: a slice of the state's own vectors).
    pub fn moments_mut(&mut self) -> (&mut [Vec<f32>], &mut [Vec<f32>]) {
        (&mut self.first, &mut self.second)
    }

    /// Restores [`moments`](Self::moments); `Err` (nothing changed) when their shapes are not
    /// this state's.
    pub fn restore_moments(
        &mut self,
        step: i32,
        first: Vec<Vec<f32>>,
        second: Vec<Vec<f32>>,
    ) -> Result<(), String> {
        let shape = |m: &[Vec<f32>]| m.iter().map(Vec::len).collect::<Vec<_>>();
        if shape(&first) != shape(&self.first) || shape(&second) != shape(&self.second) {
            return Err(format!(
                "optimizer moments of shape {:?} where this network has {:?}",
                shape(&first),
                shape(&self.first)
            ));
        }
        (self.step, self.first, self.second) = (step, first, second);
        self.corrections = corrections(self.optimizer, step);
        Ok(())
    }

    /// Changes the step size from the next step on (a schedule); the moments are kept.
    pub fn set_learning_rate(&mut self, rate: f32) {
        match &mut self.optimizer {
            Optimizer::Sgd { learning_rate }
            | Optimizer::Adam { learning_rate, .. }
            | Optimizer::LazyAdam { learning_rate, .. } => *learning_rate = rate,
        }
    }

    /// One step: each buffer in `parameters` moves against its gradient in `gradients`, and
    /// the new values are written with stochastic rounding from `rng`.
    pub fn step<R: Rng + ?Sized>(
        &mut self,
        parameters: &mut [&mut Buffer],
        gradients: &[&[f32]],
        rng: &mut R,
    ) {
        self.begin_step();
        for (index, (buffer, grad)) in parameters.iter_mut().zip(gradients).enumerate() {
            self.update(index, buffer, grad, Touched::All, rng);
        }
    }

    /// Starts a step: what [`update`](Self::update) then does to each buffer is that step's.
    pub fn begin_step(&mut self) {
        self.step += 1;
        self.corrections = corrections(self.optimizer, self.step);
    }

    /// The current step's update of parameter buffer number `index` (in the order of the
    /// lengths this state was made for) from its gradient `grad`, of which `touched` says
    /// where it may be non-zero; new values written with stochastic rounding from `rng`
    /// (one draw a written value, in index order). Only [`Optimizer::LazyAdam`] looks at
    /// `touched`. Panics if `index` or the lengths do not match this state's.
    pub fn update<R: Rng + ?Sized>(
        &mut self,
        index: usize,
        buffer: &mut Buffer,
        grad: &[f32],
        touched: Touched<'_>,
        rng: &mut R,
    ) {
        assert_eq!(buffer.len(), grad.len(), "a gradient for every parameter");
        match (self.optimizer, touched) {
            (
                Optimizer::LazyAdam {
                    learning_rate,
                    beta1,
                    beta2,
                    epsilon,
                },
                Touched::Columns {
                    row_length,
                    columns,
                },
            ) => {
                let adam = self.adam_constants(learning_rate, beta1, beta2, epsilon);
                // The touched entries' indices, row by row (index order), then their new
                // values in one pass of arithmetic and one of stochastic writes.
                self.indices.clear();
                for row in 0..buffer.len() / row_length {
                    let base = (row * row_length) as u32;
                    self.indices.extend(columns.iter().map(|&c| base + c));
                }
                let (m, v) = (&mut self.first[index], &mut self.second[index]);
                let values = buffer.values();
                self.scratch.clear();
                self.scratch.extend(self.indices.iter().map(|&i| {
                    let i = i as usize;
                    adam.moved_folded(values[i], grad[i], &mut m[i], &mut v[i])
                }));
                buffer.write_stochastic_at(&self.indices, &self.scratch, rng);
            }
            (
                Optimizer::Adam {
                    learning_rate,
                    beta1,
                    beta2,
                    epsilon,
                }
                | Optimizer::LazyAdam {
                    learning_rate,
                    beta1,
                    beta2,
                    epsilon,
                },
                _,
            ) => {
                let adam = self.adam_constants(learning_rate, beta1, beta2, epsilon);
                let folded = matches!(self.optimizer, Optimizer::LazyAdam { .. });
                self.scratch.clear();
                self.scratch.extend_from_slice(buffer.values());
                let (m, v) = (&mut self.first[index], &mut self.second[index]);
                let entries = self
                    .scratch
                    .iter_mut()
                    .zip(grad.iter())
                    .zip(m.iter_mut())
                    .zip(v.iter_mut());
                if folded {
                    entries.for_each(|(((w, &g), m), v)| *w = adam.moved_folded(*w, g, m, v));
                } else {
                    entries.for_each(|(((w, &g), m), v)| *w = adam.moved(*w, g, m, v));
                }
                buffer.write_stochastic(0, &self.scratch, rng);
            }
            (Optimizer::Sgd { learning_rate }, _) => {
                self.scratch.clear();
                self.scratch.extend_from_slice(buffer.values());
                for (w, &g) in self.scratch.iter_mut().zip(grad.iter()) {
                    *w -= learning_rate * g;
                }
                buffer.write_stochastic(0, &self.scratch, rng);
            }
        }
    }

    fn adam_constants(&self, learning_rate: f32, beta1: f32, beta2: f32, epsilon: f32) -> Adam {
        let (correction1, correction2) = self.corrections;
        Adam {
            learning_rate,
            beta1,
            beta2,
            epsilon,
            correction1,
            correction2,
            folded_step: learning_rate * correction2.sqrt() / correction1,
        }
    }
}

/// Adam's bias corrections `(1 - beta1^step, 1 - beta2^step)` (0 for SGD).
fn corrections(optimizer: Optimizer, step: i32) -> (f32, f32) {
    match optimizer {
        Optimizer::Adam { beta1, beta2, .. } | Optimizer::LazyAdam { beta1, beta2, .. } => {
            (1.0 - beta1.powi(step), 1.0 - beta2.powi(step))
        }
        Optimizer::Sgd { .. } => (0.0, 0.0),
    }
}

/// Adam's constants for one step, bias corrections included.
#[derive(Debug, Clone, Copy)]
struct Adam {
    learning_rate: f32,
    beta1: f32,
    beta2: f32,
    epsilon: f32,
    correction1: f32,
    correction2: f32,
    /// `learning_rate * sqrt(correction2) / correction1`: TensorFlow's step size.
    folded_step: f32,
}

impl Adam {
    /// Weight `w` moved by gradient `g` (Kingma and Ba's form), updating its moments.
    #[inline]
    fn moved(&self, w: f32, g: f32, m: &mut f32, v: &mut f32) -> f32 {
        *m = flush_tiny(self.beta1 * *m + (1.0 - self.beta1) * g);
        *v = flush_tiny(self.beta2 * *v + (1.0 - self.beta2) * g * g);
        w - self.learning_rate * (*m / self.correction1)
            / ((*v / self.correction2).sqrt() + self.epsilon)
    }

    /// Weight `w` moved by gradient `g` (TensorFlow's form, bias corrections folded into the
    /// step size), updating its moments.
    #[inline]
    fn moved_folded(&self, w: f32, g: f32, m: &mut f32, v: &mut f32) -> f32 {
        *m = flush_tiny(self.beta1 * *m + (1.0 - self.beta1) * g);
        *v = flush_tiny(self.beta2 * *v + (1.0 - self.beta2) * g * g);
        w - self.folded_step * *m / (v.sqrt() + self.epsilon)
    }
}
