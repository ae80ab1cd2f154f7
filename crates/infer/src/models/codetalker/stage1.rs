//! CodeTalker stage 1: the VQ-VAE motion prior (`models/stage1_vocaset.py`,
//! `models/stage1_BIWI.py` with `quant_factor = 0`, `INaffine = False`).
//!
//! Tensor names (under `autoencoder.` in the runtime model): `encoder.vertice_mapping.0`,
//! `encoder.squasher.0.0` (the convolution), `encoder.encoder_linear_embedding.net`,
//! `encoder.encoder_transformer.net.{k}.fn.{norm,fn.*}`, BIWI's
//! `encoder.encoder_linear_embedding_post.net`; `decoder.decoder_linear_embedding_pre.net` (BIWI),
//! `decoder.expander.0.0`, `decoder.decoder_linear_embedding.net`, `decoder.decoder_transformer.*`,
//! `decoder.vertice_map_reverse`; `quantize.embedding.weight`. The two `*_pos_embedding.pe`
//! buffers are not read: with batch 1 they add their row 0, `[0, 1, 0, 1, …]`, to every frame.

use std::ops::Range;

use facetalk_core::ops::{self, Activation, Conv1d, PaddingMode};
use facetalk_core::{Codebook, Quantized, ShapeError, Tensor, WeightsPrefix};
use serde::{Deserialize, Serialize};

use crate::models::ModelError;
use crate::models::layers::{LayerNorm, Linear, split_rows};

/// Which official stage-1 class the checkpoint comes from (the config's `autoencoder` key).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Stage1Variant {
    /// `stage1_vocaset`: codes are the hidden features themselves; the vertex head has a bias.
    #[serde(rename = "stage1_vocaset")]
    Vocaset,
    /// `stage1_BIWI`: linear maps between hidden features and codes
    /// (`encoder_linear_embedding_post`, `decoder_linear_embedding_pre`); no vertex-head bias.
    #[serde(rename = "stage1_BIWI")]
    Biwi,
}

/// The stage-1 sizes (the official config keys).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Stage1Config {
    /// The official class.
    pub autoencoder: Stage1Variant,
    /// Vertex coordinates per frame, `3·V`.
    pub in_dim: usize,
    /// Width of the encoder and decoder (1024 officially).
    pub hidden_size: usize,
    /// Transformer layers of the encoder and of the decoder (6).
    pub num_hidden_layers: usize,
    /// Attention heads (8).
    pub num_attention_heads: usize,
    /// MLP width (1536).
    pub intermediate_size: usize,
    /// Codebook entries (256).
    pub n_embed: usize,
    /// Dimension of one code (64 for VOCASET, 128 for BIWI).
    pub zquant_dim: usize,
    /// Codes per frame (16 for VOCASET, 8 for BIWI).
    pub face_quan_num: usize,
    /// Negative slope of the LeakyReLUs (0.2).
    #[serde(default = "default_neg")]
    pub neg: f32,
}

fn default_neg() -> f32 {
    0.2
}

impl Stage1Config {
    /// Width of one frame's codes, `face_quan_num · zquant_dim`.
    pub fn code_dim(&self) -> usize {
        self.face_quan_num * self.zquant_dim
    }
}

/// `Residual(Norm(Attention))`: `x + to_out(softmax(q·kᵀ/√hidden)·v)` on `LayerNorm(x)`, with the
/// packed bias-free `to_qkv` split into q, k, v at load. Note the scale `hidden^−0.5`, not
/// `head_dim^−0.5`.
#[derive(Debug)]
struct AttentionBlock {
    norm: LayerNorm,
    q: Linear,
    k: Linear,
    v: Linear,
    to_out: Linear,
    heads: usize,
    scale: f32,
}

/// `Residual(Norm(MLP))`: `x + l2(gelu_tanh(l1(LayerNorm(x))))`.
#[derive(Debug)]
struct MlpBlock {
    norm: LayerNorm,
    l1: Linear,
    l2: Linear,
}

/// The official `Transformer` (`net` of alternating attention and MLP blocks, pre-norm, no mask,
/// no final norm).
#[derive(Debug)]
struct Transformer {
    layers: Vec<(AttentionBlock, MlpBlock)>,
}

