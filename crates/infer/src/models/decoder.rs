//! The autoregressive pieces FaceFormer and CodeTalker stage 2 share: the periodic positional
//! encoding, the biased causal mask and the alignment mask (for any length: the official code's
//! 600-frame tables are computed here from their formulas instead), and PyTorch's
//! `nn.TransformerDecoder` of post-norm `nn.TransformerDecoderLayer`s with ReLU, run one frame at a
//! time with a key/value cache.
//!
//! The cache is exact: with the causal mask and the per-frame alignment mask, the decoder output at
//! position `j` does not depend on later positions, so each step only computes the new position,
//! attending to the cached keys and values of the earlier ones. The memory (audio) keys and values
//! are projected once per layer.

use std::ops::Range;

use facetalk_core::ops::activation::softmax_in_place;
use facetalk_core::{ShapeError, Tensor, WeightsPrefix};

use super::layers::{LayerNorm, Linear, split_rows};
use super::{Dataset, ModelError};

/// The heads of the biased mask, fixed by the official `init_biased_mask(n_head=4, …)`.
pub const BIASED_MASK_HEADS: usize = 4;

/// The periodic positional encoding `PPE` (FaceFormer §3.2): row `t` is the sinusoid table of
/// position `t mod period`, `pe[t, 2k] = sin(t'·10000^(−2k/d))`, `pe[t, 2k+1] = cos(…)`.
///
/// The table is computed in `f32` with PyTorch's order of operations (the frequencies as
/// `exp(2k·(−ln 10000 / d))`), so it matches the official buffer to rounding.
#[derive(Clone, Debug)]
pub struct PeriodicPositionalEncoding {
    table: Tensor,
}

impl PeriodicPositionalEncoding {
    /// The encoding of width `d_model` with the given period (≥ 1).
    pub fn new(d_model: usize, period: usize) -> Self {
        let period = period.max(1);
        let factor = (-(10000.0f64.ln()) / d_model as f64) as f32;
        let mut table = Tensor::zeros([period, d_model]);
        for (t, row) in table
            .data_mut()
            .chunks_exact_mut(d_model.max(1))
            .enumerate()
        {
            for (k2, pair) in row.chunks_mut(2).enumerate() {
                let freq = ((2 * k2) as f32 * factor).exp();
                let angle = t as f32 * freq;
                pair[0] = angle.sin();
                if let Some(c) = pair.get_mut(1) {
                    *c = angle.cos();
                }
            }
        }
        Self { table }
    }

    /// The same encoding computed in `f64` and cast once, as the two-stage model's PyTorch code
    /// (`layers.periodic_positional_encoding`) computes it.
    pub fn new_f64(d_model: usize, period: usize) -> Self {
        let period = period.max(1);
        let factor = -(10000.0f64.ln()) / d_model as f64;
        let mut table = Tensor::zeros([period, d_model]);
        for (t, row) in table
            .data_mut()
            .chunks_exact_mut(d_model.max(1))
            .enumerate()
        {
            for (k2, pair) in row.chunks_mut(2).enumerate() {
                let angle = t as f64 * ((2 * k2) as f64 * factor).exp();
                pair[0] = angle.sin() as f32;
                if let Some(c) = pair.get_mut(1) {
                    *c = angle.cos() as f32;
                }
            }
        }
        Self { table }
    }

    /// The encoding of position `t`.
    pub fn row(&self, t: usize) -> &[f32] {
        self.table.row(t % self.table.shape()[0])
    }

    /// `x + pe[t]` for one token.
    pub fn add(&self, x: &[f32], t: usize) -> Vec<f32> {
        x.iter().zip(self.row(t)).map(|(a, b)| a + b).collect()
    }
}

/// The slope of head `h` of the biased mask: `0.25^(h+1)` (0.25, 0.0625, 0.015625, 0.00390625),
/// what the official `get_slopes(4)` gives.
fn alibi_slope(h: usize) -> f32 {
    0.25f32.powi(h as i32 + 1)
}

/// Entry `[h, i, j]` of the biased causal mask for `j ≤ i` (the entries above the diagonal are
/// `−inf`): `−slope_h·⌊(i − j)/period⌋`. The official code slices a `[4, 600, 600]` table of these;
/// the formula has no length limit.
pub fn biased_mask_value(h: usize, i: usize, j: usize, period: usize) -> f32 {
    -alibi_slope(h) * ((i - j) / period.max(1)) as f32
}

