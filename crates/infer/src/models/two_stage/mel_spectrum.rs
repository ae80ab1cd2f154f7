//! The mel energies of one frame, shared by both front ends ([`super::features`] and
//! [`super::whisper`]): the frame times a periodic Hann window of `n_fft` samples, the
//! `n_fft`-point real DFT (by `realfft`, in `f64`, no scaling), the power `|X_b|²` of its
//! `n_fft/2 + 1` bins, and each mel filter's weighted sum of the power over its non-zero bins
//! (its zero weights would add exact zeros, so the sum equals the full product's).

use std::f64::consts::PI;
use std::sync::Arc;

use realfft::num_complex::Complex;
use realfft::{RealFftPlanner, RealToComplex};

/// The window, the filterbank with each filter's non-zero bins, and the DFT plan, built once.
pub(super) struct MelSpectrum {
    window: Vec<f64>,
    /// `[n_mels][n_fft/2 + 1]`.
    filters: Vec<Vec<f64>>,
    /// Each filter's non-zero bins, `first .. end`.
    bands: Vec<(usize, usize)>,
    fft: Arc<dyn RealToComplex<f64>>,
}

/// The buffers of one frame's DFT and its mel energies, reused from frame to frame.
pub(super) struct SpectrumScratch {
    input: Vec<f64>,
    spectrum: Vec<Complex<f64>>,
    fft: Vec<Complex<f64>>,
    power: Vec<f64>,
    energies: Vec<f64>,
}

impl MelSpectrum {
    /// Frames of `n_fft` samples through `filters` (`n_fft/2 + 1` weights each).
    pub(super) fn new(n_fft: usize, filters: Vec<Vec<f64>>) -> Self {
        let bands = filters
            .iter()
            .map(|f| {
                let first = f.iter().position(|&w| w != 0.0).unwrap_or(0);
                let end = f.iter().rposition(|&w| w != 0.0).map_or(first, |l| l + 1);
                (first, end)
            })
            .collect();
        Self {
            window: (0..n_fft)
                .map(|i| 0.5 - 0.5 * (2.0 * PI * i as f64 / n_fft as f64).cos())
                .collect(),
            filters,
            bands,
            fft: RealFftPlanner::<f64>::new().plan_fft_forward(n_fft),
        }
    }

    /// The periodic Hann window.
    pub(super) fn window(&self) -> &[f64] {
        &self.window
    }

    /// The filterbank, `n_mels` rows of `n_fft/2 + 1` weights.
    pub(super) fn filters(&self) -> &[Vec<f64>] {
        &self.filters
    }

    /// Buffers for [`energies`](Self::energies).
    pub(super) fn scratch(&self) -> SpectrumScratch {
        SpectrumScratch {
            input: self.fft.make_input_vec(),
            spectrum: self.fft.make_output_vec(),
            fft: self.fft.make_scratch_vec(),
            power: vec![0.0; self.window.len() / 2 + 1],
            energies: vec![0.0; self.filters.len()],
        }
    }

    /// The mel energies (`n_mels` values) of the frame whose `n`-th sample is `sample(n)`.
    pub(super) fn energies<'s>(
        &self,
        sample: impl Fn(usize) -> f32,
        scratch: &'s mut SpectrumScratch,
    ) -> &'s [f64] {
        for (n, (x, &w)) in scratch.input.iter_mut().zip(&self.window).enumerate() {
            *x = f64::from(sample(n)) * w;
        }
        self.fft
            .process_with_scratch(&mut scratch.input, &mut scratch.spectrum, &mut scratch.fft)
            .expect("the buffers come from the plan");
        for (p, c) in scratch.power.iter_mut().zip(&scratch.spectrum) {
            *p = c.re * c.re + c.im * c.im;
        }
        for ((e, filter), &(first, end)) in scratch
            .energies
            .iter_mut()
            .zip(&self.filters)
            .zip(&self.bands)
        {
            *e = filter[first..end]
                .iter()
                .zip(&scratch.power[first..end])
                .map(|(w, p)| w * p)
                .sum();
        }
        &scratch.energies
    }
}
