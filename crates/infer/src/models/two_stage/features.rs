//! The log-mel front end of `training/facetalk_train/features.py`, step by step in `f64` and cast
//! to `f32` once at the end, as the Python does:
//!
//! 1. frames without padding, frame `k` = samples `160k .. 160k + 400`;
//! 2. the periodic Hann window `0.5 − 0.5·cos(2πn/400)`;
//! 3. the power spectrum of the 400-point real DFT (201 bins, no scaling), by `realfft`;
//! 4. 80 HTK-mel triangles of peak 1 over 0–8000 Hz, evaluated at the bin frequencies;
//! 5. `ln(max(E, 1e-10))`;
//! 6. per-bin normalisation: over the utterance, causal with a prior, or none.

use facetalk_core::Tensor;

use super::NotStreamable;
use super::config::{LogMelFrontEnd, Normalization};
use super::mel_spectrum::{MelSpectrum, SpectrumScratch};

/// The HTK mel scale, `2595·log10(1 + f/700)`.
fn hz_to_mel(f: f64) -> f64 {
    2595.0 * (1.0 + f / 700.0).log10()
}

/// Its inverse, `700·(10^(m/2595) − 1)`.
fn mel_to_hz(m: f64) -> f64 {
    700.0 * (10f64.powf(m / 2595.0) - 1.0)
}

/// The front end with its window, filterbank and DFT plan built once.
pub struct LogMel {
    config: LogMelFrontEnd,
    spectrum: MelSpectrum,
}

impl std::fmt::Debug for LogMel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LogMel")
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

impl LogMel {
    /// The front end of a validated configuration ([`LogMelFrontEnd::validate`]).
    pub fn new(config: &LogMelFrontEnd) -> Self {
        let (lo, hi) = (hz_to_mel(config.f_min), hz_to_mel(config.f_max));
        let points: Vec<f64> = (0..config.n_mels + 2)
            .map(|j| mel_to_hz(lo + j as f64 * (hi - lo) / (config.n_mels + 1) as f64))
            .collect();
        let n_bins = config.n_fft / 2 + 1;
        let filters: Vec<Vec<f64>> = points
            .windows(3)
            .map(|p| {
                let (left, centre, right) = (p[0], p[1], p[2]);
                (0..n_bins)
                    .map(|b| {
                        let f = b as f64 * f64::from(config.sample_rate) / config.n_fft as f64;
                        let rising = (f - left) / (centre - left);
                        let falling = (right - f) / (right - centre);
                        rising.min(falling).max(0.0)
                    })
                    .collect()
            })
            .collect();
        Self {
            config: config.clone(),
            spectrum: MelSpectrum::new(config.n_fft, filters),
        }
    }

    /// Feature frames for `samples` samples: `1 + (N − 400) // 160`, 0 below one frame.
    pub fn num_frames(&self, samples: usize) -> usize {
        if samples < self.config.win_length {
            0
        } else {
            1 + (samples - self.config.win_length) / self.config.hop_length
        }
    }

    /// The configuration.
    pub fn config(&self) -> &LogMelFrontEnd {
        &self.config
    }

    /// Mel bins per frame.
    pub fn n_mels(&self) -> usize {
        self.config.n_mels
    }

    /// The periodic Hann window (`f64`).
    pub fn window(&self) -> &[f64] {
        self.spectrum.window()
    }

    /// The filterbank, `n_mels` rows of `n_fft/2 + 1` weights (`f64`).
    pub fn filters(&self) -> &[Vec<f64>] {
        self.spectrum.filters()
    }

    /// Steps 1–5 for one frame of `win_length` samples into `out` (`n_mels` values).
    fn frame_into(&self, frame: &[f32], scratch: &mut SpectrumScratch, out: &mut [f64]) {
        let floor = self.config.log_floor;
        for (o, &e) in out
            .iter_mut()
            .zip(self.spectrum.energies(|n| frame[n], scratch))
        {
            *o = e.max(floor).ln();
        }
    }

    fn scratch(&self) -> SpectrumScratch {
        self.spectrum.scratch()
    }

    /// Steps 1–5: the un-normalised log-mel of every frame, `M` rows of `n_mels` values (`f64`).
    pub fn log_mel(&self, samples: &[f32]) -> Vec<Vec<f64>> {
        let mut scratch = self.scratch();
        (0..self.num_frames(samples.len()))
            .map(|k| {
                let start = k * self.config.hop_length;
                let mut row = vec![0.0; self.config.n_mels];
                self.frame_into(
                    &samples[start..start + self.config.win_length],
                    &mut scratch,
                    &mut row,
                );
                row
            })
            .collect()
    }

