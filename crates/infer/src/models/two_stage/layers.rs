//! `facetalk_train.models.layers`: attention with explicit `q_proj`/`k_proj`/`v_proj`/`out_proj`,
//! pre-norm encoder and decoder layers run incrementally over key/value caches, the ALiBi slopes
//! and the key ranges of the masks.
//!
//! Every mask is a function of query and key positions; blocked entries (PyTorch's `−1e9`) get
//! exactly zero weight in `f32`, so a query attends only the key range its mask opens, which is
//! what these layers compute. Every product is batch-invariant ([`InvariantLinear`]) and every
//! other step works row by row, so a position's value does not depend on how the positions were
//! grouped: pushing a sequence one row at a time or all at once gives the same bits, and no table
//! limits the length.

use std::ops::Range;

use facetalk_core::ops::{Activation, InvariantLinear};
use facetalk_core::{ShapeError, Tensor, WeightsPrefix};

use super::kernels::{AttendScratch, Query, attend};
use crate::models::ModelError;
use crate::models::layers::LayerNorm;

/// LayerNorm epsilon of every layer (`LN_EPS`).
pub const LN_EPS: f32 = 1e-5;

/// What an attention bias grows with, for query position `i` and key position `j`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Distance {
    /// `|i − j|` (the speech encoder's band).
    Symmetric,
    /// `i − j` (the causal prior decoder).
    Past,
    /// `⌊(i − j)/period⌋` (the stage-2 decoder's biased causal mask).
    PastPeriods(usize),
}

impl Distance {
    fn of(self, i: usize, j: usize) -> f32 {
        match self {
            Self::Symmetric => i.abs_diff(j) as f32,
            Self::Past => (i - j) as f32,
            Self::PastPeriods(period) => ((i - j) / period) as f32,
        }
    }
}

/// The ALiBi bias of an attention: `−m_h·distance(i, j)` on the logit of head `h`.
#[derive(Clone, Copy, Debug)]
pub struct Bias<'a> {
    /// `−m_h` per head.
    pub neg_slopes: &'a [f32],
    /// The distance.
    pub distance: Distance,
}

/// `−m_h` for the ALiBi slopes of `n_heads` heads.
pub fn neg_alibi_slopes(n_heads: usize) -> Vec<f32> {
    alibi_slopes(n_heads).into_iter().map(|s| -s).collect()
}

/// ALiBi head slopes for any head count (`alibi_slopes`): `2^(−8(h+1)/n)` for a power of two `n`,
/// else those of the largest power of two `c < n` followed by the even-indexed slopes of `2c`;
/// computed in `f64`, cast once.
pub fn alibi_slopes(n_heads: usize) -> Vec<f32> {
    let power_of_two = |n: usize| (0..n).map(move |h| 2f64.powf(-8.0 * (h + 1) as f64 / n as f64));
    let slopes: Vec<f64> = if n_heads.is_power_of_two() {
        power_of_two(n_heads).collect()
    } else {
        let c = 1usize << n_heads.ilog2();
        power_of_two(c)
            .chain(power_of_two(2 * c).step_by(2).take(n_heads - c))
            .collect()
    };
    slopes.into_iter().map(|s| s as f32).collect()
}

/// The open keys of a query at `i` among `n` keys, for `past` keys before it and `future` after
/// (`None`: unbounded).
pub fn key_range(i: usize, n: usize, past: Option<usize>, future: Option<usize>) -> Range<usize> {
    let start = past.map_or(0, |p| i.saturating_sub(p));
    let end = future.map_or(n, |f| (i + f + 1).min(n));
    start..end.max(start)
}

pub use crate::models::layers::load_linear;

/// `LayerNorm` of every row of `x` (rows of `norm`'s width).
pub fn norm_rows(norm: &LayerNorm, x: &[f32], width: usize) -> Result<Vec<f32>, ShapeError> {
    let rows = x.len() / width.max(1);
    Ok(norm
        .forward(&Tensor::from_vec([rows, width], x.to_vec())?)?
        .into_vec())
}

/// `x += y` for rows of equal length.
fn add_assign(x: &mut [f32], y: &[f32]) {
    x.iter_mut().zip(y).for_each(|(a, b)| *a += b);
}

