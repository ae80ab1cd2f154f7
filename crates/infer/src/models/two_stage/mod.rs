//! Our two-stage model (the paper's system, trained and exported by `training/facetalk_train`),
//! run in pure Rust from `model.safetensors` + `model.json`, exact to the PyTorch code to float
//! rounding. Module names follow the PyTorch modules, so a tensor name means the same on both
//! sides:
//!
//! - [`config`]: `model.json` (`export.py`);
//! - [`features`]: the log-mel front end (`features.py`);
//! - [`whisper`]: the Whisper front end, its log-mel and audio encoder (`whisper.py`);
//! - [`layers`]: attention, pre-norm layers with a key/value cache, ALiBi slopes and masks
//!   (`models/layers.py`);
//! - [`speech_encoder`]: the log-mel and wav2vec 2.0 speech encoders (`models/speech_encoder.py`);
//! - [`stage2`]: the autoregressive decoder and its heads (`models/stage2.py`);
//! - [`detectors`]: the frame detectors that floor the seal and the jaw (`detectors.py`);
//! - [`vqvae`]: the quantizer and the causal prior decoder (`models/vqvae.py`);
//! - [`kernels`]: the vectorised exp, GELU and attention of one query;
//! - [`stream`]: the whole model run incrementally ([`MotionStream`]).
//!
//! [`TwoStageModel`] runs the `two_stage` system and its `no_codebook` ablation, offline
//! ([`TwoStageModel::animate`]) or as a stream ([`TwoStageModel::stream`]), both through the same
//! incremental pipeline: the work per frame and the memory held are bounded by the attention
//! windows (`left_context`, `self_attn_window`, `decoder_window`; an unbounded window grows with
//! the input), there is no length limit, and a stream's frames equal the offline ones to the bit.

pub mod config;
pub mod detectors;
pub mod features;
pub mod kernels;
pub mod layers;
mod mel_spectrum;
pub mod speech_encoder;
pub mod stage2;
pub mod stream;
pub mod vqvae;
pub mod whisper;

use std::path::Path;

use facetalk_core::{Motion, Tensor, Weights};

use self::config::{
    DetectorsConfig, EncoderConfig, FrontEnd, ModelConfig, MotionSpace, MouthClose,
};
use self::detectors::Detection;
use self::features::LogMel;
use self::speech_encoder::{LogMelSpeechEncoder, Wav2Vec2SpeechEncoder};
use self::stage2::{DecodeTrace, SpeechToMotion};
pub use self::stream::{MotionStream, NotStreamable};
use self::stream::{Pipeline, Recording, motion_frames};
use self::whisper::WhisperEncoder;
use super::ModelError;

/// Samples per block when [`TwoStageModel::animate`] feeds a whole input through the pipeline
/// (2 s: enough rows for the batched products, little memory).
const OFFLINE_BLOCK: usize = 32_000;

/// The speech encoder with its front end.
#[derive(Debug)]
enum SpeechEncoder {
    LogMel {
        frontend: LogMel,
        encoder: LogMelSpeechEncoder,
    },
    /// The log-mel speech encoder reading Whisper's hidden states at 50 Hz.
    Whisper {
        frontend: WhisperEncoder,
        normalization: config::Normalization,
        encoder: LogMelSpeechEncoder,
    },
    Wav2Vec2(Wav2Vec2SpeechEncoder),
}

impl SpeechEncoder {
    /// Width of the speech encoder's output.
    fn out_dim(&self) -> usize {
        match self {
            Self::LogMel { encoder, .. } | Self::Whisper { encoder, .. } => encoder.out_dim(),
            Self::Wav2Vec2(e) => e.out_dim(),
        }
    }
}

/// Vertex offsets from the template, one frame of `vertex_count` offsets after another (the
/// output of a `vertices` model, in data units).
#[derive(Clone, Debug, PartialEq)]
pub struct VertexOffsets {
    /// Frames per second.
    pub fps: f32,
    /// Vertices per frame.
    pub vertex_count: usize,
    /// `frames × vertex_count` offsets, frame-major.
    pub offsets: Vec<[f32; 3]>,
}

impl VertexOffsets {
    /// Number of frames.
    pub fn frame_count(&self) -> usize {
        self.offsets.len() / self.vertex_count.max(1)
    }
}

/// What a model animates.
#[derive(Clone, Debug, PartialEq)]
pub enum Animation {
    /// ARKit-52 weights with the model's blendshape names and frame rate.
    Blendshapes(Motion),
    /// Vertex offsets from the template.
    Vertices(VertexOffsets),
}

