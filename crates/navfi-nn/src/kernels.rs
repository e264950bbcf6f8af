//! Dense kernels on row-major `f32` slices: what layers compute with. Plain loops: for the
//! small shapes of Grid World policies they beat a GEMM call's overhead (measured in
//! ../shared/DEPENDENCIES.md), and they need no unsafe code. Rows of input that are mostly
//! zero (one-hot states) take a sparse path over their non-zero entries only.

/// Whether a row is sparse enough for the sparse paths (at most 1 in 8 entries non-zero).
#[inline]
fn sparse(row: &[f32]) -> bool {
    row.iter().filter(|&&v| v != 0.0).count() * 8 <= row.len()
}

/// `output[b][o] = bias[o] + sum_i weights[o][i] * input[b][i]` for `batch` rows.
pub fn affine(input: &[f32], weights: &[f32], bias: &[f32], output: &mut [f32], batch: usize) {
    let (outputs, inputs) = (bias.len(), weights.len() / bias.len());
    for b in 0..batch {
        let x = &input[b * inputs..(b + 1) * inputs];
        let y = &mut output[b * outputs..(b + 1) * outputs];
        if sparse(x) {
            y.copy_from_slice(bias);
            for (i, &xi) in x.iter().enumerate().filter(|(_, v)| **v != 0.0) {
                for (o, y) in y.iter_mut().enumerate() {
                    *y += weights[o * inputs + i] * xi;
                }
            }
            continue;
        }
        for (o, y) in y.iter_mut().enumerate() {
            let row = &weights[o * inputs..(o + 1) * inputs];
            *y = bias[o] + dot(row, x);
        }
    }
}

/// The dot product, in four independent sums so the loop vectorises.
#[inline]
pub fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut sums = [0.0f32; 4];
    let (a_chunks, b_chunks) = (a.chunks_exact(4), b.chunks_exact(4));
    let (a_rest, b_rest) = (a_chunks.remainder(), b_chunks.remainder());
    for (x, y) in a_chunks.zip(b_chunks) {
        for k in 0..4 {
            sums[k] += x[k] * y[k];
        }
    }
    let tail: f32 = a_rest.iter().zip(b_rest).map(|(x, y)| x * y).sum();
    (sums[0] + sums[1]) + (sums[2] + sums[3]) + tail
}

/// Gradients of [`affine`]: `grad_weights[o][i] = sum_b grad_output[b][o] * input[b][i]`,
/// `grad_bias[o] = sum_b grad_output[b][o]`, and (if given)
/// `grad_input[b][i] = sum_o grad_output[b][o] * weights[o][i]`. Overwrites its outputs.
pub fn affine_backward(
    input: &[f32],
    weights: &[f32],
    grad_output: &[f32],
    grad_weights: &mut [f32],
    grad_bias: &mut [f32],
    grad_input: Option<&mut [f32]>,
    batch: usize,
) {
    let (outputs, inputs) = (grad_bias.len(), weights.len() / grad_bias.len());
    grad_weights.fill(0.0);
    grad_bias.fill(0.0);
    for b in 0..batch {
        let x = &input[b * inputs..(b + 1) * inputs];
        let g = &grad_output[b * outputs..(b + 1) * outputs];
        grad_bias.iter_mut().zip(g).for_each(|(gb, &go)| *gb += go);
        if sparse(x) {
            for (i, &xi) in x.iter().enumerate().filter(|(_, v)| **v != 0.0) {
                for (o, &go) in g.iter().enumerate() {
                    grad_weights[o * inputs + i] += go * xi;
                }
            }
            continue;
        }
        for_each_nonzero(g, |o, go| {
            for (w, &xi) in grad_weights[o * inputs..(o + 1) * inputs].iter_mut().zip(x) {
                *w += go * xi;
            }
        });
    }
    if let Some(grad_input) = grad_input {
        grad_input.fill(0.0);
        for b in 0..batch {
            let g = &grad_output[b * outputs..(b + 1) * outputs];
            let gi = &mut grad_input[b * inputs..(b + 1) * inputs];
            for_each_nonzero(g, |o, go| {
                for (x, &w) in gi.iter_mut().zip(&weights[o * inputs..(o + 1) * inputs]) {
                    *x += go * w;
                }
            });
        }
    }
}

/// Outputs up to which [`for_each_nonzero`] gathers the non-zero ones first.
const GATHERED_OUTPUTS: usize = 32;

