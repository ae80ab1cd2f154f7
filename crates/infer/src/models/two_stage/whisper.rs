//! The Whisper front end of `training/facetalk_train/whisper.py`: OpenAI Whisper's audio encoder
//! (`tiny.en`, as published or distilled for the band) on a bounded attention band, so that it
//! streams. The log-mel speech encoder of stage 2 reads its hidden states at 50 Hz.
//!
//! - Log-mel ([`WhisperLogMel`]), as the reference's `log_mel_spectrogram`: 400-sample periodic
//!   Hann frames every 160 samples, centred with reflect padding of 200 samples, the last frame
//!   dropped (`M = N // 160` frames; frame `k` covers samples `160k − 200 .. 160k + 200`), the
//!   power of the 400-point DFT (in `f64`), the mel filters `mel_filters [n_mels, 201]` of the
//!   weights, `log10(max(E, 1e-10))` (cast to `f32`), a floor 8 below the maximum — the
//!   utterance's, or (`causal`) the running maximum over the frames so far of each frame's
//!   maximum — and `(x + 4)/4`, in `f32` as the PyTorch code. Fewer than 201 samples give
//!   `N // 160` rows of zeros.
//! - Encoder ([`WhisperEncoder`]): `GELU(conv1)` (kernel 3, padding 1), `GELU(conv2)` (kernel 3,
//!   stride 2, padding 1: `J = (M + 1) // 2` frames), `+ positional_embedding[j mod n_ctx]`
//!   (cyclic positions, phase 0), pre-norm blocks whose self-attention (no key bias, no position
//!   bias) sees keys `j − left_context ..= j + lookahead_frames`, then `ln_post`. The
//!   attention accumulates its softmax denominators and value sums in `f64`
//!   ([`MultiHeadAttention::with_wide_sums`]): over the 1500 keys of an unbounded band the
//!   `f32` chains in key order drift by 1.7e-4 from the reference after the four blocks (the
//!   many small weights are rounded away in the same direction), the `f64` sums by 2.3e-5, what
//!   the projections' `f32` chains (`K` = 384 and 1536, about 1e-5 each) leave; on the deployed
//!   band of ≤ 102 keys they cost no measurable time.
//!
//! Both run incrementally ([`WhisperStream`]): a mel frame once the samples up to its window's
//! end (`160k + 200`) have arrived (the reflected tail frames when the utterance is complete), a
//! convolution frame once its inputs have, each block's output once its `lookahead_frames` future
//! inputs have, key/value caches bounded by `left_context`. Every product is batch-invariant and
//! every other step works row by row, so a stream gives the offline values to the bit.
//!
//! Look-ahead of encoder frame `j` (at `20j` ms): the convolutions read mel frame `2j + 2`, whose
//! window ends at sample `320j + 520`, and each block adds `lookahead_frames` frames:
//! [`WhisperConfig::samples_needed`] gives `320·(j + n_layers·lookahead_frames) + 520` samples,
//! `32.5 + 20·n_layers·lookahead_frames` ms past the frame.

use facetalk_core::ops::{Activation, InvariantLinear};
use facetalk_core::{Tensor, WeightsPrefix};
use serde::Deserialize;

use super::config::Normalization;

use super::layers::{
    Band, EncoderLayer, EncoderLayerState, FeedForward, LN_EPS, MultiHeadAttention, load_linear,
    norm_rows,
};
use super::mel_spectrum::{MelSpectrum, SpectrumScratch};
use super::stream::NotStreamable;
use crate::models::ModelError;
use crate::models::layers::LayerNorm;

/// Input samples per second.
pub const SAMPLE_RATE: u32 = 16000;
/// DFT size and window length.
pub const N_FFT: usize = 400;
/// Samples between mel frames.
pub const HOP: usize = 160;
/// Reflect padding at each end (`N_FFT / 2`).
pub const PAD: usize = N_FFT / 2;
/// Frequency bins of the DFT.
pub const N_BINS: usize = N_FFT / 2 + 1;
/// Encoder frames per second.
pub const FEATURE_RATE: u32 = 50;
/// Floor of the mel energies before the log.
pub const LOG_FLOOR: f64 = 1e-10;
/// The floor of the log-mel lies this far below the maximum.
pub const DYNAMIC_RANGE: f32 = 8.0;