/// Keys and values of the positions `first .. len()`, `width` values per position: a cache that
/// forgets positions no query will attend again.
#[derive(Clone, Debug, Default)]
pub struct KvCache {
    keys: Vec<f32>,
    values: Vec<f32>,
    first: usize,
    width: usize,
}

impl KvCache {
    /// Appends the key and value rows of the next positions.
    fn push_rows(&mut self, keys: &[f32], values: &[f32], width: usize) {
        self.width = width;
        self.keys.extend_from_slice(keys);
        self.values.extend_from_slice(values);
    }

    /// Number of positions pushed so far (forgotten ones included).
    pub fn len(&self) -> usize {
        self.first + self.keys.len() / self.width.max(1)
    }

    /// Whether nothing was pushed yet.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Number of positions held in memory.
    pub fn held(&self) -> usize {
        self.keys.len() / self.width.max(1)
    }

    /// Keys and values of the positions in `range`, which must be held.
    fn rows(&self, range: &Range<usize>) -> Result<(&[f32], &[f32]), ShapeError> {
        if range.start < self.first || range.end > self.len() {
            return Err(ShapeError::new(
                "KvCache::rows",
                format!(
                    "positions {range:?} outside the held {}..{}",
                    self.first,
                    self.len()
                ),
            ));
        }
        let (a, b) = (
            (range.start - self.first) * self.width,
            (range.end - self.first) * self.width,
        );
        Ok((&self.keys[a..b], &self.values[a..b]))
    }

    /// Forgets the positions before `position`, once they are as many as those held (amortised
    /// O(1) per position, memory bounded by twice the window).
    fn forget_before(&mut self, position: usize) {
        let held = self.held();
        let dead = position.saturating_sub(self.first).min(held);
        if dead > 0 && 2 * dead >= held {
            let cut = dead * self.width;
            self.keys.drain(..cut);
            self.values.drain(..cut);
            self.first += dead;
        }
    }
}

/// `MultiHeadAttention`: heads are contiguous column blocks; logits `(q·k)/sqrt(d_head) + bias`.
#[derive(Debug)]
pub struct MultiHeadAttention {
    q_proj: InvariantLinear,
    k_proj: InvariantLinear,
    v_proj: InvariantLinear,
    out_proj: InvariantLinear,
    heads: usize,
    scale: f32,
    /// The softmax and value sums in `f64` ([`Query::wide_sums`]; off unless asked for).
    wide_sums: bool,
}

impl MultiHeadAttention {
    /// Loads `{q,k,v,out}_proj` under `w`: width `d_model`, keys and values from `d_kv` inputs.
    pub fn load(
        w: &WeightsPrefix<'_>,
        d_model: usize,
        heads: usize,
        d_kv: usize,
    ) -> Result<Self, ModelError> {
        Ok(Self {
            q_proj: load_linear(&w.pp("q_proj"), d_model, d_model, true)?,
            k_proj: load_linear(&w.pp("k_proj"), d_kv, d_model, true)?,
            v_proj: load_linear(&w.pp("v_proj"), d_kv, d_model, true)?,
            out_proj: load_linear(&w.pp("out_proj"), d_model, d_model, true)?,
            heads,
            scale: (1.0 / ((d_model / heads) as f64).sqrt()) as f32,
            wide_sums: false,
        })
    }

    /// The attention from its four projections (width `q_proj.out_features()`, `heads` heads of
    /// contiguous columns, scale `1/sqrt(d_head)`), for layouts other than `{q,k,v,out}_proj`.
    pub fn from_parts(
        q_proj: InvariantLinear,
        k_proj: InvariantLinear,
        v_proj: InvariantLinear,
        out_proj: InvariantLinear,
        heads: usize,
    ) -> Self {
        let d_model = q_proj.out_features();
        Self {
            q_proj,
            k_proj,
            v_proj,
            out_proj,
            heads,
            scale: (1.0 / ((d_model / heads.max(1)) as f64).sqrt()) as f32,
            wide_sums: false,
        }
    }