/// The audio frames motion frame `i` may attend to (the official `enc_dec_mask`): frame `i` at
/// 30 Hz for VOCASET, frames `2i` and `2i + 1` at 50 Hz for BIWI.
pub fn alignment_window(dataset: Dataset, i: usize) -> Range<usize> {
    match dataset {
        Dataset::Vocaset => i..i + 1,
        Dataset::Biwi => 2 * i..2 * i + 2,
    }
}

/// Multi-head attention of one query over `n` keys: `q: [H·d]`, `keys` and `values`: `[n, H·d]`
/// row-major, heads side by side; the logit of head `h` and key `j` is `(q_h·k_j)·scale + bias(h, j)`.
/// The peers' queries already carry PyTorch's `head_dim^-0.5` scaling (`scale` 1, exact); the
/// two-stage model scales the products, as its PyTorch code does.
pub(super) fn attend_one(
    q: &[f32],
    keys: &[f32],
    values: &[f32],
    heads: usize,
    scale: f32,
    bias: impl Fn(usize, usize) -> f32,
) -> Vec<f32> {
    let width = q.len();
    let d = width / heads;
    let n = keys.len() / width.max(1);
    let mut out = vec![0.0f32; width];
    let mut scores = vec![0.0f32; n];
    for h in 0..heads {
        let qh = &q[h * d..(h + 1) * d];
        for (j, s) in scores.iter_mut().enumerate() {
            let kh = &keys[j * width + h * d..j * width + (h + 1) * d];
            *s = qh.iter().zip(kh).map(|(a, b)| a * b).sum::<f32>() * scale + bias(h, j);
        }
        softmax_in_place(&mut scores);
        let oh = &mut out[h * d..(h + 1) * d];
        for (j, &p) in scores.iter().enumerate() {
            let vh = &values[j * width + h * d..j * width + (h + 1) * d];
            for (o, v) in oh.iter_mut().zip(vh) {
                *o += p * v;
            }
        }
    }
    out
}

/// PyTorch's `nn.MultiheadAttention` (`in_proj_weight [3d, d]` packed q, k, v; `in_proj_bias`;
/// `out_proj`), with the packed projection split at load.
#[derive(Debug)]
struct MultiheadAttention {
    q: Linear,
    k: Linear,
    v: Linear,
    out_proj: Linear,
    heads: usize,
}

impl MultiheadAttention {
    fn load(w: &WeightsPrefix<'_>, d: usize, heads: usize) -> Result<Self, ModelError> {
        let weights = split_rows(&w.get("in_proj_weight", &[3 * d, d])?, 3)?;
        let biases = split_rows(&w.get("in_proj_bias", &[3 * d])?, 3)?;
        let mut projections = weights
            .into_iter()
            .zip(biases)
            .map(|(weight, bias)| Linear::from_parts(weight, Some(bias)))
            .collect::<Result<Vec<_>, _>>()?;
        let (Some(v), Some(k), Some(q)) = (projections.pop(), projections.pop(), projections.pop())
        else {
            return Err(ModelError::Config(format!(
                "{}: cannot split into q, k, v",
                w.full_name("in_proj_weight")
            )));
        };
        Ok(Self {
            q,
            k,
            v,
            out_proj: Linear::load(&w.pp("out_proj"), d, d, true)?,
            heads,
        })
    }

    /// The query of one token, scaled by `head_dim^-0.5` as PyTorch does before the product.
    fn query(&self, x: &[f32]) -> Result<Vec<f32>, ShapeError> {
        let mut q = self.q.forward_row(x)?;
        let scale = ((x.len() / self.heads) as f32).powf(-0.5);
        for v in &mut q {
            *v *= scale;
        }
        Ok(q)
    }
}

/// Per-layer projections of the decoder memory, computed once per clip.
#[derive(Debug)]
struct MemoryKv {
    keys: Tensor,
    values: Tensor,
}

/// One `nn.TransformerDecoderLayer` (post-norm, ReLU, eval mode):
/// `x = norm1(x + SA(x)); x = norm2(x + CA(x, mem)); x = norm3(x + linear2(relu(linear1(x))))`.
#[derive(Debug)]
struct TransformerDecoderLayer {
    self_attn: MultiheadAttention,
    multihead_attn: MultiheadAttention,
    linear1: Linear,
    linear2: Linear,
    norm1: LayerNorm,
    norm2: LayerNorm,
    norm3: LayerNorm,
}