/// `whisper.WhisperConfig`: the encoder's sizes and the streaming band (`frontend.whisper` of
/// `model.json`; absent fields take the Python defaults, `tiny.en` with a band of 100 past and 1
/// future frame).
#[derive(Clone, Debug, PartialEq, Eq, Deserialize)]
#[serde(default)]
pub struct WhisperConfig {
    /// Mel filters (80).
    pub n_mels: usize,
    /// Positions of the positional embedding (1500), cycled past the end.
    pub n_ctx: usize,
    /// Encoder width (384).
    pub d_model: usize,
    /// Attention heads (6).
    pub n_heads: usize,
    /// Blocks (4).
    pub n_layers: usize,
    /// Past encoder frames each block attends (`None`: all).
    pub left_context: Option<usize>,
    /// Future encoder frames each block attends (`None`: all).
    pub lookahead_frames: Option<usize>,
    /// `FILE` or `FILE#PREFIX`: where the encoder's tensors are (an exported model:
    /// `model.safetensors#frontend.whisper.`).
    pub weights: String,
}

impl Default for WhisperConfig {
    fn default() -> Self {
        Self {
            n_mels: 80,
            n_ctx: 1500,
            d_model: 384,
            n_heads: 6,
            n_layers: 4,
            left_context: Some(100),
            lookahead_frames: Some(1),
            weights: String::new(),
        }
    }
}

impl WhisperConfig {
    /// Checks that the sizes fit together.
    pub fn validate(&self) -> Result<(), ModelError> {
        if self.n_mels == 0 || self.n_ctx == 0 || self.d_model == 0 {
            return Err(ModelError::Config(format!(
                "whisper: n_mels {}, n_ctx {}, d_model {} must be positive",
                self.n_mels, self.n_ctx, self.d_model
            )));
        }
        if self.n_heads == 0 || !self.d_model.is_multiple_of(self.n_heads) {
            return Err(ModelError::Config(format!(
                "whisper: width {} is not a positive multiple of {} heads",
                self.d_model, self.n_heads
            )));
        }
        Ok(())
    }

    /// The weights spec split into its file and its tensor-name prefix (without the trailing
    /// dot): `"model.safetensors#frontend.whisper."` → `("model.safetensors", "frontend.whisper")`.
    pub fn weights_spec(&self) -> (&str, &str) {
        let (file, prefix) = self.weights.split_once('#').unwrap_or((&self.weights, ""));
        (file, prefix.strip_suffix('.').unwrap_or(prefix))
    }

    /// Encoder frames for `samples` samples: `(N // 160 + 1) // 2`.
    pub fn num_frames(samples: usize) -> usize {
        (samples / HOP).div_ceil(2)
    }

    /// Future encoder frames every output frame depends on through the blocks
    /// (`n_layers·lookahead_frames`; `None`: unbounded).
    pub fn frames_ahead(&self) -> Option<usize> {
        self.lookahead_frames.map(|f| f * self.n_layers)
    }

    /// The samples that must have arrived before encoder frame `j` is final in a stream (the
    /// mel window of conv frame `j + n_layers·lookahead_frames`, see the module documentation);
    /// `None` with an unbounded look-ahead.
    pub fn samples_needed(&self, j: usize) -> Option<usize> {
        let q = j + self.frames_ahead()?;
        Some((2 * q + 2) * HOP + PAD)
    }

    /// Audio past an encoder frame's time that the frame depends on, in ms
    /// (`WhisperConfig.lookahead_ms`): `32.5 + 20·n_layers·lookahead_frames`.
    pub fn lookahead_ms(&self) -> Option<f64> {
        let frames = self.lookahead_frames?;
        Some(
            1000.0 * (2 * HOP + N_FFT / 2) as f64 / f64::from(SAMPLE_RATE)
                + 20.0 * self.n_layers as f64 * frames as f64,
        )
    }
}

/// The log-mel of the Whisper front end: window, filters and DFT plan built once.
pub struct WhisperLogMel {
    n_mels: usize,
    spectrum: MelSpectrum,
}