/// Every intermediate of one run, as the parity fixtures record them.
#[derive(Clone, Debug)]
pub struct Trace {
    /// Log-mel before normalisation, `[M, n_mels]` (log-mel models); for Whisper models the
    /// normalised log-mel its encoder reads (`whisper.log_mel`), `[M, whisper.n_mels]`.
    pub logmel: Option<Tensor>,
    /// The front end's output (`features.features`): `[M, n_mels]` (log-mel models), or the
    /// Whisper encoder's hidden states `[J, whisper.d_model]` (Whisper models).
    pub features: Option<Tensor>,
    /// The normalised samples (wav2vec2 models).
    pub normalized_audio: Option<Vec<f32>>,
    /// The CNN features, `[S, C]` (wav2vec2 models).
    pub cnn_features: Option<Tensor>,
    /// The speech encoder's output, `[T, d_enc]`.
    pub encoder_output: Tensor,
    /// After `audio_feature_map`, `[T, d]`.
    pub audio_features: Tensor,
    /// The decoder's per-step values.
    pub decode: DecodeTrace,
    /// Code indices, `T` rows of `fq` (`two_stage`).
    pub codes: Vec<Vec<usize>>,
    /// The motion in model units (before dividing by `motion_scale`), `T` rows of `D`.
    pub motion: Vec<Vec<f32>>,
    /// The frame detectors' probabilities, `T` of them (empty for a model without detectors).
    pub detections: Vec<Detection>,
}

/// An exported two-stage (or `no_codebook`) model, loaded.
#[derive(Debug)]
pub struct TwoStageModel {
    config: ModelConfig,
    encoder: SpeechEncoder,
    stage2: SpeechToMotion,
    units: OutputUnits,
}

impl TwoStageModel {
    /// Loads `dir/model.json` and the weights file it names, checking every tensor's name and
    /// shape and the tensor count. A Whisper front end's weights (`frontend.whisper.weights`,
    /// `FILE#PREFIX`) are read from the model's own weights file when `FILE` names it, else from
    /// `FILE` relative to `dir`.
    pub fn load(dir: impl AsRef<Path>) -> Result<Self, ModelError> {
        let dir = dir.as_ref();
        let config = ModelConfig::from_file(&dir.join("model.json"))?;
        let weights = Weights::open(dir.join(&config.tensors.file))?;
        Self::build(config, &weights, Some(dir))
    }

    /// Builds the model from a parsed configuration and its weights (e.g. compiled into the
    /// program, as [`crate::assets::default_model`] does), with the same checks as [`load`](Self::load);
    /// a Whisper front end's weights must be in `weights` (`model.safetensors#PREFIX`).
    pub fn from_parts(config: ModelConfig, weights: &Weights) -> Result<Self, ModelError> {
        Self::build(config, weights, None)
    }

    /// The Whisper encoder of `spec` (`FILE#PREFIX`): in `weights` when `FILE` is the model's
    /// weights file (or empty), else `dir/FILE`.
    fn load_whisper(
        config: &ModelConfig,
        fe: &config::WhisperFrontEnd,
        weights: &Weights,
        dir: Option<&Path>,
    ) -> Result<WhisperEncoder, ModelError> {
        let (file, prefix) = fe.whisper.weights_spec();
        if file.is_empty() || file == config.tensors.file {
            return WhisperEncoder::load(&weights.prefix(prefix), &fe.whisper);
        }
        let Some(dir) = dir else {
            return Err(ModelError::Config(format!(
                "the whisper weights {:?} are not in the model's weights file {:?}",
                fe.whisper.weights, config.tensors.file
            )));
        };
        let other = Weights::open(dir.join(file))?;
        WhisperEncoder::load(&other.prefix(prefix), &fe.whisper)
    }

    fn build(
        config: ModelConfig,
        weights: &Weights,
        dir: Option<&Path>,
    ) -> Result<Self, ModelError> {
        let count = weights.names().len();
        if count != config.tensors.count {
            return Err(ModelError::Config(format!(
                "{} holds {count} tensors, model.json says {}",
                config.tensors.file, config.tensors.count
            )));
        }
        let arch = &config.architecture;
        let encoder = match (&arch.encoder, &config.frontend) {
            (EncoderConfig::LogMel(enc), FrontEnd::LogMel(fe)) => SpeechEncoder::LogMel {
                frontend: LogMel::new(fe),
                encoder: LogMelSpeechEncoder::load(weights, enc, config.fps)?,
            },
            (EncoderConfig::LogMel(enc), FrontEnd::Whisper(fe)) => SpeechEncoder::Whisper {
                frontend: Self::load_whisper(&config, fe, weights, dir)?,
                normalization: fe.normalization,
                encoder: LogMelSpeechEncoder::load(weights, enc, config.fps)?,
            },
            (EncoderConfig::Wav2Vec2(enc), FrontEnd::Wav2Vec2 { .. }) => {
                SpeechEncoder::Wav2Vec2(Wav2Vec2SpeechEncoder::load(weights, enc)?)
            }
            _ => {
                return Err(ModelError::Config(
                    "the front end does not fit the speech encoder".into(),
                ));
            }
        };
        let d_enc = encoder.out_dim();
        let stage2 = SpeechToMotion::load(weights, arch, d_enc)?;
        let units = OutputUnits::new(&config)?;
        Ok(Self {
            config,
            encoder,
            stage2,
            units,
        })
    }

