//! Mono audio at any sample rate to the models' 16 kHz, streaming: `rubato`'s FFT resampler fed in
//! chunks, its delay trimmed, so the output lines up with the input sample for sample.
//!
//! Both the file decoder (`audio::load_audio_16k`) and the live session
//! ([`SpeechSession`](crate::SpeechSession)) resample through it.

use rubato::audioadapter_buffers::direct::InterleavedSlice;
use rubato::{Fft, FixedSync, Resampler as _};
use thiserror::Error;

use crate::audio::MODEL_SAMPLE_RATE;

/// Input frames per resampler call.
const CHUNK: usize = 1024;

/// The lowest input sample rate accepted, in Hz. Below it a rate with no common factor with
/// 16 kHz would need FFTs of millions of points.
pub const MIN_RATE: u32 = 1_000;

/// The highest input sample rate accepted, in Hz (four times 192 kHz studio audio).
pub const MAX_RATE: u32 = 768_000;

/// The resampler could not be built or run.
#[derive(Clone, Debug, PartialEq, Eq, Error)]
#[non_exhaustive]
pub enum ResampleError {
    /// A sample rate outside [`MIN_RATE`]..=[`MAX_RATE`].
    #[error("the sample rate {0} Hz is outside {MIN_RATE} to {MAX_RATE} Hz")]
    UnsupportedRate(u32),
    /// `rubato` refused the rates or a buffer.
    #[error("the resampler failed: {0}")]
    Rubato(String),
    /// Samples were pushed after [`Resampler::finish`].
    #[error("the audio was already finished")]
    Finished,
}

/// Streams mono samples at `input_rate` into 16 kHz output: [`push`](Self::push) any chunks,
/// [`take`](Self::take) what is ready, [`finish`](Self::finish) the rest. In all, `N` input
/// samples give exactly `ceil(N · 16000 / input_rate)` output samples, whatever the chunking.
pub struct Resampler {
    input_rate: u32,
    resampler: Option<Fft<f32>>,
    pending: Vec<f32>,
    output: Vec<f32>,
    input_len: usize,
    delay_left: usize,
    /// Output samples produced so far, taken or not.
    produced: usize,
    finished: bool,
}

impl std::fmt::Debug for Resampler {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Resampler")
            .field("input_rate", &self.input_rate)
            .field("input_len", &self.input_len)
            .finish_non_exhaustive()
    }
}

impl Resampler {
    /// A resampler from `input_rate` Hz ([`MIN_RATE`] to [`MAX_RATE`]) to 16 kHz (a
    /// pass-through at 16 kHz).
    pub fn new(input_rate: u32) -> Result<Self, ResampleError> {
        if !(MIN_RATE..=MAX_RATE).contains(&input_rate) {
            return Err(ResampleError::UnsupportedRate(input_rate));
        }
        let resampler = if input_rate == MODEL_SAMPLE_RATE {
            None
        } else {
            Some(
                Fft::new(
                    input_rate as usize,
                    MODEL_SAMPLE_RATE as usize,
                    CHUNK,
                    1,
                    FixedSync::Input,
                )
                .map_err(|e| ResampleError::Rubato(e.to_string()))?,
            )
        };
        let delay_left = resampler.as_ref().map_or(0, |r| r.output_delay());
        Ok(Self {
            input_rate,
            resampler,
            pending: Vec::new(),
            output: Vec::new(),
            input_len: 0,
            delay_left,
            produced: 0,
            finished: false,
        })
    }

    /// The input sample rate.
    pub fn input_rate(&self) -> u32 {
        self.input_rate
    }

    /// The most audio, in milliseconds, that an output sample waits for past its own time before
    /// [`take`](Self::take) can return it: one input chunk and the resampler's delay (0 at
    /// 16 kHz).
    pub fn latency_ms(&self) -> f64 {
        match &self.resampler {
            None => 0.0,
            Some(r) => {
                1000.0 * CHUNK as f64 / f64::from(self.input_rate)
                    + 1000.0 * r.output_delay() as f64 / f64::from(MODEL_SAMPLE_RATE)
            }
        }
    }

    /// Makes room for the output of `input_frames` input frames, if the memory is there.
    pub fn reserve_for(&mut self, input_frames: u64) {
        let output = (input_frames.saturating_mul(u64::from(MODEL_SAMPLE_RATE)))
            .div_ceil(u64::from(self.input_rate));
        if let Ok(output) = usize::try_from(output) {
            // Only a hint: without the memory, the output grows as it is decoded.
            let _ = self.output.try_reserve_exact(output);
        }
    }

    /// Appends input samples.
    pub fn push(&mut self, samples: impl IntoIterator<Item = f32>) -> Result<(), ResampleError> {
        if self.finished {
            return Err(ResampleError::Finished);
        }
        let before = self.pending.len();
        self.pending.extend(samples);
        self.input_len += self.pending.len() - before;
        if self.resampler.is_none() {
            self.produced += self.pending.len();
            self.output.append(&mut self.pending);
            return Ok(());
        }
        let mut start = 0;
        while self.pending.len() - start >= CHUNK {
            let chunk = self.pending[start..start + CHUNK].to_vec();
            self.process(&chunk, None)?;
            start += CHUNK;
        }
        self.pending.drain(..start);
        Ok(())
    }

    /// The 16 kHz samples ready so far, removed from the resampler.
    pub fn take(&mut self) -> Vec<f32> {
        std::mem::take(&mut self.output)
    }

