//! A batch-invariant `nn.Linear`: each output element is one chain of fused multiply-adds,
//! `y = fma(x[k−1], w[k−1], … fma(x[1], w[1], fma(x[0], w[0], b)))`, in input order, whatever the
//! number of rows computed together, the thread count or the CPU's vector width.
//!
//! That makes a row's result independent of how its rows were batched: a stream that computes
//! its frames in chunks of any size gets exactly the values an offline pass over the whole input
//! gets. Fused multiply-adds round once, so the AVX-512, AVX2 and portable paths (the latter with
//! `f32::mul_add`) give identical bits.
//!
//! The weight is stored transposed in panels of [`PANEL`] output columns (`[panel][in][PANEL]`,
//! the last panel zero-padded to a multiple of [`LANES`]), so that a block of rows broadcasts one
//! input at a time against contiguous weight vectors: no horizontal sums, and one weight load
//! serves every row of the block.
//!
//! The panels hold `f32` or, for weights that are half-precision values (published that way, as
//! Whisper's), `f16` ([`WeightStorage`], [`InvariantLinear::from_f16`]): the kernels widen each
//! weight vector to `f32` as they load it (AVX-512F `vcvtph2ps`, F16C on AVX2, `f16::to_f32`
//! otherwise). Widening is exact, so an `f16` layer gives the bits of the `f32` layer holding the
//! same values, on every path, while products of few rows, which are bound by the bytes of weight
//! they read, read half as many.

use half::f16;
use rayon::prelude::*;

use super::multiply_adds::count_product;
use crate::tensor::{ShapeError, Tensor};

/// Output columns per weight vector of the kernels (and the padding granularity of panels).
pub const LANES: usize = 16;

/// Output columns per weight panel.
pub const PANEL: usize = 128;

/// Products smaller than this many multiply-adds run on the calling thread.
const PARALLEL_MIN_MACS: usize = 1 << 18;

/// Products of more rows than this are split over threads by rows; fewer, by panels.
const PARALLEL_ROWS: usize = 16;

/// Weights from which packing is split over threads (by panels; the result is the same).
const PARALLEL_PACK_MIN: usize = 1 << 20;

/// How an [`InvariantLinear`] stores its packed weights.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WeightStorage {
    /// `f32`, 4 bytes per weight.
    F32,
    /// IEEE half precision, 2 bytes per weight, widened exactly to `f32` in the kernels: the
    /// products equal those of `f32` panels holding the same values, to the bit.
    F16,
}

/// PyTorch's `nn.Linear` (`weight [out, in]`, optional `bias [out]`) packed for batch-invariant
/// products (see the module documentation).
#[derive(Clone, Debug)]
pub struct InvariantLinear {
    in_features: usize,
    out_features: usize,
    /// `[panel][in][width]` with `width = PANEL` except for the last panel.
    packed: Packed,
    /// The bias zero-padded to the panels' columns (zeros without a bias).
    bias: Vec<f32>,
}

/// The packed panels in their storage type.
#[derive(Clone, Debug)]
enum Packed {
    F32(Vec<f32>),
    F16(Vec<f16>),
}

/// An element type of packed weights, widened exactly to `f32` before its multiply-add.
trait Weight: Copy + Default + Send + Sync {
    fn widen(self) -> f32;
}

impl Weight for f32 {
    #[inline(always)]
    fn widen(self) -> f32 {
        self
    }
}

impl Weight for f16 {
    #[inline(always)]
    fn widen(self) -> f32 {
        self.to_f32()
    }
}

/// The kernel family this CPU runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Isa {
    #[cfg(target_arch = "x86_64")]
    Avx512,
    #[cfg(target_arch = "x86_64")]
    Avx2,
    Portable,
}

/// The fastest kernel family this CPU runs for panels of `storage` (the AVX2 kernel of `f16`
/// panels also needs F16C; AVX-512F has its own conversion).
fn detect_isa(storage: WeightStorage) -> Isa {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            return Isa::Avx512;
        }
        if std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma")
            && (storage == WeightStorage::F32 || std::arch::is_x86_feature_detected!("f16c"))
        {
            return Isa::Avx2;
        }
    }
    let _ = storage;
    Isa::Portable
}

/// The bias zero-padded to `padded` columns, checked against `out_features`.
fn padded_bias(
    out_features: usize,
    padded: usize,
    bias: Option<&Tensor>,
    weight_shape: &[usize],
    context: &'static str,
) -> Result<Vec<f32>, ShapeError> {
    let mut padded_bias = vec![0.0f32; padded];
    if let Some(b) = bias {
        if b.len() != out_features {
            return Err(ShapeError::new(
                context,
                format!(
                    "bias has {} elements, weight {weight_shape:?} has {out_features} outputs",
                    b.len(),
                ),
            ));
        }
        padded_bias[..out_features].copy_from_slice(b.data());
    }
    Ok(padded_bias)
}

