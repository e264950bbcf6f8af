//! The ONNX operators navfi runs: attributes read and checked, output shapes, and the f32
//! kernels of one sample.

use super::{MAX_NODE_OPERATIONS, MAX_TENSOR_ELEMENTS, MAX_WINDOW, Source, bad, elements, proto};
use crate::error::Result;
use crate::gemm::{View, gemm};
use crate::kernels::affine;

/// Errors unless the product of `sizes` (a node's multiply-adds) is within
/// [`MAX_NODE_OPERATIONS`].
fn operations(sizes: &[usize], what: &str) -> Result<()> {
    let work = sizes
        .iter()
        .try_fold(1u64, |n, &d| n.checked_mul(d as u64))
        .filter(|&n| n <= MAX_NODE_OPERATIONS);
    match work {
        Some(_) => Ok(()),
        None => Err(bad(format!(
            "{what}: sizes {sizes:?} cost more than {MAX_NODE_OPERATIONS} multiply-adds a pass, navfi's limit for one node (navfi_nn::onnx::MAX_NODE_OPERATIONS)"
        ))),
    }
}

/// A 2-D window: kernel, strides and pads (top, left, bottom, right).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Window {
    kernel: [usize; 2],
    strides: [usize; 2],
    pads: [usize; 4],
}

impl Window {
    /// The output size of an input of `height x width`.
    fn output(&self, height: usize, width: usize, what: &str) -> Result<[usize; 2]> {
        let (h, w) = (
            height + self.pads[0] + self.pads[2],
            width + self.pads[1] + self.pads[3],
        );
        if h < self.kernel[0] || w < self.kernel[1] {
            return Err(bad(format!(
                "{what}: a {:?} window over a padded {h}x{w} input",
                self.kernel
            )));
        }
        Ok([
            (h - self.kernel[0]) / self.strides[0] + 1,
            (w - self.kernel[1]) / self.strides[1] + 1,
        ])
    }
}

/// An operator with its attributes.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum Op {
    Gemm {
        trans_b: bool,
        alpha: f32,
        beta: f32,
    },
    MatMul,
    Add,
    Conv(Window),
    Relu,
    LeakyRelu(f32),
    Tanh,
    Sigmoid,
    MaxPool(Window),
    AveragePool {
        window: Window,
        count_pad: bool,
    },
    Flatten(usize),
    Reshape,
    Identity,
    Softmax(i64),
}

/// A node's attributes, by name.
struct Attributes<'a> {
    node: &'a proto::NodeProto,
    what: &'a str,
}

impl Attributes<'_> {
    fn get(&self, name: &str) -> Option<&proto::AttributeProto> {
        self.node.attribute.iter().find(|a| a.name == name)
    }

    fn int(&self, name: &str, default: i64) -> i64 {
        self.get(name).map_or(default, |a| a.i)
    }

    fn float(&self, name: &str, default: f32) -> f32 {
        self.get(name).map_or(default, |a| a.f)
    }

    fn ints(&self, name: &str) -> Option<&[i64]> {
        self.get(name).map(|a| &a.ints[..])
    }

    fn string(&self, name: &str) -> String {
        self.get(name).map_or(String::new(), |a| {
            String::from_utf8_lossy(&a.s).into_owned()
        })
    }

    /// Errors unless every attribute is one of `known`.
    fn only(&self, known: &[&str]) -> Result<()> {
        match self
            .node
            .attribute
            .iter()
            .find(|a| !known.contains(&a.name.as_str()))
        {
            Some(a) => Err(bad(format!(
                "{}: attribute `{}` is not supported",
                self.what, a.name
            ))),
            None => Ok(()),
        }
    }

    /// Two positive sizes from `name` (default `default`).
    fn pair(&self, name: &str, default: usize) -> Result<[usize; 2]> {
        match self.ints(name) {
            None => Ok([default; 2]),
            Some([a, b])
                if (1..=MAX_WINDOW as i64).contains(a) && (1..=MAX_WINDOW as i64).contains(b) =>
            {
                Ok([*a as usize, *b as usize])
            }
            Some(other) => Err(bad(format!(
                "{}: {name} {other:?}: navfi runs 2-D windows of sizes 1 to {MAX_WINDOW}",
                self.what
            ))),
        }
    }

    fn window(&self, kernel: Option<[usize; 2]>) -> Result<Window> {
        let kernel = match (self.ints("kernel_shape"), kernel) {
            (Some(_), _) => self.pair("kernel_shape", 1)?,
            (None, Some(k)) => k,
            (None, None) => return Err(bad(format!("{}: no kernel_shape", self.what))),
        };
        let pads = match self.ints("pads") {
            None => [0; 4],
            Some(p) if p.len() == 4 && p.iter().all(|&v| (0..=MAX_WINDOW as i64).contains(&v)) => {
                [p[0] as usize, p[1] as usize, p[2] as usize, p[3] as usize]
            }
            Some(p) => {
                return Err(bad(format!(
                    "{}: pads {p:?}: give 4 values from 0 to {MAX_WINDOW}",
                    self.what
                )));
            }
        };
        let auto_pad = self.string("auto_pad");
        if !(auto_pad.is_empty() || auto_pad == "NOTSET") {
            return Err(bad(format!(
                "{}: auto_pad {auto_pad}: give explicit pads",
                self.what
            )));
        }
        if self
            .ints("dilations")
            .is_some_and(|d| d.iter().any(|&v| v != 1))
        {
            return Err(bad(format!("{}: dilations other than 1", self.what)));
        }
        Ok(Window {
            kernel,
            strides: self.pair("strides", 1)?,
            pads,
        })
    }
}