impl Transformer {
    fn load(cfg: &Stage1Config, w: &WeightsPrefix<'_>) -> Result<Self, ModelError> {
        let h = cfg.hidden_size;
        let net = w.pp("net");
        let mut layers = Vec::with_capacity(cfg.num_hidden_layers);
        for l in 0..cfg.num_hidden_layers {
            let attn = net.pp(2 * l).pp("fn");
            let qkv = split_rows(&attn.pp("fn").get("to_qkv.weight", &[3 * h, h])?, 3)?;
            let mut parts = qkv
                .into_iter()
                .map(|weight| Linear::from_parts(weight, None))
                .collect::<Result<Vec<_>, _>>()?;
            let (Some(v), Some(k), Some(q)) = (parts.pop(), parts.pop(), parts.pop()) else {
                return Err(ModelError::Config(format!(
                    "{}: cannot split into q, k, v",
                    attn.pp("fn").full_name("to_qkv.weight")
                )));
            };
            let mlp = net.pp(2 * l + 1).pp("fn");
            layers.push((
                AttentionBlock {
                    norm: LayerNorm::load(&attn.pp("norm"), h, 1e-5)?,
                    q,
                    k,
                    v,
                    to_out: Linear::load(&attn.pp("fn").pp("to_out"), h, h, true)?,
                    heads: cfg.num_attention_heads,
                    scale: (h as f32).powf(-0.5),
                },
                MlpBlock {
                    norm: LayerNorm::load(&mlp.pp("norm"), h, 1e-5)?,
                    l1: Linear::load(&mlp.pp("fn").pp("l1"), h, cfg.intermediate_size, true)?,
                    l2: Linear::load(&mlp.pp("fn").pp("l2"), cfg.intermediate_size, h, true)?,
                },
            ));
        }
        Ok(Self { layers })
    }

    /// `x: [n, H]` → `[n, H]`, or only its last row (`[1, H]`) with `last_only`: the last layer
    /// then computes the query, the residuals and the MLP of that row alone (keys and values still
    /// come from every row, the attention being bidirectional).
    fn forward(&self, x: Tensor, last_only: bool) -> Result<Tensor, ShapeError> {
        self.forward_with_context(x, last_only, None)
    }

    /// [`forward`](Self::forward) with extra keys and values per layer (rows outside `x` that every
    /// row of `x` also attends to). With `retire_first`, row 0's keys and values of each layer are
    /// appended to the context afterwards.
    fn forward_with_context(
        &self,
        mut x: Tensor,
        last_only: bool,
        mut context: Option<(&mut [LayerContext], bool)>,
    ) -> Result<Tensor, ShapeError> {
        for (l, (attn, mlp)) in self.layers.iter().enumerate() {
            let only_last = last_only && l + 1 == self.layers.len();
            let normed = attn.norm.forward(&x)?;
            let mut k = attn.k.forward(&normed)?;
            let mut v = attn.v.forward(&normed)?;
            let h = x.last_dim();
            let retired = match context.as_mut() {
                Some((ctx, retire_first)) => {
                    let c = &mut ctx[l];
                    let own = k.len();
                    let first = if *retire_first {
                        Some((k.row(0).to_vec(), v.row(0).to_vec()))
                    } else {
                        None
                    };
                    let mut keys = std::mem::take(&mut c.keys);
                    keys.extend_from_slice(k.data());
                    let mut values = std::mem::take(&mut c.values);
                    values.extend_from_slice(v.data());
                    let rows = keys.len() / h;
                    k = Tensor::from_vec([rows, h], keys)?;
                    v = Tensor::from_vec([rows, h], values)?;
                    Some((own, first))
                }
                None => None,
            };
            if only_last {
                let (n, _) = x.dims2("Transformer::forward")?;
                x = x.slice_rows(n - 1, n)?;
                let q = attn.q.forward(&normed.slice_rows(n - 1, n)?)?;
                let a =
                    ops::scaled_dot_product_attention(&q, &k, &v, attn.heads, attn.scale, None)?;
                x.add_assign(&attn.to_out.forward(&a)?)?;
            } else {
                let q = attn.q.forward(&normed)?;
                let a =
                    ops::scaled_dot_product_attention(&q, &k, &v, attn.heads, attn.scale, None)?;
                x.add_assign(&attn.to_out.forward(&a)?)?;
            }
            if let (Some((ctx, _)), Some((own, first))) = (context.as_mut(), retired) {
                let c = &mut ctx[l];
                let mut keys = k.into_vec();
                keys.truncate(keys.len() - own);
                let mut values = v.into_vec();
                values.truncate(values.len() - own);
                if let Some((fk, fv)) = first {
                    keys.extend(fk);
                    values.extend(fv);
                }
                c.keys = keys;
                c.values = values;
            }
            let mut hidden = mlp.l1.forward(&mlp.norm.forward(&x)?)?;
            Activation::GeluTanh.apply(&mut hidden);
            x.add_assign(&mlp.l2.forward(&hidden)?)?;
        }
        Ok(x)
    }
}

