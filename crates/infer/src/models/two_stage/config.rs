//! `model.json`, the configuration `training/facetalk_train/export.py` writes beside
//! `model.safetensors`: frame rate, motion space, blendshape names, styles, the front end, the
//! look-ahead and the full architecture. Absent fields take the defaults of the Python dataclasses
//! (`Stage2Config`, `LogMelEncoderConfig`, `Wav2Vec2Config`, `VQVAEConfig`, `FrontEndConfig`,
//! `WhisperConfig`), so a config means the same on both sides.

use std::path::Path;

use facetalk_core::arkit::ARKIT_NAMES;
use serde::Deserialize;

use super::whisper::{FEATURE_RATE as WHISPER_FEATURE_RATE, WhisperConfig};
use crate::models::ModelError;

/// The `format` value of an exported model.
pub const FORMAT: &str = "facetalk-model";
/// The `format_version` this runtime reads.
pub const FORMAT_VERSION: u32 = 1;

/// The whole `model.json`.
#[derive(Clone, Debug, Deserialize)]
pub struct ModelConfig {
    /// Always [`FORMAT`].
    pub format: String,
    /// Always [`FORMAT_VERSION`].
    pub format_version: u32,
    /// `two_stage` or `no_codebook` (the systems this runtime runs).
    pub system: String,
    /// Motion frames per second.
    pub fps: u32,
    /// What the model outputs.
    pub motion_space: MotionSpace,
    /// Values per output frame: 52, or `3·vertex_count`.
    pub motion_dim: usize,
    /// Model units per data unit: the output is divided by it.
    #[serde(default = "one")]
    pub motion_scale: f64,
    /// The ARKit names in output order (ARKit models).
    #[serde(default)]
    pub blendshape_names: Option<Vec<String>>,
    /// What the `mouthClose` output means (ARKit models; absent: a weight).
    #[serde(default)]
    pub mouth_close: Option<MouthClose>,
    /// Vertices per frame (vertex models).
    #[serde(default)]
    pub vertex_count: Option<usize>,
    /// Style names: row `i` of `style_embedding.weight` is `styles[i]`.
    pub styles: Vec<String>,
    /// The speech front end.
    pub frontend: FrontEnd,
    /// The stage-2 network (encoder and prior included).
    pub architecture: Stage2Config,
    /// The weights file.
    pub tensors: TensorsInfo,
}

/// The output space of a model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
pub enum MotionSpace {
    /// ARKit-52 blendshape weights.
    #[serde(rename = "arkit52")]
    Arkit52,
    /// Vertex offsets from the template, `V·3` per frame.
    #[serde(rename = "vertices")]
    Vertices,
}

/// The meaning of an ARKit model's `mouthClose` output (`mouth_close` in `model.json`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
pub enum MouthClose {
    /// The ARKit weight itself.
    #[default]
    #[serde(rename = "weight")]
    Weight,
    /// The seal fraction `s` (1: lips sealed whatever the jaw does), as
    /// `training/facetalk_train/arkit.py` encodes it; the weight is
    /// `clamp(s, 0, 1)·clamp(jawOpen, 0, 1)`, the relation the phone-driven animator writes.
    #[serde(rename = "seal_fraction")]
    SealFraction,
}

/// The `tensors` entry: which file holds the weights.
#[derive(Clone, Debug, Deserialize)]
pub struct TensorsInfo {
    /// File name inside the model directory.
    pub file: String,
    /// Number of tensors in it.
    pub count: usize,
}

/// The front end (`frontend`): the log-mel front end of `features.py`, the Whisper encoder of
/// `whisper.py`, or the wav2vec 2.0 input normalisation.
#[derive(Clone, Debug, Deserialize)]
#[serde(tag = "type")]
pub enum FrontEnd {
    /// `features.FrontEndConfig`.
    #[serde(rename = "log_mel")]
    LogMel(Box<LogMelFrontEnd>),
    /// `features.FrontEndConfig` with `type = "whisper"`: Whisper's audio encoder.
    #[serde(rename = "whisper")]
    Whisper(Box<WhisperFrontEnd>),
    /// Raw samples normalised over the clip, `(x − μ)/sqrt(σ² + normalize_eps)`.
    #[serde(rename = "wav2vec2")]
    Wav2Vec2 {
        /// Input sample rate (16000).
        #[serde(default = "sample_rate")]
        sample_rate: u32,
        /// Whether the input is normalised.
        #[serde(default = "yes")]
        do_normalize: bool,
        /// The epsilon of the normalisation.
        #[serde(default = "w2v_normalize_eps")]
        normalize_eps: f64,
    },
}