/// The key/value cache of one layer: the rows of every position decoded so far.
#[derive(Debug, Default)]
struct LayerCache {
    keys: Vec<f32>,
    values: Vec<f32>,
}

impl TransformerDecoderLayer {
    fn load(w: &WeightsPrefix<'_>, d: usize, heads: usize, ffn: usize) -> Result<Self, ModelError> {
        Ok(Self {
            self_attn: MultiheadAttention::load(&w.pp("self_attn"), d, heads)?,
            multihead_attn: MultiheadAttention::load(&w.pp("multihead_attn"), d, heads)?,
            linear1: Linear::load(&w.pp("linear1"), d, ffn, true)?,
            linear2: Linear::load(&w.pp("linear2"), ffn, d, true)?,
            norm1: LayerNorm::load(&w.pp("norm1"), d, 1e-5)?,
            norm2: LayerNorm::load(&w.pp("norm2"), d, 1e-5)?,
            norm3: LayerNorm::load(&w.pp("norm3"), d, 1e-5)?,
        })
    }

    /// The output at position `i` for input `x` there, appending its keys and values to `cache`.
    fn step(
        &self,
        x: &[f32],
        i: usize,
        period: usize,
        cache: &mut LayerCache,
        memory: &MemoryKv,
        window: Range<usize>,
    ) -> Result<Vec<f32>, ShapeError> {
        let d = x.len();
        let heads = self.self_attn.heads;
        cache.keys.extend(self.self_attn.k.forward_row(x)?);
        cache.values.extend(self.self_attn.v.forward_row(x)?);
        let q = self.self_attn.query(x)?;
        let sa = attend_one(&q, &cache.keys, &cache.values, heads, 1.0, |h, j| {
            biased_mask_value(h, i, j, period)
        });
        let h1 = self.residual_norm(x, &self.self_attn.out_proj.forward_row(&sa)?, &self.norm1)?;

        let (start, end) = (window.start * d, window.end * d);
        let (Some(keys), Some(values)) = (
            memory.keys.data().get(start..end),
            memory.values.data().get(start..end),
        ) else {
            return Err(ShapeError::new(
                "TransformerDecoderLayer::step",
                format!(
                    "alignment window {window:?} outside the memory of {} frames",
                    memory.keys.shape()[0]
                ),
            ));
        };
        let q = self.multihead_attn.query(&h1)?;
        let ca = attend_one(&q, keys, values, self.multihead_attn.heads, 1.0, |_, _| 0.0);
        let h2 = self.residual_norm(
            &h1,
            &self.multihead_attn.out_proj.forward_row(&ca)?,
            &self.norm2,
        )?;

        let mut ff = self.linear1.forward_row(&h2)?;
        for v in &mut ff {
            *v = v.max(0.0);
        }
        self.residual_norm(&h2, &self.linear2.forward_row(&ff)?, &self.norm3)
    }

    /// `norm(x + y)` for one row.
    fn residual_norm(
        &self,
        x: &[f32],
        y: &[f32],
        norm: &LayerNorm,
    ) -> Result<Vec<f32>, ShapeError> {
        let sum: Vec<f32> = x.iter().zip(y).map(|(a, b)| a + b).collect();
        Ok(norm
            .forward(&Tensor::from_vec([1, sum.len()], sum)?)?
            .into_vec())
    }
}

/// PyTorch's `nn.TransformerDecoder` (no final norm) over `transformer_decoder.layers.{l}`, with the
/// peers' masks: the biased causal self-attention mask and the alignment memory mask.
#[derive(Debug)]
pub struct TransformerDecoder {
    layers: Vec<TransformerDecoderLayer>,
    d_model: usize,
    period: usize,
    dataset: Dataset,
}

/// The state of one autoregressive decode: the memory projections and each layer's cache.
#[derive(Debug)]
pub struct DecoderState {
    memory: Vec<MemoryKv>,
    caches: Vec<LayerCache>,
    memory_frames: usize,
    position: usize,
}

