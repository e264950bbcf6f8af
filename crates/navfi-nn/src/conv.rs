//! Convolution and max-pooling kernels on channel-major (C, H, W) `f32` maps of one sample.
//!
//! Convolution lowers to a matrix product: the input's patches become the columns of a
//! `(C k k) x (OH OW)` matrix (im2col), and the filters, `F x (C k k)` row major, multiply it.
//! Gradients go back the same way (col2im).

use crate::gemm::{View, gemm};

/// Padding of a convolution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Padding {
    /// No padding: the output shrinks by `kernel - 1` (before striding).
    Valid,
    /// Zero padding of `(kernel - 1) / 2` on every side: with stride 1 and an odd kernel the
    /// output has the input's size.
    Same,
}

/// The geometry of a convolution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConvShape {
    /// Input channels.
    pub channels: usize,
    /// Input height.
    pub height: usize,
    /// Input width.
    pub width: usize,
    /// Number of filters (output channels).
    pub filters: usize,
    /// Square kernel size.
    pub kernel: usize,
    /// Stride in both directions.
    pub stride: usize,
    /// Padding.
    pub padding: Padding,
}

impl ConvShape {
    /// Padding on each side.
    pub fn pad(&self) -> usize {
        match self.padding {
            Padding::Valid => 0,
            Padding::Same => (self.kernel - 1) / 2,
        }
    }

    /// Output height.
    pub fn out_height(&self) -> usize {
        (self.height + 2 * self.pad() - self.kernel) / self.stride + 1
    }

    /// Output width.
    pub fn out_width(&self) -> usize {
        (self.width + 2 * self.pad() - self.kernel) / self.stride + 1
    }

    /// Weights per filter, `C k k`.
    pub fn patch(&self) -> usize {
        self.channels * self.kernel * self.kernel
    }

    /// Output positions, `OH OW`.
    pub fn positions(&self) -> usize {
        self.out_height() * self.out_width()
    }

    /// Values of a sample's lowered input (`im2col`'s columns), `patch x positions`.
    pub fn columns(&self) -> usize {
        self.patch() * self.positions()
    }

    /// Values of a sample's output, `filters x positions`.
    pub fn outputs(&self) -> usize {
        self.filters * self.positions()
    }
}

/// The output columns `x` whose input column `x * stride + offset - pad` lies inside
/// `[0, width)`: `x0..x1` (empty when none does).
fn inside(
    offset: usize,
    pad: usize,
    stride: usize,
    width: usize,
    outputs: usize,
) -> (usize, usize) {
    let end = if width + pad > offset {
        ((width + pad - offset - 1) / stride + 1).min(outputs)
    } else {
        0
    };
    (pad.saturating_sub(offset).div_ceil(stride).min(end), end)
}

/// Fills `columns` (`patch x positions`, row major) with the input's patches.
pub fn im2col(input: &[f32], shape: &ConvShape, columns: &mut [f32]) {
    let (k, s, pad) = (shape.kernel, shape.stride, shape.pad());
    let (h, w) = (shape.height, shape.width);
    let (oh, ow) = (shape.out_height(), shape.out_width());
    let positions = oh * ow;
    let rows = columns[..shape.patch() * positions].chunks_exact_mut(positions);
    for (row, out) in rows.enumerate() {
        let (c, ky, kx) = (row / (k * k), row / k % k, row % k);
        let plane = &input[c * h * w..(c + 1) * h * w];
        // Padding is zero: only the columns in x0..x1 read the input.
        let (x0, x1) = inside(kx, pad, s, w, ow);
        for (y, line) in out.chunks_exact_mut(ow).enumerate() {
            let Some(iy) = (y * s + ky).checked_sub(pad).filter(|&iy| iy < h) else {
                line.fill(0.0);
                continue;
            };
            line[..x0].fill(0.0);
            line[x1..].fill(0.0);
            if x0 == x1 {
                continue;
            }
            let start = iy * w + x0 * s + kx - pad;
            let source = &plane[start..start + (x1 - x0 - 1) * s + 1];
            if s == 1 {
                line[x0..x1].copy_from_slice(source);
            } else {
                for (v, &u) in line[x0..x1].iter_mut().zip(source.iter().step_by(s)) {
                    *v = u;
                }
            }
        }
    }
}