/// One layer's keys and values of the rows before a decoding window.
#[derive(Debug, Default, Clone)]
struct LayerContext {
    keys: Vec<f32>,
    values: Vec<f32>,
}

/// `Conv1d(k=5, padding=2, padding_mode="replicate")` → `LeakyReLU(neg)` → `InstanceNorm1d` (no
/// affine, eps 1e-5, statistics over time): the `squasher`/`expander` block with `quant_factor = 0`.
#[derive(Debug)]
struct ConvBlock {
    weight: Tensor,
    bias: Tensor,
    activation: Activation,
}

impl ConvBlock {
    fn load(w: &WeightsPrefix<'_>, h: usize, neg: f32) -> Result<Self, ModelError> {
        Ok(Self {
            weight: w.get("weight", &[h, h, 5])?,
            bias: w.get("bias", &[h])?,
            activation: Activation::LeakyRelu(neg),
        })
    }

    /// `x: [T, H]` (time-major) → `[T, H]`.
    fn forward(&self, x: &Tensor) -> Result<Tensor, ShapeError> {
        let spec = Conv1d::default().with_padding(2, PaddingMode::Replicate);
        let mut y = ops::conv1d(&x.transpose()?, &self.weight, Some(&self.bias), &spec)?;
        self.activation.apply(&mut y);
        ops::instance_norm_time(&y, None, None, 1e-5)?.transpose()
    }

    /// The convolution and activation (no norm) at output rows `rows` of the `n`-frame sequence
    /// `x` (time-major, `[n, H]` flattened), replicate padding included: `[rows.len(), H]`.
    fn conv_rows(&self, x: &[f32], n: usize, rows: Range<usize>) -> Result<Tensor, ShapeError> {
        let h = self.bias.len();
        let taps = rows.len() + 4;
        let mut cols = vec![0.0f32; h * taps];
        for j in 0..taps {
            let t = (rows.start + j).saturating_sub(2).min(n - 1);
            for (c, &v) in x[t * h..(t + 1) * h].iter().enumerate() {
                cols[c * taps + j] = v;
            }
        }
        let input = Tensor::from_vec([h, taps], cols)?;
        let mut y = ops::conv1d(&input, &self.weight, Some(&self.bias), &Conv1d::default())?;
        self.activation.apply(&mut y);
        y.transpose()
    }
}

/// `x + pe[0]` of the official `PositionalEncoding` with batch 1: `+1` on every odd channel
/// (`cos 0`), `+0` on the even ones (`sin 0`).
fn add_constant_position(x: &mut Tensor) {
    let width = x.last_dim().max(1);
    for row in x.data_mut().chunks_exact_mut(width) {
        for v in row.iter_mut().skip(1).step_by(2) {
            *v += 1.0;
        }
    }
}

/// The encoder: vertex offsets `[T, 3V]` → pre-quantisation features `[T, code_dim]`.
#[derive(Debug)]
struct MotionEncoder {
    vertice_mapping: Linear,
    squasher: ConvBlock,
    encoder_linear_embedding: Linear,
    encoder_transformer: Transformer,
    encoder_linear_embedding_post: Option<Linear>,
    activation: Activation,
}

impl MotionEncoder {
    fn load(cfg: &Stage1Config, w: &WeightsPrefix<'_>) -> Result<Self, ModelError> {
        let h = cfg.hidden_size;
        Ok(Self {
            vertice_mapping: Linear::load(&w.pp("vertice_mapping").pp(0), cfg.in_dim, h, true)?,
            squasher: ConvBlock::load(&w.pp("squasher").pp(0).pp(0), h, cfg.neg)?,
            encoder_linear_embedding: Linear::load(
                &w.pp("encoder_linear_embedding").pp("net"),
                h,
                h,
                true,
            )?,
            encoder_transformer: Transformer::load(cfg, &w.pp("encoder_transformer"))?,
            encoder_linear_embedding_post: match cfg.autoencoder {
                Stage1Variant::Vocaset => None,
                Stage1Variant::Biwi => Some(Linear::load(
                    &w.pp("encoder_linear_embedding_post").pp("net"),
                    h,
                    cfg.code_dim(),
                    true,
                )?),
            },
            activation: Activation::LeakyRelu(cfg.neg),
        })
    }

