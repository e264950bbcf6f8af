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
    first: Vec<Vec<f32>>,
    second: Vec<Vec<f32>>,
    scratch: Vec<f32>,
}

impl OptimizerState {
    /// State for parameters of these lengths.
    pub fn new(optimizer: Optimizer, lengths: &[usize]) -> Self {
        Self {
            optimizer,
            step: 0,
            first: lengths.iter().map(|&n| vec![0.0; n]).collect(),
            second: lengths.iter().map(|&n| vec![0.0; n]).collect(),
            scratch: Vec::new(),
        }
    }

    /// Steps taken and the moments (first, second) of every parameter buffer: what a
    /// checkpoint must keep for a resumed run to continue exactly.
    pub fn moments(&self) -> (i32, &[Vec<f32>], &[Vec<f32>]) {
        (self.step, &self.first, &self.second)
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
        Ok(())
    }

    /// Changes the step size from the next step on (a schedule); the moments are kept.
    pub fn set_learning_rate(&mut self, rate: f32) {
        match &mut self.optimizer {
            Optimizer::Sgd { learning_rate } | Optimizer::Adam { learning_rate, .. } => {
                *learning_rate = rate
            }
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
        self.step += 1;
        for (index, (buffer, grad)) in parameters.iter_mut().zip(gradients).enumerate() {
            self.scratch.clear();
            self.scratch.extend_from_slice(buffer.values());
            match self.optimizer {
                Optimizer::Sgd { learning_rate } => {
                    for (w, &g) in self.scratch.iter_mut().zip(grad.iter()) {
                        *w -= learning_rate * g;
                    }
                }
                Optimizer::Adam {
                    learning_rate,
                    beta1,
                    beta2,
                    epsilon,
                } => {
                    let correction1 = 1.0 - beta1.powi(self.step);
                    let correction2 = 1.0 - beta2.powi(self.step);
                    let (m, v) = (&mut self.first[index], &mut self.second[index]);
                    for (((w, &g), m), v) in self
                        .scratch
                        .iter_mut()
                        .zip(grad.iter())
                        .zip(m.iter_mut())
                        .zip(v.iter_mut())
                    {
                        *m = flush_tiny(beta1 * *m + (1.0 - beta1) * g);
                        *v = flush_tiny(beta2 * *v + (1.0 - beta2) * g * g);
                        *w -= learning_rate * (*m / correction1)
                            / ((*v / correction2).sqrt() + epsilon);
                    }
                }
            }
            buffer.write_stochastic(0, &self.scratch, rng);
        }
    }
}