impl std::fmt::Debug for WhisperLogMel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WhisperLogMel")
            .field("n_mels", &self.n_mels)
            .finish_non_exhaustive()
    }
}

impl WhisperLogMel {
    /// The log-mel with the filters `mel_filters` (`[n_mels, 201]`).
    pub fn new(mel_filters: &Tensor) -> Result<Self, ModelError> {
        let shape = mel_filters.shape();
        if shape.len() != 2 || shape[1] != N_BINS || shape[0] == 0 {
            return Err(ModelError::Config(format!(
                "whisper mel_filters has shape {shape:?}, expected [n_mels, {N_BINS}]"
            )));
        }
        let filters: Vec<Vec<f64>> = mel_filters
            .data()
            .chunks_exact(N_BINS)
            .map(|row| row.iter().map(|&v| f64::from(v)).collect())
            .collect();
        Ok(Self {
            n_mels: shape[0],
            spectrum: MelSpectrum::new(N_FFT, filters),
        })
    }

    /// Mel filters.
    pub fn n_mels(&self) -> usize {
        self.n_mels
    }

    /// Mel frames for `samples` samples: `N // 160`.
    pub fn num_frames(samples: usize) -> usize {
        samples / HOP
    }

    fn scratch(&self) -> SpectrumScratch {
        self.spectrum.scratch()
    }

    /// `log10(max(E, 1e-10))` of frame `k` into `out` (`n_mels` values): `sample(i)` gives the
    /// sample at index `i` of the reflect-padded signal's range `160k − 200 .. 160k + 200`.
    fn frame_into(
        &self,
        k: usize,
        sample: impl Fn(i64) -> f32,
        scratch: &mut SpectrumScratch,
        out: &mut [f32],
    ) {
        let start = (k * HOP) as i64 - PAD as i64;
        let energies = self
            .spectrum
            .energies(|n| sample(start + n as i64), scratch);
        for (o, &e) in out.iter_mut().zip(energies) {
            *o = e.max(LOG_FLOOR).log10() as f32;
        }
    }

    /// The un-normalised log-mel of every frame of a whole utterance, `M` rows of `n_mels`.
    fn raw_frames(&self, samples: &[f32]) -> Vec<f32> {
        let n = samples.len();
        let mut out = vec![0.0f32; Self::num_frames(n) * self.n_mels];
        if n <= PAD {
            return out;
        }
        let mut scratch = self.scratch();
        for (k, row) in out.chunks_exact_mut(self.n_mels).enumerate() {
            self.frame_into(k, |i| samples[reflect(i, n)], &mut scratch, row);
        }
        out
    }

    /// The normalised log-mel `[M, n_mels]` of a whole utterance (`whisper.log_mel`), with
    /// `utterance` or `causal` normalisation.
    pub fn log_mel(&self, samples: &[f32], normalization: Normalization) -> Tensor {
        let mut stream = self.stream_over(samples, normalization);
        let rows = stream.push(samples, true);
        let m = rows.len() / self.n_mels;
        Tensor::from_vec([m, self.n_mels], rows).expect("rows of n_mels values")
    }

    /// A frame-by-frame log-mel over the whole of `samples` (pushed afterwards, in any chunks),
    /// read once first for the `utterance` maximum.
    pub fn stream_over(
        &self,
        samples: &[f32],
        normalization: Normalization,
    ) -> WhisperMelStream<'_> {
        let peak = match normalization {
            Normalization::Utterance => {
                let raw = self.raw_frames(samples);
                let max = raw.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                Peak::Fixed(if raw.is_empty() { 0.0 } else { max })
            }
            _ => Peak::Running(f32::NEG_INFINITY),
        };
        self.stream_with(peak)
    }

    /// A frame-by-frame log-mel for a stream: `causal` normalisation only (the `utterance`
    /// maximum is not known before the end).
    pub fn stream(
        &self,
        normalization: Normalization,
    ) -> Result<WhisperMelStream<'_>, NotStreamable> {
        match normalization {
            Normalization::Causal => Ok(self.stream_with(Peak::Running(f32::NEG_INFINITY))),
            _ => Err(NotStreamable::UtteranceNormalization),
        }
    }

    fn stream_with(&self, peak: Peak) -> WhisperMelStream<'_> {
        WhisperMelStream {
            front: self,
            buffer: Vec::new(),
            buffer_start: 0,
            received: 0,
            next_frame: 0,
            peak,
            scratch: self.scratch(),
        }
    }
}

