//! `facetalk_train.models.stage2.SpeechToMotion.generate`: the autoregressive stage-2 decoder.
//!
//! Step `i` feeds `x_i = motion_map(m_{i−1}) + style_embedding[s] + PPE(i)` (`m_{−1} = 0`)
//! through pre-norm decoder layers — biased causal self-attention `−m_h·⌊(i − j)/period⌋` over
//! a key/value cache (optionally the last `self_attn_window` frames), cross-attention to the audio
//! frames `i − align_left ..= i + align_right` with keys and values projected once — and the final
//! `norm`; then `two_stage`: `feat_map` → quantizer → causal prior decoder step; `no_codebook`:
//! `motion_head`. A model with frame detectors ([`super::detectors`]) also returns their
//! probabilities per frame.

use std::collections::VecDeque;

use facetalk_core::ops::InvariantLinear;
use facetalk_core::{Tensor, Weights};

use super::config::Stage2Config;
use super::detectors::{Detection, FrameDetectors};
use super::layers::{
    Bias, DecoderLayer, Distance, KvCache, LN_EPS, MemoryCache, key_range, load_linear,
    neg_alibi_slopes, norm_rows,
};
use super::vqvae::{Prior, PriorState};
use crate::models::ModelError;
use crate::models::decoder::PeriodicPositionalEncoding;
use crate::models::layers::LayerNorm;

/// What turns the decoder output into motion.
#[derive(Debug)]
enum Head {
    /// `feat_map` (no bias) to code space, then the frozen prior.
    TwoStage {
        feat_map: InvariantLinear,
        prior: Box<Prior>,
    },
    /// `motion_head`: direct regression (the `no_codebook` ablation).
    NoCodebook { motion_head: InvariantLinear },
}

/// Stage 2 after the speech encoder: `audio_feature_map`, style, decoder and head.
#[derive(Debug)]
pub struct SpeechToMotion {
    cfg: Stage2Config,
    audio_feature_map: InvariantLinear,
    style_embedding: Tensor,
    motion_map: InvariantLinear,
    layers: Vec<DecoderLayer>,
    norm: LayerNorm,
    head: Head,
    detectors: Option<FrameDetectors>,
    ppe: PeriodicPositionalEncoding,
    neg_slopes: Vec<f32>,
}

/// The per-step values of one decode, as the parity fixtures record them (`[T, ·]` each).
#[derive(Clone, Debug, Default)]
pub struct DecodeTrace {
    /// `motion_map(m_{i−1}) + style`, before the PPE.
    pub decoder_input: Vec<Vec<f32>>,
    /// The same after the PPE.
    pub decoder_input_ppe: Vec<Vec<f32>>,
    /// After the decoder's final norm.
    pub decoder_output: Vec<Vec<f32>>,
    /// `feat_map` output (`two_stage`).
    pub code_features: Vec<Vec<f32>>,
}

/// The frames a decode produced.
#[derive(Clone, Debug, Default)]
pub struct Decoded {
    /// Motion frames in model units, rows of `D`.
    pub motion: Vec<Vec<f32>>,
    /// Code indices, rows of `fq` (`two_stage`; empty otherwise).
    pub codes: Vec<Vec<usize>>,
    /// The frame detectors' probabilities, one per frame (empty for a model without them).
    pub detections: Vec<Detection>,
}

/// The state of a decode over a growing utterance: the audio keys and values seen so far, the
/// self-attention caches, the prior's state (from the first frame on) and the last motion frame.
#[derive(Debug)]
pub struct DecoderState {
    style: usize,
    memory: Vec<MemoryCache>,
    caches: Vec<KvCache>,
    prior: Option<PriorState>,
    prev: Vec<f32>,
    next: usize,
    /// The detectors' probabilities of the audio rows not yet decoded.
    detections: VecDeque<Detection>,
}

impl Decoded {
    /// Appends the frames of a later decode.
    pub fn append(&mut self, later: Decoded) {
        self.motion.extend(later.motion);
        self.codes.extend(later.codes);
        self.detections.extend(later.detections);
    }
}

impl DecoderState {
    /// Frames decoded so far.
    pub fn frames(&self) -> usize {
        self.next
    }

    /// Positions held per layer: self-attention caches, then cross-attention memories, then the
    /// prior's caches.
    pub fn held(&self) -> Vec<usize> {
        let mut held: Vec<usize> = self.caches.iter().map(KvCache::held).collect();
        held.extend(self.memory.iter().map(MemoryCache::held));
        if let Some(p) = &self.prior {
            held.extend(p.held());
        }
        held
    }
}