/// `w: [out_features, in_features]` (row-major) in panels of `padded` columns.
fn pack<T: Weight>(w: &[T], out_features: usize, in_features: usize, padded: usize) -> Vec<T> {
    let mut packed = vec![T::default(); padded * in_features];
    let jobs: Vec<(usize, &mut [T])> = panels(padded, in_features, &mut packed).collect();
    let pack_panel = |(start, panel): (usize, &mut [T])| {
        let width = panel.len() / in_features.max(1);
        let columns = out_features.saturating_sub(start).min(width);
        // Blocks of LANES columns × LANES inputs: the rows read and the panel lines written
        // stay few enough for the cache whatever the strides (powers of two alias otherwise).
        let mut block = [[T::default(); LANES]; LANES];
        for c0 in (0..columns).step_by(LANES) {
            let block_columns = (columns - c0).min(LANES);
            for p0 in (0..in_features).step_by(LANES) {
                let inputs = (in_features - p0).min(LANES);
                for (c, row) in block.iter_mut().enumerate().take(block_columns) {
                    let src = (start + c0 + c) * in_features + p0;
                    row[..inputs].copy_from_slice(&w[src..src + inputs]);
                }
                for p in 0..inputs {
                    let dst = &mut panel[(p0 + p) * width + c0..][..block_columns];
                    for (c, d) in dst.iter_mut().enumerate() {
                        *d = block[c][p];
                    }
                }
            }
        }
    };
    if padded * in_features >= PARALLEL_PACK_MIN {
        jobs.into_par_iter().for_each(pack_panel);
    } else {
        jobs.into_iter().for_each(pack_panel);
    }
    packed
}

impl InvariantLinear {
    /// Packs `weight: [out, in]` and `bias: [out]`, the weights as `f32`.
    pub fn new(weight: &Tensor, bias: Option<&Tensor>) -> Result<Self, ShapeError> {
        let (out_features, in_features) = weight.dims2("InvariantLinear::new")?;
        Self::from_f32(out_features, in_features, weight.data(), bias)
    }

    /// Packs `weight` (`out_features · in_features` values, PyTorch's `[out, in]` layout, row
    /// after row) and `bias: [out]`, the weights as `f32`: [`new`](Self::new) from a slice, such
    /// as weights read in place from a file.
    pub fn from_f32(
        out_features: usize,
        in_features: usize,
        weight: &[f32],
        bias: Option<&Tensor>,
    ) -> Result<Self, ShapeError> {
        let context = "InvariantLinear::from_f32";
        Self::packed(
            out_features,
            in_features,
            weight,
            bias,
            context,
            Packed::F32,
        )
    }

    /// Packs the half-precision `weight` (`out_features · in_features` values, PyTorch's
    /// `[out, in]` layout, row after row) and `bias: [out]`, keeping the weights in `f16`
    /// ([`WeightStorage::F16`]): the products equal, to the bit, those of [`new`](Self::new) on
    /// the weights widened to `f32`.
    pub fn from_f16(
        out_features: usize,
        in_features: usize,
        weight: &[f16],
        bias: Option<&Tensor>,
    ) -> Result<Self, ShapeError> {
        let context = "InvariantLinear::from_f16";
        Self::packed(
            out_features,
            in_features,
            weight,
            bias,
            context,
            Packed::F16,
        )
    }

    /// `weight` checked against `[out_features, in_features]`, packed and stored by `storage`.
    fn packed<T: Weight>(
        out_features: usize,
        in_features: usize,
        weight: &[T],
        bias: Option<&Tensor>,
        context: &'static str,
        storage: fn(Vec<T>) -> Packed,
    ) -> Result<Self, ShapeError> {
        let shape = [out_features, in_features];
        if out_features.checked_mul(in_features) != Some(weight.len()) {
            return Err(ShapeError::new(
                context,
                format!("{} weights are not {shape:?}", weight.len()),
            ));
        }
        let padded = out_features.div_ceil(LANES) * LANES;
        let bias = padded_bias(out_features, padded, bias, &shape, context)?;
        Ok(Self {
            in_features,
            out_features,
            packed: storage(pack(weight, out_features, in_features, padded)),
            bias,
        })
    }

    /// The same layer with its weights stored as `f32` (a copy if they already are): the same
    /// products, twice the bytes of an `f16` layer.
    pub fn widened(&self) -> Self {
        let packed = match &self.packed {
            Packed::F32(p) => Packed::F32(p.clone()),
            Packed::F16(p) => Packed::F32(p.iter().map(|w| w.to_f32()).collect()),
        };
        Self {
            in_features: self.in_features,
            out_features: self.out_features,
            packed,
            bias: self.bias.clone(),
        }
    }

    /// How the weights are stored.
    pub fn storage(&self) -> WeightStorage {
        match self.packed {
            Packed::F32(_) => WeightStorage::F32,
            Packed::F16(_) => WeightStorage::F16,
        }
    }

    /// Bytes of the packed weights (padding columns included), which a product reads once per
    /// block of rows.
    pub fn weight_bytes(&self) -> usize {
        match &self.packed {
            Packed::F32(p) => std::mem::size_of_val(p.as_slice()),
            Packed::F16(p) => std::mem::size_of_val(p.as_slice()),
        }
    }

    /// Number of inputs per row.
    pub fn in_features(&self) -> usize {
        self.in_features
    }

    /// Number of outputs per row.
    pub fn out_features(&self) -> usize {
        self.out_features
    }

    /// `x · weightᵀ + bias` for `x`, rows of `in_features` values one after another; the rows
    /// of the result likewise.
    pub fn forward(&self, x: &[f32]) -> Result<Vec<f32>, ShapeError> {
        let rows = self.rows_of(x)?;
        let mut out = vec![0.0f32; rows * self.out_features];
        self.compute(x, rows, &mut out);
        Ok(out)
    }

    /// [`forward`](Self::forward) into `out` (`rows · out_features` values).
    pub fn forward_into(&self, x: &[f32], out: &mut [f32]) -> Result<(), ShapeError> {
        let rows = self.rows_of(x)?;
        if out.len() != rows * self.out_features {
            return Err(ShapeError::new(
                "InvariantLinear::forward_into",
                format!(
                    "output holds {} values for {rows} rows of {}",
                    out.len(),
                    self.out_features
                ),
            ));
        }
        self.compute(x, rows, out);
        Ok(())
    }

