//! wav2vec 2.0 as FaceFormer and CodeTalker use it: Hugging Face's `Wav2Vec2Model` layout
//! (transformers 4.6.1) with the peers' own `forward(input_values, dataset)`, which adapts the CNN
//! features to the motion frame rate *before* the feature projection.
//!
//! Tensor names are HF's, under the prefix the caller gives (`audio_encoder` in both peers):
//! `feature_extractor.conv_layers.{i}.conv.weight`, `feature_extractor.conv_layers.0.layer_norm.*`
//! (the group norm), `feature_projection.{layer_norm,projection}.*`,
//! `encoder.pos_conv_embed.conv.{weight_g,weight_v,bias}`, `encoder.layer_norm.*`,
//! `encoder.layers.{l}.{attention.{q,k,v,out}_proj,layer_norm,feed_forward.{intermediate,output}_dense,final_layer_norm}.*`.

use facetalk_core::ops::{self, Activation, Conv1d};
use facetalk_core::{ShapeError, Tensor, WeightsPrefix};
use serde::{Deserialize, Serialize};

use super::layers::{LayerNorm, Linear};
use super::{Dataset, ModelError};

/// The fields of Hugging Face's `Wav2Vec2Config` that inference reads, with their names; any other
/// field of an HF `config.json` is ignored. Absent fields take the `facebook/wav2vec2-base-960h`
/// values, the encoder both peers start from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Wav2Vec2Config {
    /// Width of the transformer (768).
    pub hidden_size: usize,
    /// Number of transformer layers (12).
    pub num_hidden_layers: usize,
    /// Attention heads per layer (12).
    pub num_attention_heads: usize,
    /// Width of each feed-forward block (3072).
    pub intermediate_size: usize,
    /// Activation of the feed-forward blocks (`"gelu"`: exact erf GELU).
    pub hidden_act: String,
    /// Epsilon of every layer norm (1e-5).
    pub layer_norm_eps: f32,
    /// Normalisation of the CNN (`"group"`: a group norm on the first convolution only).
    pub feat_extract_norm: String,
    /// Activation of the CNN and the positional convolution (`"gelu"`).
    pub feat_extract_activation: String,
    /// Output channels of each convolution (7 × 512).
    pub conv_dim: Vec<usize>,
    /// Stride of each convolution (5, 2, 2, 2, 2, 2, 2).
    pub conv_stride: Vec<usize>,
    /// Kernel size of each convolution (10, 3, 3, 3, 3, 2, 2).
    pub conv_kernel: Vec<usize>,
    /// Whether the convolutions have biases (false).
    pub conv_bias: bool,
    /// Kernel size of the positional convolution (128).
    pub num_conv_pos_embeddings: usize,
    /// Groups of the positional convolution (16).
    pub num_conv_pos_embedding_groups: usize,
    /// Pre-norm transformer layers (`true` in the large "stable layer norm" models; false here).
    pub do_stable_layer_norm: bool,
}

impl Default for Wav2Vec2Config {
    fn default() -> Self {
        Self {
            hidden_size: 768,
            num_hidden_layers: 12,
            num_attention_heads: 12,
            intermediate_size: 3072,
            hidden_act: "gelu".into(),
            layer_norm_eps: 1e-5,
            feat_extract_norm: "group".into(),
            feat_extract_activation: "gelu".into(),
            conv_dim: vec![512; 7],
            conv_stride: vec![5, 2, 2, 2, 2, 2, 2],
            conv_kernel: vec![10, 3, 3, 3, 3, 2, 2],
            conv_bias: false,
            num_conv_pos_embeddings: 128,
            num_conv_pos_embedding_groups: 16,
            do_stable_layer_norm: false,
        }
    }
}

