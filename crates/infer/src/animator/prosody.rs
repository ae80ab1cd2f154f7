//! Per-frame prosody: normalised loudness and a pitch track, given or computed from audio samples.

use std::borrow::Cow;

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Lowest pitch tracked, in Hz.
pub const MIN_PITCH_HZ: f32 = 60.0;
/// Highest pitch tracked, in Hz.
pub const MAX_PITCH_HZ: f32 = 400.0;

/// Window of the loudness measure, in seconds.
const LOUDNESS_WINDOW_SECS: f64 = 0.04;
/// YIN integration window, in seconds (the analysis also looks one longest period further).
const PITCH_WINDOW_SECS: f64 = 0.03;
/// YIN threshold on the cumulative-mean-normalised difference: below it, a lag is a period.
const YIN_THRESHOLD: f64 = 0.15;
/// Frames quieter than this many dB below the loudest frame are unvoiced.
const VOICING_FLOOR_DB: f64 = 40.0;
/// Audio is averaged down to at most this rate before pitch analysis (pitch ≤ 400 Hz needs far less).
const PITCH_RATE_HZ: u32 = 16_000;

/// Invalid prosody or audio.
#[derive(Clone, Debug, PartialEq, Error)]
#[non_exhaustive]
pub enum ProsodyError {
    /// A frame rate that is not positive and finite.
    #[error("prosody fps must be positive and finite, got {0}")]
    Fps(f32),
    /// A sample rate of 0.
    #[error("sample rate must be positive")]
    SampleRate,
    /// A NaN or infinite audio sample.
    #[error("audio sample {0} is not finite")]
    Sample(usize),
    /// A loudness value outside [0, 1].
    #[error("loudness at frame {frame} is {value}, expected a normalised value in [0, 1]")]
    Loudness {
        /// Frame index.
        frame: usize,
        /// The value.
        value: f32,
    },
    /// A pitch that is negative or not finite.
    #[error("pitch at frame {frame} is {value} Hz, expected ≥ 0 (0 = unvoiced)")]
    Pitch {
        /// Frame index.
        frame: usize,
        /// The value.
        value: f32,
    },
}

/// Prosody at a frame rate: frame `k` describes time `k / fps`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Prosody {
    /// Frames per second.
    pub fps: f32,
    /// Loudness per frame, normalised to [0, 1] over the utterance (empty: unknown).
    pub loudness: Vec<f32>,
    /// Fundamental frequency per frame in Hz, 0 where unvoiced (empty: unknown).
    pub pitch_hz: Vec<f32>,
}

impl Prosody {
    /// Loudness and pitch of mono `samples` at `sample_rate`, one frame every `1 / fps` seconds
    /// (frame `k` centred on `k / fps`; `ceil(duration · fps) + 1` frames).
    ///
    /// Loudness is the RMS over 40 ms in dB, mapped to [0, 1] between a floor and the loudest
    /// frame; the floor is the 10th-percentile frame, kept between 60 and 30 dB below the loudest
    /// (so a pause's noise floor maps to about 0 and a steady tone to 1). Pitch is YIN over
    /// 60–400 Hz with parabolic refinement, on audio averaged down to ≤ 16 kHz; frames with no
    /// clear period, or quieter than 40 dB below the loudest, are unvoiced (0).
    pub fn from_samples(samples: &[f32], sample_rate: u32, fps: f32) -> Result<Self, ProsodyError> {
        if !(fps.is_finite() && fps > 0.0) {
            return Err(ProsodyError::Fps(fps));
        }
        if sample_rate == 0 {
            return Err(ProsodyError::SampleRate);
        }
        if let Some(index) = samples.iter().position(|s| !s.is_finite()) {
            return Err(ProsodyError::Sample(index));
        }
        let rate = f64::from(sample_rate);
        let fps = f64::from(fps);
        let duration = samples.len() as f64 / rate;
        let frames = (duration * fps - 1e-9).ceil().max(0.0) as usize + 1;
        let centre = |k: usize, rate: f64| (k as f64 / fps * rate).round() as isize;

        let half = (LOUDNESS_WINDOW_SECS * rate / 2.0).round().max(1.0) as isize;
        let db: Vec<f64> = (0..frames)
            .map(|k| {
                let c = centre(k, rate);
                let energy: f64 = (c - half..c + half)
                    .map(|i| f64::from(sample(samples, i)).powi(2))
                    .sum();
                10.0 * (energy / (2 * half) as f64 + 1e-12).log10()
            })
            .collect();
        let top = db.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let mut sorted = db.clone();
        sorted.sort_by(f64::total_cmp);
        let floor = sorted[sorted.len() / 10].clamp(top - 60.0, top - 30.0);
        let silent = top < -100.0;
        let loudness = db
            .iter()
            .map(|&d| {
                if silent {
                    0.0
                } else {
                    ((d - floor) / (top - floor)).clamp(0.0, 1.0) as f32
                }
            })
            .collect();

        let factor = sample_rate.div_ceil(PITCH_RATE_HZ).max(1) as usize;
        // At or below the pitch rate the samples are used as they are (no copy: an hour at
        // 16 kHz is 230 MB).
        let low: Cow<'_, [f32]> = if factor == 1 {
            Cow::Borrowed(samples)
        } else {
            samples
                .chunks(factor)
                .map(|c| c.iter().sum::<f32>() / c.len() as f32)
                .collect()
        };
        let low_rate = rate / factor as f64;
        let pitch_hz = (0..frames)
            .map(|k| {
                if silent || db[k] < top - VOICING_FLOOR_DB {
                    0.0
                } else {
                    yin(&low, centre(k, low_rate), low_rate)
                }
            })
            .collect();
        Ok(Self {
            fps: fps as f32,
            loudness,
            pitch_hz,
        })
    }

    /// Checks the frame rate and that loudness is in [0, 1] and pitch finite and ≥ 0.
    pub fn validate(&self) -> Result<(), ProsodyError> {
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(ProsodyError::Fps(self.fps));
        }
        if let Some((frame, &value)) = self
            .loudness
            .iter()
            .enumerate()
            .find(|(_, v)| !(0.0..=1.0).contains(*v))
        {
            return Err(ProsodyError::Loudness { frame, value });
        }
        if let Some((frame, &value)) = self
            .pitch_hz
            .iter()
            .enumerate()
            .find(|(_, v)| !(v.is_finite() && **v >= 0.0))
        {
            return Err(ProsodyError::Pitch { frame, value });
        }
        Ok(())
    }

    /// Loudness at time `t` (linear between frames, held past the ends); `None` without loudness.
    pub fn loudness_at(&self, t: f64) -> Option<f32> {
        let track = &self.loudness;
        let last = track.len().checked_sub(1)?;
        let x = (t * f64::from(self.fps)).clamp(0.0, last as f64);
        let i = (x.floor() as usize).min(last);
        let j = (i + 1).min(last);
        let f = (x - i as f64) as f32;
        Some(track[i] + (track[j] - track[i]) * f)
    }
}