/// How log-mel frames are normalised per mel bin (`features.normalize`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
pub enum Normalization {
    /// Mean and population variance over the whole utterance.
    #[serde(rename = "utterance")]
    Utterance,
    /// Running statistics from the utterance start with a prior of `prior_frames` frames.
    #[serde(rename = "causal")]
    Causal,
    /// No normalisation.
    #[serde(rename = "none")]
    None,
}

/// `features.FrontEndConfig`. Only the values of the specification run (16 kHz, 400-sample
/// periodic Hann frames every 160 samples, a 400-point DFT, HTK mel filters of peak 1, natural
/// log, no centre padding): [`LogMelFrontEnd::validate`] refuses others.
#[derive(Clone, Debug, Deserialize)]
#[serde(default)]
pub struct LogMelFrontEnd {
    /// 16000.
    pub sample_rate: u32,
    /// Samples per frame (400).
    pub win_length: usize,
    /// Samples between frames (160).
    pub hop_length: usize,
    /// DFT size (400: no zero padding).
    pub n_fft: usize,
    /// Mel filters (80).
    pub n_mels: usize,
    /// Lowest filter edge in Hz (0).
    pub f_min: f64,
    /// Highest filter edge in Hz (8000).
    pub f_max: f64,
    /// `hann_periodic`.
    pub window: String,
    /// `htk`.
    pub mel_scale: String,
    /// `none` (triangles of peak 1).
    pub mel_norm: String,
    /// false.
    pub center: bool,
    /// `ln`.
    pub log: String,
    /// Floor of the energies before the log (1e-10).
    pub log_floor: f64,
    /// The normalisation mode.
    pub normalization: Normalization,
    /// Epsilon of the normalisation (1e-5).
    pub norm_eps: f64,
    /// `n0` of the causal mode.
    pub prior_frames: f64,
    /// Training-set mean per mel bin (empty: zeros).
    pub prior_mean: Vec<f64>,
    /// Training-set variance per mel bin (empty: ones).
    pub prior_var: Vec<f64>,
}

impl Default for LogMelFrontEnd {
    fn default() -> Self {
        Self {
            sample_rate: 16000,
            win_length: 400,
            hop_length: 160,
            n_fft: 400,
            n_mels: 80,
            f_min: 0.0,
            f_max: 8000.0,
            window: "hann_periodic".into(),
            mel_scale: "htk".into(),
            mel_norm: "none".into(),
            center: false,
            log: "ln".into(),
            log_floor: 1e-10,
            normalization: Normalization::Utterance,
            norm_eps: 1e-5,
            prior_frames: 100.0,
            prior_mean: Vec::new(),
            prior_var: Vec::new(),
        }
    }
}