    fn rows_of(&self, x: &[f32]) -> Result<usize, ShapeError> {
        let k = self.in_features;
        if (k == 0 && !x.is_empty()) || (k > 0 && !x.len().is_multiple_of(k)) {
            return Err(ShapeError::new(
                "InvariantLinear::forward",
                format!("{} inputs are not rows of {k}", x.len()),
            ));
        }
        Ok(x.len().checked_div(k).unwrap_or(0))
    }

    fn compute(&self, x: &[f32], rows: usize, out: &mut [f32]) {
        let n = self.out_features;
        count_product(rows, n, self.in_features);
        if rows == 0 || n == 0 {
            return;
        }
        let isa = detect_isa(self.storage());
        let macs = rows * n * self.in_features;
        let threads = rayon::current_num_threads();
        if threads > 1 && macs >= PARALLEL_MIN_MACS && rows > PARALLEL_ROWS {
            // One task per thread, in whole 6-row blocks: each task reads all of the weights, so
            // more tasks would only read them more often (the split changes no row's bits).
            let chunk_rows = rows.div_ceil(threads).div_ceil(6).max(1) * 6;
            x.par_chunks(chunk_rows * self.in_features)
                .zip(out.par_chunks_mut(chunk_rows * n))
                .for_each(|(xc, oc)| self.compute_serial(isa, xc, oc.len() / n, oc));
        } else if threads > 1 && macs >= PARALLEL_MIN_MACS && rows == 1 {
            // One row: its panels' columns are contiguous, each written where it belongs.
            out.par_chunks_mut(PANEL).enumerate().for_each(|(i, part)| {
                let width = part.len();
                self.panel_rows(isa, x, 1, i * PANEL, part, width);
            });
        } else if threads > 1 && macs >= PARALLEL_MIN_MACS {
            // Few rows of a wide product: split the output columns by panel instead.
            let panel_starts: Vec<usize> = (0..n).step_by(PANEL).collect();
            let results: Vec<(usize, Vec<f32>)> = panel_starts
                .into_par_iter()
                .map(|start| {
                    let width = (n - start).min(PANEL);
                    let mut part = vec![0.0f32; rows * width];
                    self.panel_rows(isa, x, rows, start, &mut part, width);
                    (start, part)
                })
                .collect();
            for (start, part) in results {
                let width = (n - start).min(PANEL);
                for (dst, src) in out.chunks_exact_mut(n).zip(part.chunks_exact(width)) {
                    dst[start..start + width].copy_from_slice(src);
                }
            }
        } else {
            self.compute_serial(isa, x, rows, out);
        }
    }

    /// All panels for `rows` rows of `x` into `out` (row stride `out_features`).
    fn compute_serial(&self, isa: Isa, x: &[f32], rows: usize, out: &mut [f32]) {
        let n = self.out_features;
        for start in (0..n).step_by(PANEL) {
            let width = (n - start).min(PANEL);
            let mut panel_out = OutView {
                data: &mut *out,
                stride: n,
                offset: start,
                width,
            };
            self.panel_rows_view(isa, x, rows, start, &mut panel_out);
        }
    }

    /// The columns `start .. start + width` for `rows` rows into `out`, `width` per row.
    fn panel_rows(
        &self,
        isa: Isa,
        x: &[f32],
        rows: usize,
        start: usize,
        out: &mut [f32],
        width: usize,
    ) {
        let mut view = OutView {
            data: out,
            stride: width,
            offset: 0,
            width,
        };
        self.panel_rows_view(isa, x, rows, start, &mut view);
    }

    fn panel_rows_view(&self, isa: Isa, x: &[f32], rows: usize, start: usize, out: &mut OutView) {
        match &self.packed {
            Packed::F32(packed) => {
                let job = self.job(packed, x, rows, start);
                match isa {
                    #[cfg(target_arch = "x86_64")]
                    // SAFETY: `detect_isa` returned Avx512 only after detecting AVX-512F; `job`
                    // checked the operands.
                    Isa::Avx512 => unsafe { x86::panel_avx512(&job, rows, out) },
                    #[cfg(target_arch = "x86_64")]
                    // SAFETY: `detect_isa` returned Avx2 only after detecting AVX2 and FMA;
                    // `job` checked the operands.
                    Isa::Avx2 => unsafe { x86::panel_avx2(&job, rows, out) },
                    Isa::Portable => panel_portable(&job, rows, out),
                }
            }
            Packed::F16(packed) => {
                let job = self.job(packed, x, rows, start);
                match isa {
                    #[cfg(target_arch = "x86_64")]
                    // SAFETY: `detect_isa` returned Avx512 only after detecting AVX-512F (which
                    // has the 16-lane conversion); `job` checked the operands.
                    Isa::Avx512 => unsafe { x86::panel_avx512(&job, rows, out) },
                    #[cfg(target_arch = "x86_64")]
                    // SAFETY: `detect_isa` returned Avx2 for f16 panels only after detecting
                    // AVX2, FMA and F16C; `job` checked the operands.
                    Isa::Avx2 => unsafe { x86::panel_avx2_f16c(&job, rows, out) },
                    Isa::Portable => panel_portable(&job, rows, out),
                }
            }
        }
    }

