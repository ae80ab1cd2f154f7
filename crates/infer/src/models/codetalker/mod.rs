//! CodeTalker (`Doubiiu/CodeTalker`): stage 2 (`models/stage2.py`, `CodeTalker.predict`) maps
//! speech to codes of the stage-1 VQ-VAE motion prior ([`stage1`]) one frame at a time, feeding
//! each decoded frame back.
//!
//! Stage-2 tensor names are the official ones (`audio_encoder.*`, `audio_feature_map`,
//! `vertice_map`, `transformer_decoder.layers.{l}.*`, `feat_map`, `learnable_style_emb`); the
//! stage-1 tensors are under `autoencoder.`, as in the runtime model. `PPE.pe` is recomputed.
//!
//! # The fed-back frame, exact and fast
//! At step `i` the official loop quantises the stage-2 output of the whole prefix, decodes it with
//! the stage-1 decoder and feeds back the last decoded frame (at step 0 the single frame's codes
//! are duplicated, so the instance norm sees two identical frames and outputs 0: the first
//! fed-back frame is a constant). Stage 2 is causal, so its key/value cache is exact; the stage-1
//! decoder is not (bidirectional attention, instance-norm statistics over the prefix, replicate
//! padding). Both modes run it through a [`stage1::PrefixDecoder`], which computes each frame's
//! convolution once and keeps the instance-norm sums:
//! - [`CodeTalkerMode::Exact`] runs every prefix frame through the layers after the norm at every
//!   step (only the last row of the last layer), as the official code's re-decode computes it; the
//!   cost grows with the square of the length.
//! - [`CodeTalkerMode::Fast`] runs only the last `window` frames through them; older frames enter
//!   the attention through cached keys and values. An approximation, O(window) layer work per
//!   frame; see [`CodeTalkerMode::DEFAULT_WINDOW`] for its measured error.
//!
//! The final motion is, in both modes, the official full decode of all codes.

pub mod stage1;

use facetalk_core::{Tensor, WeightsPrefix};
use serde::{Deserialize, Serialize};

use self::stage1::{Stage1Config, VqAutoEncoder};
use super::decoder::{PeriodicPositionalEncoding, TransformerDecoder};
use super::layers::Linear;
use super::peer::PeerConfig;
use super::wav2vec2::{AudioEncoding, Wav2Vec2Model};
use super::{ModelError, StyleSelection};

/// CodeTalker's architecture: the stage-1 autoencoder and the stage-2 sizes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Config {
    /// The VQ-VAE.
    pub stage1: Stage1Config,
    /// The speech-to-code transformer.
    pub stage2: Stage2Config,
}

/// The stage-2 sizes (the official config keys).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Stage2Config {
    /// Decoder width (1024 officially).
    pub feature_dim: usize,
    /// Decoder heads (must be 4: the biased mask is built for 4).
    pub n_head: usize,
    /// Decoder layers (6 for VOCASET, 12 for BIWI).
    pub num_layers: usize,
    /// Feed-forward width; `None` means the official `2·feature_dim`.
    #[serde(default)]
    pub dim_feedforward: Option<usize>,
    /// Vertex coordinates per frame, `3·V` (equal to stage 1's `in_dim`).
    pub vertice_dim: usize,
}

/// How CodeTalker decodes the frame it feeds back at each step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum CodeTalkerMode {
    /// As the official `predict`: the whole prefix is re-decoded at every step.
    #[default]
    Exact,
    /// Only the last `window` frames of the prefix are decoded (`window` ≥ 2); for clips of at
    /// most `window` frames this is identical to `Exact`.
    Fast {
        /// Frames decoded per step.
        window: usize,
    },
}