/// Sample `i`, 0 outside the signal.
fn sample(samples: &[f32], i: isize) -> f32 {
    usize::try_from(i)
        .ok()
        .and_then(|i| samples.get(i))
        .copied()
        .unwrap_or(0.0)
}

/// YIN pitch estimate around sample `centre`, in Hz; 0 if no lag in 60–400 Hz is clearly periodic.
fn yin(samples: &[f32], centre: isize, rate: f64) -> f32 {
    let window = (PITCH_WINDOW_SECS * rate).round() as isize;
    let min_lag = (rate / f64::from(MAX_PITCH_HZ)).floor().max(1.0) as usize;
    let max_lag = (rate / f64::from(MIN_PITCH_HZ)).ceil() as usize;
    let start = centre - (window + max_lag as isize) / 2;
    let x: Vec<f64> = (start..start + window + max_lag as isize + 2)
        .map(|i| f64::from(sample(samples, i)))
        .collect();
    let w = window as usize;
    // Difference function d(τ) and its cumulative-mean normalisation d'(τ) = d(τ)·τ / Σ₁^τ d.
    let mut normalised = vec![1.0f64; max_lag + 2];
    let mut running = 0.0;
    for (lag, n) in normalised.iter_mut().enumerate().skip(1) {
        let d: f64 = (0..w).map(|j| (x[j] - x[j + lag]).powi(2)).sum();
        running += d;
        *n = if running > 0.0 {
            d * lag as f64 / running
        } else {
            1.0
        };
    }
    let Some(mut lag) = (min_lag..=max_lag).find(|&lag| normalised[lag] < YIN_THRESHOLD) else {
        return 0.0;
    };
    while lag < max_lag && normalised[lag + 1] < normalised[lag] {
        lag += 1;
    }
    // Parabolic interpolation of the minimum.
    let (a, b, c) = (normalised[lag - 1], normalised[lag], normalised[lag + 1]);
    let curvature = a - 2.0 * b + c;
    let offset = if curvature > 0.0 {
        (0.5 * (a - c) / curvature).clamp(-0.5, 0.5)
    } else {
        0.0
    };
    let hz = rate / (lag as f64 + offset);
    if (f64::from(MIN_PITCH_HZ) * 0.95..=f64::from(MAX_PITCH_HZ) * 1.05).contains(&hz) {
        hz as f32
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tone(hz: f32, secs: f32, rate: u32, amplitude: f32) -> Vec<f32> {
        let n = (secs * rate as f32) as usize;
        (0..n)
            .map(|i| amplitude * (std::f32::consts::TAU * hz * i as f32 / rate as f32).sin())
            .collect()
    }

    fn median_voiced(p: &Prosody) -> f32 {
        let mut voiced: Vec<f32> = p.pitch_hz.iter().copied().filter(|&f| f > 0.0).collect();
        voiced.sort_by(f32::total_cmp);
        voiced[voiced.len() / 2]
    }

    #[test]
    fn sine_pitch_is_found() {
        for (hz, rate) in [
            (150.0, 16_000),
            (220.0, 16_000),
            (100.0, 44_100),
            (330.0, 22_050),
        ] {
            let p = Prosody::from_samples(&tone(hz, 1.0, rate, 0.5), rate, 50.0).unwrap();
            assert_eq!(p.pitch_hz.len(), 51);
            // Away from the edges every frame is voiced and close to the tone.
            for &f in &p.pitch_hz[3..48] {
                assert!((f - hz).abs() < hz * 0.01, "{hz} Hz at {rate}: got {f}");
            }
            assert!(p.loudness[10..40].iter().all(|&l| l > 0.95));
        }
    }

    #[test]
    fn harmonic_tone_is_not_an_octave_off() {
        let rate = 16_000;
        let n = rate as usize;
        let f0 = 120.0f32;
        let samples: Vec<f32> = (0..n)
            .map(|i| {
                let t = i as f32 / rate as f32;
                (1..=8)
                    .map(|h| (std::f32::consts::TAU * f0 * h as f32 * t).sin() / h as f32)
                    .sum::<f32>()
                    * 0.3
            })
            .collect();
        let p = Prosody::from_samples(&samples, rate, 100.0).unwrap();
        assert!(
            (median_voiced(&p) - f0).abs() < 2.0,
            "{}",
            median_voiced(&p)
        );
    }

    #[test]
    fn silence_is_unvoiced_and_quiet() {
        let rate = 16_000;
        let mut samples = vec![0.0; rate as usize / 2];
        samples.extend(tone(150.0, 0.5, rate, 0.3));
        let p = Prosody::from_samples(&samples, rate, 100.0).unwrap();
        for k in 0..45 {
            assert_eq!(p.pitch_hz[k], 0.0, "frame {k}");
            assert!(p.loudness[k] < 0.05, "frame {k}: {}", p.loudness[k]);
        }
        assert!((median_voiced(&p) - 150.0).abs() < 1.5);
        assert!(p.loudness[75] > 0.95);
        let all_silent = Prosody::from_samples(&[0.0; 8000], rate, 30.0).unwrap();
        assert!(all_silent.loudness.iter().all(|&l| l == 0.0));
        assert!(all_silent.pitch_hz.iter().all(|&f| f == 0.0));
        assert_eq!(all_silent.validate(), Ok(()));
    }

    #[test]
    fn noise_is_mostly_unvoiced() {
        // A fixed-seed LCG: white noise without a period.
        let mut state = 12345u32;
        let noise: Vec<f32> = (0..16_000)
            .map(|_| {
                state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                (state >> 8) as f32 / (1u32 << 24) as f32 - 0.5
            })
            .collect();
        let p = Prosody::from_samples(&noise, 16_000, 100.0).unwrap();
        let voiced = p.pitch_hz.iter().filter(|&&f| f > 0.0).count();
        assert!(voiced * 10 < p.pitch_hz.len(), "{voiced} voiced frames");
    }

    #[test]
    fn quieter_speech_is_less_loud() {
        let rate = 16_000;
        let mut samples = tone(150.0, 0.5, rate, 0.5);
        samples.extend(tone(150.0, 0.5, rate, 0.05));
        let p = Prosody::from_samples(&samples, rate, 100.0).unwrap();
        assert!(p.loudness[25] > 0.95);
        assert!((0.2..0.8).contains(&p.loudness[75]), "{}", p.loudness[75]);
        assert!((p.loudness_at(0.25).unwrap() - p.loudness[25]).abs() < 1e-6);
        assert!(p.loudness_at(100.0).is_some());
    }

    #[test]
    fn bad_input_is_rejected() {
        assert_eq!(
            Prosody::from_samples(&[0.0], 16_000, 0.0),
            Err(ProsodyError::Fps(0.0))
        );
        assert_eq!(
            Prosody::from_samples(&[0.0], 0, 30.0),
            Err(ProsodyError::SampleRate)
        );
        assert_eq!(
            Prosody::from_samples(&[0.0, f32::NAN], 16_000, 30.0),
            Err(ProsodyError::Sample(1))
        );
        let bad = Prosody {
            fps: 30.0,
            loudness: vec![0.5, 1.5],
            pitch_hz: vec![],
        };
        assert!(matches!(
            bad.validate(),
            Err(ProsodyError::Loudness { frame: 1, .. })
        ));
        let bad = Prosody {
            fps: 30.0,
            loudness: vec![],
            pitch_hz: vec![100.0, -1.0],
        };
        assert!(matches!(
            bad.validate(),
            Err(ProsodyError::Pitch { frame: 1, .. })
        ));
        let empty = Prosody {
            fps: 30.0,
            loudness: vec![],
            pitch_hz: vec![],
        };
        assert_eq!(empty.loudness_at(0.0), None);
    }
}
