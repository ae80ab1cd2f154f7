//! Speech input as the peers' demos prepare it: 16 kHz mono samples in [−1, 1) (librosa's
//! `load(sr=16000)`; [`crate::audio::load_audio_16k`] decodes 16-bit PCM to the same `i16/32768`),
//! normalised by the `Wav2Vec2Processor` of transformers 4.6.1.

/// Where `sqrt(var + eps)` of [`normalize_clip`] is rounded: the two reference implementations
/// differ in the last bit, and parity needs the right one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ClipNormalization {
    /// NumPy on float32 audio (transformers' `Wav2Vec2FeatureExtractor`): `var + eps` and the
    /// square root in `f64`.
    NumPy,
    /// PyTorch on float32 tensors (facetalk's training): `var + eps` and the square root in `f32`.
    Torch,
}

/// `(x − mean(x)) / sqrt(var(x) + eps)` over the whole clip (population variance), with the mean
/// and variance accumulated in `f64` and rounded to `f32` as both references do.
pub fn normalize_clip(samples: &[f32], eps: f64, rounding: ClipNormalization) -> Vec<f32> {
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
    let denom = match rounding {
        ClipNormalization::NumPy => (f64::from(var as f32) + eps).sqrt() as f32,
        ClipNormalization::Torch => (var as f32 + eps as f32).sqrt(),
    };
    samples.iter().map(|&v| (v - mean) / denom).collect()
}

/// The peers' wav2vec2 input normalisation, as transformers 4.6.1 computes it: `eps = 1e-5`
/// (newer transformers use `1e-7`), NumPy rounding. On the peer fixtures this is bit-identical to
/// the official input.
pub fn normalize(samples: &[f32]) -> Vec<f32> {
    normalize_clip(samples, 1e-5, ClipNormalization::NumPy)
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
}
