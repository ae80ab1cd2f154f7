//! Matrix products on the `gemm` crate: plain products and PyTorch's `nn.Linear`.
//!
//! Parallelism follows the caller's rayon pool (`rayon::ThreadPool::install`), so an embedding
//! application decides how many cores facetalk uses. `gemm` splits work over output blocks only, so
//! results are bit-identical whatever the thread count.

use super::matvec::matvec;
use super::multiply_adds::count_product;
use crate::tensor::{ShapeError, Tensor};

/// Products smaller than this many multiply-adds run on the calling thread.
const PARALLEL_MIN_MACS: usize = 1 << 18;

/// Inputs of at most this many rows go through the matrix-vector kernel, one row at a time: for
/// them a dot product per weight row beats the blocked GEMM (measured in `benches/gemm.rs`).
const MATVEC_MAX_ROWS: usize = 2;

/// A strided, read-only matrix operand: element `(r, c)` is at `data[offset + r*row_stride + c*col_stride]`.
#[derive(Clone, Copy)]
pub(crate) struct MatRef<'a> {
    pub data: &'a [f32],
    pub offset: usize,
    pub row_stride: usize,
    pub col_stride: usize,
}

impl<'a> MatRef<'a> {
    /// A contiguous row-major `rows × cols` matrix.
    pub fn row_major(data: &'a [f32], cols: usize) -> Self {
        Self {
            data,
            offset: 0,
            row_stride: cols,
            col_stride: 1,
        }
    }

    /// The transpose of a contiguous row-major matrix with `cols` columns.
    pub fn transposed(data: &'a [f32], cols: usize) -> Self {
        Self {
            data,
            offset: 0,
            row_stride: 1,
            col_stride: cols,
        }
    }

    /// Whether every element of an `rows × cols` view lies inside `data`.
    fn fits(&self, rows: usize, cols: usize) -> bool {
        if rows == 0 || cols == 0 {
            return true;
        }
        let last = self.offset + (rows - 1) * self.row_stride + (cols - 1) * self.col_stride;
        last < self.data.len()
    }
}

/// A strided, writable matrix: element `(r, c)` is at `data[offset + r*row_stride + c]`.
pub(crate) struct MatMut<'a> {
    pub data: &'a mut [f32],
    pub offset: usize,
    pub row_stride: usize,
}

impl<'a> MatMut<'a> {
    /// A contiguous row-major matrix with `cols` columns.
    pub fn row_major(data: &'a mut [f32], cols: usize) -> Self {
        Self {
            data,
            offset: 0,
            row_stride: cols,
        }
    }
}

/// `dst[m×n] (+)= lhs[m×k] · rhs[k×n]` for `(m, n, k) = dims`.
///
/// With `accumulate`, the product is added to what `dst` holds; otherwise `dst` is overwritten.
///
/// # Panics
/// If an operand view does not fit inside its slice (a bug in the caller, never input-dependent).
pub(crate) fn gemm_into(
    (m, n, k): (usize, usize, usize),
    dst: MatMut<'_>,
    lhs: MatRef<'_>,
    rhs: MatRef<'_>,
    accumulate: bool,
) {
    if m == 0 || n == 0 {
        return;
    }
    let MatMut {
        data: dst,
        offset: dst_offset,
        row_stride: dst_row_stride,
    } = dst;
    let dst_view = MatRef {
        data: dst,
        offset: dst_offset,
        row_stride: dst_row_stride,
        col_stride: 1,
    };
    assert!(
        dst_view.fits(m, n) && lhs.fits(m, k) && rhs.fits(k, n),
        "gemm_into: operand view out of bounds"
    );
    if k == 0 {
        if !accumulate {
            for r in 0..m {
                let start = dst_offset + r * dst_row_stride;
                dst[start..start + n].fill(0.0);
            }
        }
        return;
    }
    count_product(m, n, k);
    let threads = rayon::current_num_threads();
    let parallelism = if threads > 1 && m * n * k >= PARALLEL_MIN_MACS {
        gemm::Parallelism::Rayon(threads)
    } else {
        gemm::Parallelism::None
    };
    // SAFETY: the asserts above prove that every element the three views address lies inside its
    // slice; `dst` is borrowed mutably and so cannot alias `lhs` or `rhs`. Strides fit `isize`
    // because they index into live slices.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr().add(dst_offset),
            1,
            dst_row_stride as isize,
            accumulate,
            lhs.data.as_ptr().add(lhs.offset),
            lhs.col_stride as isize,
            lhs.row_stride as isize,
            rhs.data.as_ptr().add(rhs.offset),
            rhs.col_stride as isize,
            rhs.row_stride as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            parallelism,
        );
    }
}

/// `a · b` for `a: [m, k]`, `b: [k, n]`.
pub fn matmul(a: &Tensor, b: &Tensor) -> Result<Tensor, ShapeError> {
    let (m, k) = a.dims2("matmul")?;
    let (k2, n) = b.dims2("matmul")?;
    if k != k2 {
        return Err(ShapeError::new(
            "matmul",
            format!("inner dimensions differ: [{m}, {k}] · [{k2}, {n}]"),
        ));
    }
    let mut out = Tensor::zeros([m, n]);
    gemm_into(
        (m, n, k),
        MatMut::row_major(out.data_mut(), n),
        MatRef::row_major(a.data(), k),
        MatRef::row_major(b.data(), n),
        false,
    );
    Ok(out)
}