/// Adds the columns' entries back onto the input positions they came from (im2col's
/// transpose). Each input position sums its entries in the order of the columns' rows, then
/// positions, whatever the shape.
pub fn col2im(columns: &[f32], shape: &ConvShape, input: &mut [f32]) {
    let (k, s, pad) = (shape.kernel, shape.stride, shape.pad());
    let (h, w) = (shape.height, shape.width);
    let (oh, ow) = (shape.out_height(), shape.out_width());
    let positions = oh * ow;
    let input = &mut input[..shape.channels * h * w];
    input.fill(0.0);
    let rows = columns[..shape.patch() * positions].chunks_exact(positions);
    for (row, cols) in rows.enumerate() {
        let (c, ky, kx) = (row / (k * k), row / k % k, row % k);
        let (x0, x1) = inside(kx, pad, s, w, ow);
        if x0 == x1 {
            continue;
        }
        for (y, line) in cols.chunks_exact(ow).enumerate() {
            let Some(iy) = (y * s + ky).checked_sub(pad).filter(|&iy| iy < h) else {
                continue;
            };
            let start = (c * h + iy) * w + x0 * s + kx - pad;
            let target = &mut input[start..start + (x1 - x0 - 1) * s + 1];
            if s == 1 {
                target
                    .iter_mut()
                    .zip(&line[x0..x1])
                    .for_each(|(t, v)| *t += v);
            } else {
                for (t, v) in target.iter_mut().step_by(s).zip(&line[x0..x1]) {
                    *t += v;
                }
            }
        }
    }
}

/// `output (F x positions) = weights (F x patch) * im2col(input) + bias`; `columns` is
/// scratch of `patch x positions`.
pub fn conv_forward(
    input: &[f32],
    weights: &[f32],
    bias: &[f32],
    shape: &ConvShape,
    columns: &mut [f32],
    output: &mut [f32],
) {
    let (f, patch, positions) = (shape.filters, shape.patch(), shape.positions());
    im2col(input, shape, columns);
    for (row, &b) in output[..f * positions]
        .chunks_exact_mut(positions)
        .zip(bias)
    {
        row.fill(b);
    }
    gemm(
        View::new(weights, f, patch),
        View::new(columns, patch, positions),
        output,
        1.0,
    );
}

/// Gradients of [`conv_forward`] given `columns` from the forward pass: adds
/// `grad_out * columns^T` to `grad_weights` and the row sums to `grad_bias` (so a batch
/// accumulates; zero them first), and writes the input's, `col2im(weights^T * grad_out)`,
/// if asked, with `scratch` of `patch x positions`. The two halves are
/// [`conv_weight_gradients`] and [`conv_input_gradient`]: the same numbers, called apart.
#[allow(clippy::too_many_arguments)]
pub fn conv_backward(
    columns: &[f32],
    weights: &[f32],
    grad_output: &[f32],
    shape: &ConvShape,
    grad_weights: &mut [f32],
    grad_bias: &mut [f32],
    grad_input: Option<(&mut [f32], &mut [f32])>,
) {
    conv_weight_gradients(columns, grad_output, shape, grad_weights, grad_bias);
    if let Some((grad_input, scratch)) = grad_input {
        conv_input_gradient(weights, grad_output, shape, grad_input, scratch);
    }
}

/// Adds one sample's `grad_out * columns^T` to `grad_weights` and `grad_out`'s row sums to
/// `grad_bias`: a batch's gradients are these sums over its samples, in the order called.
pub fn conv_weight_gradients(
    columns: &[f32],
    grad_output: &[f32],
    shape: &ConvShape,
    grad_weights: &mut [f32],
    grad_bias: &mut [f32],
) {
    let (f, patch, positions) = (shape.filters, shape.patch(), shape.positions());
    gemm(
        View::new(grad_output, f, positions),
        View::new(columns, patch, positions).t(),
        grad_weights,
        1.0,
    );
    for (g, row) in grad_bias
        .iter_mut()
        .zip(grad_output.chunks_exact(positions))
    {
        *g += row.iter().sum::<f32>();
    }
}