    fn forward(&self, offsets: &Tensor) -> Result<Tensor, ShapeError> {
        let mut x = self.vertice_mapping.forward(offsets)?;
        self.activation.apply(&mut x);
        let x = self.squasher.forward(&x)?;
        let mut x = self.encoder_linear_embedding.forward(&x)?;
        add_constant_position(&mut x);
        let x = self.encoder_transformer.forward(x, false)?;
        match &self.encoder_linear_embedding_post {
            Some(post) => post.forward(&x),
            None => Ok(x),
        }
    }
}

/// The decoder: codes `[T, code_dim]` → vertex offsets `[T, 3V]`.
#[derive(Debug)]
struct MotionDecoder {
    decoder_linear_embedding_pre: Option<Linear>,
    expander: ConvBlock,
    decoder_linear_embedding: Linear,
    decoder_transformer: Transformer,
    vertice_map_reverse: Linear,
}

impl MotionDecoder {
    fn load(cfg: &Stage1Config, w: &WeightsPrefix<'_>) -> Result<Self, ModelError> {
        let h = cfg.hidden_size;
        let biwi = cfg.autoencoder == Stage1Variant::Biwi;
        Ok(Self {
            decoder_linear_embedding_pre: if biwi {
                Some(Linear::load(
                    &w.pp("decoder_linear_embedding_pre").pp("net"),
                    cfg.code_dim(),
                    h,
                    true,
                )?)
            } else {
                None
            },
            expander: ConvBlock::load(&w.pp("expander").pp(0).pp(0), h, cfg.neg)?,
            decoder_linear_embedding: Linear::load(
                &w.pp("decoder_linear_embedding").pp("net"),
                h,
                h,
                true,
            )?,
            decoder_transformer: Transformer::load(cfg, &w.pp("decoder_transformer"))?,
            vertice_map_reverse: Linear::load(&w.pp("vertice_map_reverse"), h, cfg.in_dim, !biwi)?,
        })
    }

    /// All frames of the decode, `[T, 3V]`.
    fn forward(&self, codes: &Tensor) -> Result<Tensor, ShapeError> {
        let x = self.expander.forward(&self.conv_input(codes)?)?;
        self.after_norm(x, false, None)
    }

    /// The input of the `expander` convolution: the codes, through BIWI's
    /// `decoder_linear_embedding_pre`.
    fn conv_input(&self, codes: &Tensor) -> Result<Tensor, ShapeError> {
        match &self.decoder_linear_embedding_pre {
            Some(pre) => pre.forward(codes),
            None => Ok(codes.clone()),
        }
    }

    /// Everything after the instance norm, for all rows or only the last one (`[1, 3V]`).
    fn after_norm(
        &self,
        normed: Tensor,
        last_only: bool,
        context: Option<(&mut [LayerContext], bool)>,
    ) -> Result<Tensor, ShapeError> {
        let mut x = self.decoder_linear_embedding.forward(&normed)?;
        add_constant_position(&mut x);
        let x = self
            .decoder_transformer
            .forward_with_context(x, last_only, context)?;
        self.vertice_map_reverse.forward(&x)
    }
}

/// The stage-1 VQ-VAE (`VQAutoEncoder`).
#[derive(Debug)]
pub struct VqAutoEncoder {
    encoder: MotionEncoder,
    decoder: MotionDecoder,
    quantize: Codebook,
    config: Stage1Config,
}

