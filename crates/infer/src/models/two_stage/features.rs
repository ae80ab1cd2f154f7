//! The log-mel front end of `training/facetalk_train/features.py`, step by step in `f64` and cast
//! to `f32` once at the end, as the Python does:
//!
//! 1. frames without padding, frame `k` = samples `160k .. 160k + 400`;
//! 2. the periodic Hann window `0.5 − 0.5·cos(2πn/400)`;
//! 3. the power spectrum of the 400-point real DFT (201 bins, no scaling), by `realfft`;
//! 4. 80 HTK-mel triangles of peak 1 over 0–8000 Hz, evaluated at the bin frequencies;
//! 5. `ln(max(E, 1e-10))`;
//! 6. per-bin normalisation: over the utterance, causal with a prior, or none.

use std::f64::consts::PI;
use std::sync::Arc;

use facetalk_core::Tensor;
use realfft::{RealFftPlanner, RealToComplex};

use super::config::{LogMelFrontEnd, Normalization};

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
    window: Vec<f64>,
    /// `[n_mels][n_bins]`.
    filters: Vec<Vec<f64>>,
    fft: Arc<dyn RealToComplex<f64>>,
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
        let n = config.win_length;
        let window = (0..n)
            .map(|i| 0.5 - 0.5 * (2.0 * PI * i as f64 / n as f64).cos())
            .collect();
        let (lo, hi) = (hz_to_mel(config.f_min), hz_to_mel(config.f_max));
        let points: Vec<f64> = (0..config.n_mels + 2)
            .map(|j| mel_to_hz(lo + j as f64 * (hi - lo) / (config.n_mels + 1) as f64))
            .collect();
        let n_bins = config.n_fft / 2 + 1;
        let filters = points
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
        let fft = RealFftPlanner::<f64>::new().plan_fft_forward(config.n_fft);
        Self {
            config: config.clone(),
            window,
            filters,
            fft,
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

    /// Mel bins per frame.
    pub fn n_mels(&self) -> usize {
        self.config.n_mels
    }

    /// The periodic Hann window (`f64`).
    pub fn window(&self) -> &[f64] {
        &self.window
    }

    /// The filterbank, `n_mels` rows of `n_fft/2 + 1` weights (`f64`).
    pub fn filters(&self) -> &[Vec<f64>] {
        &self.filters
    }

    /// Steps 1–5: the un-normalised log-mel of every frame, `M` rows of `n_mels` values (`f64`).
    pub fn log_mel(&self, samples: &[f32]) -> Vec<Vec<f64>> {
        let frames = self.num_frames(samples.len());
        let mut input = self.fft.make_input_vec();
        let mut spectrum = self.fft.make_output_vec();
        let mut scratch = self.fft.make_scratch_vec();
        let mut power = vec![0.0f64; spectrum.len()];
        let floor = self.config.log_floor;
        (0..frames)
            .map(|k| {
                let start = k * self.config.hop_length;
                let frame = &samples[start..start + self.config.win_length];
                for ((x, &s), &w) in input.iter_mut().zip(frame).zip(&self.window) {
                    *x = f64::from(s) * w;
                }
                self.fft
                    .process_with_scratch(&mut input, &mut spectrum, &mut scratch)
                    .expect("the buffers come from the plan");
                for (p, c) in power.iter_mut().zip(&spectrum) {
                    *p = c.re * c.re + c.im * c.im;
                }
                self.filters
                    .iter()
                    .map(|filter| {
                        let energy: f64 = filter.iter().zip(&power).map(|(w, p)| w * p).sum();
                        energy.max(floor).ln()
                    })
                    .collect()
            })
            .collect()
    }

    /// Step 6 in `f64` on rows from [`log_mel`](Self::log_mel), in place.
    pub fn normalize(&self, logmel: &mut [Vec<f64>]) {
        let n_mels = self.config.n_mels;
        let eps = self.config.norm_eps;
        let frames = logmel.len();
        if frames == 0 {
            return;
        }
        match self.config.normalization {
            Normalization::None => {}
            Normalization::Utterance => {
                for m in 0..n_mels {
                    let mean = logmel.iter().map(|r| r[m]).sum::<f64>() / frames as f64;
                    let var =
                        logmel.iter().map(|r| (r[m] - mean).powi(2)).sum::<f64>() / frames as f64;
                    let denom = (var + eps).sqrt();
                    for row in logmel.iter_mut() {
                        row[m] = (row[m] - mean) / denom;
                    }
                }
            }
            Normalization::Causal => {
                let n0 = self.config.prior_frames;
                let s1: Vec<f64> = (0..n_mels)
                    .map(|m| n0 * self.config.prior_mean.get(m).copied().unwrap_or(0.0))
                    .collect();
                let s2: Vec<f64> = (0..n_mels)
                    .map(|m| {
                        let mu = self.config.prior_mean.get(m).copied().unwrap_or(0.0);
                        let var = self.config.prior_var.get(m).copied().unwrap_or(1.0);
                        n0 * (var + mu * mu)
                    })
                    .collect();
                // `n0·μ0 + cumsum(L)`: the running sums first, the prior added at each frame.
                let mut c1 = vec![0.0f64; n_mels];
                let mut c2 = vec![0.0f64; n_mels];
                for (t, row) in logmel.iter_mut().enumerate() {
                    let count = n0 + (t + 1) as f64;
                    for m in 0..n_mels {
                        let x = row[m];
                        c1[m] += x;
                        c2[m] += x * x;
                        let mean = (s1[m] + c1[m]) / count;
                        let var = ((s2[m] + c2[m]) / count - mean * mean).max(0.0);
                        row[m] = (x - mean) / (var + eps).sqrt();
                    }
                }
            }
        }
    }

    /// The front end's output, `[M, n_mels]` `f32`: [`log_mel`](Self::log_mel), then
    /// [`normalize`](Self::normalize), cast once.
    pub fn features(&self, samples: &[f32]) -> Tensor {
        let mut rows = self.log_mel(samples);
        self.normalize(&mut rows);
        to_tensor(&rows, self.config.n_mels)
    }
}

/// `f64` rows cast to an `f32` tensor `[rows, cols]`.
pub fn to_tensor(rows: &[Vec<f64>], cols: usize) -> Tensor {
    let data = rows.iter().flatten().map(|&v| v as f32).collect();
    Tensor::from_vec([rows.len(), cols], data).expect("rows of the front end's width")
}
