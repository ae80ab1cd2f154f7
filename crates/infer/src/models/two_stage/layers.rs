//! `facetalk_train.models.layers`: attention with explicit `q_proj`/`k_proj`/`v_proj`/`out_proj`,
//! pre-norm encoder and decoder layers with a key/value cache, the ALiBi slopes and the masks.
//!
//! Every mask is a function of query and key positions; blocked entries (PyTorch's `−1e9`) get
//! exactly zero weight in `f32`, so a query attends only the key range its mask opens, which is
//! what these layers compute: offline (every row of a sequence) and step by step give the same
//! rows, and no table limits the length.

use std::ops::Range;

use facetalk_core::ops::gelu_erf;
use facetalk_core::{ShapeError, Tensor, WeightsPrefix};

use crate::models::ModelError;
use crate::models::decoder::attend_one;
use crate::models::layers::{LayerNorm, Linear};

/// LayerNorm epsilon of every layer (`LN_EPS`).
pub const LN_EPS: f32 = 1e-5;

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

/// A `[n, width]` row-major matrix of keys (or values) of the positions `first ..`: a cache that
/// can forget positions no query will attend again.
#[derive(Clone, Debug, Default)]
pub struct KvCache {
    keys: Vec<f32>,
    values: Vec<f32>,
    first: usize,
    width: usize,
}

impl KvCache {
    /// Appends one position's key and value rows.
    fn push(&mut self, k: &[f32], v: &[f32]) {
        self.width = k.len();
        self.keys.extend_from_slice(k);
        self.values.extend_from_slice(v);
    }

    /// Number of positions pushed so far (forgotten ones included).
    fn len(&self) -> usize {
        self.first + self.keys.len() / self.width.max(1)
    }

    /// Keys and values of the positions in `range` (which must be kept).
    fn rows(&self, range: &Range<usize>) -> (&[f32], &[f32]) {
        let (a, b) = (
            (range.start - self.first) * self.width,
            (range.end - self.first) * self.width,
        );
        (&self.keys[a..b], &self.values[a..b])
    }