impl Op {
    /// The operator of `node`, its attributes checked.
    pub(super) fn parse(node: &proto::NodeProto, what: &str) -> Result<Self> {
        let a = Attributes { node, what };
        Ok(match node.op_type.as_str() {
            "Gemm" => {
                a.only(&["alpha", "beta", "transA", "transB"])?;
                if a.int("transA", 0) != 0 {
                    return Err(bad(format!("{what}: transA 1 is not supported")));
                }
                Op::Gemm {
                    trans_b: a.int("transB", 0) != 0,
                    alpha: a.float("alpha", 1.0),
                    beta: a.float("beta", 1.0),
                }
            }
            "MatMul" => Op::MatMul,
            "Add" => Op::Add,
            "Conv" => {
                a.only(&[
                    "kernel_shape",
                    "strides",
                    "pads",
                    "dilations",
                    "group",
                    "auto_pad",
                ])?;
                if a.int("group", 1) != 1 {
                    return Err(bad(format!("{what}: group other than 1")));
                }
                // The kernel's size comes from the weights when the attribute is absent.
                Op::Conv(a.window(Some([0, 0]))?)
            }
            "Relu" => Op::Relu,
            "LeakyRelu" => Op::LeakyRelu(a.float("alpha", 0.01)),
            "Tanh" => Op::Tanh,
            "Sigmoid" => Op::Sigmoid,
            "MaxPool" | "AveragePool" => {
                a.only(&[
                    "kernel_shape",
                    "strides",
                    "pads",
                    "dilations",
                    "auto_pad",
                    "ceil_mode",
                    "storage_order",
                    "count_include_pad",
                ])?;
                if a.int("ceil_mode", 0) != 0 || a.int("storage_order", 0) != 0 {
                    return Err(bad(format!(
                        "{what}: ceil_mode and storage_order other than 0"
                    )));
                }
                let window = a.window(None)?;
                if node.op_type == "MaxPool" {
                    Op::MaxPool(window)
                } else {
                    Op::AveragePool {
                        window,
                        count_pad: a.int("count_include_pad", 0) != 0,
                    }
                }
            }
            "Flatten" => {
                let axis = a.int("axis", 1);
                if axis < 0 {
                    return Err(bad(format!("{what}: negative axis {axis}")));
                }
                Op::Flatten(axis as usize)
            }
            "Reshape" => {
                if a.int("allowzero", 0) != 0 {
                    return Err(bad(format!("{what}: allowzero 1 is not supported")));
                }
                Op::Reshape
            }
            "Identity" => Op::Identity,
            "Softmax" => Op::Softmax(a.int("axis", -1)),
            other => return Err(bad(format!("{what}: operator {other}"))),
        })
    }