/// Index of the reflect-padded sample `i` in a signal of `n > 200` samples.
fn reflect(i: i64, n: usize) -> usize {
    let n = n as i64;
    let r = if i < 0 {
        -i
    } else if i >= n {
        2 * (n - 1) - i
    } else {
        i
    };
    r as usize
}

/// The maximum the floor is taken from.
#[derive(Clone, Copy, Debug)]
enum Peak {
    /// The utterance's, known in advance.
    Fixed(f32),
    /// The running maximum of the frames so far (`causal`).
    Running(f32),
}

/// The Whisper log-mel on a growing stream of samples: frame `k` once samples up to `160k + 200`
/// have arrived (and at least 201, for the reflection at the start), the tail frames, whose
/// windows reach past the end, when the utterance is complete.
pub struct WhisperMelStream<'a> {
    front: &'a WhisperLogMel,
    /// Samples from absolute index `buffer_start` on.
    buffer: Vec<f32>,
    buffer_start: usize,
    received: usize,
    next_frame: usize,
    peak: Peak,
    scratch: SpectrumScratch,
}

impl std::fmt::Debug for WhisperMelStream<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WhisperMelStream")
            .field("next_frame", &self.next_frame)
            .finish_non_exhaustive()
    }
}

impl WhisperMelStream<'_> {
    /// Frames computed so far.
    pub fn frames(&self) -> usize {
        self.next_frame
    }

    /// Appends `samples` (the last ones if `complete`) and returns the normalised frames that
    /// became available, `n_mels` values each.
    pub fn push(&mut self, samples: &[f32], complete: bool) -> Vec<f32> {
        let n_mels = self.front.n_mels;
        self.buffer.extend_from_slice(samples);
        self.received += samples.len();
        let n = self.received;
        let total = WhisperLogMel::num_frames(n);
        let mut out = Vec::new();
        if n <= PAD {
            // Too short to reflect: `N // 160` rows of zeros at the end.
            if complete {
                out.resize((total - self.next_frame) * n_mels, 0.0);
                self.next_frame = total;
            }
            return out;
        }
        let mut row = vec![0.0f32; n_mels];
        loop {
            let k = self.next_frame;
            let ready = if complete {
                k < total
            } else {
                k * HOP + PAD <= n
            };
            if !ready {
                break;
            }
            let (buffer, start) = (&self.buffer, self.buffer_start);
            self.front.frame_into(
                k,
                |i| {
                    let r = if complete {
                        reflect(i, n)
                    } else {
                        i.unsigned_abs() as usize
                    };
                    buffer[r - start]
                },
                &mut self.scratch,
                &mut row,
            );
            let peak = match &mut self.peak {
                Peak::Fixed(p) => *p,
                Peak::Running(p) => {
                    let frame_max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                    *p = p.max(frame_max);
                    *p
                }
            };
            let floor = peak - DYNAMIC_RANGE;
            out.extend(row.iter().map(|&v| (v.max(floor) + 4.0) / 4.0));
            self.next_frame += 1;
        }
        // The next frame reads from `160k − 200` on (reflected indices of later frames lie
        // inside their own windows).
        let keep_from = (self.next_frame * HOP).saturating_sub(PAD).min(n);
        let drop = keep_from.saturating_sub(self.buffer_start);
        if drop > 0 {
            self.buffer.drain(..drop);
            self.buffer_start += drop;
        }
        out
    }
}

/// A convolution of kernel 3 over frames, as a batch-invariant product of the three input frames
/// `[x_{t−1}, x_t, x_{t+1}]` (zeros outside the sequence) with the kernel laid out `[out, 3, in]`.
#[derive(Debug)]
struct Conv3 {
    linear: InvariantLinear,
    channels: usize,
}