impl VqAutoEncoder {
    /// Loads the autoencoder under `w` (`autoencoder` in the runtime CodeTalker model).
    pub fn load(cfg: &Stage1Config, w: &WeightsPrefix<'_>) -> Result<Self, ModelError> {
        if cfg.hidden_size == 0
            || cfg.num_attention_heads == 0
            || !cfg.hidden_size.is_multiple_of(cfg.num_attention_heads)
        {
            return Err(ModelError::Config(format!(
                "stage-1 hidden_size {} is not a multiple of num_attention_heads {}",
                cfg.hidden_size, cfg.num_attention_heads
            )));
        }
        if cfg.autoencoder == Stage1Variant::Vocaset && cfg.code_dim() != cfg.hidden_size {
            return Err(ModelError::Config(format!(
                "stage1_vocaset needs face_quan_num·zquant_dim = hidden_size, got {}·{} and {}",
                cfg.face_quan_num, cfg.zquant_dim, cfg.hidden_size
            )));
        }
        let embedding = w
            .pp("quantize")
            .pp("embedding")
            .get("weight", &[cfg.n_embed, cfg.zquant_dim])?;
        Ok(Self {
            encoder: MotionEncoder::load(cfg, &w.pp("encoder"))?,
            decoder: MotionDecoder::load(cfg, &w.pp("decoder"))?,
            quantize: Codebook::new(embedding)?,
            config: cfg.clone(),
        })
    }

    /// The configuration the autoencoder was loaded with.
    pub fn config(&self) -> &Stage1Config {
        &self.config
    }

    /// The codebook (`quantize.embedding.weight`).
    pub fn codebook(&self) -> &Codebook {
        &self.quantize
    }

    /// The encoder's output for vertex offsets `[T, 3V]` (motion minus template): the input of
    /// `quantize`, `[T·face_quan_num, zquant_dim]` (chunk `c` of frame `t` at row `t·fq + c`).
    pub fn encode(&self, offsets: &Tensor) -> Result<Tensor, ShapeError> {
        let (frames, _) = offsets.dims2("VqAutoEncoder::encode")?;
        self.encoder
            .forward(offsets)?
            .reshape([frames * self.config.face_quan_num, self.config.zquant_dim])
    }

    /// `quantize`: the nearest codebook entry of every row of `z: [N, zquant_dim]` by squared L2
    /// (ties to the lowest index), returned as the official straight-through value `z + (e − z)`
    /// rounded in `f32` (which differs from `e` in the last bits).
    pub fn quantize(&self, z: &Tensor) -> Result<Quantized, ShapeError> {
        let mut q = self.quantize.quantize(z)?;
        for (e, &zv) in q.vectors.data_mut().iter_mut().zip(z.data()) {
            *e = zv + (*e - zv);
        }
        Ok(q)
    }

    /// `decode`: quantised codes `[T·fq, zquant_dim]` → vertex offsets `[T, 3V]`.
    pub fn decode(&self, codes: &Tensor) -> Result<Tensor, ShapeError> {
        self.decoder.forward(&self.frames(codes)?)
    }

    /// An empty [`PrefixDecoder`] for this autoencoder: exact with `window` `None`, else
    /// windowed (see [`PrefixDecoder::last_frame`]).
    pub fn prefix_decoder(&self, window: Option<usize>) -> PrefixDecoder<'_> {
        PrefixDecoder {
            vq: self,
            window,
            inputs: Vec::new(),
            frames: 0,
            fixed: Vec::new(),
            sum: vec![0.0; self.config.hidden_size],
            sum_sq: vec![0.0; self.config.hidden_size],
            context: vec![LayerContext::default(); self.config.num_hidden_layers],
        }
    }

    /// Codes `[T·fq, zdim]` viewed as frames `[T, fq·zdim]`.
    fn frames(&self, codes: &Tensor) -> Result<Tensor, ShapeError> {
        let code_dim = self.config.code_dim();
        let (rows, _) = codes.dims2("VqAutoEncoder::decode")?;
        if rows == 0 || !rows.is_multiple_of(self.config.face_quan_num) {
            return Err(ShapeError::new(
                "VqAutoEncoder::decode",
                format!(
                    "{rows} codes are not a positive multiple of {} per frame",
                    self.config.face_quan_num
                ),
            ));
        }
        codes
            .clone()
            .reshape([rows / self.config.face_quan_num, code_dim])
    }
}

/// Decodes the last frame of a growing code prefix, as `decode(prefix)[-1]`, without redoing the
/// work that does not change from one frame to the next.
///
/// The `expander` convolution output of frame `t` is final once frame `t + 2` exists (only the
/// last two frames see the replicate padding), so it is computed once and its per-channel sums are
/// kept for the instance norm; the last two frames are recomputed at each call. What follows the
/// norm depends on every frame's statistics and runs on every frame (exact) or on a window of the
/// latest ones (see [`last_frame`](Self::last_frame)).
#[derive(Debug)]
pub struct PrefixDecoder<'a> {
    vq: &'a VqAutoEncoder,
    /// Frames run through the layers after the norm; `None`: all.
    window: Option<usize>,
    /// Convolution inputs of every frame, `[frames, H]`.
    inputs: Vec<f32>,
    frames: usize,
    /// Convolution outputs (after the activation) of the final frames, `[frames − 2, H]`.
    fixed: Vec<f32>,
    /// Per-channel sums of `fixed` and of its squares.
    sum: Vec<f64>,
    sum_sq: Vec<f64>,
    context: Vec<LayerContext>,
}

