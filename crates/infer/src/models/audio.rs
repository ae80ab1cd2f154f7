//! Speech input as the peers' demos prepare it: 16 kHz mono samples in [−1, 1) (librosa's
//! `load(sr=16000)`; [`crate::audio::load_audio_16k`] decodes 16-bit PCM to the same `i16/32768`),
//! normalised by the `Wav2Vec2Processor` of transformers 4.6.1.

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
}