impl Conv3 {
    /// `nn.Conv1d(c_in, c_out, 3)` under `w`: `weight [c_out, c_in, 3]`, `bias [c_out]`; the
    /// kernel in `f16` panels if the file stores it as `F16` (the same products, see
    /// [`load_linear`]).
    fn load(w: &WeightsPrefix<'_>, c_in: usize, c_out: usize) -> Result<Self, ModelError> {
        let shape = [c_out, c_in, 3];
        let bias = w.get("bias", &[c_out])?;
        let linear = match w.get_f16("weight", &shape)? {
            Some(half) => InvariantLinear::from_f16(
                c_out,
                3 * c_in,
                &taps_first(&half, c_out, c_in),
                Some(&bias),
            )?,
            None => {
                let weight = w.get("weight", &shape)?;
                let laid = taps_first(weight.data(), c_out, c_in);
                InvariantLinear::new(&Tensor::from_vec([c_out, 3 * c_in], laid)?, Some(&bias))?
            }
        };
        Ok(Self {
            linear,
            channels: c_in,
        })
    }
}

/// A kernel-3 convolution's weight `[c_out, c_in, 3]` laid out `[c_out, 3, c_in]`.
fn taps_first<T: Copy + Default>(src: &[T], c_out: usize, c_in: usize) -> Vec<T> {
    let mut laid = vec![T::default(); c_out * 3 * c_in];
    for o in 0..c_out {
        for c in 0..c_in {
            for k in 0..3 {
                laid[(o * 3 + k) * c_in + c] = src[(o * c_in + c) * 3 + k];
            }
        }
    }
    laid
}

/// Rows of a sequence from absolute index `first` on; rows before `first` are forgotten.
#[derive(Debug, Default)]
struct Rows {
    data: Vec<f32>,
    first: usize,
    len: usize,
}

impl Rows {
    fn push(&mut self, rows: &[f32], width: usize) {
        self.data.extend_from_slice(rows);
        self.len += rows.len() / width.max(1);
    }

    /// Row `i` (`None` outside the sequence `0 .. len`); `i` must not be forgotten.
    fn get(&self, i: i64, width: usize) -> Option<&[f32]> {
        if i < 0 || i as usize >= self.len {
            return None;
        }
        let at = (i as usize - self.first) * width;
        Some(&self.data[at..at + width])
    }

    fn forget_before(&mut self, i: usize, width: usize) {
        let dead = i.min(self.len).saturating_sub(self.first);
        if dead > 0 {
            self.data.drain(..dead * width);
            self.first += dead;
        }
    }
}

/// Whisper's audio encoder (`whisper.WhisperEncoder`) with its log-mel.
#[derive(Debug)]
pub struct WhisperEncoder {
    cfg: WhisperConfig,
    mel: WhisperLogMel,
    conv1: Conv3,
    conv2: Conv3,
    /// `[n_ctx, d_model]`.
    positional_embedding: Vec<f32>,
    blocks: Vec<EncoderLayer>,
    ln_post: LayerNorm,
}

/// The state of a [`WhisperEncoder`] over a growing utterance (after the log-mel).
#[derive(Debug, Default)]
pub struct WhisperEncoderState {
    mel: Rows,
    conv1: Rows,
    conv2_done: usize,
    blocks: Vec<EncoderLayerState>,
}

impl WhisperEncoderState {
    /// Positions held in the blocks' key/value caches, per block.
    pub fn held(&self) -> Vec<usize> {
        self.blocks.iter().map(EncoderLayerState::held).collect()
    }
}