impl LogMelFrontEnd {
    /// Checks that the front end is the specified one and its prior fits `n_mels`.
    pub fn validate(&self) -> Result<(), ModelError> {
        let unsupported = |what: String| Err(ModelError::Unsupported(format!("front end {what}")));
        if self.sample_rate != 16000 {
            return unsupported(format!("sample_rate {}", self.sample_rate));
        }
        if self.win_length == 0 || self.n_fft != self.win_length || self.hop_length == 0 {
            return unsupported(format!(
                "n_fft {} / win_length {} / hop_length {} (n_fft must equal win_length)",
                self.n_fft, self.win_length, self.hop_length
            ));
        }
        if self.window != "hann_periodic"
            || self.mel_scale != "htk"
            || self.mel_norm != "none"
            || self.center
            || self.log != "ln"
        {
            return unsupported(format!(
                "window {:?}, mel_scale {:?}, mel_norm {:?}, center {}, log {:?}",
                self.window, self.mel_scale, self.mel_norm, self.center, self.log
            ));
        }
        if self.n_mels == 0 || !(self.f_min >= 0.0 && self.f_max > self.f_min) {
            return Err(ModelError::Config(format!(
                "front end: {} mel filters over {}..{} Hz",
                self.n_mels, self.f_min, self.f_max
            )));
        }
        for (name, v) in [
            ("prior_mean", &self.prior_mean),
            ("prior_var", &self.prior_var),
        ] {
            if !v.is_empty() && v.len() != self.n_mels {
                return Err(ModelError::Config(format!(
                    "front end {name} has {} values for {} mel bins",
                    v.len(),
                    self.n_mels
                )));
            }
        }
        if self.normalization == Normalization::Causal && self.prior_frames < 0.0 {
            return Err(ModelError::Config(format!(
                "front end prior_frames {} is negative",
                self.prior_frames
            )));
        }
        Ok(())
    }
}

/// `features.FrontEndConfig` of `type = "whisper"`: the fields the Whisper front end reads (the
/// log-mel fields of [`LogMelFrontEnd`] are ignored; its log-mel is Whisper's own).
#[derive(Clone, Debug, Deserialize)]
#[serde(default)]
pub struct WhisperFrontEnd {
    /// 16000.
    pub sample_rate: u32,
    /// `utterance` (the reference) or `causal` (streams exactly).
    pub normalization: Normalization,
    /// The encoder (`whisper.WhisperConfig`).
    pub whisper: WhisperConfig,
}

impl Default for WhisperFrontEnd {
    fn default() -> Self {
        Self {
            sample_rate: 16000,
            normalization: Normalization::Utterance,
            whisper: WhisperConfig::default(),
        }
    }
}

impl WhisperFrontEnd {
    /// Checks the rate, the normalisation (`utterance` or `causal`) and the encoder's sizes.
    pub fn validate(&self) -> Result<(), ModelError> {
        if self.sample_rate != 16000 {
            return Err(ModelError::Unsupported(format!(
                "whisper front end sample_rate {}",
                self.sample_rate
            )));
        }
        if self.normalization == Normalization::None {
            return Err(ModelError::Unsupported(
                "whisper front end normalization \"none\" (utterance or causal)".into(),
            ));
        }
        self.whisper.validate()
    }
}

/// `models.stage2.Stage2Config` (the `architecture` entry).
#[derive(Clone, Debug, Deserialize)]
#[serde(default)]
pub struct Stage2Config {
    /// `two_stage` or `no_codebook`.
    pub system: String,
    /// Values per motion frame.
    pub motion_dim: usize,
    /// Rows of the style embedding.
    pub n_styles: usize,
    /// Motion frames per second.
    pub fps: u32,
    /// Decoder width.
    pub d_model: usize,
    /// Decoder layers.
    pub n_layers: usize,
    /// Decoder heads.
    pub n_heads: usize,
    /// Decoder feed-forward width.
    pub d_ff: usize,
    /// PPE and biased-mask period (`None`: `fps`).
    pub period: Option<usize>,
    /// Past frames the decoder self-attention sees (`None`: all).
    pub self_attn_window: Option<usize>,
    /// Audio frames before frame `i` that frame `i` attends.
    pub align_left: usize,
    /// Audio frames after frame `i` that frame `i` attends.
    pub align_right: usize,
    /// The speech encoder.
    pub encoder: EncoderConfig,
    /// The stage-1 prior (`two_stage`).
    pub prior: Option<VqVaeConfig>,
    /// The floors of the frame detectors (`detectors.DetectorsConfig`), if the model has them.
    pub detectors: Option<DetectorsConfig>,
}

/// `architecture.detectors`: how the two frame detectors' probabilities floor the output (see
/// [`super::detectors`]). Either floor may be off; the detectors' tensors are there regardless.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq)]
pub struct DetectorsConfig {
    /// The floor of the seal fraction: `max(s, ramp(P(sealed)))`.
    #[serde(default)]
    pub seal: Option<Ramp>,
    /// The floor of jawOpen: `max(jawOpen, jaw_open·ramp(P(open vowel)))`.
    #[serde(default)]
    pub open: Option<Ramp>,
}