    /// The attention with its softmax denominators and value sums accumulated in `f64`
    /// ([`Query::wide_sums`]): for long key ranges, where the `f32` chains lose the small
    /// weights. Still one fixed order per query, so as batch-invariant as the `f32` sums.
    pub fn with_wide_sums(self) -> Self {
        Self {
            wide_sums: true,
            ..self
        }
    }

    /// Appends the keys and values of the rows `x` (`d_kv` values each) to `cache`.
    pub fn push_kv(&self, x: &[f32], cache: &mut KvCache) -> Result<(), ShapeError> {
        let (k, v) = (self.k_proj.forward(x)?, self.v_proj.forward(x)?);
        cache.push_rows(&k, &v, self.k_proj.out_features());
        Ok(())
    }

    /// `out_proj` of the attention of the query rows `q` (positions `first ..`) over the cached
    /// keys `range(i)` of each position `i`, with `bias` (none: plain attention).
    fn attend_queries(
        &self,
        q: &[f32],
        first: usize,
        cache: &KvCache,
        range: impl Fn(usize) -> Range<usize>,
        bias: Option<Bias<'_>>,
    ) -> Result<Vec<f32>, ShapeError> {
        let width = self.q_proj.out_features();
        let mut heads_out = vec![0.0f32; q.len()];
        let mut scratch = AttendScratch::default();
        let mut distances = Vec::new();
        for (r, (qi, oi)) in q
            .chunks_exact(width)
            .zip(heads_out.chunks_exact_mut(width))
            .enumerate()
        {
            let i = first + r;
            let keys = range(i);
            let (k, v) = cache.rows(&keys)?;
            if let Some(b) = bias {
                distances.clear();
                distances.extend(keys.clone().map(|j| b.distance.of(i, j)));
            }
            let query = Query {
                q: qi,
                keys: k,
                values: v,
                heads: self.heads,
                scale: self.scale,
                bias: bias.map(|b| (b.neg_slopes, distances.as_slice())),
                wide_sums: self.wide_sums,
            };
            attend(&query, &mut scratch, oi);
        }
        self.out_proj.forward(&heads_out)
    }
}

/// `FeedForward`: `linear2(GELU_erf(linear1(x)))`.
#[derive(Debug)]
pub struct FeedForward {
    linear1: InvariantLinear,
    linear2: InvariantLinear,
}

impl FeedForward {
    /// Loads `linear1` `[d_ff, d]` and `linear2` `[d, d_ff]` under `w`.
    pub fn load(w: &WeightsPrefix<'_>, d: usize, d_ff: usize) -> Result<Self, ModelError> {
        Ok(Self {
            linear1: load_linear(&w.pp("linear1"), d, d_ff, true)?,
            linear2: load_linear(&w.pp("linear2"), d_ff, d, true)?,
        })
    }

    /// The block from its two projections (`linear1 [d_ff, d]`, `linear2 [d, d_ff]`).
    pub fn from_parts(linear1: InvariantLinear, linear2: InvariantLinear) -> Self {
        Self { linear1, linear2 }
    }

    /// The block on every row of `x` (rows of `d`).
    pub fn forward(&self, x: &[f32]) -> Result<Vec<f32>, ShapeError> {
        let mut h = self.linear1.forward(x)?;
        Activation::GeluErf.apply_slice(&mut h);
        self.linear2.forward(&h)
    }
}

/// The state of an [`EncoderLayer`] over a growing sequence: the cache of its keys and values,
/// and the inputs and queries of the positions it has not output yet.
#[derive(Debug, Default)]
pub struct EncoderLayerState {
    cache: KvCache,
    pending_x: Vec<f32>,
    pending_q: Vec<f32>,
    received: usize,
    done: usize,
}

impl EncoderLayerState {
    /// Positions whose keys and values are held.
    pub fn held(&self) -> usize {
        self.cache.held()
    }
}

/// Which keys each position of an [`EncoderLayer`] attends: the `past` positions before it and
/// the `future` after (`None`: unbounded), with `bias` (`None`: plain attention).
#[derive(Clone, Copy)]
pub struct Band<'a> {
    /// Past positions attended.
    pub past: Option<usize>,
    /// Future positions attended.
    pub future: Option<usize>,
    /// The logit bias.
    pub bias: Option<Bias<'a>>,
}