    /// The multiply-adds (or, for element-wise operators, the values written) of one pass
    /// of this node, whose inputs and output have the shapes given (as
    /// [`output_shape`](Self::output_shape) checked them: no product overflows).
    pub(super) fn cost(&self, inputs: &[(Source, Vec<usize>)], output: &[usize]) -> u64 {
        let product = |sizes: &[usize]| sizes.iter().map(|&d| d as u64).product::<u64>();
        let written = product(output);
        match self {
            // m x n outputs, k multiply-adds each.
            Op::Gemm { .. } | Op::MatMul => {
                let k = inputs
                    .first()
                    .and_then(|(_, a)| a.get(1))
                    .copied()
                    .unwrap_or(1);
                written * k as u64
            }
            // Each output a patch of the input's channels (Conv) or one channel's window.
            Op::Conv(window) => {
                let channels = inputs
                    .first()
                    .and_then(|(_, x)| x.get(1))
                    .copied()
                    .unwrap_or(1);
                written * (channels * window.kernel[0] * window.kernel[1]) as u64
            }
            Op::MaxPool(window) | Op::AveragePool { window, .. } => {
                written * (window.kernel[0] * window.kernel[1]) as u64
            }
            _ => written,
        }
    }

    /// The output shape, from the inputs' (checked: counts, ranks, matching sizes).
    pub(super) fn output_shape(
        &mut self,
        inputs: &[(Source, Vec<usize>)],
        constants: &[Vec<i64>],
        what: &str,
    ) -> Result<Vec<usize>> {
        let shape = |k: usize| -> Result<&[usize]> {
            inputs
                .get(k)
                .map(|(_, s)| &s[..])
                .ok_or_else(|| bad(format!("{what}: input {k} is missing")))
        };
        let count = |n: std::ops::RangeInclusive<usize>| -> Result<()> {
            if n.contains(&inputs.len()) {
                Ok(())
            } else {
                Err(bad(format!("{what}: {} inputs", inputs.len())))
            }
        };
        match self {
            Op::Gemm { trans_b, .. } => {
                count(2..=3)?;
                let (a, b) = (shape(0)?, shape(1)?);
                let ([m, k], [b0, b1]) = (a, b) else {
                    return Err(bad(format!(
                        "{what}: inputs of shapes {a:?} and {b:?}; Gemm takes 2-D"
                    )));
                };
                let (bk, n) = if *trans_b { (*b1, *b0) } else { (*b0, *b1) };
                if bk != *k {
                    return Err(bad(format!("{what}: {a:?} by {b:?} do not multiply")));
                }
                if inputs.len() == 3 {
                    broadcast(shape(2)?, &[*m, n], what)?;
                }
                operations(&[*m, *k, n], what)?;
                Ok(vec![*m, n])
            }
            Op::MatMul => {
                count(2..=2)?;
                let (a, b) = (shape(0)?, shape(1)?);
                match (a, b) {
                    ([m, k], [bk, n]) if k == bk => {
                        operations(&[*m, *k, *n], what)?;
                        Ok(vec![*m, *n])
                    }
                    _ => Err(bad(format!(
                        "{what}: {a:?} by {b:?}; navfi multiplies 2-D matrices"
                    ))),
                }
            }
            Op::Add => {
                count(2..=2)?;
                let out = broadcast_shapes(shape(0)?, shape(1)?, what)?;
                Ok(out)
            }
            Op::Conv(window) => {
                count(2..=3)?;
                let (x, w) = (shape(0)?, shape(1)?);
                let ([1, c, h, wd], [f, wc, kh, kw]) = (x, w) else {
                    return Err(bad(format!(
                        "{what}: input {x:?} and weights {w:?}; Conv takes 1 x C x H x W and F x C x kh x kw"
                    )));
                };
                if wc != c {
                    return Err(bad(format!(
                        "{what}: weights of {wc} channels for an input of {c}"
                    )));
                }
                if window.kernel == [0, 0] {
                    window.kernel = [*kh, *kw];
                } else if window.kernel != [*kh, *kw] {
                    return Err(bad(format!(
                        "{what}: kernel_shape {:?} but weights {w:?}",
                        window.kernel
                    )));
                }
                if inputs.len() == 3 && shape(2)? != [*f] {
                    return Err(bad(format!(
                        "{what}: a bias of shape {:?} for {f} filters",
                        shape(2)?
                    )));
                }
                let [oh, ow] = window.output(*h, *wd, what)?;
                // The unfolded input (im2col) is a tensor too, and the product its work.
                elements(&[*c, *kh, *kw, oh, ow], &format!("{what}'s unfolded input"))?;
                operations(&[*f, *c, *kh, *kw, oh, ow], what)?;
                Ok(vec![1, *f, oh, ow])
            }
            Op::MaxPool(window) | Op::AveragePool { window, .. } => {
                count(1..=1)?;
                let x = shape(0)?;
                let [1, c, h, w] = x else {
                    return Err(bad(format!(
                        "{what}: input {x:?}; pools take 1 x C x H x W"
                    )));
                };
                let [oh, ow] = window.output(*h, *w, what)?;
                operations(&[*c, oh, ow, window.kernel[0], window.kernel[1]], what)?;
                Ok(vec![1, *c, oh, ow])
            }
            Op::Relu | Op::LeakyRelu(_) | Op::Tanh | Op::Sigmoid | Op::Identity => {
                count(1..=1)?;
                Ok(shape(0)?.to_vec())
            }
            Op::Softmax(axis) => {
                count(1..=1)?;
                let x = shape(0)?;
                let rank = x.len() as i64;
                if *axis < -rank || *axis >= rank {
                    return Err(bad(format!("{what}: axis {axis} of a rank-{rank} input")));
                }
                if axis.rem_euclid(rank.max(1)) != rank - 1 {
                    return Err(bad(format!(
                        "{what}: softmax over axis {axis}; navfi takes the last"
                    )));
                }
                Ok(x.to_vec())
            }
            Op::Flatten(axis) => {
                count(1..=1)?;
                let x = shape(0)?;
                if *axis > x.len() {
                    return Err(bad(format!(
                        "{what}: axis {axis} of a rank-{} input",
                        x.len()
                    )));
                }
                Ok(vec![
                    x[..*axis].iter().product(),
                    x[*axis..].iter().product(),
                ])
            }
            Op::Reshape => {
                count(2..=2)?;
                let x = shape(0)?;
                let Source::Constant(c) = inputs[1].0 else {
                    return Err(bad(format!(
                        "{what}: the shape must be an int64 initializer"
                    )));
                };
                let total: usize = x.iter().product();
                let target = &constants[c];
                let mut out = Vec::with_capacity(target.len());
                let mut infer = None;
                for (k, &d) in target.iter().enumerate() {
                    match d {
                        0 => out.push(*x.get(k).ok_or_else(|| {
                            bad(format!("{what}: shape {target:?}: 0 past the input's rank"))
                        })?),
                        -1 if infer.is_none() => {
                            infer = Some(k);
                            out.push(1);
                        }
                        d if d > 0 && d as u64 <= MAX_TENSOR_ELEMENTS as u64 => {
                            out.push(d as usize)
                        }
                        _ => return Err(bad(format!("{what}: shape {target:?}"))),
                    }
                }
                let known = elements(&out, what)?;
                if let Some(k) = infer {
                    if known == 0 || !total.is_multiple_of(known) {
                        return Err(bad(format!("{what}: {x:?} cannot take shape {target:?}")));
                    }
                    out[k] = total / known;
                }
                if elements(&out, what)? != total {
                    return Err(bad(format!("{what}: {x:?} cannot take shape {target:?}")));
                }
                Ok(out)
            }
        }
    }