/// `jaw_open·clamp((p − from)/(to − from), 0, 1)` of a detector's probability `p`.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
pub struct Ramp {
    /// The probability where the ramp leaves 0.
    #[serde(rename = "from")]
    pub start: f32,
    /// The probability where it reaches its top.
    #[serde(rename = "to")]
    pub end: f32,
    /// Its top (1 for the seal floor).
    #[serde(default = "one_f32")]
    pub jaw_open: f32,
}

impl Ramp {
    /// The ramp's value at probability `p`.
    pub fn at(&self, p: f32) -> f32 {
        self.jaw_open * ((p - self.start) / (self.end - self.start)).clamp(0.0, 1.0)
    }

    fn validate(&self, which: &str) -> Result<(), ModelError> {
        let ordered = 0.0 <= self.start && self.start < self.end && self.end <= 1.0;
        if !(ordered && (0.0..=1.0).contains(&self.jaw_open)) {
            return Err(ModelError::Config(format!(
                "detectors.{which}: needs 0 <= from < to <= 1 and jaw_open in 0..=1, got from {}, \
                 to {}, jaw_open {}",
                self.start, self.end, self.jaw_open
            )));
        }
        Ok(())
    }
}

impl Default for Stage2Config {
    fn default() -> Self {
        Self {
            system: "two_stage".into(),
            motion_dim: 52,
            n_styles: 1,
            fps: 30,
            d_model: 128,
            n_layers: 2,
            n_heads: 4,
            d_ff: 256,
            period: None,
            self_attn_window: None,
            align_left: 0,
            align_right: 0,
            encoder: EncoderConfig::LogMel(LogMelEncoderConfig::default()),
            prior: None,
            detectors: None,
        }
    }
}

impl Stage2Config {
    /// The PPE and biased-mask period: `period`, else `fps`.
    pub fn ppe_period(&self) -> usize {
        self.period.unwrap_or(self.fps as usize)
    }
}

/// The speech encoder of stage 2 (`architecture.encoder`).
#[derive(Clone, Debug, Deserialize)]
#[serde(tag = "type")]
pub enum EncoderConfig {
    /// `LogMelEncoderConfig`.
    #[serde(rename = "log_mel")]
    LogMel(LogMelEncoderConfig),
    /// `Wav2Vec2Config` (the Python defaults, a small model, for absent fields).
    #[serde(rename = "wav2vec2")]
    Wav2Vec2(Wav2Vec2EncoderConfig),
}

/// `models.speech_encoder.LogMelEncoderConfig`.
#[derive(Clone, Debug, Deserialize)]
#[serde(default)]
pub struct LogMelEncoderConfig {
    /// Mel bins per feature frame.
    pub n_mels: usize,
    /// Motion frames per second (`None`: the stage-2 `fps`, as `SpeechToMotion` sets it).
    pub fps: Option<u32>,
    /// Feature frames per second (100).
    pub feature_rate: u32,
    /// `K`: mel frames per motion frame.
    pub window_frames: usize,
    /// `R`: the newest mel frame read is `c_i + R` (may be negative).
    pub right_frames: i64,
    /// Encoder width.
    pub d_model: usize,
    /// Encoder layers.
    pub n_layers: usize,
    /// Encoder heads.
    pub n_heads: usize,
    /// Encoder feed-forward width.
    pub d_ff: usize,
    /// Future motion frames layer 0 sees (`None`: every layer unbounded).
    #[serde(default = "lookahead_default")]
    pub lookahead_frames: Option<usize>,
    /// Past motion frames every layer sees (`None`: unbounded).
    #[serde(default = "left_context_default")]
    pub left_context: Option<usize>,
}

impl Default for LogMelEncoderConfig {
    fn default() -> Self {
        Self {
            n_mels: 80,
            fps: None,
            feature_rate: 100,
            window_frames: 8,
            right_frames: 2,
            d_model: 128,
            n_layers: 4,
            n_heads: 4,
            d_ff: 512,
            lookahead_frames: lookahead_default(),
            left_context: left_context_default(),
        }
    }
}