/// `EncoderLayer` (pre-norm): `x += Attn(self_attn_norm(x))`, `x += FFN(ffn_norm(x))`.
#[derive(Debug)]
pub struct EncoderLayer {
    width: usize,
    self_attn_norm: LayerNorm,
    self_attn: MultiHeadAttention,
    ffn_norm: LayerNorm,
    ffn: FeedForward,
}

impl EncoderLayer {
    /// Loads the layer under `w`.
    pub fn load(
        w: &WeightsPrefix<'_>,
        d: usize,
        heads: usize,
        d_ff: usize,
    ) -> Result<Self, ModelError> {
        Ok(Self {
            width: d,
            self_attn_norm: LayerNorm::load(&w.pp("self_attn_norm"), d, LN_EPS)?,
            self_attn: MultiHeadAttention::load(&w.pp("self_attn"), d, heads, d)?,
            ffn_norm: LayerNorm::load(&w.pp("ffn_norm"), d, LN_EPS)?,
            ffn: FeedForward::load(&w.pp("ffn"), d, d_ff)?,
        })
    }

    /// The layer from its parts (width `d`), for layouts other than `self_attn`/`ffn`.
    pub fn from_parts(
        d: usize,
        self_attn_norm: LayerNorm,
        self_attn: MultiHeadAttention,
        ffn_norm: LayerNorm,
        ffn: FeedForward,
    ) -> Self {
        Self {
            width: d,
            self_attn_norm,
            self_attn,
            ffn_norm,
            ffn,
        }
    }

    /// Appends the rows `x` (the next positions) and returns the outputs that became final:
    /// position `i` once position `i + future` has arrived, or every remaining position when the
    /// sequence is `complete`. Keys no later position attends are forgotten.
    pub fn push(
        &self,
        state: &mut EncoderLayerState,
        x: &[f32],
        complete: bool,
        band: Band<'_>,
    ) -> Result<Vec<f32>, ShapeError> {
        let d = self.width;
        let normed = norm_rows(&self.self_attn_norm, x, d)?;
        self.self_attn.push_kv(&normed, &mut state.cache)?;
        state
            .pending_q
            .extend(self.self_attn.q_proj.forward(&normed)?);
        state.pending_x.extend_from_slice(x);
        state.received += x.len() / d;
        let ready = if complete {
            state.received
        } else {
            band.future
                .map_or(state.done, |f| state.received.saturating_sub(f))
        }
        .max(state.done);
        let count = ready - state.done;
        if count == 0 {
            return Ok(Vec::new());
        }
        let received = state.received;
        let a = self.self_attn.attend_queries(
            &state.pending_q[..count * d],
            state.done,
            &state.cache,
            |i| key_range(i, received, band.past, band.future),
            band.bias,
        )?;
        let mut y: Vec<f32> = state.pending_x.drain(..count * d).collect();
        state.pending_q.drain(..count * d);
        add_assign(&mut y, &a);
        let f = self.ffn.forward(&norm_rows(&self.ffn_norm, &y, d)?)?;
        add_assign(&mut y, &f);
        state.done = ready;
        state
            .cache
            .forget_before(band.past.map_or(0, |p| ready.saturating_sub(p)));
        Ok(y)
    }
}

/// The cross-attention keys and values of a [`DecoderLayer`]: the memory rows seen so far.
#[derive(Debug, Default)]
pub struct MemoryCache(KvCache);

impl MemoryCache {
    /// Memory rows pushed so far.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// Whether no memory row was pushed yet.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// Memory rows held.
    pub fn held(&self) -> usize {
        self.0.held()
    }

    /// Forgets the rows before `position`.
    pub fn forget_before(&mut self, position: usize) {
        self.0.forget_before(position);
    }
}

/// `DecoderLayer` (pre-norm): causal `self_attn`, `cross_attn` to the audio, `ffn`, each after
/// its `*_norm`.
#[derive(Debug)]
pub struct DecoderLayer {
    width: usize,
    self_attn_norm: LayerNorm,
    self_attn: MultiHeadAttention,
    cross_attn_norm: LayerNorm,
    cross_attn: MultiHeadAttention,
    ffn_norm: LayerNorm,
    ffn: FeedForward,
}