impl Wav2Vec2Config {
    /// Checks that the configuration is one this port runs (the peers' post-norm, group-norm
    /// layout) and that its sizes fit together.
    pub fn validate(&self) -> Result<(), ModelError> {
        if self.do_stable_layer_norm {
            return Err(ModelError::Unsupported(
                "wav2vec2 with do_stable_layer_norm=true (pre-norm layers)".into(),
            ));
        }
        if self.feat_extract_norm != "group" {
            return Err(ModelError::Unsupported(format!(
                "wav2vec2 feat_extract_norm {:?} (only \"group\")",
                self.feat_extract_norm
            )));
        }
        let layers = self.conv_dim.len();
        if layers == 0 || self.conv_stride.len() != layers || self.conv_kernel.len() != layers {
            return Err(ModelError::Config(format!(
                "wav2vec2 conv_dim, conv_stride and conv_kernel must have the same non-zero \
                 length, got {}, {} and {}",
                layers,
                self.conv_stride.len(),
                self.conv_kernel.len()
            )));
        }
        if self.conv_stride.contains(&0) || self.conv_kernel.contains(&0) {
            return Err(ModelError::Config(
                "wav2vec2 conv strides and kernels must be positive".into(),
            ));
        }
        let heads = self.num_attention_heads;
        let groups = self.num_conv_pos_embedding_groups;
        if heads == 0 || !self.hidden_size.is_multiple_of(heads) {
            return Err(ModelError::Config(format!(
                "wav2vec2 hidden_size {} is not a multiple of num_attention_heads {heads}",
                self.hidden_size
            )));
        }
        if groups == 0
            || !self.hidden_size.is_multiple_of(groups)
            || self.num_conv_pos_embeddings == 0
        {
            return Err(ModelError::Config(format!(
                "wav2vec2 hidden_size {} does not fit a positional convolution of kernel {} in \
                 {groups} groups",
                self.hidden_size, self.num_conv_pos_embeddings
            )));
        }
        activation(&self.hidden_act)?;
        activation(&self.feat_extract_activation)?;
        Ok(())
    }

    /// Number of CNN frames (≈ 50 Hz) for `samples` input samples: ⌊(L − k)/s⌋ + 1 per layer,
    /// 0 if the input is shorter than the receptive field.
    pub fn cnn_frames(&self, samples: usize) -> usize {
        let mut len = samples;
        for (&k, &s) in self.conv_kernel.iter().zip(&self.conv_stride) {
            if len < k {
                return 0;
            }
            len = (len - k) / s + 1;
        }
        len
    }
}

/// An HF `ACT2FN` name as a kernel activation.
fn activation(name: &str) -> Result<Activation, ModelError> {
    match name {
        "gelu" => Ok(Activation::GeluErf),
        "gelu_new" => Ok(Activation::GeluTanh),
        "relu" => Ok(Activation::Relu),
        other => Err(ModelError::Unsupported(format!(
            "wav2vec2 activation {other:?} (only gelu, gelu_new, relu)"
        ))),
    }
}

/// What the audio encoder computed, stage by stage (each time-major, `[frames, channels]`).
#[derive(Clone, Debug)]
pub struct AudioEncoding {
    /// Output of `feature_extractor` (the CNN), `[S, conv_dim[-1]]`, before any length handling.
    pub cnn_features: Tensor,
    /// Output of `feature_projection`, `[S', hidden]`, after the dataset's length handling.
    pub feature_projection: Tensor,
    /// The encoder's `last_hidden_state`, `[S', hidden]`.
    pub last_hidden_state: Tensor,
}

/// One convolution of the feature extractor (`feature_extractor.conv_layers.{i}`).
#[derive(Debug)]
struct ConvLayer {
    weight: Tensor,
    bias: Option<Tensor>,
    /// The group norm of layer 0 (one group per channel), `layer_norm.{weight,bias}`.
    group_norm: Option<(Tensor, Tensor)>,
    stride: usize,
}

/// Input columns processed per convolution call, bounding the im2col buffer (`C_in·K` rows by this
/// many columns) to about 16 MiB on long inputs.
const IM2COL_MAX_ELEMENTS: usize = 1 << 22;

impl ConvLayer {
    /// `x: [C_in, T]` → `[C_out, T']`, computed in chunks of output steps so that the im2col
    /// buffer stays small on long audio (the convolutions have no padding, so chunks are
    /// independent).
    fn conv(&self, x: &Tensor) -> Result<Tensor, ShapeError> {
        let (c_in, steps) = x.dims2("wav2vec2 conv")?;
        let kernel = self.weight.last_dim();
        let c_out = self.weight.shape()[0];
        let spec = Conv1d {
            stride: self.stride,
            ..Conv1d::default()
        };
        let out_steps = spec.output_len(steps, kernel);
        let chunk = (IM2COL_MAX_ELEMENTS / (c_in * kernel).max(1)).max(64);
        if out_steps <= chunk {
            return ops::conv1d(x, &self.weight, self.bias.as_ref(), &spec);
        }
        let mut out = vec![0.0f32; c_out * out_steps];
        let mut start = 0;
        while start < out_steps {
            let end = (start + chunk).min(out_steps);
            let (in_start, in_end) = (start * self.stride, (end - 1) * self.stride + kernel);
            let mut slice = Vec::with_capacity(c_in * (in_end - in_start));
            for row in x.rows() {
                slice.extend_from_slice(&row[in_start..in_end]);
            }
            let part = Tensor::from_vec([c_in, in_end - in_start], slice)?;
            let y = ops::conv1d(&part, &self.weight, self.bias.as_ref(), &spec)?;
            for (dst, src) in out.chunks_exact_mut(out_steps).zip(y.rows()) {
                dst[start..end].copy_from_slice(src);
            }
            start = end;
        }
        Tensor::from_vec([c_out, out_steps], out)
    }
}

