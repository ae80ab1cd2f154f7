//! `facetalk_train.models.speech_encoder`: audio → one feature vector per motion frame.
//!
//! - [`LogMelSpeechEncoder`]: `FrameGather` (motion frame `i` reads the `K` mel frames
//!   `c_i + R − K + 1 .. c_i + R`, `c_i = (100·i) // fps`, zeros outside the utterance, flattened
//!   frame-major) → `input_proj` + GELU → pre-norm layers with the bounded band mask (layer 0 sees
//!   `lookahead_frames` future frames, later layers none; every layer `left_context` past frames;
//!   symmetric ALiBi bias `−m_h·|i − j|`) → `norm`.
//! - [`Wav2Vec2SpeechEncoder`]: the Hugging Face layout of [`crate::models::wav2vec2`] under
//!   `speech_encoder.`, its CNN features resampled to the `T` motion frames.

use facetalk_core::ops::gelu_erf;
use facetalk_core::{Tensor, Weights};

use super::config::{LogMelEncoderConfig, Wav2Vec2EncoderConfig};
use super::layers::{EncoderLayer, LN_EPS, alibi_slopes, key_range};
use crate::models::ModelError;
use crate::models::audio::{ClipNormalization, normalize_clip};
use crate::models::layers::{LayerNorm, Linear};
use crate::models::wav2vec2::Wav2Vec2Model;

/// The log-mel speech encoder (`LogMelSpeechEncoder`).
#[derive(Debug)]
pub struct LogMelSpeechEncoder {
    cfg: LogMelEncoderConfig,
    fps: u32,
    input_proj: Linear,
    layers: Vec<EncoderLayer>,
    norm: LayerNorm,
    slopes: Vec<f32>,
}

impl LogMelSpeechEncoder {
    /// Loads `speech_encoder.*` for motion at `fps` frames per second.
    pub fn load(w: &Weights, cfg: &LogMelEncoderConfig, fps: u32) -> Result<Self, ModelError> {
        let w = w.prefix("speech_encoder");
        let d = cfg.d_model;
        Ok(Self {
            input_proj: Linear::load(&w.pp("input_proj"), cfg.window_frames * cfg.n_mels, d, true)?,
            layers: (0..cfg.n_layers)
                .map(|i| EncoderLayer::load(&w.pp("layers").pp(i), d, cfg.n_heads, cfg.d_ff))
                .collect::<Result<_, _>>()?,
            norm: LayerNorm::load(&w.pp("norm"), d, LN_EPS)?,
            slopes: alibi_slopes(cfg.n_heads),
            fps: cfg.fps.unwrap_or(fps),
            cfg: cfg.clone(),
        })
    }

    /// Output width.
    pub fn out_dim(&self) -> usize {
        self.cfg.d_model
    }

    /// `FrameGather`: `mel: [M, n_mels]` → `[T, K·n_mels]`.
    pub fn gather(&self, mel: &Tensor, num_frames: usize) -> Tensor {
        let (k, n) = (self.cfg.window_frames, self.cfg.n_mels);
        let m = mel.shape()[0] as i64;
        let mut out = Tensor::zeros([num_frames, k * n]);
        for (i, row) in out.data_mut().chunks_exact_mut(k * n).enumerate() {
            let c = (i as u64 * u64::from(self.cfg.feature_rate) / u64::from(self.fps)) as i64;
            let start = c + self.cfg.right_frames - k as i64 + 1;
            for (slot, dst) in row.chunks_exact_mut(n).enumerate() {
                let frame = start + slot as i64;
                if (0..m).contains(&frame) {
                    dst.copy_from_slice(mel.row(frame as usize));
                }
            }
        }
        out
    }

    /// Future frames layer `layer` attends (`None`: unbounded).
    fn layer_lookahead(&self, layer: usize) -> Option<usize> {
        self.cfg
            .lookahead_frames
            .map(|f| if layer == 0 { f } else { 0 })
    }

    /// The encoder on normalised log-mel `mel: [M, n_mels]`, for `num_frames` motion frames:
    /// `[T, d_model]`.
    pub fn forward(&self, mel: &Tensor, num_frames: usize) -> Result<Tensor, ModelError> {
        let mut x = self.input_proj.forward(&self.gather(mel, num_frames))?;
        for v in x.data_mut() {
            *v = gelu_erf(*v);
        }
        let slopes = &self.slopes;
        for (l, layer) in self.layers.iter().enumerate() {
            let future = self.layer_lookahead(l);
            x = layer.forward(
                &x,
                |i| key_range(i, num_frames, self.cfg.left_context, future),
                |h, i, j| -slopes[h] * i.abs_diff(j) as f32,
            )?;
        }
        Ok(self.norm.forward(&x)?)
    }
}

/// The wav2vec 2.0 speech encoder (`Wav2Vec2SpeechEncoder`).
#[derive(Debug)]
pub struct Wav2Vec2SpeechEncoder {
    model: Wav2Vec2Model,
    do_normalize: bool,
    normalize_eps: f64,
}

/// What the wav2vec 2.0 encoder computed for one clip.
#[derive(Clone, Debug)]
pub struct Wav2Vec2Output {
    /// The normalised input samples.
    pub normalized_audio: Vec<f32>,
    /// The CNN features, `[S, C]`.
    pub cnn_features: Tensor,
    /// The encoder output at the motion rate, `[T, hidden]`.
    pub hidden: Tensor,
}

impl Wav2Vec2SpeechEncoder {
    /// Loads `speech_encoder.*` in the Hugging Face layout.
    pub fn load(w: &Weights, cfg: &Wav2Vec2EncoderConfig) -> Result<Self, ModelError> {
        Ok(Self {
            model: Wav2Vec2Model::load(&cfg.hf(), &w.prefix("speech_encoder"))?,
            do_normalize: cfg.do_normalize,
            normalize_eps: cfg.normalize_eps,
        })
    }

    /// Output width.
    pub fn out_dim(&self) -> usize {
        self.model.config().hidden_size
    }

    /// The encoder on 16 kHz samples for `num_frames` motion frames.
    pub fn forward(
        &self,
        samples: &[f32],
        num_frames: usize,
    ) -> Result<Wav2Vec2Output, ModelError> {
        let normalized_audio = if self.do_normalize {
            normalize_clip(samples, self.normalize_eps, ClipNormalization::Torch)
        } else {
            samples.to_vec()
        };
        let enc = self
            .model
            .forward_resampled(&normalized_audio, num_frames)?;
        Ok(Wav2Vec2Output {
            normalized_audio,
            cnn_features: enc.cnn_features,
            hidden: enc.last_hidden_state,
        })
    }
}