    /// Step 6 in `f64` on rows from [`log_mel`](Self::log_mel), in place.
    pub fn normalize(&self, logmel: &mut [Vec<f64>]) {
        let mut normalizer = match self.config.normalization {
            Normalization::Utterance => {
                let (mean, var) =
                    utterance_moments(self.n_mels(), |f| logmel.iter().for_each(|r| f(r)));
                FrameNormalizer::fixed(mean, var, self.config.norm_eps)
            }
            Normalization::Causal => FrameNormalizer::causal(&self.config),
            Normalization::None => FrameNormalizer::None,
        };
        for row in logmel {
            normalizer.apply(row);
        }
    }

    /// The front end's output, `[M, n_mels]` `f32`: [`log_mel`](Self::log_mel), then
    /// [`normalize`](Self::normalize), cast once.
    pub fn features(&self, samples: &[f32]) -> Tensor {
        let mut rows = self.log_mel(samples);
        self.normalize(&mut rows);
        to_tensor(&rows, self.config.n_mels)
    }

    /// A frame-by-frame front end for a stream: `causal` and `none` normalisation only, since
    /// `utterance` statistics are not known before the end.
    pub fn stream(&self) -> Result<LogMelStream<'_>, NotStreamable> {
        let normalizer = match self.config.normalization {
            Normalization::Utterance => return Err(NotStreamable::UtteranceNormalization),
            Normalization::Causal => FrameNormalizer::causal(&self.config),
            Normalization::None => FrameNormalizer::None,
        };
        Ok(self.stream_with(normalizer))
    }

    /// A frame-by-frame front end for the whole of `samples`, which it reads once more first for
    /// the `utterance` statistics (without keeping any frame): the offline result in bounded
    /// memory, for every normalisation mode.
    pub fn stream_over(&self, samples: &[f32]) -> LogMelStream<'_> {
        let normalizer = match self.config.normalization {
            Normalization::Utterance => {
                let (mean, var) = self.utterance_statistics(samples);
                FrameNormalizer::fixed(mean, var, self.config.norm_eps)
            }
            Normalization::Causal => FrameNormalizer::causal(&self.config),
            Normalization::None => FrameNormalizer::None,
        };
        self.stream_with(normalizer)
    }

    fn stream_with(&self, normalizer: FrameNormalizer) -> LogMelStream<'_> {
        LogMelStream {
            front: self,
            buffer: Vec::new(),
            buffer_start: 0,
            next_frame: 0,
            normalizer,
            scratch: self.scratch(),
            raw: vec![0.0; self.config.n_mels],
        }
    }

    /// The per-bin mean and population variance of the log-mel of `samples`
    /// ([`utterance_moments`]), recomputing each frame rather than keeping it.
    fn utterance_statistics(&self, samples: &[f32]) -> (Vec<f64>, Vec<f64>) {
        let frames = self.num_frames(samples.len());
        let mut scratch = self.scratch();
        let mut row = vec![0.0; self.n_mels()];
        utterance_moments(self.n_mels(), |f| {
            for k in 0..frames {
                let start = k * self.config.hop_length;
                let frame = &samples[start..start + self.config.win_length];
                self.frame_into(frame, &mut scratch, &mut row);
                f(&row);
            }
        })
    }
}

/// The mean and population variance per column of `n` columns of the rows `visit` hands out,
/// visited twice: the mean, then the squared deviations, each summed in row order.
fn utterance_moments(
    n: usize,
    mut visit: impl FnMut(&mut dyn FnMut(&[f64])),
) -> (Vec<f64>, Vec<f64>) {
    let mut sum = vec![0.0f64; n];
    let mut count = 0usize;
    visit(&mut |r| {
        sum.iter_mut().zip(r).for_each(|(s, x)| *s += x);
        count += 1;
    });
    let count = count.max(1) as f64;
    let mean: Vec<f64> = sum.iter().map(|s| s / count).collect();
    let mut dev = vec![0.0f64; n];
    visit(&mut |r| {
        for ((d, x), m) in dev.iter_mut().zip(r).zip(&mean) {
            *d += (x - m).powi(2);
        }
    });
    (mean, dev.iter().map(|d| d / count).collect())
}

/// Step 6 applied one frame at a time.
#[derive(Clone, Debug)]
enum FrameNormalizer {
    /// `none`.
    None,
    /// `(x − mean)/denom` with statistics known in advance (`utterance`).
    Fixed { mean: Vec<f64>, denom: Vec<f64> },
    /// `causal`: the prior's sums `n0·μ0`, `n0·(σ0² + μ0²)`, the running sums, the frame count.
    Causal {
        n0: f64,
        eps: f64,
        prior_s1: Vec<f64>,
        prior_s2: Vec<f64>,
        c1: Vec<f64>,
        c2: Vec<f64>,
        frames: usize,
    },
}