/// `feature_extractor`: the convolutions that turn 16 kHz samples into ≈ 50 Hz features.
#[derive(Debug)]
struct FeatureExtractor {
    conv_layers: Vec<ConvLayer>,
    activation: Activation,
}

impl FeatureExtractor {
    fn load(cfg: &Wav2Vec2Config, w: &WeightsPrefix<'_>) -> Result<Self, ModelError> {
        let mut conv_layers = Vec::with_capacity(cfg.conv_dim.len());
        let mut c_in = 1;
        for (i, ((&c_out, &k), &stride)) in cfg
            .conv_dim
            .iter()
            .zip(&cfg.conv_kernel)
            .zip(&cfg.conv_stride)
            .enumerate()
        {
            let layer = w.pp("conv_layers").pp(i);
            let conv = layer.pp("conv");
            let group_norm = if i == 0 {
                let norm = layer.pp("layer_norm");
                Some((norm.get("weight", &[c_out])?, norm.get("bias", &[c_out])?))
            } else {
                None
            };
            conv_layers.push(ConvLayer {
                weight: conv.get("weight", &[c_out, c_in, k])?,
                bias: if cfg.conv_bias {
                    Some(conv.get("bias", &[c_out])?)
                } else {
                    None
                },
                group_norm,
                stride,
            });
            c_in = c_out;
        }
        Ok(Self {
            conv_layers,
            activation: activation(&cfg.feat_extract_activation)?,
        })
    }

    /// `samples` → `[S, C]` (time-major).
    fn forward(&self, samples: &[f32]) -> Result<Tensor, ShapeError> {
        let mut x = Tensor::from_vec([1, samples.len()], samples.to_vec())?;
        for layer in &self.conv_layers {
            x = layer.conv(&x)?;
            if let Some((weight, bias)) = &layer.group_norm {
                let channels = weight.len();
                x = ops::group_norm(&x, channels, Some(weight), Some(bias), 1e-5)?;
            }
            self.activation.apply(&mut x);
        }
        x.transpose()
    }
}

/// The weight-normed positional convolution `encoder.pos_conv_embed`, with `weight_g` and
/// `weight_v` fused at load: `w[:, :, k] = g[k]·v[:, :, k] / ‖v[:, :, k]‖` (`dim=2`).
#[derive(Debug)]
struct PositionalConvEmbedding {
    weight: Tensor,
    bias: Tensor,
    groups: usize,
    activation: Activation,
}

impl PositionalConvEmbedding {
    fn load(cfg: &Wav2Vec2Config, w: &WeightsPrefix<'_>) -> Result<Self, ModelError> {
        let h = cfg.hidden_size;
        let k = cfg.num_conv_pos_embeddings;
        let groups = cfg.num_conv_pos_embedding_groups;
        let g = w.get("weight_g", &[1, 1, k])?;
        let mut weight = w.get("weight_v", &[h, h / groups, k])?;
        // torch's `_weight_norm(v, g, dim=2)`: v · (g / ‖v‖), the norm over dims 0 and 1 per tap.
        let mut norms = vec![0.0f64; k];
        for (i, v) in weight.data().iter().enumerate() {
            norms[i % k] += f64::from(*v) * f64::from(*v);
        }
        let factors: Vec<f32> = norms
            .iter()
            .zip(g.data())
            .map(|(n, g)| g / (n.sqrt() as f32))
            .collect();
        for (i, v) in weight.data_mut().iter_mut().enumerate() {
            *v *= factors[i % k];
        }
        Ok(Self {
            weight,
            bias: w.get("bias", &[h])?,
            groups,
            activation: activation(&cfg.feat_extract_activation)?,
        })
    }

