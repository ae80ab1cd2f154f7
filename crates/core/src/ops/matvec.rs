//! Matrix-vector products `W·x` for row-major `W`, the shape of autoregressive decoding (one frame
//! at a time), where a blocked GEMM leaves most of the machine idle.
//!
//! Each output is a dot product of a contiguous weight row with `x`. On x86-64 with AVX2 and FMA
//! (detected at run time) the dot product uses 256-bit fused multiply-adds; elsewhere a portable
//! eight-lane loop that the compiler vectorises. Each row's summation order is fixed, so results do
//! not depend on the thread count.

use rayon::prelude::*;

/// Products smaller than this many multiply-adds run on the calling thread.
const PARALLEL_MIN_MACS: usize = 1 << 17;

/// `out[i] (+)= dot(w[i·k..(i+1)·k], x)` for every row `i` of `w` (`out.len()` rows of `k = x.len()`).
///
/// With `accumulate` the dot products are added to `out`; otherwise they replace it.
///
/// # Panics
/// If `w` does not hold `out.len() · x.len()` elements (a caller bug, never input-dependent).
pub(crate) fn matvec(w: &[f32], x: &[f32], out: &mut [f32], accumulate: bool) {
    let k = x.len();
    assert_eq!(w.len(), out.len() * k, "matvec: weight size mismatch");
    if k == 0 {
        if !accumulate {
            out.fill(0.0);
        }
        return;
    }
    let dot = dot_kernel();
    let row = |(i, o): (usize, &mut f32)| {
        let d = dot(&w[i * k..(i + 1) * k], x);
        *o = if accumulate { *o + d } else { d };
    };
    if rayon::current_num_threads() > 1 && w.len() >= PARALLEL_MIN_MACS {
        out.par_iter_mut()
            .enumerate()
            .with_min_len(64)
            .for_each(row);
    } else {
        out.iter_mut().enumerate().for_each(row);
    }
}

/// The fastest dot-product kernel this CPU supports.
fn dot_kernel() -> fn(&[f32], &[f32]) -> f32 {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            return dot_avx2_fma_checked;
        }
    }
    dot_portable
}

/// Eight independent partial sums so that the compiler can keep them in one vector register.
fn dot_portable(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let chunks = a.len() / 8;
    for c in 0..chunks {
        for l in 0..8 {
            acc[l] += a[c * 8 + l] * b[c * 8 + l];
        }
    }
    let mut sum = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for i in chunks * 8..a.len() {
        sum += a[i] * b[i];
    }
    sum
}

#[cfg(target_arch = "x86_64")]
fn dot_avx2_fma_checked(a: &[f32], b: &[f32]) -> f32 {
    // SAFETY: only handed out by `dot_kernel` after detecting AVX2 and FMA.
    unsafe { dot_avx2_fma(a, b) }
}

/// # Safety
/// The CPU must support AVX2 and FMA; `a` and `b` must have equal lengths.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn dot_avx2_fma(a: &[f32], b: &[f32]) -> f32 {
    use std::arch::x86_64::*;
    let n = a.len().min(b.len());
    let (pa, pb) = (a.as_ptr(), b.as_ptr());
    let mut acc = [_mm256_setzero_ps(); 4];
    let mut i = 0;
    // SAFETY (all loads): `i + 32 <= n` (or `i + 8 <= n` below) keeps every 8-lane load in bounds.
    while i + 32 <= n {
        for (j, a_j) in acc.iter_mut().enumerate() {
            let off = i + 8 * j;
            *a_j = _mm256_fmadd_ps(
                unsafe { _mm256_loadu_ps(pa.add(off)) },
                unsafe { _mm256_loadu_ps(pb.add(off)) },
                *a_j,
            );
        }
        i += 32;
    }
    while i + 8 <= n {
        acc[0] = _mm256_fmadd_ps(
            unsafe { _mm256_loadu_ps(pa.add(i)) },
            unsafe { _mm256_loadu_ps(pb.add(i)) },
            acc[0],
        );
        i += 8;
    }
    let v = _mm256_add_ps(_mm256_add_ps(acc[0], acc[1]), _mm256_add_ps(acc[2], acc[3]));
    let mut lanes = [0.0f32; 8];
    // SAFETY: `lanes` holds exactly 8 floats.
    unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), v) };
    let mut sum = ((lanes[0] + lanes[4]) + (lanes[1] + lanes[5]))
        + ((lanes[2] + lanes[6]) + (lanes[3] + lanes[7]));
    while i < n {
        sum += a[i] * b[i];
        i += 1;
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernels_agree_with_a_plain_sum() {
        for k in [0, 1, 7, 8, 31, 32, 33, 100, 1024] {
            let a: Vec<f32> = (0..k).map(|i| (i as f32 * 0.3).sin()).collect();
            let b: Vec<f32> = (0..k).map(|i| (i as f32 * 0.7).cos()).collect();
            let want: f64 = a.iter().zip(&b).map(|(x, y)| f64::from(x * y)).sum();
            assert!((f64::from(dot_portable(&a, &b)) - want).abs() < 1e-4);
            assert!(
                (f64::from(dot_kernel()(&a, &b)) - want).abs() < 1e-4,
                "k = {k}"
            );
        }
    }

    #[test]
    fn accumulates_and_ignores_thread_count() {
        let k = 700;
        let rows = 600;
        let w: Vec<f32> = (0..rows * k).map(|i| (i as f32 * 0.01).sin()).collect();
        let x: Vec<f32> = (0..k).map(|i| (i as f32 * 0.02).cos()).collect();
        let run = |threads| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let mut out = vec![1.0f32; rows];
            pool.install(|| matvec(&w, &x, &mut out, true));
            out
        };
        let one = run(1);
        assert_eq!(one, run(2));
        let mut fresh = vec![0.0f32; rows];
        matvec(&w, &x, &mut fresh, false);
        for (a, b) in one.iter().zip(&fresh) {
            assert!((a - 1.0 - b).abs() < 1e-4);
        }
    }
}
