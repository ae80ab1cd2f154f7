//! The per-row kernels of the two-stage runtime, written so that the compiler vectorises them
//! (AVX2 when the CPU has it, else the baseline SSE2) with the same operations, hence the same
//! bits, on every path: the softmax attention of one query, with
//! [`fast_math::exp`](facetalk_core::ops::fast_math::exp). (GELU is
//! `facetalk_core::ops::Activation::GeluErf`, vectorised the same way.)
//!
//! - Attention: per head, `softmax((q·k_j)·scale + bias(h, j))` over the given keys, then the
//!   weighted sum of the values; dot products in eight partial sums. The softmax denominator and
//!   the value sums are `f32` chains in key order, or, with [`Query::wide_sums`], `f64` sums in key
//!   order rounded once per output. Either way a query's result depends only on its own keys.

use facetalk_core::ops::fast_math::{exp, has_avx2};

/// `Σ a_i·b_i`: eight partial sums over the chunks of eight (products, then sums, unfused),
/// added as `((s0 + s4) + (s1 + s5)) + ((s2 + s6) + (s3 + s7))`, then the leftover products in
/// order. The vectorised scoring of [`attend`] computes exactly this.
#[inline(always)]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let mut ca = a.chunks_exact(8);
    let mut cb = b.chunks_exact(8);
    for (x, y) in (&mut ca).zip(&mut cb) {
        for l in 0..8 {
            acc[l] += x[l] * y[l];
        }
    }
    let mut sum = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for (x, y) in ca.remainder().iter().zip(cb.remainder()) {
        sum += x * y;
    }
    sum
}

/// One query's attention (see [`attend`]).
pub struct Query<'a> {
    /// `[heads·d]`, heads side by side.
    pub q: &'a [f32],
    /// `[n, heads·d]` row-major.
    pub keys: &'a [f32],
    /// `[n, heads·d]` row-major.
    pub values: &'a [f32],
    /// Number of heads.
    pub heads: usize,
    /// The logit scale (`1/sqrt(d)`).
    pub scale: f32,
    /// `(factor per head, distance per key)`: head `h`, key `j` get `factor[h]·distance[j]`
    /// added to their logit.
    pub bias: Option<(&'a [f32], &'a [f32])>,
    /// Accumulate the softmax denominator `Σ_j p_j`, the weights `p_j/Σ p` and the weighted sum
    /// of the values in `f64` (still in key order), rounding each output to `f32` once. Over
    /// long key ranges the `f32` chains drop the many small weights' contributions
    /// systematically (about 1e-4 after Whisper's four blocks over 1500 keys); the wide sums,
    /// sixteen columns at a time in registers, cost about what the `f32` ones do.
    pub wide_sums: bool,
}

/// Scratch space of [`attend`], reused across queries.
#[derive(Debug, Default)]
pub struct AttendScratch {
    scores: Vec<f32>,
    sums: Vec<f64>,
}

/// The logits of head `h` (`[n]`) into `scores`, one key at a time.
#[inline(always)]
fn scores_portable(query: &Query, h: usize, from: usize, scores: &mut [f32]) {
    let width = query.q.len();
    let d = width / query.heads;
    let qh = &query.q[h * d..(h + 1) * d];
    for (j, s) in scores.iter_mut().enumerate().skip(from) {
        let kh = &query.keys[j * width + h * d..j * width + (h + 1) * d];
        *s = dot(qh, kh) * query.scale;
        if let Some((factor, distance)) = query.bias {
            *s += factor[h] * distance[j];
        }
    }
}

/// Columns of a head whose `f64` value sums [`wide_value_sum`] keeps in registers at once.
const WIDE_COLUMNS: usize = 16;

/// `out[c] = Σ_j weights[j]·values[j·stride + offset + c]` for `c < L`, in `f64` in key order
/// (products and sums unfused), rounded once.
#[inline(always)]
fn wide_value_sum<const L: usize>(
    weights: &[f64],
    values: &[f32],
    stride: usize,
    offset: usize,
    out: &mut [f32],
) {
    let mut acc = [0.0f64; L];
    for (j, &w) in weights.iter().enumerate() {
        let v = &values[j * stride + offset..j * stride + offset + L];
        for (a, &x) in acc.iter_mut().zip(v) {
            *a += w * f64::from(x);
        }
    }
    for (o, a) in out.iter_mut().zip(acc) {
        *o = a as f32;
    }
}