    /// The operands of the panel starting at column `start` for `rows` rows of `x`, checked.
    fn job<'a, W: Weight>(
        &'a self,
        packed: &'a [W],
        x: &'a [f32],
        rows: usize,
        start: usize,
    ) -> PanelJob<'a, W> {
        let k = self.in_features;
        let padded = self.bias.len();
        let panel_width = (padded - start).min(PANEL);
        let job = PanelJob {
            x,
            k,
            panel: &packed[start * k..(start + panel_width) * k],
            panel_width,
            bias: &self.bias[start..start + panel_width],
        };
        assert!(
            job.x.len() >= rows * k && job.panel.len() == k * panel_width,
            "InvariantLinear: operands too short"
        );
        job
    }
}

/// `(first column, panel)` for every panel of `padded` columns over `k` inputs.
fn panels<T>(padded: usize, k: usize, packed: &mut [T]) -> impl Iterator<Item = (usize, &mut [T])> {
    let mut rest = packed;
    (0..padded).step_by(PANEL).map(move |start| {
        let width = (padded - start).min(PANEL);
        let (panel, tail) = std::mem::take(&mut rest).split_at_mut(width * k);
        rest = tail;
        (start, panel)
    })
}

/// One panel's operands.
struct PanelJob<'a, W> {
    /// Input rows of `k` values.
    x: &'a [f32],
    k: usize,
    /// `[k][panel_width]`.
    panel: &'a [W],
    panel_width: usize,
    /// `[panel_width]`.
    bias: &'a [f32],
}

/// Where a panel's outputs go: row `r`, panel column `c` → `data[r·stride + offset + c]` for
/// `c < width` (the real, unpadded columns).
struct OutView<'a> {
    data: &'a mut [f32],
    stride: usize,
    offset: usize,
    width: usize,
}

impl OutView<'_> {
    /// Stores `values` as row `r`'s panel columns `c ..`, dropping padding columns.
    fn store(&mut self, r: usize, c: usize, values: &[f32]) {
        if c >= self.width {
            return;
        }
        let take = (self.width - c).min(values.len());
        let base = r * self.stride + self.offset + c;
        self.data[base..base + take].copy_from_slice(&values[..take]);
    }
}

/// The definition, one `mul_add` chain per output (CPUs without the vector kernels).
fn panel_portable<W: Weight>(job: &PanelJob<W>, rows: usize, out: &mut OutView) {
    let (k, pw) = (job.k, job.panel_width);
    let mut acc = vec![0.0f32; pw];
    for r in 0..rows {
        acc.copy_from_slice(job.bias);
        let x = &job.x[r * k..(r + 1) * k];
        for (p, &xp) in x.iter().enumerate() {
            let w = &job.panel[p * pw..(p + 1) * pw];
            for (a, &wc) in acc.iter_mut().zip(w) {
                *a = xp.mul_add(wc.widen(), *a);
            }
        }
        out.store(r, 0, &acc);
    }
}