/// `a · bᵀ` for `a: [m, k]`, `b: [n, k]`.
pub fn matmul_transposed(a: &Tensor, b: &Tensor) -> Result<Tensor, ShapeError> {
    let (m, k) = a.dims2("matmul_transposed")?;
    let (n, k2) = b.dims2("matmul_transposed")?;
    if k != k2 {
        return Err(ShapeError::new(
            "matmul_transposed",
            format!("inner dimensions differ: [{m}, {k}] · [{n}, {k2}]ᵀ"),
        ));
    }
    let mut out = Tensor::zeros([m, n]);
    gemm_into(
        (m, n, k),
        MatMut::row_major(out.data_mut(), n),
        MatRef::row_major(a.data(), k),
        MatRef::transposed(b.data(), k),
        false,
    );
    Ok(out)
}

/// PyTorch's `nn.Linear`: `x · weightᵀ + bias` for `x: [m, in]`, `weight: [out, in]`, `bias: [out]`.
///
/// A single row (an autoregressive step) takes the matrix-vector kernel; more rows take `gemm`.
pub fn linear(x: &Tensor, weight: &Tensor, bias: Option<&Tensor>) -> Result<Tensor, ShapeError> {
    let (m, k) = x.dims2("linear")?;
    let (n, k2) = weight.dims2("linear")?;
    if k != k2 {
        return Err(ShapeError::new(
            "linear",
            format!("input has {k} features, weight [{n}, {k2}] expects {k2}"),
        ));
    }
    let mut out = Tensor::zeros([m, n]);
    if let Some(bias) = bias {
        if bias.len() != n {
            return Err(ShapeError::new(
                "linear",
                format!("bias has {} elements, weight has {n} outputs", bias.len()),
            ));
        }
        out.add_row_assign(bias.data())?;
    }
    if m <= MATVEC_MAX_ROWS {
        count_product(m, n, k);
        for (row, dst) in x.rows().zip(out.data_mut().chunks_exact_mut(n.max(1))) {
            matvec(weight.data(), row, dst, bias.is_some());
        }
    } else {
        gemm_into(
            (m, n, k),
            MatMut::row_major(out.data_mut(), n),
            MatRef::row_major(x.data(), k),
            MatRef::transposed(weight.data(), k),
            bias.is_some(),
        );
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(a: &Tensor, b: &Tensor) -> Tensor {
        let (m, k) = a.dims2("t").unwrap();
        let n = b.shape()[1];
        let mut out = vec![0.0f32; m * n];
        for i in 0..m {
            for j in 0..n {
                out[i * n + j] = (0..k)
                    .map(|p| a.data()[i * k + p] * b.data()[p * n + j])
                    .sum();
            }
        }
        Tensor::from_vec([m, n], out).unwrap()
    }

    fn ramp(shape: [usize; 2], seed: f32) -> Tensor {
        let len = shape[0] * shape[1];
        Tensor::from_vec(
            shape,
            (0..len)
                .map(|i| (i as f32 * 0.37 + seed).sin() * 2.0)
                .collect(),
        )
        .unwrap()
    }

    #[test]
    fn matches_naive_product() {
        for &(m, k, n) in &[(1, 7, 5), (3, 1, 4), (17, 33, 9), (64, 64, 64)] {
            let a = ramp([m, k], 0.1);
            let b = ramp([k, n], 0.7);
            let got = matmul(&a, &b).unwrap();
            let want = naive(&a, &b);
            assert!(got.max_abs_diff(&want).unwrap() < 1e-4, "{m}x{k}x{n}");
            let bt = b.transpose().unwrap();
            let got_t = matmul_transposed(&a, &bt).unwrap();
            assert!(got_t.max_abs_diff(&want).unwrap() < 1e-4);
        }
    }

    #[test]
    fn linear_adds_bias_and_checks_shapes() {
        let x = ramp([2, 3], 0.0);
        let w = ramp([4, 3], 1.0);
        let b = Tensor::from_vec([4], vec![1.0, 2.0, 3.0, 4.0]).unwrap();
        let y = linear(&x, &w, Some(&b)).unwrap();
        let mut want = naive(&x, &w.transpose().unwrap());
        want.add_row_assign(b.data()).unwrap();
        assert!(y.max_abs_diff(&want).unwrap() < 1e-5);
        assert!(linear(&x, &ramp([4, 2], 0.0), None).is_err());
        assert!(linear(&x, &w, Some(&Tensor::zeros([3]))).is_err());
    }

    #[test]
    fn empty_inner_dimension_gives_zeros() {
        let a = Tensor::zeros([2, 0]);
        let b = Tensor::zeros([0, 3]);
        assert_eq!(matmul(&a, &b).unwrap(), Tensor::zeros([2, 3]));
    }

    #[test]
    fn thread_count_does_not_change_results() {
        let a = ramp([300, 512], 0.3);
        let w = ramp([700, 512], 0.9);
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let two = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let y1 = one.install(|| linear(&a, &w, None).unwrap());
        let y2 = two.install(|| linear(&a, &w, None).unwrap());
        assert_eq!(y1, y2);
    }
}
