//! Matrix products through matrixmultiply (runtime-dispatched AVX-512/AVX2/FMA kernels), the
//! one place in navfi that calls unsafe code: every call checks that the slices cover the
//! matrices its dimensions and strides describe, and the output cannot alias the inputs
//! (`&mut` against `&`), which is all `sgemm` requires.

#![allow(unsafe_code)]

/// A row-major or transposed view of a matrix in a slice: `rows x cols` with the given row
/// and column strides (in elements).
#[derive(Debug, Clone, Copy)]
pub struct View<'a> {
    data: &'a [f32],
    rows: usize,
    cols: usize,
    row_stride: usize,
    col_stride: usize,
}

impl<'a> View<'a> {
    /// `rows x cols`, row major.
    pub fn new(data: &'a [f32], rows: usize, cols: usize) -> Self {
        Self {
            data,
            rows,
            cols,
            row_stride: cols,
            col_stride: 1,
        }
    }

    /// The transpose of this view (no copy).
    pub fn t(self) -> Self {
        Self {
            data: self.data,
            rows: self.cols,
            cols: self.rows,
            row_stride: self.col_stride,
            col_stride: self.row_stride,
        }
    }

    /// Panics unless the slice covers every element the view can reach.
    fn check(&self, what: &str) {
        if self.rows == 0 || self.cols == 0 {
            return;
        }
        let last = (self.rows - 1) * self.row_stride + (self.cols - 1) * self.col_stride;
        assert!(
            last < self.data.len(),
            "gemm: {what} needs {} elements, has {}",
            last + 1,
            self.data.len()
        );
    }
}

/// `c = a * b + beta * c` with `c` row major `a.rows x b.cols`; `beta` 0 overwrites `c`
/// (whatever it held, NaN included), 1 accumulates. Panics on mismatched shapes.
pub fn gemm(a: View, b: View, c: &mut [f32], beta: f32) {
    let (m, k, n) = (a.rows, a.cols, b.cols);
    assert_eq!(k, b.rows, "gemm: inner dimensions {k} and {}", b.rows);
    assert!(
        c.len() >= m * n,
        "gemm: output needs {} elements, has {}",
        m * n,
        c.len()
    );
    a.check("a");
    b.check("b");
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        c[..m * n].iter_mut().for_each(|v| *v *= beta);
        return;
    }
    // SAFETY: the checks above keep every element sgemm reads from `a` and `b` and writes in
    // `c` (m x n, row stride n) inside their slices; `c` is borrowed mutably, so it cannot
    // overlap `a` or `b`.
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            1.0,
            a.data.as_ptr(),
            a.row_stride as isize,
            a.col_stride as isize,
            b.data.as_ptr(),
            b.row_stride as isize,
            b.col_stride as isize,
            beta,
            c.as_mut_ptr(),
            n as isize,
            1,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(a: &[f32], b: &[f32], m: usize, k: usize, n: usize) -> Vec<f32> {
        let mut c = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                c[i * n + j] = (0..k).map(|p| a[i * k + p] * b[p * n + j]).sum();
            }
        }
        c
    }

    #[test]
    fn products_and_transposes_match_the_naive_ones() {
        for (m, k, n) in [(1, 1, 1), (3, 5, 2), (17, 33, 9), (64, 7, 1)] {
            let a: Vec<f32> = (0..m * k)
                .map(|i| ((i * 37 % 11) as f32 - 5.0) / 4.0)
                .collect();
            let b: Vec<f32> = (0..k * n)
                .map(|i| ((i * 13 % 7) as f32 - 3.0) / 2.0)
                .collect();
            let expected = naive(&a, &b, m, k, n);
            let mut c = vec![f32::NAN; m * n];
            gemm(View::new(&a, m, k), View::new(&b, k, n), &mut c, 0.0);
            for (x, y) in c.iter().zip(&expected) {
                assert!((x - y).abs() < 1e-4, "{m}x{k}x{n}: {x} vs {y}");
            }
            // (b^T a^T)^T = a b: through transposed views.
            let mut ct = vec![0.0; n * m];
            gemm(
                View::new(&b, k, n).t(),
                View::new(&a, m, k).t(),
                &mut ct,
                0.0,
            );
            for i in 0..m {
                for j in 0..n {
                    assert!((ct[j * m + i] - expected[i * n + j]).abs() < 1e-4);
                }
            }
            gemm(View::new(&a, m, k), View::new(&b, k, n), &mut c, 1.0);
            assert!((c[0] - 2.0 * expected[0]).abs() < 1e-4);
        }
    }

    #[test]
    #[should_panic(expected = "inner dimensions")]
    fn mismatched_shapes_panic() {
        gemm(
            View::new(&[1.0; 6], 2, 3),
            View::new(&[1.0; 6], 2, 3),
            &mut [0.0; 9],
            0.0,
        );
    }
}