impl CodeTalkerMode {
    /// The window of [`CodeTalkerMode::fast`], in frames.
    ///
    /// At the official sizes a fast step is bound by reading the weights (≈ 0.5 GB per frame for
    /// stage 2, `vertice_map` and the stage-1 layers, whatever the window), not by arithmetic: on a
    /// shared 2-vCPU machine, 5 s of speech (149 frames) took 13.9 s with window 2, 18.9 s with 8,
    /// 18.5 s with 16 and 21.7 s with 32 (exact: 35 s). So the window is as large as comes almost
    /// free. Measured with `examples/codetalker_fast_error.rs` on the peer fixtures (random weights,
    /// mean |offset| ≈ 0.07–0.08; no trained checkpoint was available), window 16, clip_3p0s
    /// (89 / 74 frames) and 20 s (599 / 499 frames):
    ///
    /// | model | teacher-forced mean / max \|Δ\| | closed-loop mean \|Δ\|, codes equal |
    /// |---|---|---|
    /// | codetalker_vocaset, 3 s | 6.3e-3 / 3.8e-2 | 3.1e-2, 85 % |
    /// | codetalker_vocaset, 20 s | 7.9e-3 / 6.9e-2 | 3.4e-2, 81 % |
    /// | codetalker_biwi, 3 s | 5.1e-3 / 3.5e-2 | 1.4e-2, 96 % |
    /// | codetalker_biwi, 20 s | 4.7e-3 / 3.6e-2 | 3.2e-2, 84 % |
    ///
    /// Teacher-forced: the fed-back frame decoded from the exact code prefix, windowed against
    /// exact (the approximation itself; window 8 gives 1.5–2 times these, 32 about half).
    /// Closed-loop: a whole fast run against the exact one, where the first changed code changes
    /// all that follows, which with random weights is most codes after it. Without the cached keys
    /// and values of older frames the teacher-forced error was about 4 times larger.
    pub const DEFAULT_WINDOW: usize = 16;

    /// Fast mode with [`Self::DEFAULT_WINDOW`].
    pub fn fast() -> Self {
        Self::Fast {
            window: Self::DEFAULT_WINDOW,
        }
    }
}

/// Everything CodeTalker computes on one clip, for inspection and parity checks.
#[derive(Clone, Debug)]
pub struct CodeTalkerTrace {
    /// The audio encoder's stages.
    pub audio: AudioEncoding,
    /// The decoder memory `audio_feature_map(last_hidden_state)`, `[S', d]`.
    pub audio_feature_map: Tensor,
    /// The decoder input of every position, `PPE([style, fed-back tokens…])`, `[T, d]`.
    pub decoder_inputs: Tensor,
    /// The code of every chunk, `T·face_quan_num` (chunk `c` of frame `t` at `t·fq + c`).
    pub code_indices: Vec<usize>,
    /// Row `i`: the decoded frame step `i` fed back (offsets; row `T − 1` is the last frame of the
    /// final decode, which the official loop computes but does not use), `[T, 3V]`.
    pub feedback_offsets: Tensor,
    /// The predicted vertex offsets from the template (the final decode of all codes), `[T, 3V]`.
    pub offsets: Tensor,
}

/// A loaded CodeTalker (stage 2 with its stage-1 autoencoder).
#[derive(Debug)]
pub struct CodeTalker {
    dataset: super::Dataset,
    audio_encoder: Wav2Vec2Model,
    audio_feature_map: Linear,
    vertice_map: Linear,
    ppe: PeriodicPositionalEncoding,
    transformer_decoder: TransformerDecoder,
    feat_map: Linear,
    learnable_style_emb: Tensor,
    autoencoder: VqAutoEncoder,
}

impl CodeTalker {
    /// Loads CodeTalker with the sizes of `cfg` and the dataset, period, subjects and wav2vec2
    /// configuration of `peer`, every tensor under `w` checked by name and shape.
    pub fn load(
        peer: &PeerConfig,
        cfg: &Config,
        w: &WeightsPrefix<'_>,
    ) -> Result<Self, ModelError> {
        let s2 = &cfg.stage2;
        let d = s2.feature_dim;
        if s2.vertice_dim != cfg.stage1.in_dim {
            return Err(ModelError::Config(format!(
                "stage-2 vertice_dim {} differs from stage-1 in_dim {}",
                s2.vertice_dim, cfg.stage1.in_dim
            )));
        }
        let subjects = peer.train_subjects.len();
        Ok(Self {
            dataset: peer.dataset,
            audio_encoder: Wav2Vec2Model::load(&peer.wav2vec2, &w.pp("audio_encoder"))?,
            audio_feature_map: Linear::load(
                &w.pp("audio_feature_map"),
                peer.wav2vec2.hidden_size,
                d,
                true,
            )?,
            vertice_map: Linear::load(&w.pp("vertice_map"), s2.vertice_dim, d, true)?,
            ppe: PeriodicPositionalEncoding::new(d, peer.period),
            transformer_decoder: TransformerDecoder::load(
                &w.pp("transformer_decoder"),
                d,
                s2.n_head,
                s2.dim_feedforward.unwrap_or(2 * d),
                s2.num_layers,
                peer.period,
                peer.dataset,
            )?,
            feat_map: Linear::load(&w.pp("feat_map"), d, cfg.stage1.code_dim(), false)?,
            learnable_style_emb: w.pp("learnable_style_emb").get("weight", &[subjects, d])?,
            autoencoder: VqAutoEncoder::load(&cfg.stage1, &w.pp("autoencoder"))?,
        })
    }