/// Softmax of the logits and the weighted sum of head `h`'s values into `out_h` (`sums`:
/// scratch of the `wide_sums` path).
#[inline(always)]
fn mix_values(query: &Query, h: usize, scores: &mut [f32], sums: &mut Vec<f64>, out_h: &mut [f32]) {
    let width = query.q.len();
    let d = width / query.heads;
    let max = scores.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    for s in scores.iter_mut() {
        *s = exp(*s - max);
    }
    if query.wide_sums {
        let sum = scores.iter().fold(0.0f64, |a, &s| a + f64::from(s));
        let inv = 1.0 / sum;
        sums.clear();
        sums.extend(scores.iter().map(|&p| f64::from(p) * inv));
        let (full, offset) = (d / WIDE_COLUMNS * WIDE_COLUMNS, h * d);
        for c in (0..full).step_by(WIDE_COLUMNS) {
            wide_value_sum::<WIDE_COLUMNS>(sums, query.values, width, offset + c, &mut out_h[c..]);
        }
        for c in full..d {
            wide_value_sum::<1>(sums, query.values, width, offset + c, &mut out_h[c..]);
        }
        return;
    }
    let sum: f32 = scores.iter().fold(0.0, |a, &s| a + s);
    let inv = 1.0 / sum;
    out_h.fill(0.0);
    for (j, &p) in scores.iter().enumerate() {
        let w = p * inv;
        let vh = &query.values[j * width + h * d..j * width + (h + 1) * d];
        for (o, v) in out_h.iter_mut().zip(vh) {
            *o += w * v;
        }
    }
}

#[inline(always)]
fn attend_portable(query: &Query, scores: &mut [f32], sums: &mut Vec<f64>, out: &mut [f32]) {
    let d = query.q.len() / query.heads;
    for h in 0..query.heads {
        scores_portable(query, h, 0, scores);
        mix_values(query, h, scores, sums, &mut out[h * d..(h + 1) * d]);
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    use super::{Query, mix_values, scores_portable};

    /// [`super::attend`] with the logits of eight keys at a time: eight accumulators of eight
    /// lanes, reduced together by the same additions as `dot` (halves, then two horizontal
    /// adds), so the bits equal the portable path's.
    ///
    /// # Safety
    /// The CPU must support AVX2; `query` must be consistent (`keys`, `values` of `n` rows of
    /// `q.len()`, `bias` of `heads` and `n` values, `d` a multiple of 8) and `scores` hold `n`.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn attend_avx2(
        query: &Query,
        scores: &mut [f32],
        sums: &mut Vec<f64>,
        out: &mut [f32],
    ) {
        let width = query.q.len();
        let d = width / query.heads;
        let n = scores.len();
        let blocks = n / 8 * 8;
        let keys = query.keys.as_ptr();
        let scale = _mm256_set1_ps(query.scale);
        // Lane i of the reduction holds key [0, 2, 4, 6, 1, 3, 5, 7][i].
        let order = _mm256_setr_epi32(0, 4, 1, 5, 2, 6, 3, 7);
        for h in 0..query.heads {
            let qh = query.q[h * d..].as_ptr();
            for j0 in (0..blocks).step_by(8) {
                let mut acc = [_mm256_setzero_ps(); 8];
                for c in (0..d).step_by(8) {
                    // SAFETY: c + 8 <= d; keys j0..j0+8 exist (j0 + 8 <= n).
                    let qv = unsafe { _mm256_loadu_ps(qh.add(c)) };
                    for (t, a) in acc.iter_mut().enumerate() {
                        let k = unsafe { _mm256_loadu_ps(keys.add((j0 + t) * width + h * d + c)) };
                        *a = _mm256_add_ps(*a, _mm256_mul_ps(qv, k));
                    }
                }
                let half = |x: __m256, y: __m256| {
                    _mm256_add_ps(
                        _mm256_permute2f128_ps::<0x20>(x, y),
                        _mm256_permute2f128_ps::<0x31>(x, y),
                    )
                };
                let (w01, w23) = (half(acc[0], acc[1]), half(acc[2], acc[3]));
                let (w45, w67) = (half(acc[4], acc[5]), half(acc[6], acc[7]));
                let sums = _mm256_hadd_ps(_mm256_hadd_ps(w01, w23), _mm256_hadd_ps(w45, w67));
                let mut s = _mm256_mul_ps(_mm256_permutevar8x32_ps(sums, order), scale);
                if let Some((factor, distance)) = query.bias {
                    // SAFETY: `distance` holds n values.
                    let dist = unsafe { _mm256_loadu_ps(distance.as_ptr().add(j0)) };
                    s = _mm256_add_ps(s, _mm256_mul_ps(_mm256_set1_ps(factor[h]), dist));
                }
                // SAFETY: scores holds n values.
                unsafe { _mm256_storeu_ps(scores.as_mut_ptr().add(j0), s) };
            }
            scores_portable(query, h, blocks, scores);
            mix_values(query, h, scores, sums, &mut out[h * d..(h + 1) * d]);
        }
    }

    /// The portable attention compiled for AVX2 (vectorised softmax and value sums).
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn attend_portable_avx2(
        query: &Query,
        scores: &mut [f32],
        sums: &mut Vec<f64>,
        out: &mut [f32],
    ) {
        super::attend_portable(query, scores, sums, out);
    }
}

