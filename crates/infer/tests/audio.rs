//! Audio decoding: every supported container reaches 16 kHz mono with the right length and tone;
//! bad files are errors that name the file.

use std::path::PathBuf;

use facetalk::audio::{AudioError, MODEL_SAMPLE_RATE, load_audio_16k};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/fixtures/audio")
        .join(name)
}

/// Estimated frequency of a tone from its zero crossings.
fn frequency(samples: &[f32], rate: u32) -> f32 {
    let crossings = samples
        .windows(2)
        .filter(|w| w[0] < 0.0 && w[1] >= 0.0)
        .count();
    crossings as f32 * rate as f32 / samples.len() as f32
}

#[test]
fn decodes_every_container_to_16k_mono() {
    // (file, seconds): 440 Hz sines at -6 dB made with sox (and lame for MP3).
    for (name, secs) in [
        ("tone_8k_stereo.wav", 0.5),
        ("tone_48k_float.wav", 0.25),
        ("tone_44k.flac", 0.5),
        ("tone_44k.ogg", 0.5),
        ("tone_44k.mp3", 0.5),
    ] {
        let audio = load_audio_16k(&fixture(name)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(audio.sample_rate, MODEL_SAMPLE_RATE);
        let expected = (secs * 16_000.0) as usize;
        // MP3 adds encoder padding (up to ~2 frames of 1152 samples at 44.1 kHz).
        let slack = if name.ends_with(".mp3") { 1_700 } else { 1 };
        assert!(
            audio.samples.len() >= expected && audio.samples.len() <= expected + slack,
            "{name}: {} samples",
            audio.samples.len()
        );
        let body = &audio.samples[800..expected - 800];
        let f = frequency(body, 16_000);
        assert!((f - 440.0).abs() < 10.0, "{name}: {f} Hz");
        let peak = body.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        assert!((0.4..0.6).contains(&peak), "{name}: peak {peak}");
    }
}

#[test]
fn bad_files_are_errors_naming_the_file() {
    for name in ["empty.wav", "not_audio.wav", "truncated.wav", "missing.wav"] {
        let err = load_audio_16k(&fixture(name)).expect_err(name);
        assert!(err.to_string().contains(name), "{name}: {err}");
    }
    assert!(matches!(
        load_audio_16k(&fixture("missing.wav")),
        Err(AudioError::Io { .. })
    ));
    // A FLAC cut short keeps what could be decoded, or fails cleanly; it never panics.
    if let Ok(audio) = load_audio_16k(&fixture("truncated.flac")) {
        assert!(audio.samples.len() < 8_000);
    }
}