impl SpeechToMotion {
    /// Loads everything but `speech_encoder.*`; the encoder output has width `d_enc`.
    pub fn load(w: &Weights, cfg: &Stage2Config, d_enc: usize) -> Result<Self, ModelError> {
        let d = cfg.d_model;
        let dec = w.prefix("decoder");
        let head = match (cfg.system.as_str(), &cfg.prior) {
            ("two_stage", Some(prior)) => Head::TwoStage {
                feat_map: load_linear(&w.prefix("feat_map"), d, prior.code_frame_dim(), false)?,
                prior: Box::new(Prior::load(w, prior)?),
            },
            ("no_codebook", _) => Head::NoCodebook {
                motion_head: load_linear(&w.prefix("motion_head"), d, cfg.motion_dim, true)?,
            },
            (other, _) => {
                return Err(ModelError::Unsupported(format!("system {other:?}")));
            }
        };
        Ok(Self {
            audio_feature_map: load_linear(&w.prefix("audio_feature_map"), d_enc, d, true)?,
            style_embedding: w
                .prefix("style_embedding")
                .get("weight", &[cfg.n_styles, d])?,
            motion_map: load_linear(&w.prefix("motion_map"), cfg.motion_dim, d, true)?,
            layers: (0..cfg.n_layers)
                .map(|i| DecoderLayer::load(&dec.pp("layers").pp(i), d, cfg.n_heads, cfg.d_ff, d))
                .collect::<Result<_, _>>()?,
            norm: LayerNorm::load(&dec.pp("norm"), d, LN_EPS)?,
            head,
            detectors: match cfg.detectors {
                Some(_) => Some(FrameDetectors::load(w, d)?),
                None => None,
            },
            ppe: PeriodicPositionalEncoding::new_f64(d, cfg.ppe_period()),
            neg_slopes: neg_alibi_slopes(cfg.n_heads),
            cfg: cfg.clone(),
        })
    }

    /// Number of styles.
    pub fn n_styles(&self) -> usize {
        self.cfg.n_styles
    }

    /// `audio_feature_map` on encoder output rows.
    pub fn audio_features(&self, encoded: &[f32]) -> Result<Vec<f32>, ModelError> {
        Ok(self.audio_feature_map.forward(encoded)?)
    }

    /// A fresh decode with style `style` (checked by the caller).
    pub fn start(&self, style: usize) -> DecoderState {
        DecoderState {
            style,
            memory: self.layers.iter().map(|_| MemoryCache::default()).collect(),
            caches: self.layers.iter().map(|_| KvCache::default()).collect(),
            prior: None,
            prev: vec![0.0; self.cfg.motion_dim],
            next: 0,
            detections: VecDeque::new(),
        }
    }

    /// Appends audio feature rows (after [`audio_features`](Self::audio_features)): the
    /// cross-attention keys and values of every layer, and the frame detectors' probabilities.
    pub fn push_audio(&self, state: &mut DecoderState, audio: &[f32]) -> Result<(), ModelError> {
        for (layer, memory) in self.layers.iter().zip(&mut state.memory) {
            layer.push_memory(audio, memory)?;
        }
        if let Some(detectors) = &self.detectors {
            state.detections.extend(detectors.forward(audio)?);
        }
        Ok(())
    }

    /// Decodes every frame whose audio window `i − align_left ..= i + align_right` has arrived
    /// (all frames when the utterance is `complete`), recording the per-step values into `trace`
    /// if given.
    pub fn decode_ready(
        &self,
        state: &mut DecoderState,
        complete: bool,
        mut trace: Option<&mut DecodeTrace>,
    ) -> Result<Decoded, ModelError> {
        let audio_rows = state.memory.first().map_or(0, MemoryCache::len);
        let ready = if complete {
            audio_rows
        } else {
            audio_rows.saturating_sub(self.cfg.align_right)
        };
        let style_row = self.style_embedding.row(state.style);
        let bias = Bias {
            neg_slopes: &self.neg_slopes,
            distance: Distance::PastPeriods(self.cfg.ppe_period()),
        };
        let mut out = Decoded::default();
        while state.next < ready {
            let i = state.next;
            let mut tok = self.motion_map.forward(&state.prev)?;
            tok.iter_mut().zip(style_row).for_each(|(a, b)| *a += b);
            let mut x = self.ppe.add(&tok, i);
            let self_range = key_range(i, i + 1, self.cfg.self_attn_window, Some(0));
            let memory_range = key_range(
                i,
                audio_rows,
                Some(self.cfg.align_left),
                Some(self.cfg.align_right),
            );
            if let Some(tr) = trace.as_deref_mut() {
                tr.decoder_input.push(tok);
                tr.decoder_input_ppe.push(x.clone());
            }
            for ((layer, cache), memory) in
                self.layers.iter().zip(&mut state.caches).zip(&state.memory)
            {
                x = layer.step(
                    &x,
                    cache,
                    self_range.clone(),
                    bias,
                    memory,
                    memory_range.clone(),
                )?;
            }
            let h = norm_rows(&self.norm, &x, self.cfg.d_model)?;
            let m = match &self.head {
                Head::TwoStage { feat_map, prior } => {
                    let feat = feat_map.forward(&h)?;
                    let (idx, zq) = prior.quantize(&feat)?;
                    out.codes.push(idx);
                    if let Some(tr) = trace.as_deref_mut() {
                        tr.code_features.push(feat);
                    }
                    prior.step(state.prior.get_or_insert_with(|| prior.start()), &zq)?
                }
                Head::NoCodebook { motion_head } => motion_head.forward(&h)?,
            };
            if let Some(tr) = trace.as_deref_mut() {
                tr.decoder_output.push(h);
            }
            out.motion.push(m.clone());
            out.detections.extend(state.detections.pop_front());
            state.prev = m;
            state.next += 1;
        }
        let next_start = state.next.saturating_sub(self.cfg.align_left);
        for memory in &mut state.memory {
            memory.forget_before(next_start);
        }
        Ok(out)
    }
}