/// Writes the input's gradient of one sample, `col2im(weights^T * grad_out)`, with
/// `scratch` of `patch x positions`; it reads no other sample's numbers.
pub fn conv_input_gradient(
    weights: &[f32],
    grad_output: &[f32],
    shape: &ConvShape,
    grad_input: &mut [f32],
    scratch: &mut [f32],
) {
    let (f, patch, positions) = (shape.filters, shape.patch(), shape.positions());
    gemm(
        View::new(weights, f, patch).t(),
        View::new(grad_output, f, positions),
        scratch,
        0.0,
    );
    col2im(scratch, shape, grad_input);
}

/// The geometry of a max-pool: square window `size`, `stride`, no padding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PoolShape {
    /// Channels.
    pub channels: usize,
    /// Input height.
    pub height: usize,
    /// Input width.
    pub width: usize,
    /// Window size.
    pub size: usize,
    /// Stride.
    pub stride: usize,
}

impl PoolShape {
    /// Output height.
    pub fn out_height(&self) -> usize {
        (self.height - self.size) / self.stride + 1
    }

    /// Output width.
    pub fn out_width(&self) -> usize {
        (self.width - self.size) / self.stride + 1
    }

    /// Output values, `C OH OW`.
    pub fn outputs(&self) -> usize {
        self.channels * self.out_height() * self.out_width()
    }
}

/// Max-pool of `input` into `output`; `argmax` gets the input index each output came from
/// (the first of equal maxima; NaN never wins over a number).
pub fn max_pool(input: &[f32], shape: &PoolShape, output: &mut [f32], argmax: &mut [u32]) {
    let (oh, ow) = (shape.out_height(), shape.out_width());
    for c in 0..shape.channels {
        for y in 0..oh {
            for x in 0..ow {
                let mut best = f32::NEG_INFINITY;
                let mut at = (c * shape.height + y * shape.stride) * shape.width + x * shape.stride;
                for dy in 0..shape.size {
                    let row =
                        (c * shape.height + y * shape.stride + dy) * shape.width + x * shape.stride;
                    for dx in 0..shape.size {
                        let v = input[row + dx];
                        if v > best {
                            (best, at) = (v, row + dx);
                        }
                    }
                }
                let o = (c * oh + y) * ow + x;
                output[o] = best;
                argmax[o] = at as u32;
            }
        }
    }
}