    /// Forgets the positions before `position`, once they are as many as those kept (amortised
    /// O(1) per step, memory bounded by twice the window).
    fn forget_before(&mut self, position: usize) {
        let live = self.len() - self.first;
        let dead = position.saturating_sub(self.first).min(live);
        if dead > 0 && 2 * dead >= live {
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
    q_proj: Linear,
    k_proj: Linear,
    v_proj: Linear,
    out_proj: Linear,
    heads: usize,
    scale: f32,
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
            q_proj: Linear::load(&w.pp("q_proj"), d_model, d_model, true)?,
            k_proj: Linear::load(&w.pp("k_proj"), d_kv, d_model, true)?,
            v_proj: Linear::load(&w.pp("v_proj"), d_kv, d_model, true)?,
            out_proj: Linear::load(&w.pp("out_proj"), d_model, d_model, true)?,
            heads,
            scale: (1.0 / ((d_model / heads) as f64).sqrt()) as f32,
        })
    }

    /// Keys and values of `memory: [n, d_kv]` (`project_kv`).
    pub fn project_kv(&self, memory: &Tensor) -> Result<(Tensor, Tensor), ShapeError> {
        Ok((self.k_proj.forward(memory)?, self.v_proj.forward(memory)?))
    }

    /// Self-attention over a whole sequence `x: [n, d]`: query `i` attends the keys `range(i)`,
    /// with `bias(h, i, j)` added.
    pub fn forward_seq(
        &self,
        x: &Tensor,
        range: impl Fn(usize) -> Range<usize>,
        bias: impl Fn(usize, usize, usize) -> f32,
    ) -> Result<Tensor, ShapeError> {
        let q = self.q_proj.forward(x)?;
        let (k, v) = self.project_kv(x)?;
        let width = q.last_dim();
        let mut out = Vec::with_capacity(q.len());
        for (i, qi) in q.rows().enumerate() {
            let r = range(i);
            let (a, b) = (r.start * width, r.end * width);
            out.extend(attend_one(
                qi,
                &k.data()[a..b],
                &v.data()[a..b],
                self.heads,
                self.scale,
                |h, j| bias(h, i, r.start + j),
            ));
        }
        self.out_proj.forward(&Tensor::from_vec(q.shape(), out)?)
    }

    /// One query row `x` over the keys and values `keys`, `values` (`[n, d]`, the first being
    /// position `first`), with `bias(h, j)` for absolute key positions `j`.
    fn attend_row(
        &self,
        x: &[f32],
        keys: &[f32],
        values: &[f32],
        first: usize,
        bias: impl Fn(usize, usize) -> f32,
    ) -> Result<Vec<f32>, ShapeError> {
        let q = self.q_proj.forward_row(x)?;
        let out = attend_one(&q, keys, values, self.heads, self.scale, |h, j| {
            bias(h, first + j)
        });
        self.out_proj.forward_row(&out)
    }

    /// One step of self-attention: `x` (position `cache.len()`) is appended to `cache`, then
    /// attends the cached positions in `range`.
    pub fn step(
        &self,
        x: &[f32],
        cache: &mut KvCache,
        range: Range<usize>,
        bias: impl Fn(usize, usize) -> f32,
    ) -> Result<Vec<f32>, ShapeError> {
        cache.push(&self.k_proj.forward_row(x)?, &self.v_proj.forward_row(x)?);
        cache.forget_before(range.start);
        let (k, v) = cache.rows(&range);
        self.attend_row(x, k, v, range.start, bias)
    }

    /// One query row over precomputed memory keys and values (`[n, d]`), restricted to `range`.
    pub fn step_memory(
        &self,
        x: &[f32],
        memory: &(Tensor, Tensor),
        range: Range<usize>,
    ) -> Result<Vec<f32>, ShapeError> {
        let width = memory.0.last_dim();
        let (a, b) = (range.start * width, range.end * width);
        let (Some(k), Some(v)) = (memory.0.data().get(a..b), memory.1.data().get(a..b)) else {
            return Err(ShapeError::new(
                "MultiHeadAttention::step_memory",
                format!(
                    "keys {range:?} outside a memory of {} rows",
                    memory.0.shape()[0]
                ),
            ));
        };
        self.attend_row(x, k, v, range.start, |_, _| 0.0)
    }
}

/// `FeedForward`: `linear2(GELU_erf(linear1(x)))`.
#[derive(Debug)]
pub struct FeedForward {
    linear1: Linear,
    linear2: Linear,
}

impl FeedForward {
    /// Loads `linear1` `[d_ff, d]` and `linear2` `[d, d_ff]` under `w`.
    pub fn load(w: &WeightsPrefix<'_>, d: usize, d_ff: usize) -> Result<Self, ModelError> {
        Ok(Self {
            linear1: Linear::load(&w.pp("linear1"), d, d_ff, true)?,
            linear2: Linear::load(&w.pp("linear2"), d_ff, d, true)?,
        })
    }

    /// The block on every row of `x: [n, d]`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor, ShapeError> {
        let mut h = self.linear1.forward(x)?;
        for v in h.data_mut() {
            *v = gelu_erf(*v);
        }
        self.linear2.forward(&h)
    }
}

/// `x + f(x)` for rows of equal length.
fn add(x: &[f32], y: &[f32]) -> Vec<f32> {
    x.iter().zip(y).map(|(a, b)| a + b).collect()
}

/// `LayerNorm` of one row.
pub fn norm_row(norm: &LayerNorm, x: &[f32]) -> Result<Vec<f32>, ShapeError> {
    Ok(norm
        .forward(&Tensor::from_vec([1, x.len()], x.to_vec())?)?
        .into_vec())
}

fn ffn_row(ffn: &FeedForward, x: &[f32]) -> Result<Vec<f32>, ShapeError> {
    Ok(ffn
        .forward(&Tensor::from_vec([1, x.len()], x.to_vec())?)?
        .into_vec())
}