    /// Runs one chunk (zero-padded to the chunk size if `partial` gives a shorter length).
    fn process(&mut self, chunk: &[f32], partial: Option<usize>) -> Result<(), ResampleError> {
        let Some(resampler) = &mut self.resampler else {
            return Ok(());
        };
        let failed = |e: &dyn std::fmt::Display| ResampleError::Rubato(e.to_string());
        let mut input = chunk.to_vec();
        input.resize(CHUNK, 0.0);
        let out_frames = resampler.output_frames_next();
        let mut out = vec![0.0f32; out_frames];
        let adapter_in = InterleavedSlice::new(&input, 1, CHUNK).map_err(|e| failed(&e))?;
        let mut adapter_out =
            InterleavedSlice::new_mut(&mut out, 1, out_frames).map_err(|e| failed(&e))?;
        let indexing = rubato::Indexing {
            partial_len: partial,
            ..Default::default()
        };
        let (_, written) = resampler
            .process_into_buffer(&adapter_in, &mut adapter_out, Some(&indexing))
            .map_err(|e| failed(&e))?;
        let skip = self.delay_left.min(written);
        self.delay_left -= skip;
        self.output.extend_from_slice(&out[skip..written]);
        self.produced += written - skip;
        Ok(())
    }

    /// Ends the input and returns the samples not yet taken, so that the output comes to exactly
    /// `ceil(input_len · 16000 / input_rate)` samples in all. Later pushes are refused.
    pub fn finish(&mut self) -> Result<Vec<f32>, ResampleError> {
        if self.finished {
            return Err(ResampleError::Finished);
        }
        self.finished = true;
        if self.resampler.is_none() {
            return Ok(self.take());
        }
        let expected = (self.input_len as u64 * u64::from(MODEL_SAMPLE_RATE))
            .div_ceil(u64::from(self.input_rate)) as usize;
        let taken = self.produced - self.output.len();
        let rest = std::mem::take(&mut self.pending);
        if !rest.is_empty() {
            self.process(&rest, Some(rest.len()))?;
        }
        // The resampler's delay still holds output: pump silence through until it is out. Its
        // FFT spans at most a second of input (plus a chunk), so two seconds always suffice.
        let most_chunks = 2 * self.input_rate as usize / CHUNK + 2;
        let mut pumped = 0;
        while taken + self.output.len() < expected {
            self.process(&[], Some(0))?;
            pumped += 1;
            if pumped > most_chunks {
                return Err(ResampleError::Rubato("the resampler did not flush".into()));
            }
        }
        self.output.truncate(expected.saturating_sub(taken));
        Ok(self.take())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tone(rate: u32, seconds: f32) -> Vec<f32> {
        let n = (rate as f32 * seconds) as usize;
        (0..n)
            .map(|i| (2.0 * std::f32::consts::PI * 440.0 * i as f32 / rate as f32).sin() * 0.5)
            .collect()
    }

    #[test]
    fn resampling_keeps_length_and_a_tone() {
        let rate = 44_100;
        let mut r = Resampler::new(rate).unwrap();
        for chunk in tone(rate, 1.0).chunks(777) {
            r.push(chunk.iter().copied()).unwrap();
        }
        let mut out = r.take();
        out.extend(r.finish().unwrap());
        assert_eq!(out.len(), 16_000);
        // Compare with the ideal 440 Hz tone at 16 kHz away from the edges, allowing the FFT
        // resampler's sub-sample delay (about 0.2 samples, 12 µs).
        let error_at = |shift: f32| {
            (1000..15_000)
                .map(|i| {
                    let t = (i as f32 + shift) / 16_000.0;
                    (out[i] - (2.0 * std::f32::consts::PI * 440.0 * t).sin() * 0.5).abs()
                })
                .fold(0.0f32, f32::max)
        };
        let best = (-10..=10)
            .map(|s| error_at(s as f32 * 0.05))
            .fold(f32::INFINITY, f32::min);
        assert!(best < 0.005, "max error {best}");
    }

    #[test]
    fn taking_as_it_goes_gives_the_same_samples_as_taking_at_the_end() {
        let input = tone(48_000, 0.7);
        let mut whole = Resampler::new(48_000).unwrap();
        whole.push(input.iter().copied()).unwrap();
        let expected = whole.finish().unwrap();
        let mut live = Resampler::new(48_000).unwrap();
        let mut got = Vec::new();
        for chunk in input.chunks(333) {
            live.push(chunk.iter().copied()).unwrap();
            got.extend(live.take());
        }
        got.extend(live.finish().unwrap());
        assert_eq!(got, expected);
        assert_eq!(got.len(), (input.len() * 16_000).div_ceil(48_000));
        assert!(live.latency_ms() > 20.0 && live.latency_ms() < 40.0);
    }

    #[test]
    fn sixteen_kilohertz_passes_through() {
        let mut r = Resampler::new(16_000).unwrap();
        r.push([0.1, 0.2, 0.3]).unwrap();
        assert_eq!(r.take(), vec![0.1, 0.2, 0.3]);
        r.push([0.4]).unwrap();
        assert_eq!(r.finish().unwrap(), vec![0.4]);
        assert_eq!(r.latency_ms(), 0.0);
    }

    #[test]
    fn bad_rates_and_late_pushes_are_refused() {
        for rate in [0, 7, MIN_RATE - 1, MAX_RATE + 1, u32::MAX] {
            assert_eq!(
                Resampler::new(rate).unwrap_err(),
                ResampleError::UnsupportedRate(rate)
            );
        }
        for rate in [MIN_RATE, 8_000, 44_100, 192_000, 767_999, MAX_RATE] {
            assert!(Resampler::new(rate).is_ok(), "{rate} Hz");
        }
        let mut r = Resampler::new(8_000).unwrap();
        r.finish().unwrap();
        assert_eq!(r.push([0.0]).unwrap_err(), ResampleError::Finished);
        assert_eq!(r.finish().unwrap_err(), ResampleError::Finished);
    }
}
