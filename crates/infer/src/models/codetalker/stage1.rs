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

use facetalk_core::ops::{self, Activation, Conv1d, PaddingMode, gelu_tanh};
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
    fn forward(&self, mut x: Tensor, last_only: bool) -> Result<Tensor, ShapeError> {
        for (l, (attn, mlp)) in self.layers.iter().enumerate() {
            let only_last = last_only && l + 1 == self.layers.len();
            let normed = attn.norm.forward(&x)?;
            let k = attn.k.forward(&normed)?;
            let v = attn.v.forward(&normed)?;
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
            let mut hidden = mlp.l1.forward(&mlp.norm.forward(&x)?)?;
            for v in hidden.data_mut() {
                *v = gelu_tanh(*v);
            }
            x.add_assign(&mlp.l2.forward(&hidden)?)?;
        }
        Ok(x)
    }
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

    /// All frames, or only the last one with `last_only` (`[1, 3V]`).
    fn forward(&self, codes: &Tensor, last_only: bool) -> Result<Tensor, ShapeError> {
        let x = match &self.decoder_linear_embedding_pre {
            Some(pre) => self.expander.forward(&pre.forward(codes)?)?,
            None => self.expander.forward(codes)?,
        };
        let mut x = self.decoder_linear_embedding.forward(&x)?;
        add_constant_position(&mut x);
        let x = self.decoder_transformer.forward(x, last_only)?;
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
        self.decoder.forward(&self.frames(codes)?, false)
    }

    /// The last row of [`decode`](Self::decode) (`[3V]`), computing only what it depends on.
    pub fn decode_last(&self, codes: &Tensor) -> Result<Vec<f32>, ShapeError> {
        Ok(self.decoder.forward(&self.frames(codes)?, true)?.into_vec())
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