/// `models.speech_encoder.Wav2Vec2Config` (field names as in `transformers`).
#[derive(Clone, Debug, Deserialize)]
#[serde(default)]
pub struct Wav2Vec2EncoderConfig {
    /// Output channels of each convolution.
    pub conv_dim: Vec<usize>,
    /// Kernel of each convolution.
    pub conv_kernel: Vec<usize>,
    /// Stride of each convolution.
    pub conv_stride: Vec<usize>,
    /// Whether the convolutions have biases.
    pub conv_bias: bool,
    /// `group` (the only layout implemented on both sides).
    pub feat_extract_norm: String,
    /// Transformer width.
    pub hidden_size: usize,
    /// Transformer layers.
    pub num_hidden_layers: usize,
    /// Attention heads.
    pub num_attention_heads: usize,
    /// Feed-forward width.
    pub intermediate_size: usize,
    /// Kernel of the positional convolution.
    pub num_conv_pos_embeddings: usize,
    /// Groups of the positional convolution.
    pub num_conv_pos_embedding_groups: usize,
    /// Epsilon of every layer norm.
    pub layer_norm_eps: f32,
    /// Whether the input is normalised over the clip.
    pub do_normalize: bool,
    /// Epsilon of that normalisation.
    pub normalize_eps: f64,
}

impl Default for Wav2Vec2EncoderConfig {
    fn default() -> Self {
        Self {
            conv_dim: vec![64; 7],
            conv_kernel: vec![10, 3, 3, 3, 3, 2, 2],
            conv_stride: vec![5, 2, 2, 2, 2, 2, 2],
            conv_bias: false,
            feat_extract_norm: "group".into(),
            hidden_size: 64,
            num_hidden_layers: 2,
            num_attention_heads: 4,
            intermediate_size: 128,
            num_conv_pos_embeddings: 16,
            num_conv_pos_embedding_groups: 4,
            layer_norm_eps: 1e-5,
            do_normalize: true,
            normalize_eps: 1e-7,
        }
    }
}

impl Wav2Vec2EncoderConfig {
    /// The same model in the configuration of the HF-layout port ([`super::super::wav2vec2`]).
    pub fn hf(&self) -> crate::models::wav2vec2::Wav2Vec2Config {
        crate::models::wav2vec2::Wav2Vec2Config {
            hidden_size: self.hidden_size,
            num_hidden_layers: self.num_hidden_layers,
            num_attention_heads: self.num_attention_heads,
            intermediate_size: self.intermediate_size,
            hidden_act: "gelu".into(),
            layer_norm_eps: self.layer_norm_eps,
            feat_extract_norm: self.feat_extract_norm.clone(),
            feat_extract_activation: "gelu".into(),
            conv_dim: self.conv_dim.clone(),
            conv_stride: self.conv_stride.clone(),
            conv_kernel: self.conv_kernel.clone(),
            conv_bias: self.conv_bias,
            num_conv_pos_embeddings: self.num_conv_pos_embeddings,
            num_conv_pos_embedding_groups: self.num_conv_pos_embedding_groups,
            do_stable_layer_norm: false,
        }
    }
}

/// `models.vqvae.VQVAEConfig` (the fields the prior decoder and quantizer read).
#[derive(Clone, Debug, Deserialize)]
#[serde(default)]
pub struct VqVaeConfig {
    /// Values per motion frame.
    pub motion_dim: usize,
    /// Width of the prior decoder.
    pub hidden: usize,
    /// Causal layers of the prior decoder.
    pub decoder_layers: usize,
    /// Heads of those layers.
    pub n_heads: usize,
    /// Feed-forward width of those layers.
    pub d_ff: usize,
    /// Kernel of the causal convolution.
    pub conv_kernel: usize,
    /// `fq`: codes per motion frame.
    pub face_quan_num: usize,
    /// `zdim`: dimension of a code.
    pub zquant_dim: usize,
    /// `K`: codebook entries.
    pub codebook_size: usize,
    /// Past frames the decoder attends (`None`: all).
    #[serde(default = "decoder_window_default")]
    pub decoder_window: Option<usize>,
    /// Negative slope of the leaky ReLU after the convolution.
    pub leaky_slope: f32,
}