/// Calls `f(o, g[o])` for every `o` with `g[o] != 0.0` (NaN included), in increasing `o`.
/// A short row's non-zero entries are gathered first without a branch an entry: a DQN's
/// loss touches one action of each row, at random, and a branch on each output mispredicts
/// about once a row.
#[inline]
fn for_each_nonzero(g: &[f32], mut f: impl FnMut(usize, f32)) {
    if g.len() <= GATHERED_OUTPUTS {
        let mut found = [0u8; GATHERED_OUTPUTS];
        let mut count = 0;
        for (o, &go) in g.iter().enumerate() {
            // count <= o < g.len(): always in range.
            found[count] = o as u8;
            count += usize::from(go != 0.0);
        }
        for &o in &found[..count] {
            f(usize::from(o), g[usize::from(o)]);
        }
    } else {
        for (o, &go) in g.iter().enumerate() {
            if go != 0.0 {
                f(o, go);
            }
        }
    }
}

/// ReLU in place.
pub fn relu(values: &mut [f32]) {
    values.iter_mut().for_each(|v| *v = v.max(0.0));
}

/// ReLU's backward: zeroes `grad` where the forward output was not positive.
pub fn relu_backward(output: &[f32], grad: &mut [f32]) {
    // A select, not a branch, so the loop vectorises.
    grad.iter_mut()
        .zip(output)
        .for_each(|(g, &y)| *g = if y <= 0.0 { 0.0 } else { *g });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn affine_by_hand() {
        // 2 outputs, 3 inputs, batch 2.
        let w = [1.0, 2.0, 3.0, -1.0, 0.5, 0.0];
        let bias = [0.5, -0.5];
        let x = [1.0, 1.0, 1.0, 2.0, 0.0, -1.0];
        let mut y = [0.0; 4];
        affine(&x, &w, &bias, &mut y, 2);
        assert_eq!(y, [6.5, -1.0, -0.5, -2.5]);
        let go = [1.0, 0.0, 0.0, 2.0];
        let (mut gw, mut gb, mut gx) = ([0.0; 6], [0.0; 2], [0.0; 6]);
        affine_backward(&x, &w, &go, &mut gw, &mut gb, Some(&mut gx), 2);
        assert_eq!(gb, [1.0, 2.0]);
        assert_eq!(gw, [1.0, 1.0, 1.0, 4.0, 0.0, -2.0]);
        assert_eq!(gx, [1.0, 2.0, 3.0, -2.0, 1.0, 0.0]);
    }

    #[test]
    fn sparse_rows_give_the_dense_answer() {
        let w: Vec<f32> = (0..40).map(|i| (i as f32 * 0.37).sin()).collect();
        let bias = [0.1, -0.2, 0.3, 0.0];
        let mut x = [0.0f32; 10];
        x[7] = 1.0;
        let (mut sparse_y, mut dense_y) = ([0.0; 4], [0.0; 4]);
        affine(&x, &w, &bias, &mut sparse_y, 1);
        for (o, y) in dense_y.iter_mut().enumerate() {
            *y = bias[o] + (0..10).map(|i| w[o * 10 + i] * x[i]).sum::<f32>();
        }
        assert_eq!(sparse_y, dense_y);
        let go = [1.0, -2.0, 0.5, 0.0];
        let (mut gw, mut gb) = ([0.0; 40], [0.0; 4]);
        affine_backward(&x, &w, &go, &mut gw, &mut gb, None, 1);
        for o in 0..4 {
            for i in 0..10 {
                assert_eq!(gw[o * 10 + i], go[o] * x[i]);
            }
        }
    }

    #[test]
    fn nonzero_outputs_come_in_order_nan_in_and_both_zeros_out() {
        for len in [0, 1, 4, GATHERED_OUTPUTS, GATHERED_OUTPUTS + 1, 70] {
            let g: Vec<f32> = (0..len)
                .map(|o| match o % 5 {
                    0 => 0.0,
                    1 => -0.0,
                    2 => f32::NAN,
                    _ => o as f32 - 40.0,
                })
                .collect();
            let mut seen = Vec::new();
            for_each_nonzero(&g, |o, go| seen.push((o, go.to_bits())));
            let expected: Vec<(usize, u32)> = (0..len)
                .filter(|o| o % 5 >= 2)
                .map(|o| (o, g[o].to_bits()))
                .collect();
            assert_eq!(seen, expected, "{len}");
        }
    }

    #[test]
    fn dot_handles_remainders() {
        let a: Vec<f32> = (0..11).map(|i| i as f32).collect();
        assert_eq!(dot(&a, &a), (0..11).map(|i| (i * i) as f32).sum::<f32>());
    }
}