impl PrefixDecoder<'_> {
    /// Appends one frame's quantised codes (`face_quan_num · zquant_dim` values).
    pub fn push(&mut self, frame_codes: &[f32]) -> Result<(), ShapeError> {
        let code = Tensor::from_vec([1, frame_codes.len()], frame_codes.to_vec())?;
        self.inputs
            .extend_from_slice(self.vq.decoder.conv_input(&code)?.data());
        self.frames += 1;
        let h = self.vq.config.hidden_size;
        let final_rows = self.frames.saturating_sub(2);
        let done = self.fixed.len() / h;
        if final_rows > done {
            let rows =
                self.vq
                    .decoder
                    .expander
                    .conv_rows(&self.inputs, self.frames, done..final_rows)?;
            for row in rows.rows() {
                for (c, &v) in row.iter().enumerate() {
                    self.sum[c] += f64::from(v);
                    self.sum_sq[c] += f64::from(v) * f64::from(v);
                }
            }
            self.fixed.extend_from_slice(rows.data());
        }
        Ok(())
    }

    /// The decoded last frame (offsets, `[3V]`).
    ///
    /// Exact (`window` `None`): `decode(prefix)[-1]`, every frame through the layers after the norm
    /// (only the last row of the last layer is computed).
    ///
    /// Windowed (`Some(w)`, called once per pushed frame): only the last `w` frames run through
    /// the layers after the norm, whose statistics still cover every frame. Their attention also
    /// sees each earlier frame through the keys and values it had, layer by layer, at the call
    /// when it was the oldest frame of the window (its cached "context"); those are the
    /// approximation, since in the exact decode they keep changing as frames are added. The layers
    /// cost O(w) per frame; the attention reads all cached frames, O(w·T) per frame, a small term
    /// at the official sizes.
    pub fn last_frame(&mut self) -> Result<Vec<f32>, ShapeError> {
        let n = self.frames;
        if n == 0 {
            return Err(ShapeError::new(
                "PrefixDecoder::last_frame",
                "no frames pushed",
            ));
        }
        let h = self.vq.config.hidden_size;
        let fixed_rows = self.fixed.len() / h;
        let recent = self
            .vq
            .decoder
            .expander
            .conv_rows(&self.inputs, n, fixed_rows..n)?;
        // Instance-norm statistics over all n frames (biased variance, in f64).
        let (mut sum, mut sum_sq) = (self.sum.clone(), self.sum_sq.clone());
        for row in recent.rows() {
            for (c, &v) in row.iter().enumerate() {
                sum[c] += f64::from(v);
                sum_sq[c] += f64::from(v) * f64::from(v);
            }
        }
        let count = n as f64;
        let stats: Vec<(f64, f64)> = sum
            .iter()
            .zip(&sum_sq)
            .map(|(&s, &q)| {
                let mean = s / count;
                let var = (q / count - mean * mean).max(0.0);
                (mean, 1.0 / (var + 1e-5).sqrt())
            })
            .collect();
        let first = n - self.window.unwrap_or(n).clamp(1, n);
        let mut normed = Vec::with_capacity((n - first) * h);
        for t in first..n {
            let row = if t < fixed_rows {
                &self.fixed[t * h..(t + 1) * h]
            } else {
                recent.row(t - fixed_rows)
            };
            normed.extend(
                row.iter()
                    .zip(&stats)
                    .map(|(&v, &(mean, inv))| ((f64::from(v) - mean) * inv) as f32),
            );
        }
        let normed = Tensor::from_vec([n - first, h], normed)?;
        // Once the window is full its oldest frame leaves it at the next call: keep its keys and
        // values as context.
        let context = self.window.map(|w| (&mut self.context[..], n >= w));
        Ok(self
            .vq
            .decoder
            .after_norm(normed, true, context)?
            .into_vec())
    }
}