impl Default for VqVaeConfig {
    fn default() -> Self {
        Self {
            motion_dim: 52,
            hidden: 128,
            decoder_layers: 2,
            n_heads: 4,
            d_ff: 256,
            conv_kernel: 5,
            face_quan_num: 4,
            zquant_dim: 32,
            codebook_size: 256,
            decoder_window: decoder_window_default(),
            leaky_slope: 0.2,
        }
    }
}

impl VqVaeConfig {
    /// `fq·zdim`: the code features of one frame.
    pub fn code_frame_dim(&self) -> usize {
        self.face_quan_num * self.zquant_dim
    }
}

fn one() -> f64 {
    1.0
}
fn one_f32() -> f32 {
    1.0
}
fn yes() -> bool {
    true
}
fn sample_rate() -> u32 {
    16000
}
fn w2v_normalize_eps() -> f64 {
    1e-7
}
fn lookahead_default() -> Option<usize> {
    Some(1)
}
fn left_context_default() -> Option<usize> {
    Some(150)
}
fn decoder_window_default() -> Option<usize> {
    Some(150)
}

fn check_heads(what: &str, width: usize, heads: usize) -> Result<(), ModelError> {
    if heads == 0 || !width.is_multiple_of(heads) {
        return Err(ModelError::Config(format!(
            "{what}: width {width} is not a positive multiple of {heads} heads"
        )));
    }
    Ok(())
}

impl ModelConfig {
    /// Reads and validates `path` (a `model.json`).
    pub fn from_file(path: &Path) -> Result<Self, ModelError> {
        let text = std::fs::read_to_string(path).map_err(|cause| ModelError::Io {
            path: path.to_path_buf(),
            cause,
        })?;
        Self::from_json(&text, path)
    }

    /// Parses and validates `model.json` text; `path` names it in errors.
    pub fn from_json(text: &str, path: &Path) -> Result<Self, ModelError> {
        let config: Self = serde_json::from_str(text).map_err(|cause| ModelError::ConfigJson {
            path: path.to_path_buf(),
            cause,
        })?;
        config.validate()?;
        Ok(config)
    }