/// Max-pool's backward: each output's gradient goes to the input it came from.
pub fn max_pool_backward(grad_output: &[f32], argmax: &[u32], grad_input: &mut [f32]) {
    grad_input.fill(0.0);
    for (&g, &at) in grad_output.iter().zip(argmax) {
        grad_input[at as usize] += g;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use navfi_core::TrialSeed;
    use rand::RngExt;

    fn random(n: usize, seed: u64) -> Vec<f32> {
        let mut rng = TrialSeed::from_value(seed).stream("conv");
        (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
    }

    // The first, plainly written lowering: the fast one must equal it bit for bit.
    /// Fills `columns` (`patch x positions`, row major) with the input's patches.
    fn reference_im2col(input: &[f32], shape: &ConvShape, columns: &mut [f32]) {
        let (k, s, pad) = (shape.kernel, shape.stride, shape.pad() as isize);
        let (oh, ow) = (shape.out_height(), shape.out_width());
        let positions = oh * ow;
        for c in 0..shape.channels {
            let plane =
                &input[c * shape.height * shape.width..(c + 1) * shape.height * shape.width];
            for ky in 0..k {
                for kx in 0..k {
                    let row = (c * k + ky) * k + kx;
                    let out = &mut columns[row * positions..(row + 1) * positions];
                    for y in 0..oh {
                        let iy = (y * s + ky) as isize - pad;
                        let line = &mut out[y * ow..(y + 1) * ow];
                        if iy < 0 || iy >= shape.height as isize {
                            line.fill(0.0);
                            continue;
                        }
                        let source =
                            &plane[iy as usize * shape.width..(iy as usize + 1) * shape.width];
                        for (x, v) in line.iter_mut().enumerate() {
                            let ix = (x * s + kx) as isize - pad;
                            *v = if ix < 0 || ix >= shape.width as isize {
                                0.0
                            } else {
                                source[ix as usize]
                            };
                        }
                    }
                }
            }
        }
    }

    /// Adds the columns' entries back onto the input positions they came from (im2col's
    /// transpose).
    fn reference_col2im(columns: &[f32], shape: &ConvShape, input: &mut [f32]) {
        input.fill(0.0);
        let (k, s, pad) = (shape.kernel, shape.stride, shape.pad() as isize);
        let (oh, ow) = (shape.out_height(), shape.out_width());
        let positions = oh * ow;
        for c in 0..shape.channels {
            for ky in 0..k {
                for kx in 0..k {
                    let row = (c * k + ky) * k + kx;
                    let cols = &columns[row * positions..(row + 1) * positions];
                    for y in 0..oh {
                        let iy = (y * s + ky) as isize - pad;
                        if iy < 0 || iy >= shape.height as isize {
                            continue;
                        }
                        for x in 0..ow {
                            let ix = (x * s + kx) as isize - pad;
                            if ix >= 0 && ix < shape.width as isize {
                                input[(c * shape.height + iy as usize) * shape.width
                                    + ix as usize] += cols[y * ow + x];
                            }
                        }
                    }
                }
            }
        }
    }

    /// Direct convolution, the definition.
    fn naive_conv(input: &[f32], weights: &[f32], bias: &[f32], s: &ConvShape) -> Vec<f32> {
        let (oh, ow, k, pad) = (s.out_height(), s.out_width(), s.kernel, s.pad() as isize);
        let mut out = vec![0.0; s.filters * oh * ow];
        for f in 0..s.filters {
            for y in 0..oh {
                for x in 0..ow {
                    let mut acc = bias[f];
                    for c in 0..s.channels {
                        for ky in 0..k {
                            for kx in 0..k {
                                let (iy, ix) = (
                                    (y * s.stride + ky) as isize - pad,
                                    (x * s.stride + kx) as isize - pad,
                                );
                                if iy >= 0
                                    && ix >= 0
                                    && (iy as usize) < s.height
                                    && (ix as usize) < s.width
                                {
                                    acc += weights[((f * s.channels + c) * k + ky) * k + kx]
                                        * input
                                            [(c * s.height + iy as usize) * s.width + ix as usize];
                                }
                            }
                        }
                    }
                    out[(f * oh + y) * ow + x] = acc;
                }
            }
        }
        out
    }

    fn shapes() -> Vec<ConvShape> {
        let mut out = Vec::new();
        for (channels, height, width, filters, kernel, stride) in [
            (1, 5, 5, 1, 3, 1),
            (3, 9, 7, 4, 3, 2),
            (2, 11, 11, 3, 5, 1),
            (3, 15, 15, 2, 7, 4),
            (4, 4, 4, 3, 3, 1),
        ] {
            for padding in [Padding::Valid, Padding::Same] {
                out.push(ConvShape {
                    channels,
                    height,
                    width,
                    filters,
                    kernel,
                    stride,
                    padding,
                });
            }
        }
        out
    }

    #[test]
    fn im2col_convolution_equals_the_direct_one() {
        for (i, s) in shapes().into_iter().enumerate() {
            let input = random(s.channels * s.height * s.width, i as u64);
            let weights = random(s.filters * s.patch(), 100 + i as u64);
            let bias = random(s.filters, 200 + i as u64);
            let mut columns = vec![0.0; s.patch() * s.positions()];
            let mut out = vec![0.0; s.filters * s.positions()];
            conv_forward(&input, &weights, &bias, &s, &mut columns, &mut out);
            let expected = naive_conv(&input, &weights, &bias, &s);
            for (a, b) in out.iter().zip(&expected) {
                assert!((a - b).abs() < 1e-4, "{s:?}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn convolution_gradients_match_finite_differences() {
        for (i, s) in shapes()
            .into_iter()
            .enumerate()
            .filter(|(_, s)| s.height <= 11)
        {
            let input = random(s.channels * s.height * s.width, 300 + i as u64);
            let mut weights = random(s.filters * s.patch(), 400 + i as u64);
            let bias = random(s.filters, 500 + i as u64);
            let probe = random(s.filters * s.positions(), 600 + i as u64);
            // Loss = sum(probe * output): its gradient with respect to the output is `probe`.
            let loss = |input: &[f32], weights: &[f32]| -> f32 {
                naive_conv(input, weights, &bias, &s)
                    .iter()
                    .zip(&probe)
                    .map(|(o, p)| o * p)
                    .sum()
            };
            let mut columns = vec![0.0; s.patch() * s.positions()];
            im2col(&input, &s, &mut columns);
            let (mut gw, mut gb) = (vec![0.0; weights.len()], vec![0.0; s.filters]);
            let (mut gi, mut scratch) = (vec![0.0; input.len()], vec![0.0; columns.len()]);
            conv_backward(
                &columns,
                &weights,
                &probe,
                &s,
                &mut gw,
                &mut gb,
                Some((&mut gi, &mut scratch)),
            );
            let h = 1e-2;
            for j in (0..weights.len()).step_by(7) {
                let v = weights[j];
                weights[j] = v + h;
                let up = loss(&input, &weights);
                weights[j] = v - h;
                let down = loss(&input, &weights);
                weights[j] = v;
                assert!(
                    ((up - down) / (2.0 * h) - gw[j]).abs() < 1e-2,
                    "{s:?} weight {j}"
                );
            }
            let mut input = input;
            for j in (0..input.len()).step_by(5) {
                let v = input[j];
                input[j] = v + h;
                let up = loss(&input, &weights);
                input[j] = v - h;
                let down = loss(&input, &weights);
                input[j] = v;
                assert!(
                    ((up - down) / (2.0 * h) - gi[j]).abs() < 1e-2,
                    "{s:?} input {j}"
                );
            }
            let total: f32 = probe
                .chunks(s.positions())
                .map(|r| r.iter().sum::<f32>())
                .sum();
            assert!((gb.iter().sum::<f32>() - total).abs() < 1e-3);
        }
    }

    #[test]
    fn max_pool_equals_the_direct_one_and_routes_gradients() {
        for (channels, height, width, size, stride) in
            [(2, 5, 5, 2, 2), (3, 25, 25, 3, 2), (1, 7, 6, 3, 1)]
        {
            let s = PoolShape {
                channels,
                height,
                width,
                size,
                stride,
            };
            let input = random(channels * height * width, (height * 7 + size) as u64);
            let (mut out, mut arg) = (vec![0.0; s.outputs()], vec![0u32; s.outputs()]);
            max_pool(&input, &s, &mut out, &mut arg);
            let (oh, ow) = (s.out_height(), s.out_width());
            for c in 0..channels {
                for y in 0..oh {
                    for x in 0..ow {
                        let mut best = f32::NEG_INFINITY;
                        for dy in 0..size {
                            for dx in 0..size {
                                best = best.max(
                                    input[(c * height + y * stride + dy) * width + x * stride + dx],
                                );
                            }
                        }
                        let o = (c * oh + y) * ow + x;
                        assert_eq!(out[o], best);
                        assert_eq!(input[arg[o] as usize], best);
                    }
                }
            }
            let grad = random(s.outputs(), 9);
            let mut gi = vec![0.0; input.len()];
            max_pool_backward(&grad, &arg, &mut gi);
            assert!((gi.iter().sum::<f32>() - grad.iter().sum::<f32>()).abs() < 1e-4);
        }
    }

    fn bits(values: &[f32]) -> Vec<u32> {
        values.iter().map(|v| v.to_bits()).collect()
    }

    proptest::proptest! {
        #[test]
        fn lowering_equals_the_plain_loops_bit_for_bit(
            channels in 1usize..4,
            height in 1usize..14,
            width in 1usize..14,
            kernel in 1usize..6,
            stride in 1usize..5,
            same in proptest::bool::ANY,
            seed in 0u64..1000,
        ) {
            let padding = if same { Padding::Same } else { Padding::Valid };
            let s = ConvShape { channels, height, width, filters: 1, kernel, stride, padding };
            proptest::prop_assume!(height + 2 * s.pad() >= kernel && width + 2 * s.pad() >= kernel);
            let mut input = random(channels * height * width, seed);
            input.iter_mut().skip(3).step_by(11).for_each(|v| *v = f32::NAN);
            let n = s.patch() * s.positions();
            let (mut fast, mut plain) = (vec![f32::NAN; n], vec![f32::NAN; n]);
            im2col(&input, &s, &mut fast);
            reference_im2col(&input, &s, &mut plain);
            proptest::prop_assert_eq!(bits(&fast), bits(&plain));
            let columns = random(n, seed + 1);
            let (mut fast, mut plain) = (vec![f32::NAN; input.len()], vec![f32::NAN; input.len()]);
            col2im(&columns, &s, &mut fast);
            reference_col2im(&columns, &s, &mut plain);
            proptest::prop_assert_eq!(bits(&fast), bits(&plain));
        }
    }
}