    /// The stage-1 autoencoder.
    pub fn autoencoder(&self) -> &VqAutoEncoder {
        &self.autoencoder
    }

    /// The style embedding: `learnable_style_emb[first]`, or for a mix
    /// `emb[first]·w + emb[second]·(1 − w)`, as the official `predict` computes it.
    pub fn style_embedding(&self, style: &StyleSelection) -> Result<Vec<f32>, ModelError> {
        let subjects = self.learnable_style_emb.shape()[0];
        let parts = style.components(subjects)?;
        let mut emb = vec![0.0f32; self.learnable_style_emb.last_dim()];
        match parts[..] {
            [(i, _)] => emb.copy_from_slice(self.learnable_style_emb.row(i)),
            _ => {
                for (i, w) in parts {
                    for (e, v) in emb.iter_mut().zip(self.learnable_style_emb.row(i)) {
                        *e += v * w;
                    }
                }
            }
        }
        Ok(emb)
    }

    /// The official `predict` on normalised 16 kHz audio, with the fed-back frames decoded as
    /// `mode` says.
    pub fn forward(
        &self,
        input_values: &[f32],
        style: &StyleSelection,
        mode: CodeTalkerMode,
    ) -> Result<CodeTalkerTrace, ModelError> {
        let window = match mode {
            CodeTalkerMode::Exact => None,
            CodeTalkerMode::Fast { window } if window >= 2 => Some(window),
            CodeTalkerMode::Fast { window } => {
                return Err(ModelError::Config(format!(
                    "the fast-mode window must be at least 2 frames, got {window}"
                )));
            }
        };
        let style = self.style_embedding(style)?;
        let audio = self.audio_encoder.forward(input_values, self.dataset)?;
        let memory = self.audio_feature_map.forward(&audio.last_hidden_state)?;
        let frames = self.dataset.motion_frames(memory.shape()[0]);
        let s1 = self.autoencoder.config();
        let (fq, zdim) = (s1.face_quan_num, s1.zquant_dim);
        let d = style.len();
        let v3 = self.vertice_map.in_features();

        let mut state = self.transformer_decoder.start(&memory)?;
        let mut prefix = self.autoencoder.prefix_decoder(window);
        let mut decoder_inputs = Vec::with_capacity(frames * d);
        let mut code_indices = Vec::with_capacity(frames * fq);
        let mut codes = Vec::with_capacity(frames * fq * zdim);
        let mut feedback = Vec::with_capacity(frames * v3);
        let mut token = style.clone();
        for i in 0..frames {
            let tgt = self.ppe.add(&token, i);
            let out = self.transformer_decoder.step(&mut state, &tgt)?;
            decoder_inputs.extend_from_slice(&tgt);
            let z = Tensor::from_vec([fq, zdim], self.feat_map.forward_row(&out)?)?;
            let q = self.autoencoder.quantize(&z)?;
            code_indices.extend_from_slice(&q.indices);
            codes.extend_from_slice(q.vectors.data());
            if i + 1 == frames {
                break;
            }
            prefix.push(q.vectors.data())?;
            // At step 0 the official code decodes the frame twice over (InstanceNorm needs two
            // frames); the norm then outputs exactly 0, as it does for the single frame here.
            let fed = prefix.last_frame()?;
            token = self.vertice_map.forward_row(&fed)?;
            for (t, s) in token.iter_mut().zip(&style) {
                *t += s;
            }
            feedback.extend(fed);
        }
        let codes = Tensor::from_vec([frames * fq, zdim], codes)?;
        let offsets = self.autoencoder.decode(&codes)?;
        feedback.extend_from_slice(offsets.row(frames - 1));
        Ok(CodeTalkerTrace {
            audio,
            audio_feature_map: memory,
            decoder_inputs: Tensor::from_vec([frames, d], decoder_inputs)?,
            code_indices,
            feedback_offsets: Tensor::from_vec([frames, v3], feedback)?,
            offsets,
        })
    }
}
