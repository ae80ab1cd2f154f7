//! `facetalk_train.models.speech_encoder`: audio → one feature vector per motion frame.
//!
//! - [`LogMelSpeechEncoder`]: `FrameGather` (motion frame `i` reads the `K` mel frames
//!   `c_i + R − K + 1 .. c_i + R`, `c_i = (100·i) // fps`, zeros outside the utterance, flattened
//!   frame-major) → `input_proj` + GELU → pre-norm layers with the bounded band mask (layer 0 sees
//!   `lookahead_frames` future frames, later layers none; every layer `left_context` past frames;
//!   symmetric ALiBi bias `−m_h·|i − j|`) → `norm`. It runs incrementally
//!   ([`LogMelSpeechEncoder::push`]): mel frames in, each motion frame gathered once its window
//!   has arrived, each layer's output emitted once its look-ahead has arrived.
//! - [`Wav2Vec2SpeechEncoder`]: the Hugging Face layout of [`crate::models::wav2vec2`] under
//!   `speech_encoder.`, its CNN features resampled to the `T` motion frames (whole clips only).

use facetalk_core::ops::{Activation, InvariantLinear};
use facetalk_core::{Tensor, Weights};

use super::config::{LogMelEncoderConfig, Wav2Vec2EncoderConfig};

use super::layers::{
    Band, Bias, Distance, EncoderLayer, EncoderLayerState, LN_EPS, load_linear, neg_alibi_slopes,
    norm_rows,
};
use crate::models::ModelError;
use crate::models::audio::{ClipNormalization, normalize_clip};
use crate::models::layers::LayerNorm;
use crate::models::wav2vec2::Wav2Vec2Model;

/// The log-mel speech encoder (`LogMelSpeechEncoder`).
#[derive(Debug)]
pub struct LogMelSpeechEncoder {
    cfg: LogMelEncoderConfig,
    fps: u32,
    input_proj: InvariantLinear,
    layers: Vec<EncoderLayer>,
    norm: LayerNorm,
    neg_slopes: Vec<f32>,
}

/// The state of a [`LogMelSpeechEncoder`] over a growing utterance.
#[derive(Debug, Default)]
pub struct LogMelEncoderState {
    /// Normalised mel rows from absolute frame `mel_first` on.
    mel: Vec<f32>,
    mel_first: usize,
    /// Mel frames received.
    mel_frames: usize,
    /// Motion frames gathered.
    gathered: usize,
    layers: Vec<EncoderLayerState>,
}

impl LogMelEncoderState {
    /// Positions held in the layers' key/value caches, per layer.
    pub fn held(&self) -> Vec<usize> {
        self.layers.iter().map(EncoderLayerState::held).collect()
    }
}

impl LogMelSpeechEncoder {
    /// Loads `speech_encoder.*` for motion at `fps` frames per second.
    pub fn load(w: &Weights, cfg: &LogMelEncoderConfig, fps: u32) -> Result<Self, ModelError> {
        let w = w.prefix("speech_encoder");
        let d = cfg.d_model;
        Ok(Self {
            input_proj: load_linear(&w.pp("input_proj"), cfg.window_frames * cfg.n_mels, d, true)?,
            layers: (0..cfg.n_layers)
                .map(|i| EncoderLayer::load(&w.pp("layers").pp(i), d, cfg.n_heads, cfg.d_ff))
                .collect::<Result<_, _>>()?,
            norm: LayerNorm::load(&w.pp("norm"), d, LN_EPS)?,
            neg_slopes: neg_alibi_slopes(cfg.n_heads),
            fps: cfg.fps.unwrap_or(fps),
            cfg: cfg.clone(),
        })
    }

    /// Output width.
    pub fn out_dim(&self) -> usize {
        self.cfg.d_model
    }

    /// The configuration.
    pub fn config(&self) -> &LogMelEncoderConfig {
        &self.cfg
    }

    /// Future frames layer `layer` attends (`None`: unbounded).
    fn layer_lookahead(&self, layer: usize) -> Option<usize> {
        self.cfg
            .lookahead_frames
            .map(|f| if layer == 0 { f } else { 0 })
    }

    /// `c_i + R`: the newest mel frame motion frame `i` reads.
    fn newest_mel_frame(&self, i: usize) -> i64 {
        let c = (i as u64 * u64::from(self.cfg.feature_rate) / u64::from(self.fps)) as i64;
        c + self.cfg.right_frames
    }

    /// The mel frames motion frame `i` must have before it can be gathered (`c_i + R + 1`, at
    /// least 0).
    pub fn mel_frames_needed(&self, i: usize) -> usize {
        (self.newest_mel_frame(i) + 1).max(0) as usize
    }

    /// A fresh utterance.
    pub fn start(&self) -> LogMelEncoderState {
        LogMelEncoderState {
            layers: self
                .layers
                .iter()
                .map(|_| EncoderLayerState::default())
                .collect(),
            ..LogMelEncoderState::default()
        }
    }

    /// Appends normalised mel rows (`n_mels` values each), gathers every motion frame below
    /// `frames` (the motion frames of the audio so far) whose mel window has arrived — all of
    /// them when the utterance is `complete`, reading zeros past its end — and returns the
    /// encoder outputs (`d_model` values each) that became final.
    pub fn push(
        &self,
        state: &mut LogMelEncoderState,
        mel: &[f32],
        frames: usize,
        complete: bool,
    ) -> Result<Vec<f32>, ModelError> {
        let (k, n) = (self.cfg.window_frames, self.cfg.n_mels);
        state.mel.extend_from_slice(mel);
        state.mel_frames += mel.len() / n;
        let mut gathered = Vec::new();
        while state.gathered < frames
            && (complete || self.mel_frames_needed(state.gathered) <= state.mel_frames)
        {
            let start = self.newest_mel_frame(state.gathered) - k as i64 + 1;
            for slot in 0..k as i64 {
                let frame = start + slot;
                let held = frame - state.mel_first as i64;
                if frame >= 0 && (frame as usize) < state.mel_frames && held >= 0 {
                    let h = held as usize * n;
                    gathered.extend_from_slice(&state.mel[h..h + n]);
                } else {
                    gathered.extend(std::iter::repeat_n(0.0, n));
                }
            }
            state.gathered += 1;
        }
        // The next frame's window starts at `c + R − K + 1`: older mel rows are not read again.
        let keep = (self.newest_mel_frame(state.gathered) - k as i64 + 1).max(0) as usize;
        let drop = keep.min(state.mel_frames).saturating_sub(state.mel_first);
        if drop > 0 {
            state.mel.drain(..drop * n);
            state.mel_first += drop;
        }
        let mut x = self.input_proj.forward(&gathered)?;
        Activation::GeluErf.apply_slice(&mut x);
        let bias = Bias {
            neg_slopes: &self.neg_slopes,
            distance: Distance::Symmetric,
        };
        for (l, (layer, layer_state)) in self.layers.iter().zip(&mut state.layers).enumerate() {
            let band = Band {
                past: self.cfg.left_context,
                future: self.layer_lookahead(l),
                bias: Some(bias),
            };
            x = layer.push(layer_state, &x, complete, band)?;
        }
        Ok(norm_rows(&self.norm, &x, self.cfg.d_model)?)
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