    /// The model's configuration.
    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    /// Motion frames for `samples` 16 kHz samples: `N·fps // 16000`.
    pub fn num_frames(&self, samples: usize) -> usize {
        motion_frames(samples, self.config.fps)
    }

    /// Runs the model on 16 kHz mono `samples` with style `style`, recording every intermediate.
    pub fn trace(&self, samples_16k: &[f32], style: usize) -> Result<Trace, ModelError> {
        let mut rec = Recording::default();
        let decoded = self.run(samples_16k, style, Some(&mut rec), &mut |_, _| {})?;
        let d_enc = self.encoder.out_dim();
        let rows =
            |data: Vec<f32>, cols: usize| Tensor::from_vec([data.len() / cols.max(1), cols], data);
        let (logmel, features) = match &self.encoder {
            SpeechEncoder::LogMel { frontend, .. } => {
                let n = frontend.n_mels();
                let raw = rec.logmel.iter().map(|&v| v as f32).collect();
                (Some(rows(raw, n)?), Some(rows(rec.features, n)?))
            }
            SpeechEncoder::Whisper { frontend, .. } => {
                let n = frontend.config().n_mels;
                let logmel = rec.logmel.iter().map(|&v| v as f32).collect();
                let d = frontend.out_dim();
                (Some(rows(logmel, n)?), Some(rows(rec.features, d)?))
            }
            SpeechEncoder::Wav2Vec2(_) => (None, None),
        };
        Ok(Trace {
            logmel,
            features,
            normalized_audio: rec.normalized_audio,
            cnn_features: rec.cnn_features,
            encoder_output: rows(rec.encoder_output, d_enc)?,
            audio_features: rows(rec.audio_features, self.config.architecture.d_model)?,
            decode: rec.decode,
            codes: decoded.codes,
            motion: decoded.motion,
            detections: decoded.detections,
        })
    }

    fn check_style(&self, style: usize) -> Result<(), ModelError> {
        if style >= self.stage2.n_styles() {
            return Err(ModelError::Style(format!(
                "style {style} does not exist: the model has {} ({})",
                self.stage2.n_styles(),
                self.config.styles.join(", ")
            )));
        }
        Ok(())
    }

    /// The offline run: the pipeline over `samples` in blocks of [`OFFLINE_BLOCK`], calling
    /// `on_progress(frames done, frames in all)` after each block.
    fn run(
        &self,
        samples: &[f32],
        style: usize,
        mut rec: Option<&mut Recording>,
        on_progress: &mut dyn FnMut(usize, usize),
    ) -> Result<stage2::Decoded, ModelError> {
        self.check_style(style)?;
        let frames = self.num_frames(samples.len());
        if frames == 0 {
            return Err(ModelError::AudioTooShort {
                samples: samples.len(),
            });
        }
        let mut pipeline =
            Pipeline::offline(&self.config, &self.encoder, &self.stage2, samples, style);
        let mut out = stage2::Decoded {
            motion: Vec::with_capacity(frames),
            ..Default::default()
        };
        for block in samples.chunks(OFFLINE_BLOCK) {
            out.append(pipeline.push(block, rec.as_deref_mut())?);
            on_progress(out.motion.len(), frames);
        }
        out.append(pipeline.finish(rec)?);
        on_progress(out.motion.len(), frames);
        Ok(out)
    }