impl FrameNormalizer {
    fn fixed(mean: Vec<f64>, var: Vec<f64>, eps: f64) -> Self {
        let denom = var.iter().map(|v| (v + eps).sqrt()).collect();
        Self::Fixed { mean, denom }
    }

    fn causal(config: &LogMelFrontEnd) -> Self {
        let n = config.n_mels;
        let n0 = config.prior_frames;
        let mu = |m: usize| config.prior_mean.get(m).copied().unwrap_or(0.0);
        let var = |m: usize| config.prior_var.get(m).copied().unwrap_or(1.0);
        Self::Causal {
            n0,
            eps: config.norm_eps,
            prior_s1: (0..n).map(|m| n0 * mu(m)).collect(),
            prior_s2: (0..n).map(|m| n0 * (var(m) + mu(m) * mu(m))).collect(),
            c1: vec![0.0; n],
            c2: vec![0.0; n],
            frames: 0,
        }
    }

    /// Normalises the next frame in place.
    fn apply(&mut self, row: &mut [f64]) {
        match self {
            Self::None => {}
            Self::Fixed { mean, denom } => {
                for ((x, m), d) in row.iter_mut().zip(mean.iter()).zip(denom.iter()) {
                    *x = (*x - m) / d;
                }
            }
            Self::Causal {
                n0,
                eps,
                prior_s1,
                prior_s2,
                c1,
                c2,
                frames,
            } => {
                // `n0·μ0 + cumsum(L)`: the running sums first, the prior added at each frame.
                *frames += 1;
                let count = *n0 + *frames as f64;
                for (m, v) in row.iter_mut().enumerate() {
                    let x = *v;
                    c1[m] += x;
                    c2[m] += x * x;
                    let mean = (prior_s1[m] + c1[m]) / count;
                    let var = ((prior_s2[m] + c2[m]) / count - mean * mean).max(0.0);
                    *v = (x - mean) / (var + *eps).sqrt();
                }
            }
        }
    }
}

/// The front end run on a growing stream of samples: each frame is computed (and normalised)
/// as soon as its `win_length` samples have arrived; only the samples later frames still need
/// are kept.
pub struct LogMelStream<'a> {
    front: &'a LogMel,
    /// Samples from absolute index `buffer_start` on.
    buffer: Vec<f32>,
    buffer_start: usize,
    next_frame: usize,
    normalizer: FrameNormalizer,
    scratch: SpectrumScratch,
    raw: Vec<f64>,
}

impl std::fmt::Debug for LogMelStream<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LogMelStream")
            .field("next_frame", &self.next_frame)
            .finish_non_exhaustive()
    }
}

impl LogMelStream<'_> {
    /// Frames computed so far.
    pub fn frames(&self) -> usize {
        self.next_frame
    }

    /// Appends `samples` and returns the frames they complete, normalised, `n_mels` `f32` values
    /// each; with `raw`, their un-normalised `f64` values are appended there too.
    pub fn push(&mut self, samples: &[f32], mut raw: Option<&mut Vec<f64>>) -> Vec<f32> {
        let (win, hop) = (self.front.config.win_length, self.front.config.hop_length);
        let n_mels = self.front.n_mels();
        self.buffer.extend_from_slice(samples);
        let available = self.buffer_start + self.buffer.len();
        let mut out = Vec::new();
        let mut row = vec![0.0f64; n_mels];
        while self.next_frame * hop + win <= available {
            let start = self.next_frame * hop - self.buffer_start;
            self.front.frame_into(
                &self.buffer[start..start + win],
                &mut self.scratch,
                &mut self.raw,
            );
            row.copy_from_slice(&self.raw);
            if let Some(raw) = raw.as_deref_mut() {
                raw.extend_from_slice(&row);
            }
            self.normalizer.apply(&mut row);
            out.extend(row.iter().map(|&v| v as f32));
            self.next_frame += 1;
        }
        // Keep the samples from the next frame's start on.
        let keep_from = (self.next_frame * hop).min(available);
        let drop = keep_from - self.buffer_start;
        if drop > 0 {
            self.buffer.drain(..drop);
            self.buffer_start = keep_from;
        }
        out
    }
}

/// `f64` rows cast to an `f32` tensor `[rows, cols]`.
pub fn to_tensor(rows: &[Vec<f64>], cols: usize) -> Tensor {
    let data = rows.iter().flatten().map(|&v| v as f32).collect();
    Tensor::from_vec([rows.len(), cols], data).expect("rows of the front end's width")
}