/// The AVX-512 and AVX2 kernels: blocks of `MR` rows × `NR` vectors of columns whose
/// accumulators stay in registers, each lane a `fused multiply-add` chain over the inputs.
///
/// The kernels are generic over the panels' element type ([`Vector`]: how a vector of weights is
/// loaded as `f32`); the AVX2 body is compiled into one entry point per element type, since
/// `f16` panels need F16C besides AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    use half::f16;

    use super::{OutView, PanelJob, Weight};

    /// Loading a vector of packed weights as `f32` lanes. The methods are inlined into the
    /// kernels, whose target features (AVX-512F; AVX2, and F16C for `f16`) cover the
    /// instructions they use.
    pub(super) trait Vector: Weight {
        /// 16 weights from `p`, widened to `f32`.
        ///
        /// # Safety
        /// The CPU must support AVX-512F; 16 values must be readable at `p`.
        unsafe fn load16(p: *const Self) -> __m512;

        /// 8 weights from `p`, widened to `f32`.
        ///
        /// # Safety
        /// The CPU must support AVX (and F16C for `f16`); 8 values must be readable at `p`.
        unsafe fn load8(p: *const Self) -> __m256;
    }

    impl Vector for f32 {
        #[inline(always)]
        unsafe fn load16(p: *const f32) -> __m512 {
            // SAFETY: the caller guarantees AVX-512F and 16 readable floats.
            unsafe { _mm512_loadu_ps(p) }
        }

        #[inline(always)]
        unsafe fn load8(p: *const f32) -> __m256 {
            // SAFETY: the caller guarantees AVX and 8 readable floats.
            unsafe { _mm256_loadu_ps(p) }
        }
    }

    impl Vector for f16 {
        #[inline(always)]
        unsafe fn load16(p: *const f16) -> __m512 {
            // SAFETY: the caller guarantees AVX-512F and 16 readable halves (32 bytes; `loadu`
            // has no alignment requirement).
            unsafe { _mm512_cvtph_ps(_mm256_loadu_si256(p.cast::<__m256i>())) }
        }

        #[inline(always)]
        unsafe fn load8(p: *const f16) -> __m256 {
            // SAFETY: the caller guarantees AVX and F16C and 8 readable halves (16 bytes).
            unsafe { _mm256_cvtph_ps(_mm_loadu_si128(p.cast::<__m128i>())) }
        }
    }

    /// The panel with 16-lane vectors: blocks of 6 rows × 4 vectors, then of 4 rows, then the
    /// last 1–3 rows together (single rows up to 8 vectors).
    ///
    /// # Safety
    /// The CPU must support AVX-512F; `job.x` must hold `rows · k` values and `job.panel`
    /// `k · panel_width`.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn panel_avx512<W: Vector>(
        job: &PanelJob<W>,
        rows: usize,
        out: &mut OutView,
    ) {
        let pw = job.panel_width;
        // Blocks of 6 rows × 4 vectors (24 accumulators of the 32 registers: 6 broadcasts and 4
        // loads feed 24 FMAs), then at most one block of 4 rows.
        let six = rows / 6 * 6;
        for r0 in (0..six).step_by(6) {
            // SAFETY: rows r0..r0+6 lie inside the operands.
            unsafe { rows512::<W, 6>(job, r0, out) };
        }
        let full = if rows - six >= 4 {
            // SAFETY: rows six..six+4 lie inside the operands.
            unsafe { rows512::<W, 4>(job, six, out) };
            six + 4
        } else {
            six
        };
        // The last one to three rows in one pass over the weights (products of few rows, as a
        // stream's frames are, are bound by the bytes of weight they read), with as many
        // independent accumulators as the registers allow (fewer chains are latency-bound).
        let r = full;
        let mut c0 = 0;
        while c0 < pw {
            // SAFETY (each call): rows r.. r + (rows - full) and the block's columns lie inside
            // the operands.
            c0 += match (rows - full, (pw - c0) / 16) {
                (0, _) => break,
                (1, 8..) => unsafe { block512::<W, 1, 8>(job, r, c0, out) },
                (1, 4..=7) => unsafe { block512::<W, 1, 4>(job, r, c0, out) },
                (1, 2..=3) => unsafe { block512::<W, 1, 2>(job, r, c0, out) },
                (1, _) => unsafe { block512::<W, 1, 1>(job, r, c0, out) },
                (2, 8..) => unsafe { block512::<W, 2, 8>(job, r, c0, out) },
                (2, 4..=7) => unsafe { block512::<W, 2, 4>(job, r, c0, out) },
                (2, 2..=3) => unsafe { block512::<W, 2, 2>(job, r, c0, out) },
                (2, _) => unsafe { block512::<W, 2, 1>(job, r, c0, out) },
                (_, 4..) => unsafe { block512::<W, 3, 4>(job, r, c0, out) },
                (_, 2..=3) => unsafe { block512::<W, 3, 2>(job, r, c0, out) },
                (_, _) => unsafe { block512::<W, 3, 1>(job, r, c0, out) },
            };
        }
    }

    /// Every panel column of rows `r0 .. r0 + MR`: blocks of 4 vectors, then single vectors.
    ///
    /// # Safety
    /// AVX-512F; rows `r0 .. r0 + MR` of `job.x` exist.
    #[target_feature(enable = "avx512f")]
    unsafe fn rows512<W: Vector, const MR: usize>(job: &PanelJob<W>, r0: usize, out: &mut OutView) {
        let pw = job.panel_width;
        let mut c0 = 0;
        while c0 + 64 <= pw {
            // SAFETY: the caller's rows; columns c0..c0+64 lie inside the panel.
            c0 += unsafe { block512::<W, MR, 4>(job, r0, c0, out) };
        }
        while c0 < pw {
            // SAFETY: as above, 16 columns.
            c0 += unsafe { block512::<W, MR, 1>(job, r0, c0, out) };
        }
    }

    /// Rows `r0 .. r0 + MR`, panel columns `c0 .. c0 + 16·NR`; returns `16·NR`.
    ///
    /// # Safety
    /// AVX-512F; rows `r0 .. r0 + MR` of `job.x` and panel columns `c0 .. c0 + 16·NR` exist.
    #[target_feature(enable = "avx512f")]
    unsafe fn block512<W: Vector, const MR: usize, const NR: usize>(
        job: &PanelJob<W>,
        r0: usize,
        c0: usize,
        out: &mut OutView,
    ) -> usize {
        let (k, pw) = (job.k, job.panel_width);
        let x = job.x.as_ptr();
        let panel = job.panel.as_ptr();
        // SAFETY (all pointer reads): the caller guarantees rows r0..r0+MR (k values each) and
        // columns c0..c0+16·NR of every panel row p < k, and of the bias.
        let mut acc: [[__m512; NR]; MR] = [[_mm512_setzero_ps(); NR]; MR];
        for row in acc.iter_mut() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = unsafe { _mm512_loadu_ps(job.bias.as_ptr().add(c0 + 16 * j)) };
            }
        }
        // Each row's start and the panel row's, advanced by pointer steps in the loop (no index
        // arithmetic there: debug builds check every multiply).
        let rows_x: [*const f32; MR] = std::array::from_fn(|r| unsafe { x.add((r0 + r) * k) });
        let mut wp = unsafe { panel.add(c0) };
        for p in 0..k {
            let mut w = [_mm512_setzero_ps(); NR];
            for (j, wj) in w.iter_mut().enumerate() {
                *wj = unsafe { W::load16(wp.add(16 * j)) };
            }
            for (row, &xr) in acc.iter_mut().zip(&rows_x) {
                let b = _mm512_set1_ps(unsafe { *xr.add(p) });
                for (v, &wj) in row.iter_mut().zip(&w) {
                    *v = _mm512_fmadd_ps(b, wj, *v);
                }
            }
            // Past the last panel row after the last step, never read: `wrapping_add`.
            wp = wp.wrapping_add(pw);
        }
        let mut lanes = [0.0f32; 16];
        for (r, row) in acc.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                // SAFETY: `lanes` holds 16 floats.
                unsafe { _mm512_storeu_ps(lanes.as_mut_ptr(), *v) };
                out.store(r0 + r, c0 + 16 * j, &lanes);
            }
        }
        16 * NR
    }

    /// The panel of `f32` weights with 8-lane vectors (see [`panel_avx2_body`]).
    ///
    /// # Safety
    /// The CPU must support AVX2 and FMA; operands as for [`panel_avx512`].
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn panel_avx2(job: &PanelJob<f32>, rows: usize, out: &mut OutView) {
        // SAFETY: the caller's guarantees are the body's.
        unsafe { panel_avx2_body(job, rows, out) }
    }

    /// The panel of `f16` weights with 8-lane vectors (see [`panel_avx2_body`]).
    ///
    /// # Safety
    /// The CPU must support AVX2, FMA and F16C; operands as for [`panel_avx512`].
    #[target_feature(enable = "avx2,fma,f16c")]
    pub(super) unsafe fn panel_avx2_f16c(job: &PanelJob<f16>, rows: usize, out: &mut OutView) {
        // SAFETY: the caller's guarantees are the body's.
        unsafe { panel_avx2_body(job, rows, out) }
    }

    /// The panel with 8-lane vectors: blocks of 6 and then of 4 rows × 2 vectors, then the last
    /// 1–3 rows together (8, 4 or 2 vectors). Inlined into the entry points above, which enable the
    /// target features.
    ///
    /// # Safety
    /// The CPU must support AVX2 and FMA (and F16C for `f16`); operands as for
    /// [`panel_avx512`].
    #[inline(always)]
    unsafe fn panel_avx2_body<W: Vector>(job: &PanelJob<W>, rows: usize, out: &mut OutView) {
        let pw = job.panel_width;
        // Blocks of 6 rows × 2 vectors (12 accumulators of the 16 registers), then at most one
        // block of 4 rows.
        let six = rows / 6 * 6;
        for r0 in (0..six).step_by(6) {
            // SAFETY: rows r0..r0+6 lie inside the operands.
            unsafe { rows256::<W, 6>(job, r0, out) };
        }
        let full = if rows - six >= 4 {
            // SAFETY: rows six..six+4 lie inside the operands.
            unsafe { rows256::<W, 4>(job, six, out) };
            six + 4
        } else {
            six
        };
        // The last one to three rows in one pass over the weights, as in `panel_avx512`, within
        // AVX2's 16 registers.
        let r = full;
        let mut c0 = 0;
        while c0 < pw {
            // SAFETY (each call): rows r.. r + (rows - full) and the block's columns lie inside
            // the operands (panels are multiples of 16 columns).
            c0 += match (rows - full, (pw - c0) / 16) {
                (0, _) => break,
                (1, 4..) => unsafe { block256::<W, 1, 8>(job, r, c0, out) },
                (1, 2..=3) => unsafe { block256::<W, 1, 4>(job, r, c0, out) },
                (1, _) => unsafe { block256::<W, 1, 2>(job, r, c0, out) },
                (2, 2..) => unsafe { block256::<W, 2, 4>(job, r, c0, out) },
                (2, _) => unsafe { block256::<W, 2, 2>(job, r, c0, out) },
                (_, _) => unsafe { block256::<W, 3, 2>(job, r, c0, out) },
            };
        }
    }

    /// Every panel column of rows `r0 .. r0 + MR` in blocks of 2 vectors. Inlined into the AVX2
    /// entry points.
    ///
    /// # Safety
    /// AVX2 and FMA (and F16C for `f16`); rows `r0 .. r0 + MR` of `job.x` exist.
    #[inline(always)]
    unsafe fn rows256<W: Vector, const MR: usize>(job: &PanelJob<W>, r0: usize, out: &mut OutView) {
        let mut c0 = 0;
        while c0 < job.panel_width {
            // SAFETY: the caller's rows; columns c0..c0+16 (panels are multiples of 16).
            c0 += unsafe { block256::<W, MR, 2>(job, r0, c0, out) };
        }
    }

    /// Rows `r0 .. r0 + MR`, panel columns `c0 .. c0 + 8·NR`; returns `8·NR`. Inlined into the
    /// AVX2 entry points.
    ///
    /// # Safety
    /// AVX2 and FMA (and F16C for `f16`); rows `r0 .. r0 + MR` of `job.x` and panel columns
    /// `c0 .. c0 + 8·NR` exist.
    #[inline(always)]
    unsafe fn block256<W: Vector, const MR: usize, const NR: usize>(
        job: &PanelJob<W>,
        r0: usize,
        c0: usize,
        out: &mut OutView,
    ) -> usize {
        let (k, pw) = (job.k, job.panel_width);
        let x = job.x.as_ptr();
        let panel = job.panel.as_ptr();
        // SAFETY (all intrinsics and pointer reads): the caller guarantees the target features,
        // and, as in `block512` with 8-lane vectors, the operands.
        let mut acc: [[__m256; NR]; MR] = [[unsafe { _mm256_setzero_ps() }; NR]; MR];
        for row in acc.iter_mut() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = unsafe { _mm256_loadu_ps(job.bias.as_ptr().add(c0 + 8 * j)) };
            }
        }
        // As in `block512`: pointer steps, no index arithmetic in the loop.
        let rows_x: [*const f32; MR] = std::array::from_fn(|r| unsafe { x.add((r0 + r) * k) });
        let mut wp = unsafe { panel.add(c0) };
        for p in 0..k {
            let mut w = [unsafe { _mm256_setzero_ps() }; NR];
            for (j, wj) in w.iter_mut().enumerate() {
                *wj = unsafe { W::load8(wp.add(8 * j)) };
            }
            for (row, &xr) in acc.iter_mut().zip(&rows_x) {
                let b = unsafe { _mm256_set1_ps(*xr.add(p)) };
                for (v, &wj) in row.iter_mut().zip(&w) {
                    *v = unsafe { _mm256_fmadd_ps(b, wj, *v) };
                }
            }
            // Past the last panel row after the last step, never read: `wrapping_add`.
            wp = wp.wrapping_add(pw);
        }
        let mut lanes = [0.0f32; 8];
        for (r, row) in acc.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                // SAFETY: `lanes` holds 8 floats.
                unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), *v) };
                out.store(r0 + r, c0 + 8 * j, &lanes);
            }
        }
        8 * NR
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(len: usize, seed: f32) -> Vec<f32> {
        (0..len)
            .map(|i| (i as f32 * 0.37 + seed).sin() * 2.0)
            .collect()
    }

    fn layer(n: usize, k: usize, bias: bool) -> InvariantLinear {
        let w = Tensor::from_vec([n, k], ramp(n * k, 0.5)).unwrap();
        let b = Tensor::from_vec([n], ramp(n, 1.5)).unwrap();
        InvariantLinear::new(&w, bias.then_some(&b)).unwrap()
    }

    /// The definition, one `mul_add` chain per output.
    fn reference(n: usize, k: usize, bias: bool, x: &[f32]) -> Vec<f32> {
        let w = ramp(n * k, 0.5);
        let b = ramp(n, 1.5);
        x.chunks_exact(k)
            .flat_map(|row| {
                (0..n)
                    .map(|o| {
                        let mut acc = if bias { b[o] } else { 0.0 };
                        for p in 0..k {
                            acc = row[p].mul_add(w[o * k + p], acc);
                        }
                        acc
                    })
                    .collect::<Vec<_>>()
            })
            .collect()
    }

    #[test]
    fn equals_the_fused_chain_for_every_shape() {
        for &(m, k, n) in &[
            (1, 7, 5),
            (3, 1, 4),
            (5, 33, 17),
            (9, 64, 130),
            (13, 640, 128),
            // More weights than PARALLEL_PACK_MIN (packed over threads), ragged blocks.
            (2, 1031, 1021),
        ] {
            for bias in [false, true] {
                let x = ramp(m * k, 0.1);
                let lin = layer(n, k, bias);
                assert_eq!(
                    lin.forward(&x).unwrap(),
                    reference(n, k, bias, &x),
                    "{m}x{k}x{n}"
                );
            }
        }
    }

    #[test]
    fn rows_do_not_depend_on_batch_threads_or_isa() {
        let (m, k, n) = (37, 200, 300);
        let lin = layer(n, k, true);
        let x = ramp(m * k, 0.9);
        let whole = lin.forward(&x).unwrap();
        for split in [1, 2, 3, 5, 36] {
            let mut parts = lin.forward(&x[..split * k]).unwrap();
            parts.extend(lin.forward(&x[split * k..]).unwrap());
            assert_eq!(parts, whole, "split at {split}");
        }
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            assert_eq!(pool.install(|| lin.forward(&x).unwrap()), whole);
            let row = pool.install(|| lin.forward(&x[..k]).unwrap());
            assert_eq!(row, whole[..n]);
        }
        let mut portable = vec![0.0; m * n];
        lin.compute_serial(Isa::Portable, &x, m, &mut portable);
        assert_eq!(portable, whole);
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            let mut avx2 = vec![0.0; m * n];
            lin.compute_serial(Isa::Avx2, &x, m, &mut avx2);
            assert_eq!(avx2, whole);
        }
    }

    /// A deterministic generator (64-bit LCG, the high bits).
    struct Lcg(u64);

    impl Lcg {
        fn next(&mut self) -> u32 {
            self.0 = self
                .0
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (self.0 >> 32) as u32
        }

        fn below(&mut self, n: usize) -> usize {
            self.next() as usize % n
        }

        /// A finite half of either sign below 16 in magnitude, zeros and subnormals included.
        fn half(&mut self) -> f16 {
            let (sign, exponent, mantissa) = (self.next() & 1, self.below(19), self.next() & 0x3ff);
            f16::from_bits(((sign << 15) | ((exponent as u32) << 10) | mantissa) as u16)
        }

        /// An input in `[-2, 2)`, any `f32` bits there.
        fn input(&mut self) -> f32 {
            self.next() as f32 / 2f32.powi(32) * 4.0 - 2.0
        }
    }

    /// Every kernel family this machine runs for panels of `storage`.
    fn isas(storage: WeightStorage) -> Vec<Isa> {
        #[allow(unused_mut)]
        let mut isas = vec![Isa::Portable];
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
                && (storage == WeightStorage::F32 || std::arch::is_x86_feature_detected!("f16c"))
            {
                isas.push(Isa::Avx2);
            }
            if std::arch::is_x86_feature_detected!("avx512f") {
                isas.push(Isa::Avx512);
            }
        }
        let _ = storage;
        isas
    }

    fn bits(values: &[f32]) -> Vec<u32> {
        values.iter().map(|v| v.to_bits()).collect()
    }

    /// A layer of random halves in both storages (the `f32` one from the widened values), and
    /// 16 random input rows.
    fn pair(rng: &mut Lcg, k: usize, n: usize, bias: bool) -> (InvariantLinear, InvariantLinear) {
        let halves: Vec<f16> = (0..n * k).map(|_| rng.half()).collect();
        let b = Tensor::from_vec([n], (0..n).map(|_| rng.half().to_f32()).collect()).unwrap();
        let b = bias.then_some(&b);
        let wide = Tensor::from_vec([n, k], halves.iter().map(|h| h.to_f32()).collect()).unwrap();
        let f32_layer = InvariantLinear::new(&wide, b).unwrap();
        let f16_layer = InvariantLinear::from_f16(n, k, &halves, b).unwrap();
        (f32_layer, f16_layer)
    }

    /// f16 panels against the f32 kernel on the widened weights, to the bit: random shapes (odd
    /// sizes, one and several panels, the Whisper encoder's), 1..=16 rows, each kernel family
    /// the machine has for either storage.
    #[test]
    fn f16_panels_give_the_bits_of_f32_panels_on_every_path() {
        let mut rng = Lcg(0x05ee_df16);
        // (k, n): Whisper tiny's projections and convolutions, then random ones.
        let mut shapes = vec![
            (384, 384),
            (384, 1536),
            (1536, 384),
            (240, 384),
            (1, 1),
            (3, 17),
        ];
        shapes.extend((0..24).map(|_| (1 + rng.below(700), 1 + rng.below(300))));
        for (case, &(k, n)) in shapes.iter().enumerate() {
            let (f32_layer, f16_layer) = pair(&mut rng, k, n, case % 3 != 0);
            assert_eq!(f16_layer.storage(), WeightStorage::F16);
            assert_eq!(2 * f16_layer.weight_bytes(), f32_layer.weight_bytes());
            let x: Vec<f32> = (0..16 * k).map(|_| rng.input()).collect();
            let reference = bits(&f32_layer.forward(&x).unwrap());
            for rows in 1..=16 {
                let (xr, want) = (&x[..rows * k], &reference[..rows * n]);
                for isa in isas(WeightStorage::F32) {
                    let mut out = vec![0.0; rows * n];
                    f32_layer.compute_serial(isa, xr, rows, &mut out);
                    assert_eq!(bits(&out), want, "f32 {isa:?} {rows}x{k}x{n}");
                }
                for isa in isas(WeightStorage::F16) {
                    let mut out = vec![0.0; rows * n];
                    f16_layer.compute_serial(isa, xr, rows, &mut out);
                    assert_eq!(bits(&out), want, "f16 {isa:?} {rows}x{k}x{n}");
                }
                assert_eq!(bits(&f16_layer.forward(xr).unwrap()), want);
            }
            // The widened copy is the f32 layer itself.
            let widened = f16_layer.widened();
            assert_eq!(widened.storage(), WeightStorage::F32);
            assert_eq!(bits(&widened.forward(&x).unwrap()), reference);
        }
    }

    /// f16 panels: a row's bits do not depend on its batch (rows alone, in any split) or the
    /// thread count (both parallel splits: by rows past 16 rows, by panels below), and equal
    /// the f32 panels'.
    #[test]
    fn f16_rows_do_not_depend_on_batch_or_threads() {
        let mut rng = Lcg(7);
        for (m, k, n) in [
            (37, 384, 1536),
            (16, 1536, 384),
            (2, 384, 1536),
            (41, 201, 300),
        ] {
            let (f32_layer, f16_layer) = pair(&mut rng, k, n, true);
            let x: Vec<f32> = (0..m * k).map(|_| rng.input()).collect();
            let whole = bits(&f32_layer.forward(&x).unwrap());
            for split in [1, m / 3, m - 1] {
                let mut parts = f16_layer.forward(&x[..split * k]).unwrap();
                parts.extend(f16_layer.forward(&x[split * k..]).unwrap());
                assert_eq!(bits(&parts), whole, "{m}x{k}x{n} split at {split}");
            }
            for (r, row) in x.chunks_exact(k).enumerate() {
                let alone = f16_layer.forward(row).unwrap();
                assert_eq!(bits(&alone), whole[r * n..(r + 1) * n], "row {r}");
            }
            for threads in [1, 2, 3] {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                let got = pool.install(|| f16_layer.forward(&x).unwrap());
                assert_eq!(bits(&got), whole, "{m}x{k}x{n} on {threads} threads");
                let mut into = vec![0.0; m * n];
                pool.install(|| f16_layer.forward_into(&x, &mut into).unwrap());
                assert_eq!(bits(&into), whole);
            }
        }
    }

    #[test]
    fn f16_checks_shapes() {
        let halves = vec![f16::ONE; 12];
        assert!(InvariantLinear::from_f16(4, 3, &halves[..11], None).is_err());
        assert!(InvariantLinear::from_f16(4, 3, &halves, Some(&Tensor::zeros([3]))).is_err());
        let lin = InvariantLinear::from_f16(4, 3, &halves, None).unwrap();
        assert_eq!((lin.in_features(), lin.out_features()), (3, 4));
        assert_eq!(lin.forward(&[1.0; 3]).unwrap(), [3.0; 4]);
        assert!(lin.forward(&[1.0; 7]).is_err());
        assert_eq!(lin.forward(&[]).unwrap(), Vec::<f32>::new());
    }

    #[test]
    fn checks_shapes() {
        let lin = layer(4, 3, true);
        assert!(lin.forward(&[1.0; 7]).is_err());
        assert!(lin.forward_into(&[1.0; 6], &mut [0.0; 7]).is_err());
        assert_eq!(lin.forward(&[]).unwrap(), Vec::<f32>::new());
        let w = Tensor::zeros([4, 3]);
        assert!(InvariantLinear::new(&w, Some(&Tensor::zeros([3]))).is_err());
    }
}