    /// A stream with style `style` (see [`MotionStream`]): for models whose stream equals their
    /// offline output — a log-mel front end with `causal` or `none` normalisation, or a Whisper
    /// front end with `causal` normalisation and a bounded `lookahead_frames`, and a bounded
    /// encoder look-ahead. Others give [`ModelError::NotStreamable`] with the reason.
    pub fn stream(&self, style: usize) -> Result<MotionStream<'_>, ModelError> {
        self.check_style(style)?;
        Ok(MotionStream::start(
            &self.config,
            &self.encoder,
            &self.stage2,
            style,
            self.units,
        )?)
    }

    /// Animates 16 kHz mono `samples` with style `style` (an index into
    /// [`config().styles`](ModelConfig::styles)): ARKit weights for `arkit52` models, vertex
    /// offsets for `vertices` models, in data units (divided by `motion_scale`), `N·fps // 16000`
    /// frames.
    pub fn animate(&self, samples_16k: &[f32], style: usize) -> Result<Animation, ModelError> {
        self.animate_with_progress(samples_16k, style, &mut |_, _| {})
    }

    /// [`TwoStageModel::animate`], calling `on_progress(frames done, frames in all)` as the
    /// frames are decoded.
    pub fn animate_with_progress(
        &self,
        samples_16k: &[f32],
        style: usize,
        on_progress: &mut dyn FnMut(usize, usize),
    ) -> Result<Animation, ModelError> {
        let decoded = self.run(samples_16k, style, None, on_progress)?;
        let frames = self.units.apply_all(decoded);
        let fps = self.config.fps as f32;
        match self.config.motion_space {
            MotionSpace::Arkit52 => {
                let names = self.config.blendshape_names.clone().unwrap_or_default();
                Motion::new(fps, names, frames)
                    .map(Animation::Blendshapes)
                    .map_err(|e| ModelError::Config(format!("model output: {}", e.0)))
            }
            MotionSpace::Vertices => Ok(Animation::Vertices(VertexOffsets {
                fps,
                vertex_count: self.config.vertex_count.unwrap_or(0),
                offsets: frames
                    .iter()
                    .flat_map(|f| f.chunks_exact(3).map(|c| [c[0], c[1], c[2]]))
                    .collect(),
            })),
        }
    }
}

/// How the network's output rows become data units: divided by `motion_scale`, floored by the
/// frame detectors where the model has them ([`DetectorsConfig::floor`]), and for
/// [`MouthClose::SealFraction`] models the seal fraction in the `mouthClose` column turned back
/// into the ARKit weight `clamp(s, 0, 1)·clamp(jawOpen, 0, 1)`. Shared by
/// [`TwoStageModel::animate`] and [`MotionStream`], so both give the same values.
#[derive(Clone, Copy, Debug)]
pub(crate) struct OutputUnits {
    scale: f32,
    /// `(mouthClose, jawOpen)` columns of a seal-fraction model.
    seal: Option<(usize, usize)>,
    /// The detectors' floors (a seal-fraction model only: `validate` checks it).
    detectors: Option<DetectorsConfig>,
}

impl OutputUnits {
    fn new(config: &ModelConfig) -> Result<Self, ModelError> {
        let seal = if config.motion_space == MotionSpace::Arkit52
            && config.mouth_close == Some(MouthClose::SealFraction)
        {
            let names = config.blendshape_names.as_deref().unwrap_or_default();
            let column = |name: &str| {
                names.iter().position(|n| n == name).ok_or_else(|| {
                    ModelError::Config(format!(
                        "mouth_close is seal_fraction but blendshape_names lacks {name}"
                    ))
                })
            };
            Some((column("mouthClose")?, column("jawOpen")?))
        } else {
            None
        };
        Ok(Self {
            scale: config.motion_scale as f32,
            seal,
            detectors: config.architecture.detectors,
        })
    }

    /// One output row in data units, with the detectors' probabilities of its frame if the
    /// model has detectors.
    pub(crate) fn apply(&self, row: Vec<f32>, detection: Option<Detection>) -> Vec<f32> {
        let mut row: Vec<f32> = row.into_iter().map(|v| v / self.scale).collect();
        if let Some((close, jaw)) = self.seal {
            if let (Some(floors), Some(p)) = (&self.detectors, detection) {
                floors.floor(&mut row, p, close, jaw);
            }
            row[close] = row[close].clamp(0.0, 1.0) * row[jaw].clamp(0.0, 1.0);
        }
        row
    }

    /// Every decoded frame in data units ([`apply`](Self::apply)).
    pub(crate) fn apply_all(&self, decoded: stage2::Decoded) -> Vec<Vec<f32>> {
        let mut detections = decoded.detections.into_iter();
        decoded
            .motion
            .into_iter()
            .map(|row| self.apply(row, detections.next()))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seal_fraction_becomes_the_weight_times_jaw_open() {
        let units = OutputUnits {
            scale: 1.0,
            seal: Some((1, 0)),
            detectors: None,
        };
        let rows = [
            vec![0.4, 1.0, 0.3],
            vec![0.2, 0.5, 0.3],
            vec![0.3, 1.7, 0.0],
            vec![-0.1, 0.9, 0.0],
        ];
        let out: Vec<Vec<f32>> = rows.into_iter().map(|r| units.apply(r, None)).collect();
        let close: Vec<f32> = out.iter().map(|f| f[1]).collect();
        assert_eq!(close, vec![0.4, 0.1, 0.3, 0.0]);
        assert_eq!(out[0][2], 0.3, "other channels are untouched");
    }
}