/// Multi-head attention of one query over `n ≥ 1` keys into `out` (`[heads·d]`): per head `h`,
/// `softmax((q_h·k_j)·scale + factor[h]·distance[j])` over the keys, then the weighted sum of
/// the values. `scratch` is scratch space.
pub fn attend(query: &Query, scratch: &mut AttendScratch, out: &mut [f32]) {
    let n = query.keys.len() / query.q.len().max(1);
    let AttendScratch { scores, sums } = scratch;
    scores.clear();
    scores.resize(n, 0.0);
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        let d = query.q.len() / query.heads.max(1);
        if d.is_multiple_of(8) {
            // SAFETY: AVX2 was detected; the query's slices come from one cache and `d` is a
            // multiple of 8.
            unsafe { x86::attend_avx2(query, scores, sums, out) };
        } else {
            // SAFETY: AVX2 was detected.
            unsafe { x86::attend_portable_avx2(query, scores, sums, out) };
        }
        return;
    }
    attend_portable(query, scores, sums, out);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn attention_weights_sum_to_one_and_paths_agree() {
        for wide_sums in [false, true] {
            for (heads, d, n) in [(2, 5, 7), (4, 32, 157), (3, 8, 9)] {
                let q: Vec<f32> = (0..heads * d).map(|i| (i as f32 * 0.3).sin()).collect();
                let keys: Vec<f32> = (0..n * heads * d).map(|i| (i as f32 * 0.7).cos()).collect();
                let values = vec![2.0f32; n * heads * d];
                let factor: Vec<f32> = (0..heads).map(|h| -0.25 / (h + 1) as f32).collect();
                let distance: Vec<f32> = (0..n).map(|j| (n - 1 - j) as f32).collect();
                let query = Query {
                    q: &q,
                    keys: &keys,
                    values: &values,
                    heads,
                    scale: 0.5,
                    bias: Some((&factor, &distance)),
                    wide_sums,
                };
                let mut out = vec![0.0; heads * d];
                let mut scratch = AttendScratch::default();
                attend(&query, &mut scratch, &mut out);
                assert!(out.iter().all(|v| (v - 2.0).abs() < 1e-5), "{out:?}");
                // Distinct values: the fast and portable paths give the same bits.
                let values: Vec<f32> = (0..n * heads * d)
                    .map(|i| (i as f32 * 0.11).sin())
                    .collect();
                let query = Query {
                    values: &values,
                    ..query
                };
                attend(&query, &mut scratch, &mut out);
                let mut portable = vec![0.0; heads * d];
                let (mut s, mut sums) = (vec![0.0; n], Vec::new());
                attend_portable(&query, &mut s, &mut sums, &mut portable);
                assert_eq!(
                    portable, out,
                    "heads {heads}, d {d}, n {n}, wide {wide_sums}"
                );
            }
        }
    }

    #[test]
    fn wide_sums_keep_the_small_weights() {
        // One dominant key and many tiny ones: the f64 sums stay within a few ulps of the exact
        // mixture, where the f32 chains drift.
        let (heads, d, n) = (1, 8, 1500);
        let q = vec![1.0f32; d];
        let keys: Vec<f32> = (0..n * d)
            .map(|i| if i < d { 1.5 } else { ((i % 7) as f32) * 0.01 })
            .collect();
        let values: Vec<f32> = (0..n * d)
            .map(|i| ((i % 13) as f32).mul_add(0.1, 1.0))
            .collect();
        let mut exact = vec![0.0f64; d];
        let scale = 0.5f32;
        let logits: Vec<f64> = (0..n)
            .map(|j| f64::from(dot(&q, &keys[j * d..(j + 1) * d]) * scale))
            .collect();
        let max = logits.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let p: Vec<f64> = logits.iter().map(|l| (l - max).exp()).collect();
        let total: f64 = p.iter().sum();
        for (j, pj) in p.iter().enumerate() {
            for (c, e) in exact.iter_mut().enumerate() {
                *e += pj / total * f64::from(values[j * d + c]);
            }
        }
        let err = |wide_sums| {
            let query = Query {
                q: &q,
                keys: &keys,
                values: &values,
                heads,
                scale,
                bias: None,
                wide_sums,
            };
            let mut out = vec![0.0; d];
            attend(&query, &mut AttendScratch::default(), &mut out);
            out.iter()
                .zip(&exact)
                .map(|(o, e)| (f64::from(*o) - e).abs())
                .fold(0.0, f64::max)
        };
        let (narrow, wide) = (err(false), err(true));
        assert!(
            wide < 1e-6 && wide < narrow,
            "wide {wide:.2e}, f32 {narrow:.2e}"
        );
    }
}