    /// `x: [T, H]` → the positional term `[T, H]`: the convolution (padding k/2), `SamePad` (drops
    /// the last step when k is even) and the activation.
    fn forward(&self, x: &Tensor) -> Result<Tensor, ShapeError> {
        let (steps, _) = x.dims2("pos_conv_embed")?;
        let k = self.weight.last_dim();
        let spec = Conv1d {
            groups: self.groups,
            ..Conv1d::default()
        }
        .with_padding(k / 2, ops::PaddingMode::Zeros);
        let y = ops::conv1d(&x.transpose()?, &self.weight, Some(&self.bias), &spec)?;
        let out_steps = y.last_dim();
        let mut kept = Vec::with_capacity(y.shape()[0] * steps);
        for row in y.rows() {
            kept.extend(
                row[..steps.min(out_steps)]
                    .iter()
                    .map(|&v| self.activation.eval(v)),
            );
        }
        Tensor::from_vec([y.shape()[0], steps.min(out_steps)], kept)?.transpose()
    }
}

/// One post-norm encoder layer (`encoder.layers.{l}`).
#[derive(Debug)]
struct EncoderLayer {
    q_proj: Linear,
    k_proj: Linear,
    v_proj: Linear,
    out_proj: Linear,
    layer_norm: LayerNorm,
    intermediate_dense: Linear,
    output_dense: Linear,
    final_layer_norm: LayerNorm,
    heads: usize,
    activation: Activation,
}

impl EncoderLayer {
    fn load(cfg: &Wav2Vec2Config, w: &WeightsPrefix<'_>) -> Result<Self, ModelError> {
        let h = cfg.hidden_size;
        let attention = w.pp("attention");
        let ff = w.pp("feed_forward");
        Ok(Self {
            q_proj: Linear::load(&attention.pp("q_proj"), h, h, true)?,
            k_proj: Linear::load(&attention.pp("k_proj"), h, h, true)?,
            v_proj: Linear::load(&attention.pp("v_proj"), h, h, true)?,
            out_proj: Linear::load(&attention.pp("out_proj"), h, h, true)?,
            layer_norm: LayerNorm::load(&w.pp("layer_norm"), h, cfg.layer_norm_eps)?,
            intermediate_dense: Linear::load(
                &ff.pp("intermediate_dense"),
                h,
                cfg.intermediate_size,
                true,
            )?,
            output_dense: Linear::load(&ff.pp("output_dense"), cfg.intermediate_size, h, true)?,
            final_layer_norm: LayerNorm::load(&w.pp("final_layer_norm"), h, cfg.layer_norm_eps)?,
            heads: cfg.num_attention_heads,
            activation: activation(&cfg.hidden_act)?,
        })
    }

    /// `x = LN(x + MHA(x)); x = LN_final(x + FFN(x))`, attention unmasked over the whole clip.
    fn forward(&self, x: &Tensor) -> Result<Tensor, ShapeError> {
        let head_dim = x.last_dim() / self.heads;
        // HF scales the projected queries before the product, as `q_proj(x) * head_dim^-0.5`.
        let mut q = self.q_proj.forward(x)?;
        q.scale((head_dim as f32).powf(-0.5));
        let k = self.k_proj.forward(x)?;
        let v = self.v_proj.forward(x)?;
        let attn = ops::scaled_dot_product_attention(&q, &k, &v, self.heads, 1.0, None)?;
        let mut h = self.out_proj.forward(&attn)?;
        h.add_assign(x)?;
        let h = self.layer_norm.forward(&h)?;
        let mut ff = self.intermediate_dense.forward(&h)?;
        self.activation.apply(&mut ff);
        let mut out = self.output_dense.forward(&ff)?;
        out.add_assign(&h)?;
        self.final_layer_norm.forward(&out)
    }
}

/// The wav2vec 2.0 model: CNN, feature projection and transformer encoder.
#[derive(Debug)]
pub struct Wav2Vec2Model {
    config: Wav2Vec2Config,
    feature_extractor: FeatureExtractor,
    projection_norm: LayerNorm,
    projection: Linear,
    pos_conv_embed: PositionalConvEmbedding,
    encoder_norm: LayerNorm,
    layers: Vec<EncoderLayer>,
}

impl Wav2Vec2Model {
    /// Loads every tensor under `w` (e.g. `weights.prefix("audio_encoder")`), checking its shape.
    pub fn load(cfg: &Wav2Vec2Config, w: &WeightsPrefix<'_>) -> Result<Self, ModelError> {
        cfg.validate()?;
        let h = cfg.hidden_size;
        let c = *cfg.conv_dim.last().unwrap_or(&0);
        let proj = w.pp("feature_projection");
        let encoder = w.pp("encoder");
        Ok(Self {
            config: cfg.clone(),
            feature_extractor: FeatureExtractor::load(cfg, &w.pp("feature_extractor"))?,
            projection_norm: LayerNorm::load(&proj.pp("layer_norm"), c, cfg.layer_norm_eps)?,
            projection: Linear::load(&proj.pp("projection"), c, h, true)?,
            pos_conv_embed: PositionalConvEmbedding::load(
                cfg,
                &encoder.pp("pos_conv_embed").pp("conv"),
            )?,
            encoder_norm: LayerNorm::load(&encoder.pp("layer_norm"), h, cfg.layer_norm_eps)?,
            layers: (0..cfg.num_hidden_layers)
                .map(|l| EncoderLayer::load(cfg, &encoder.pp("layers").pp(l)))
                .collect::<Result<_, _>>()?,
        })
    }