impl DecoderLayer {
    /// Loads the layer under `w`; the memory has width `d_memory`.
    pub fn load(
        w: &WeightsPrefix<'_>,
        d: usize,
        heads: usize,
        d_ff: usize,
        d_memory: usize,
    ) -> Result<Self, ModelError> {
        Ok(Self {
            width: d,
            self_attn_norm: LayerNorm::load(&w.pp("self_attn_norm"), d, LN_EPS)?,
            self_attn: MultiHeadAttention::load(&w.pp("self_attn"), d, heads, d)?,
            cross_attn_norm: LayerNorm::load(&w.pp("cross_attn_norm"), d, LN_EPS)?,
            cross_attn: MultiHeadAttention::load(&w.pp("cross_attn"), d, heads, d_memory)?,
            ffn_norm: LayerNorm::load(&w.pp("ffn_norm"), d, LN_EPS)?,
            ffn: FeedForward::load(&w.pp("ffn"), d, d_ff)?,
        })
    }

    /// Appends the cross-attention keys and values of the memory rows `memory`.
    pub fn push_memory(&self, memory: &[f32], cache: &mut MemoryCache) -> Result<(), ShapeError> {
        self.cross_attn.push_kv(memory, &mut cache.0)
    }

    /// Position `i` (`cache.len()`): self-attention over the cached positions `self_range` (this
    /// one appended first) with `self_bias`, then cross-attention over the memory rows
    /// `memory_range`.
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &self,
        x: &[f32],
        cache: &mut KvCache,
        self_range: Range<usize>,
        self_bias: Bias<'_>,
        memory: &MemoryCache,
        memory_range: Range<usize>,
    ) -> Result<Vec<f32>, ShapeError> {
        let d = self.width;
        let i = cache.len();
        let normed = norm_rows(&self.self_attn_norm, x, d)?;
        self.self_attn.push_kv(&normed, cache)?;
        cache.forget_before(self_range.start);
        let q = self.self_attn.q_proj.forward(&normed)?;
        let a =
            self.self_attn
                .attend_queries(&q, i, cache, |_| self_range.clone(), Some(self_bias))?;
        let mut x = x.to_vec();
        add_assign(&mut x, &a);
        let q = self
            .cross_attn
            .q_proj
            .forward(&norm_rows(&self.cross_attn_norm, &x, d)?)?;
        let c = self
            .cross_attn
            .attend_queries(&q, i, &memory.0, |_| memory_range.clone(), None)?;
        add_assign(&mut x, &c);
        let f = self.ffn.forward(&norm_rows(&self.ffn_norm, &x, d)?)?;
        add_assign(&mut x, &f);
        Ok(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slopes_for_any_head_count() {
        assert_eq!(alibi_slopes(4), [0.25, 0.0625, 0.015625, 0.00390625]);
        let three = alibi_slopes(3);
        // c = 2: [2^-4, 2^-8], then slope 0 of 4 heads, 2^-2.
        assert_eq!(three, [0.0625, 0.00390625, 0.25]);
        assert_eq!(alibi_slopes(1), [2f32.powi(-8)]);
    }

    #[test]
    fn key_ranges_clip_to_the_sequence() {
        assert_eq!(key_range(5, 10, Some(2), Some(1)), 3..7);
        assert_eq!(key_range(0, 10, Some(2), Some(0)), 0..1);
        assert_eq!(key_range(9, 10, None, Some(3)), 0..10);
        assert_eq!(key_range(4, 10, Some(0), None), 4..10);
    }

    #[test]
    fn cache_forgets_old_positions() {
        let mut c = KvCache::default();
        for p in 0..10usize {
            c.push_rows(&[p as f32], &[-(p as f32)], 1);
            c.forget_before(p.saturating_sub(2));
        }
        assert_eq!(c.len(), 10);
        assert!(c.first > 0 && c.held() <= 6);
        assert_eq!(c.rows(&(7..10)).unwrap().0, &[7.0, 8.0, 9.0]);
        assert!(c.rows(&(0..3)).is_err());
    }
}
