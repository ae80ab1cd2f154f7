//! FaceFormer (`EvelynFan/FaceFormer`, `Faceformer.predict`): wav2vec2 audio features, one
//! post-norm transformer decoder layer with the biased causal mask and the alignment mask, and a
//! linear vertex head whose last output is fed back through `vertice_map`.
//!
//! Tensor names are the official ones: `audio_encoder.*` ([`Wav2Vec2Model`]),
//! `audio_feature_map`, `vertice_map`, `transformer_decoder.layers.{l}.*`, `vertice_map_r`,
//! `obj_vector`. The `PPE.pe` buffer is recomputed, not read.

use facetalk_core::{Tensor, WeightsPrefix};
use serde::{Deserialize, Serialize};

use super::decoder::{PeriodicPositionalEncoding, TransformerDecoder};
use super::layers::Linear;
use super::peer::PeerConfig;
use super::wav2vec2::{AudioEncoding, Wav2Vec2Model};
use super::{ModelError, StyleSelection};

/// FaceFormer's architecture sizes (its `args`; the decoder sizes are fixed in the official code,
/// and recorded here for completeness).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Config {
    /// Decoder width `d` (`feature_dim`: 64 for VOCASET, 128 for BIWI).
    pub feature_dim: usize,
    /// Vertex coordinates per frame, `3·V` (`vertice_dim`).
    pub vertice_dim: usize,
    /// Decoder heads (4 in the official code).
    #[serde(default = "four")]
    pub n_head: usize,
    /// Decoder layers (1 in the official code).
    #[serde(default = "one")]
    pub num_layers: usize,
    /// Feed-forward width of the decoder; `None` means the official `2·feature_dim`.
    #[serde(default)]
    pub dim_feedforward: Option<usize>,
}

fn four() -> usize {
    4
}

fn one() -> usize {
    1
}

/// Everything FaceFormer computes on one clip, for inspection and parity checks.
#[derive(Clone, Debug)]
pub struct FaceFormerTrace {
    /// The audio encoder's stages.
    pub audio: AudioEncoding,
    /// The decoder memory `audio_feature_map(last_hidden_state)`, `[S', d]`.
    pub audio_feature_map: Tensor,
    /// The decoder input of every position, `PPE([style, fed-back tokens…])`, `[T, d]`.
    pub decoder_inputs: Tensor,
    /// The predicted vertex offsets from the template, `[T, 3V]`.
    pub offsets: Tensor,
}

/// A loaded FaceFormer.
#[derive(Debug)]
pub struct FaceFormer {
    dataset: super::Dataset,
    audio_encoder: Wav2Vec2Model,
    audio_feature_map: Linear,
    vertice_map: Linear,
    ppe: PeriodicPositionalEncoding,
    transformer_decoder: TransformerDecoder,
    vertice_map_r: Linear,
    obj_vector: Linear,
    subjects: usize,
}

impl FaceFormer {
    /// Loads FaceFormer with the sizes of `cfg` and the dataset, period, subjects and wav2vec2
    /// configuration of `peer`, every tensor under `w` checked by name and shape.
    pub fn load(
        peer: &PeerConfig,
        cfg: &Config,
        w: &WeightsPrefix<'_>,
    ) -> Result<Self, ModelError> {
        let d = cfg.feature_dim;
        let v3 = cfg.vertice_dim;
        let subjects = peer.train_subjects.len();
        let hidden = peer.wav2vec2.hidden_size;
        Ok(Self {
            dataset: peer.dataset,
            audio_encoder: Wav2Vec2Model::load(&peer.wav2vec2, &w.pp("audio_encoder"))?,
            audio_feature_map: Linear::load(&w.pp("audio_feature_map"), hidden, d, true)?,
            vertice_map: Linear::load(&w.pp("vertice_map"), v3, d, true)?,
            ppe: PeriodicPositionalEncoding::new(d, peer.period),
            transformer_decoder: TransformerDecoder::load(
                &w.pp("transformer_decoder"),
                d,
                cfg.n_head,
                cfg.dim_feedforward.unwrap_or(2 * d),
                cfg.num_layers,
                peer.period,
                peer.dataset,
            )?,
            vertice_map_r: Linear::load(&w.pp("vertice_map_r"), d, v3, true)?,
            obj_vector: Linear::load(&w.pp("obj_vector"), subjects, d, false)?,
            subjects,
        })
    }

    /// The style embedding `obj_vector(one_hot)` for a (possibly soft) one-hot over the subjects.
    pub fn style_embedding(&self, style: &StyleSelection) -> Result<Vec<f32>, ModelError> {
        let mut one_hot = vec![0.0f32; self.subjects];
        for (i, w) in style.components(self.subjects)? {
            one_hot[i] += w;
        }
        Ok(self.obj_vector.forward_row(&one_hot)?)
    }

    /// The official `predict` on normalised 16 kHz audio: the autoregressive loop, one decoder
    /// step per frame with cached keys and values.
    pub fn forward(
        &self,
        input_values: &[f32],
        style: &StyleSelection,
    ) -> Result<FaceFormerTrace, ModelError> {
        let style = self.style_embedding(style)?;
        let audio = self.audio_encoder.forward(input_values, self.dataset)?;
        let memory = self.audio_feature_map.forward(&audio.last_hidden_state)?;
        let frames = self.dataset.motion_frames(memory.shape()[0]);
        let d = style.len();
        let v3 = self.vertice_map_r.out_features();
        let mut state = self.transformer_decoder.start(&memory)?;
        let mut decoder_inputs = Vec::with_capacity(frames * d);
        let mut offsets = Vec::with_capacity(frames * v3);
        let mut token = style.clone();
        for i in 0..frames {
            let tgt = self.ppe.add(&token, i);
            let out = self.transformer_decoder.step(&mut state, &tgt)?;
            decoder_inputs.extend_from_slice(&tgt);
            let frame = self.vertice_map_r.forward_row(&out)?;
            if i + 1 < frames {
                token = self.vertice_map.forward_row(&frame)?;
                for (t, s) in token.iter_mut().zip(&style) {
                    *t += s;
                }
            }
            offsets.extend(frame);
        }
        Ok(FaceFormerTrace {
            audio,
            audio_feature_map: memory,
            decoder_inputs: Tensor::from_vec([frames, d], decoder_inputs)?,
            offsets: Tensor::from_vec([frames, v3], offsets)?,
        })
    }
}