    /// Computes the output (`out`, of `shape`) from the inputs' values and shapes;
    /// `columns` is scratch for Conv.
    pub(super) fn run(
        &self,
        inputs: &[&[f32]],
        shapes: &[&[usize]],
        shape: &[usize],
        out: &mut [f32],
        columns: &mut Vec<f32>,
    ) {
        match self {
            Op::Gemm {
                trans_b,
                alpha,
                beta,
            } => {
                let (a, b) = (inputs[0], inputs[1]);
                let (m, k) = (shapes[0][0], shapes[0][1]);
                let n = shape[1];
                if m == 1
                    && *trans_b
                    && *alpha == 1.0
                    && *beta == 1.0
                    && shapes.get(2) == Some(&&[n][..])
                {
                    // One row by an outputs x inputs matrix plus a bias: navfi's own linear
                    // layer (dot products beat packing the matrix for one row), to the bit.
                    affine(a, b, inputs[2], out, 1);
                    return;
                }
                let b_view = if *trans_b {
                    View::new(b, n, k).t()
                } else {
                    View::new(b, k, n)
                };
                gemm(View::new(a, m, k), b_view, out, 0.0);
                if *alpha != 1.0 {
                    out.iter_mut().for_each(|v| *v *= alpha);
                }
                if let (Some(c), Some(c_shape)) = (inputs.get(2), shapes.get(2)) {
                    add_broadcast(out, shape, c, c_shape, *beta);
                }
            }
            Op::MatMul => {
                let (m, k, n) = (shapes[0][0], shapes[0][1], shapes[1][1]);
                gemm(
                    View::new(inputs[0], m, k),
                    View::new(inputs[1], k, n),
                    out,
                    0.0,
                );
            }
            Op::Add => {
                // Both broadcast into the output: the first copied, then the second added.
                out.fill(0.0);
                add_broadcast(out, shape, inputs[0], shapes[0], 1.0);
                add_broadcast(out, shape, inputs[1], shapes[1], 1.0);
            }
            Op::Conv(window) => conv(inputs, shapes[0], shapes[1], shape, window, out, columns),
            Op::MaxPool(window) => pool(inputs[0], shapes[0], shape, window, out, None),
            Op::AveragePool { window, count_pad } => {
                pool(inputs[0], shapes[0], shape, window, out, Some(*count_pad))
            }
            Op::Relu => unary(inputs[0], out, |v| v.max(0.0)),
            Op::LeakyRelu(alpha) => unary(inputs[0], out, |v| if v < 0.0 { alpha * v } else { v }),
            Op::Tanh => unary(inputs[0], out, f32::tanh),
            Op::Sigmoid => unary(inputs[0], out, |v| 1.0 / (1.0 + (-v).exp())),
            Op::Flatten(_) | Op::Reshape | Op::Identity => out.copy_from_slice(inputs[0]),
            Op::Softmax(_) => {
                let last = *shape.last().unwrap_or(&1);
                for (row, x) in out.chunks_exact_mut(last).zip(inputs[0].chunks_exact(last)) {
                    let max = x.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                    let mut sum = 0.0;
                    for (o, &v) in row.iter_mut().zip(x) {
                        *o = (v - max).exp();
                        sum += *o;
                    }
                    row.iter_mut().for_each(|o| *o /= sum);
                }
            }
        }
    }
}

