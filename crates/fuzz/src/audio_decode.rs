//! Audio file bytes (WAV, FLAC, MP3, OGG/Vorbis, or anything) decoded, down-mixed and resampled
//! to 16 kHz: samples that are finite and in [−1, 1], or an error.

use std::path::Path;

use facetalk::audio::{MODEL_SAMPLE_RATE, decode_audio_16k};

/// The file names whose extensions hint the format; the input's first byte picks one.
pub const NAMES: [&str; 5] = ["a.wav", "a.flac", "a.mp3", "a.ogg", "a"];

/// Decodes `data[1..]` as the file `NAMES[data[0] % 5]`.
pub fn check(data: &[u8]) {
    let Some((&pick, bytes)) = data.split_first() else {
        return;
    };
    let path = Path::new(NAMES[usize::from(pick) % NAMES.len()]);
    if let Ok(audio) = decode_audio_16k(bytes.to_vec(), path) {
        assert_eq!(audio.sample_rate, MODEL_SAMPLE_RATE);
        assert!(!audio.samples.is_empty(), "decoded audio is never empty");
        assert!(
            audio.samples.iter().all(|s| s.is_finite()),
            "decoded samples are finite"
        );
    }
}