impl WhisperEncoder {
    /// Loads the encoder's tensors under `w` (e.g. `frontend.whisper` of a model's weights), each
    /// by name with the shape `cfg` gives: `conv1`, `conv2`, `positional_embedding`,
    /// `mel_filters`, `blocks.{i}.{attn_ln, attn.{query, key (no bias), value, out}, mlp_ln,
    /// mlp.0, mlp.2}`, `ln_post`.
    pub fn load(w: &WeightsPrefix<'_>, cfg: &WhisperConfig) -> Result<Self, ModelError> {
        cfg.validate()?;
        let d = cfg.d_model;
        let mel = WhisperLogMel::new(&w.get("mel_filters", &[cfg.n_mels, N_BINS])?)?;
        let blocks = (0..cfg.n_layers)
            .map(|i| {
                let b = w.pp("blocks").pp(i);
                let a = b.pp("attn");
                let attn = MultiHeadAttention::from_parts(
                    load_linear(&a.pp("query"), d, d, true)?,
                    load_linear(&a.pp("key"), d, d, false)?,
                    load_linear(&a.pp("value"), d, d, true)?,
                    load_linear(&a.pp("out"), d, d, true)?,
                    cfg.n_heads,
                )
                .with_wide_sums();
                let mlp = FeedForward::from_parts(
                    load_linear(&b.pp("mlp").pp(0), d, 4 * d, true)?,
                    load_linear(&b.pp("mlp").pp(2), 4 * d, d, true)?,
                );
                Ok(EncoderLayer::from_parts(
                    d,
                    LayerNorm::load(&b.pp("attn_ln"), d, LN_EPS)?,
                    attn,
                    LayerNorm::load(&b.pp("mlp_ln"), d, LN_EPS)?,
                    mlp,
                ))
            })
            .collect::<Result<_, ModelError>>()?;
        Ok(Self {
            mel,
            conv1: Conv3::load(&w.pp("conv1"), cfg.n_mels, d)?,
            conv2: Conv3::load(&w.pp("conv2"), d, d)?,
            positional_embedding: w.get("positional_embedding", &[cfg.n_ctx, d])?.into_vec(),
            blocks,
            ln_post: LayerNorm::load(&w.pp("ln_post"), d, LN_EPS)?,
            cfg: cfg.clone(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &WhisperConfig {
        &self.cfg
    }

    /// Output width (`d_model`).
    pub fn out_dim(&self) -> usize {
        self.cfg.d_model
    }

    /// The log-mel of the front end.
    pub fn log_mel(&self) -> &WhisperLogMel {
        &self.mel
    }

    /// A fresh utterance.
    pub fn start(&self) -> WhisperEncoderState {
        WhisperEncoderState {
            blocks: self
                .blocks
                .iter()
                .map(|_| EncoderLayerState::default())
                .collect(),
            ..WhisperEncoderState::default()
        }
    }

    /// The hidden states `[J, d_model]` of a whole normalised log-mel `[M, n_mels]`
    /// (`WhisperEncoder.forward` at phase 0).
    pub fn forward(&self, mel: &Tensor) -> Result<Tensor, ModelError> {
        let mut state = self.start();
        let out = self.push(&mut state, mel.data(), true)?;
        let rows = out.len() / self.cfg.d_model;
        Ok(Tensor::from_vec([rows, self.cfg.d_model], out)?)
    }

    /// Appends normalised log-mel rows (`n_mels` values each; the last ones if `complete`) and
    /// returns the hidden states (`d_model` values each) that became final.
    pub fn push(
        &self,
        state: &mut WhisperEncoderState,
        mel: &[f32],
        complete: bool,
    ) -> Result<Vec<f32>, ModelError> {
        let (n_mels, d) = (self.cfg.n_mels, self.cfg.d_model);
        state.mel.push(mel, n_mels);
        // conv1 frame `m` reads mel frames `m − 1 ..= m + 1`.
        let m_end = if complete {
            state.mel.len
        } else {
            state.mel.len.saturating_sub(1)
        };
        let c1 = conv_frames(&self.conv1, &state.mel, state.conv1.len, m_end, 1)?;
        state.conv1.push(&c1, d);
        state
            .mel
            .forget_before(state.conv1.len.saturating_sub(1), n_mels);
        // conv2 frame `j` reads conv1 frames `2j − 1 ..= 2j + 1`: `(M + 1) // 2` frames in all.
        let j_end = if complete {
            state.conv1.len.div_ceil(2)
        } else {
            state.conv1.len / 2
        };
        let j0 = state.conv2_done.min(j_end);
        let mut x = conv_frames(&self.conv2, &state.conv1, j0, j_end, 2)?;
        for (r, row) in x.chunks_exact_mut(d).enumerate() {
            let p = (j0 + r) % self.cfg.n_ctx * d;
            for (v, e) in row.iter_mut().zip(&self.positional_embedding[p..p + d]) {
                *v += e;
            }
        }
        state.conv2_done = j_end.max(state.conv2_done);
        state
            .conv1
            .forget_before((2 * state.conv2_done).saturating_sub(1), d);
        let band = Band {
            past: self.cfg.left_context,
            future: self.cfg.lookahead_frames,
            bias: None,
        };
        for (block, block_state) in self.blocks.iter().zip(&mut state.blocks) {
            x = block.push(block_state, &x, complete, band)?;
        }
        Ok(norm_rows(&self.ln_post, &x, d)?)
    }
}

/// `GELU(conv(x))` of the output frames `from .. to` of a kernel-3 convolution of stride
/// `stride` and padding 1 over `input` (output `t` reads inputs `stride·t − 1 ..= stride·t + 1`).
fn conv_frames(
    conv: &Conv3,
    input: &Rows,
    from: usize,
    to: usize,
    stride: usize,
) -> Result<Vec<f32>, ModelError> {
    let c = conv.channels;
    let mut cols = Vec::with_capacity(to.saturating_sub(from) * 3 * c);
    for t in from..to {
        for k in 0..3i64 {
            match input.get((stride * t) as i64 - 1 + k, c) {
                Some(row) => cols.extend_from_slice(row),
                None => cols.extend(std::iter::repeat_n(0.0, c)),
            }
        }
    }
    let mut y = conv.linear.forward(&cols)?;
    Activation::GeluErf.apply_slice(&mut y);
    Ok(y)
}

/// The whole front end over one utterance, run incrementally: samples in, hidden states out.
#[derive(Debug)]
pub struct WhisperStream<'a> {
    encoder: &'a WhisperEncoder,
    mel: WhisperMelStream<'a>,
    state: WhisperEncoderState,
}

impl<'a> WhisperStream<'a> {
    /// A stream for live audio: `causal` normalisation and a bounded look-ahead only.
    pub fn new(
        encoder: &'a WhisperEncoder,
        normalization: Normalization,
    ) -> Result<Self, NotStreamable> {
        if encoder.cfg.lookahead_frames.is_none() {
            return Err(NotStreamable::UnboundedFrontEndLookahead);
        }
        Ok(Self {
            mel: encoder.mel.stream(normalization)?,
            state: encoder.start(),
            encoder,
        })
    }

    /// A run over the whole of `samples` (pushed afterwards, in any chunks), any normalisation.
    pub fn over(
        encoder: &'a WhisperEncoder,
        samples: &[f32],
        normalization: Normalization,
    ) -> Self {
        Self {
            mel: encoder.mel.stream_over(samples, normalization),
            state: encoder.start(),
            encoder,
        }
    }

    /// Appends `samples` (the last ones if `complete`) and returns the hidden states that became
    /// final (`d_model` values each); with `logmel`, the normalised log-mel rows computed are
    /// appended there.
    pub fn push(
        &mut self,
        samples: &[f32],
        complete: bool,
        logmel: Option<&mut Vec<f32>>,
    ) -> Result<Vec<f32>, ModelError> {
        let mel = self.mel.push(samples, complete);
        if let Some(rows) = logmel {
            rows.extend_from_slice(&mel);
        }
        self.encoder.push(&mut self.state, &mel, complete)
    }

    /// Positions held in the blocks' key/value caches, per block.
    pub fn held(&self) -> Vec<usize> {
        self.state.held()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reflection_and_frame_counts() {
        assert_eq!(reflect(-3, 300), 3);
        assert_eq!(reflect(300, 300), 298);
        assert_eq!(reflect(5, 300), 5);
        assert_eq!(WhisperConfig::num_frames(0), 0);
        assert_eq!(WhisperConfig::num_frames(160), 1);
        assert_eq!(WhisperConfig::num_frames(320), 1);
        assert_eq!(WhisperConfig::num_frames(480), 2);
        let cfg = WhisperConfig::default();
        assert_eq!(cfg.lookahead_ms(), Some(112.5));
        assert_eq!(cfg.samples_needed(0), Some(320 * 4 + 520));
        let spec = WhisperConfig {
            weights: "model.safetensors#frontend.whisper.".into(),
            ..cfg
        };
        assert_eq!(
            spec.weights_spec(),
            ("model.safetensors", "frontend.whisper")
        );
    }
}