fn unary(input: &[f32], out: &mut [f32], f: impl Fn(f32) -> f32) {
    out.iter_mut().zip(input).for_each(|(o, &v)| *o = f(v));
}

/// The numpy broadcast of two shapes (error naming them otherwise).
fn broadcast_shapes(a: &[usize], b: &[usize], what: &str) -> Result<Vec<usize>> {
    let rank = a.len().max(b.len());
    let dim = |s: &[usize], k: usize| {
        if k + s.len() >= rank {
            s[k + s.len() - rank]
        } else {
            1
        }
    };
    (0..rank)
        .map(|k| match (dim(a, k), dim(b, k)) {
            (x, y) if x == y => Ok(x),
            (1, y) => Ok(y),
            (x, 1) => Ok(x),
            _ => Err(bad(format!(
                "{what}: shapes {a:?} and {b:?} do not broadcast"
            ))),
        })
        .collect()
}

/// Errors unless `from` broadcasts to exactly `to`.
fn broadcast(from: &[usize], to: &[usize], what: &str) -> Result<()> {
    match broadcast_shapes(from, to, what) {
        Ok(shape) if shape == to => Ok(()),
        _ => Err(bad(format!(
            "{what}: {from:?} does not broadcast to {to:?}"
        ))),
    }
}

/// `out += scale * x` with `x` (of `x_shape`) broadcast to `shape`.
fn add_broadcast(out: &mut [f32], shape: &[usize], x: &[f32], x_shape: &[usize], scale: f32) {
    if x_shape.iter().product::<usize>() == out.len() {
        out.iter_mut().zip(x).for_each(|(o, &v)| *o += scale * v);
        return;
    }
    let rank = shape.len();
    // Strides of x in the output's index space: 0 where x is broadcast.
    let mut strides = vec![0usize; rank];
    let mut stride = 1;
    for k in (0..rank).rev() {
        let offset = k as isize - (rank - x_shape.len()) as isize;
        if offset >= 0 {
            let d = x_shape[offset as usize];
            strides[k] = if d == 1 { 0 } else { stride };
            stride *= d;
        }
    }
    let mut index = vec![0usize; rank];
    for o in out.iter_mut() {
        let at: usize = index.iter().zip(&strides).map(|(i, s)| i * s).sum();
        *o += scale * x[at];
        for k in (0..rank).rev() {
            index[k] += 1;
            if index[k] < shape[k] {
                break;
            }
            index[k] = 0;
        }
    }
}

