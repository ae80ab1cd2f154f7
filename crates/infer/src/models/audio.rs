//! Speech input as the peers' demos prepare it: 16 kHz mono samples in [−1, 1) (librosa's
//! `load(sr=16000)`), normalised by the `Wav2Vec2Processor` of transformers 4.6.1.

use std::path::Path;

use super::ModelError;

/// The sample rate every peer model expects.
pub const SAMPLE_RATE: u32 = 16_000;

/// Reads a 16 kHz WAV file (integer PCM of up to 32 bits, or 32-bit float) as mono samples:
/// integers scaled by `1/2^(bits−1)` (16-bit PCM gives `i16/32768`, bit-identical to librosa),
/// channels averaged. Other rates are refused, since no resampler is built in.
pub fn read_wav_16k(path: impl AsRef<Path>) -> Result<Vec<f32>, ModelError> {
    let path = path.as_ref();
    let wav_error = |reason: String| ModelError::Wav {
        path: path.to_path_buf(),
        reason,
    };
    let reader = hound::WavReader::open(path).map_err(|e| wav_error(e.to_string()))?;
    let spec = reader.spec();
    if spec.sample_rate != SAMPLE_RATE {
        return Err(wav_error(format!(
            "sample rate {} Hz, expected {SAMPLE_RATE} Hz (resample the file first)",
            spec.sample_rate
        )));
    }
    let channels = usize::from(spec.channels.max(1));
    let interleaved: Vec<f32> = match spec.sample_format {
        hound::SampleFormat::Int => {
            if !(1..=32).contains(&spec.bits_per_sample) {
                return Err(wav_error(format!(
                    "{} bits per sample",
                    spec.bits_per_sample
                )));
            }
            let scale = 1.0 / (1u64 << (spec.bits_per_sample - 1)) as f64;
            reader
                .into_samples::<i32>()
                .map(|s| s.map(|v| (f64::from(v) * scale) as f32))
                .collect::<Result<_, _>>()
        }
        hound::SampleFormat::Float => reader.into_samples::<f32>().collect::<Result<_, _>>(),
    }
    .map_err(|e| wav_error(e.to_string()))?;
    if channels == 1 {
        return Ok(interleaved);
    }
    Ok(interleaved
        .chunks_exact(channels)
        .map(|frame| frame.iter().sum::<f32>() / channels as f32)
        .collect())
}

/// The wav2vec2 input normalisation `(x − mean(x)) / sqrt(var(x) + 1e-5)` over the whole clip
/// (population variance), as transformers 4.6.1 computes it with NumPy on float32 audio: the mean
/// and variance rounded to `f32`, `sqrt(var + 1e-5)` in `f64`, the rest in `f32`. (Newer
/// transformers use `1e-7`.) On the peer fixtures this is bit-identical to the official input.
pub fn normalize(samples: &[f32]) -> Vec<f32> {
    if samples.is_empty() {
        return Vec::new();
    }
    let n = samples.len() as f64;
    let mean = samples.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
    let var = samples
        .iter()
        .map(|&v| (f64::from(v) - mean).powi(2))
        .sum::<f64>()
        / n;
    let mean = mean as f32;
    let denom = (f64::from(var as f32) + 1e-5).sqrt() as f32;
    samples.iter().map(|&v| (v - mean) / denom).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalised_audio_has_zero_mean_and_unit_variance() {
        let x: Vec<f32> = (0..1000)
            .map(|i| (i as f32 * 0.05).sin() * 0.3 + 0.1)
            .collect();
        let y = normalize(&x);
        let mean = y.iter().sum::<f32>() / y.len() as f32;
        let var = y.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / y.len() as f32;
        assert!(mean.abs() < 1e-5);
        assert!((var - 1.0).abs() < 1e-3);
        assert!(normalize(&[]).is_empty());
    }

    #[test]
    fn wav_errors_name_the_file() {
        let err = read_wav_16k("/nonexistent/speech.wav").unwrap_err();
        assert!(err.to_string().contains("/nonexistent/speech.wav"));
    }
}