impl TransformerDecoder {
    /// Loads `num_layers` layers of width `d_model` with `heads` heads (which must be
    /// [`BIASED_MASK_HEADS`]) and feed-forward width `dim_feedforward`.
    pub fn load(
        w: &WeightsPrefix<'_>,
        d_model: usize,
        heads: usize,
        dim_feedforward: usize,
        num_layers: usize,
        period: usize,
        dataset: Dataset,
    ) -> Result<Self, ModelError> {
        if heads != BIASED_MASK_HEADS || !d_model.is_multiple_of(heads) {
            return Err(ModelError::Config(format!(
                "the decoder needs {BIASED_MASK_HEADS} heads (the biased mask is built for \
                 {BIASED_MASK_HEADS}) dividing d_model {d_model}, got {heads}"
            )));
        }
        if period == 0 {
            return Err(ModelError::Config("period must be positive".into()));
        }
        let layers = (0..num_layers)
            .map(|l| {
                TransformerDecoderLayer::load(
                    &w.pp("layers").pp(l),
                    d_model,
                    heads,
                    dim_feedforward,
                )
            })
            .collect::<Result<_, _>>()?;
        Ok(Self {
            layers,
            d_model,
            period,
            dataset,
        })
    }

    /// A fresh decode over `memory: [S, d_model]`: every layer's memory keys and values, projected
    /// once.
    pub fn start(&self, memory: &Tensor) -> Result<DecoderState, ShapeError> {
        let (frames, width) = memory.dims2("TransformerDecoder::start")?;
        if width != self.d_model {
            return Err(ShapeError::new(
                "TransformerDecoder::start",
                format!("memory has width {width}, the decoder {}", self.d_model),
            ));
        }
        let memory_kv = self
            .layers
            .iter()
            .map(|layer| {
                Ok(MemoryKv {
                    keys: layer.multihead_attn.k.forward(memory)?,
                    values: layer.multihead_attn.v.forward(memory)?,
                })
            })
            .collect::<Result<_, ShapeError>>()?;
        Ok(DecoderState {
            memory: memory_kv,
            caches: self.layers.iter().map(|_| LayerCache::default()).collect(),
            memory_frames: frames,
            position: 0,
        })
    }

    /// Decodes the next position: `tgt` is its decoder input (positional encoding included); the
    /// result is the decoder output there, identical to the row the official full-prefix call
    /// computes for it.
    pub fn step(&self, state: &mut DecoderState, tgt: &[f32]) -> Result<Vec<f32>, ShapeError> {
        let i = state.position;
        let window = alignment_window(self.dataset, i);
        if window.end > state.memory_frames {
            return Err(ShapeError::new(
                "TransformerDecoder::step",
                format!(
                    "position {i} needs audio frames {window:?}, the memory has {}",
                    state.memory_frames
                ),
            ));
        }
        let mut x = tgt.to_vec();
        for ((layer, cache), memory) in self.layers.iter().zip(&mut state.caches).zip(&state.memory)
        {
            x = layer.step(&x, i, self.period, cache, memory, window.clone())?;
        }
        state.position += 1;
        Ok(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn biased_mask_matches_the_official_spot_values() {
        // The reference's spot check: p = 30, head 0, row 65.
        assert_eq!(biased_mask_value(0, 65, 0, 30), -0.5);
        assert_eq!(biased_mask_value(0, 65, 35, 30), -0.25);
        assert_eq!(biased_mask_value(0, 65, 36, 30), 0.0);
        assert_eq!(biased_mask_value(3, 65, 0, 30), -2.0 * 0.003_906_25);
        let slopes: Vec<f32> = (0..4).map(alibi_slope).collect();
        assert_eq!(slopes, [0.25, 0.0625, 0.015625, 0.00390625]);
        // No 600-frame limit.
        assert_eq!(biased_mask_value(1, 1000, 0, 25), -0.0625 * 40.0);
    }

    #[test]
    fn ppe_is_periodic_and_starts_with_sin0_cos0() {
        let ppe = PeriodicPositionalEncoding::new(6, 25);
        assert_eq!(ppe.row(0), &[0.0, 1.0, 0.0, 1.0, 0.0, 1.0]);
        assert_eq!(ppe.row(3), ppe.row(28));
        assert!((ppe.row(1)[0] - 1f32.sin()).abs() < 1e-7);
    }

    #[test]
    fn alignment_windows() {
        assert_eq!(alignment_window(Dataset::Vocaset, 7), 7..8);
        assert_eq!(alignment_window(Dataset::Biwi, 7), 14..16);
    }

    #[test]
    fn single_query_attention_weights_keys() {
        // Two keys, one head; the second key is blocked by the bias.
        let out = attend_one(
            &[1.0, 0.0],
            &[1.0, 0.0, 0.0, 1.0],
            &[1.0, 2.0, 3.0, 4.0],
            1,
            1.0,
            |_, j| {
                if j == 1 { f32::NEG_INFINITY } else { 0.0 }
            },
        );
        assert_eq!(out, vec![1.0, 2.0]);
    }
}