    /// Checks the format, the system, and that every size fits together.
    pub fn validate(&self) -> Result<(), ModelError> {
        let bad = |m: String| Err(ModelError::Config(m));
        if self.format != FORMAT || self.format_version != FORMAT_VERSION {
            return bad(format!(
                "format {:?} version {} (expected {FORMAT:?} version {FORMAT_VERSION})",
                self.format, self.format_version
            ));
        }
        let arch = &self.architecture;
        if self.system != arch.system {
            return bad(format!(
                "system {:?} differs from architecture.system {:?}",
                self.system, arch.system
            ));
        }
        if self.fps == 0 || arch.fps != self.fps {
            return bad(format!(
                "fps {} and architecture.fps {} must be equal and positive",
                self.fps, arch.fps
            ));
        }
        if self.motion_dim == 0 || arch.motion_dim != self.motion_dim {
            return bad(format!(
                "motion_dim {} and architecture.motion_dim {} must be equal and positive",
                self.motion_dim, arch.motion_dim
            ));
        }
        if !(self.motion_scale.is_finite() && self.motion_scale != 0.0) {
            return bad(format!("motion_scale {} is not usable", self.motion_scale));
        }
        match self.motion_space {
            MotionSpace::Arkit52 => {
                let Some(names) = &self.blendshape_names else {
                    return bad("an arkit52 model needs blendshape_names".into());
                };
                if names.len() != self.motion_dim
                    || names.iter().any(|n| !ARKIT_NAMES.contains(&n.as_str()))
                {
                    return bad(format!(
                        "blendshape_names must be {} ARKit names",
                        self.motion_dim
                    ));
                }
            }
            MotionSpace::Vertices => {
                if self.vertex_count.map(|v| 3 * v) != Some(self.motion_dim) {
                    return bad(format!(
                        "vertex_count {:?} does not give motion_dim {}",
                        self.vertex_count, self.motion_dim
                    ));
                }
            }
        }
        if arch.n_styles == 0 || self.styles.len() != arch.n_styles {
            return bad(format!(
                "{} style names for n_styles {}",
                self.styles.len(),
                arch.n_styles
            ));
        }
        check_heads("decoder", arch.d_model, arch.n_heads)?;
        if arch.ppe_period() == 0 {
            return bad("the PPE period must be positive".into());
        }
        match (arch.system.as_str(), &arch.prior) {
            ("two_stage", Some(prior)) => {
                check_heads("prior decoder", prior.hidden, prior.n_heads)?;
                if prior.motion_dim != self.motion_dim
                    || prior.conv_kernel == 0
                    || prior.code_frame_dim() == 0
                    || prior.codebook_size == 0
                {
                    return bad(format!(
                        "prior: motion_dim {}, conv_kernel {}, fq·zdim {}, codebook_size {}",
                        prior.motion_dim,
                        prior.conv_kernel,
                        prior.code_frame_dim(),
                        prior.codebook_size
                    ));
                }
            }
            ("two_stage", None) => return bad("a two_stage model needs a prior".into()),
            ("no_codebook", _) => {}
            (other, _) => {
                return Err(ModelError::Unsupported(format!(
                    "system {other:?} (this runtime runs two_stage and no_codebook)"
                )));
            }
        }
        if let Some(det) = &arch.detectors {
            if self.motion_space != MotionSpace::Arkit52
                || self.mouth_close != Some(MouthClose::SealFraction)
            {
                return bad("frame detectors need an arkit52 model with mouth_close \
                            seal_fraction"
                    .into());
            }
            for (which, ramp) in [("seal", &det.seal), ("open", &det.open)] {
                if let Some(r) = ramp {
                    r.validate(which)?;
                }
            }
        }
        match (&arch.encoder, &self.frontend) {
            (EncoderConfig::LogMel(enc), FrontEnd::LogMel(fe)) => {
                fe.validate()?;
                check_heads("speech encoder", enc.d_model, enc.n_heads)?;
                if enc.n_mels != fe.n_mels || enc.window_frames == 0 || enc.feature_rate == 0 {
                    return bad(format!(
                        "speech encoder: n_mels {} (front end {}), window_frames {}, \
                         feature_rate {}",
                        enc.n_mels, fe.n_mels, enc.window_frames, enc.feature_rate
                    ));
                }
                if enc.fps.is_some_and(|f| f != self.fps) {
                    return bad(format!(
                        "speech encoder fps {:?} differs from fps {}",
                        enc.fps, self.fps
                    ));
                }
            }
            (EncoderConfig::LogMel(enc), FrontEnd::Whisper(fe)) => {
                fe.validate()?;
                check_heads("speech encoder", enc.d_model, enc.n_heads)?;
                if enc.n_mels != fe.whisper.d_model
                    || enc.window_frames == 0
                    || enc.feature_rate != WHISPER_FEATURE_RATE
                {
                    return bad(format!(
                        "speech encoder on the whisper front end: n_mels {} (whisper d_model {}), \
                         window_frames {}, feature_rate {} (whisper: {WHISPER_FEATURE_RATE})",
                        enc.n_mels, fe.whisper.d_model, enc.window_frames, enc.feature_rate
                    ));
                }
                if enc.fps.is_some_and(|f| f != self.fps) {
                    return bad(format!(
                        "speech encoder fps {:?} differs from fps {}",
                        enc.fps, self.fps
                    ));
                }
            }
            (EncoderConfig::Wav2Vec2(enc), FrontEnd::Wav2Vec2 { sample_rate, .. }) => {
                if *sample_rate != 16000 {
                    return Err(ModelError::Unsupported(format!(
                        "wav2vec2 sample_rate {sample_rate}"
                    )));
                }
                enc.hf().validate()?;
            }
            _ => return bad("the front end does not fit the speech encoder".into()),
        }
        Ok(())
    }
}