/// Conv of one sample: im2col over the padded input, then filters x columns + bias.
fn conv(
    inputs: &[&[f32]],
    x_shape: &[usize],
    w_shape: &[usize],
    shape: &[usize],
    window: &Window,
    out: &mut [f32],
    columns: &mut Vec<f32>,
) {
    let (c, h, w) = (x_shape[1], x_shape[2], x_shape[3]);
    let (f, kh, kw) = (w_shape[0], w_shape[2], w_shape[3]);
    let (oh, ow) = (shape[2], shape[3]);
    let (patch, positions) = (c * kh * kw, oh * ow);
    columns.clear();
    columns.resize(patch * positions, 0.0);
    let x = inputs[0];
    for ch in 0..c {
        for dy in 0..kh {
            for dx in 0..kw {
                let row = (ch * kh + dy) * kw + dx;
                for y in 0..oh {
                    let iy = (y * window.strides[0] + dy) as isize - window.pads[0] as isize;
                    for xo in 0..ow {
                        let ix = (xo * window.strides[1] + dx) as isize - window.pads[1] as isize;
                        if iy >= 0 && ix >= 0 && (iy as usize) < h && (ix as usize) < w {
                            columns[row * positions + y * ow + xo] =
                                x[(ch * h + iy as usize) * w + ix as usize];
                        }
                    }
                }
            }
        }
    }
    for (k, row) in out.chunks_exact_mut(positions).enumerate() {
        row.fill(inputs.get(2).map_or(0.0, |b| b[k]));
    }
    gemm(
        View::new(inputs[1], f, patch),
        View::new(columns, patch, positions),
        out,
        1.0,
    );
}

/// Max-pool (`average` None) or average-pool (`Some(count_pad)`: whether padding counts in
/// the divisor) of one sample; padding never wins a max.
fn pool(
    x: &[f32],
    x_shape: &[usize],
    shape: &[usize],
    window: &Window,
    out: &mut [f32],
    average: Option<bool>,
) {
    let (c, h, w) = (x_shape[1], x_shape[2], x_shape[3]);
    let (oh, ow) = (shape[2], shape[3]);
    for ch in 0..c {
        for y in 0..oh {
            for xo in 0..ow {
                let (mut best, mut sum, mut inside) = (f32::NEG_INFINITY, 0.0f32, 0usize);
                for dy in 0..window.kernel[0] {
                    let iy = (y * window.strides[0] + dy) as isize - window.pads[0] as isize;
                    for dx in 0..window.kernel[1] {
                        let ix = (xo * window.strides[1] + dx) as isize - window.pads[1] as isize;
                        if iy >= 0 && ix >= 0 && (iy as usize) < h && (ix as usize) < w {
                            let v = x[(ch * h + iy as usize) * w + ix as usize];
                            if v > best {
                                best = v;
                            }
                            sum += v;
                            inside += 1;
                        }
                    }
                }
                out[(ch * oh + y) * ow + xo] = match average {
                    None => best,
                    Some(true) => sum / (window.kernel[0] * window.kernel[1]) as f32,
                    Some(false) => sum / inside.max(1) as f32,
                };
            }
        }
    }
}