/// `EncoderLayer` (pre-norm): `x += Attn(self_attn_norm(x))`, `x += FFN(ffn_norm(x))`.
#[derive(Debug)]
pub struct EncoderLayer {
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
            self_attn_norm: LayerNorm::load(&w.pp("self_attn_norm"), d, LN_EPS)?,
            self_attn: MultiHeadAttention::load(&w.pp("self_attn"), d, heads, d)?,
            ffn_norm: LayerNorm::load(&w.pp("ffn_norm"), d, LN_EPS)?,
            ffn: FeedForward::load(&w.pp("ffn"), d, d_ff)?,
        })
    }

    /// The layer over a whole sequence `x: [n, d]` (see [`MultiHeadAttention::forward_seq`]).
    pub fn forward(
        &self,
        x: &Tensor,
        range: impl Fn(usize) -> Range<usize>,
        bias: impl Fn(usize, usize, usize) -> f32,
    ) -> Result<Tensor, ShapeError> {
        let mut x = x.clone();
        x.add_assign(&self.self_attn.forward_seq(
            &self.self_attn_norm.forward(&x)?,
            range,
            bias,
        )?)?;
        let f = self.ffn.forward(&self.ffn_norm.forward(&x)?)?;
        x.add_assign(&f)?;
        Ok(x)
    }

    /// One position `x` with the layer's cache (see [`MultiHeadAttention::step`]).
    pub fn step(
        &self,
        x: &[f32],
        cache: &mut KvCache,
        range: Range<usize>,
        bias: impl Fn(usize, usize) -> f32,
    ) -> Result<Vec<f32>, ShapeError> {
        let a = self
            .self_attn
            .step(&norm_row(&self.self_attn_norm, x)?, cache, range, bias)?;
        let x = add(x, &a);
        let f = ffn_row(&self.ffn, &norm_row(&self.ffn_norm, &x)?)?;
        Ok(add(&x, &f))
    }
}

/// `DecoderLayer` (pre-norm): causal `self_attn`, `cross_attn` to the audio, `ffn`, each after
/// its `*_norm`.
#[derive(Debug)]
pub struct DecoderLayer {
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
            self_attn_norm: LayerNorm::load(&w.pp("self_attn_norm"), d, LN_EPS)?,
            self_attn: MultiHeadAttention::load(&w.pp("self_attn"), d, heads, d)?,
            cross_attn_norm: LayerNorm::load(&w.pp("cross_attn_norm"), d, LN_EPS)?,
            cross_attn: MultiHeadAttention::load(&w.pp("cross_attn"), d, heads, d_memory)?,
            ffn_norm: LayerNorm::load(&w.pp("ffn_norm"), d, LN_EPS)?,
            ffn: FeedForward::load(&w.pp("ffn"), d, d_ff)?,
        })
    }

    /// The cross-attention keys and values of the memory, computed once per utterance.
    pub fn memory_kv(&self, memory: &Tensor) -> Result<(Tensor, Tensor), ShapeError> {
        self.cross_attn.project_kv(memory)
    }

    /// One position: self-attention over `self_range` of the cache with `self_bias`, then
    /// cross-attention over the memory rows `memory_range`.
    pub fn step(
        &self,
        x: &[f32],
        cache: &mut KvCache,
        self_range: Range<usize>,
        self_bias: impl Fn(usize, usize) -> f32,
        memory: &(Tensor, Tensor),
        memory_range: Range<usize>,
    ) -> Result<Vec<f32>, ShapeError> {
        let a = self.self_attn.step(
            &norm_row(&self.self_attn_norm, x)?,
            cache,
            self_range,
            self_bias,
        )?;
        let x = add(x, &a);
        let c = self.cross_attn.step_memory(
            &norm_row(&self.cross_attn_norm, &x)?,
            memory,
            memory_range,
        )?;
        let x = add(&x, &c);
        let f = ffn_row(&self.ffn, &norm_row(&self.ffn_norm, &x)?)?;
        Ok(add(&x, &f))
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
            c.push(&[p as f32], &[-(p as f32)]);
            c.forget_before(p.saturating_sub(2));
        }
        assert_eq!(c.len(), 10);
        assert!(c.first > 0 && c.keys.len() <= 6);
        assert_eq!(c.rows(&(7..10)).0, &[7.0, 8.0, 9.0]);
    }
}