    /// The configuration the model was loaded with.
    pub fn config(&self) -> &Wav2Vec2Config {
        &self.config
    }

    /// The peers' `audio_encoder(input_values, dataset)` at inference (`frame_num=None`), on
    /// normalised 16 kHz audio.
    ///
    /// After the CNN, BIWI drops the last frame when their count is odd; VOCASET resamples the
    /// 50 Hz features to `int(S/50·30)` frames at 30 Hz ([`Dataset::hidden_frames`]) by linear
    /// interpolation with aligned corners. Fails when no motion frame results.
    pub fn forward(
        &self,
        input_values: &[f32],
        dataset: Dataset,
    ) -> Result<AudioEncoding, ModelError> {
        let samples = input_values.len();
        let s = self.config.cnn_frames(samples);
        let frames = dataset.hidden_frames(s);
        if dataset.motion_frames(frames) == 0 {
            return Err(ModelError::AudioTooShort { samples });
        }
        let cnn_features = self.feature_extractor.forward(input_values)?;
        let adapted = match dataset {
            Dataset::Biwi => cnn_features.slice_rows(0, frames)?,
            Dataset::Vocaset => ops::linear_interpolate_time(&cnn_features, frames)?,
        };
        self.encode_adapted(cnn_features, &adapted)
    }

    /// The encoder with the CNN features resampled to exactly `frames` frames by linear
    /// interpolation with aligned corners (what the two-stage model's wav2vec2 encoder does, with
    /// `frames` the motion frame count), on normalised 16 kHz audio. Fails when the audio is
    /// shorter than the CNN's receptive field.
    pub fn forward_resampled(
        &self,
        input_values: &[f32],
        frames: usize,
    ) -> Result<AudioEncoding, ModelError> {
        let samples = input_values.len();
        if self.config.cnn_frames(samples) == 0 {
            return Err(ModelError::AudioTooShort { samples });
        }
        let cnn_features = self.feature_extractor.forward(input_values)?;
        let adapted = ops::linear_interpolate_time(&cnn_features, frames)?;
        self.encode_adapted(cnn_features, &adapted)
    }

    /// Feature projection and transformer on CNN features already at the output rate.
    fn encode_adapted(
        &self,
        cnn_features: Tensor,
        adapted: &Tensor,
    ) -> Result<AudioEncoding, ModelError> {
        let feature_projection = self
            .projection
            .forward(&self.projection_norm.forward(adapted)?)?;
        let mut x = self.pos_conv_embed.forward(&feature_projection)?;
        x.add_assign(&feature_projection)?;
        let mut x = self.encoder_norm.forward(&x)?;
        for layer in &self.layers {
            x = layer.forward(&x)?;
        }
        Ok(AudioEncoding {
            cnn_features,
            feature_projection,
            last_hidden_state: x,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base_config_frames_and_validation() {
        let cfg = Wav2Vec2Config::default();
        cfg.validate().unwrap();
        assert_eq!(cfg.cnn_frames(16_000), 49);
        assert_eq!(cfg.cnn_frames(80_000), 249);
        assert_eq!(cfg.cnn_frames(399), 0);
        assert_eq!(cfg.cnn_frames(400), 1);
        let stable = Wav2Vec2Config {
            do_stable_layer_norm: true,
            ..Wav2Vec2Config::default()
        };
        assert!(matches!(stable.validate(), Err(ModelError::Unsupported(_))));
        let odd = Wav2Vec2Config {
            conv_stride: vec![5],
            ..Wav2Vec2Config::default()
        };
        assert!(matches!(odd.validate(), Err(ModelError::Config(_))));
    }

    #[test]
    fn hf_config_fields_parse_and_unknown_ones_are_ignored() {
        let cfg: Wav2Vec2Config =
            serde_json::from_str(r#"{"hidden_size": 64, "vocab_size": 32, "conv_bias": true}"#)
                .unwrap();
        assert_eq!(cfg.hidden_size, 64);
        assert!(cfg.conv_bias);
        assert_eq!(cfg.num_hidden_layers, 12);
    }
}
