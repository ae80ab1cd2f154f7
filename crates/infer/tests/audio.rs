//! Audio decoding: every supported container reaches 16 kHz mono with the right length and tone;
//! bad files are errors that name the file.

use std::path::PathBuf;

use facetalk::audio::{AudioError, MODEL_SAMPLE_RATE, decode_audio_16k, load_audio_16k};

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

/// Writes a float WAV of `samples` (interleaved) at `rate` Hz with `channels` channels.
fn write_float_wav(path: &std::path::Path, rate: u32, channels: u16, samples: &[f32]) {
    let spec = hound::WavSpec {
        channels,
        sample_rate: rate,
        bits_per_sample: 32,
        sample_format: hound::SampleFormat::Float,
    };
    let mut writer = hound::WavWriter::create(path, spec).unwrap();
    for &s in samples {
        writer.write_sample(s).unwrap();
    }
    writer.finalize().unwrap();
}

/// `secs` of a 440 Hz tone at amplitude 0.5 on every channel.
fn tone(rate: u32, channels: u16, secs: f64) -> Vec<f32> {
    let n = (secs * f64::from(rate)) as usize;
    (0..n)
        .flat_map(|i| {
            let s = 0.5 * (std::f64::consts::TAU * 440.0 * i as f64 / f64::from(rate)).sin();
            std::iter::repeat_n(s as f32, usize::from(channels))
        })
        .collect()
}

#[test]
fn rates_from_8_to_192_khz_and_1_to_8_channels_decode() {
    let dir = tempfile::tempdir().unwrap();
    for rate in [8_000, 11_025, 22_050, 44_100, 48_000, 96_000, 192_000] {
        for channels in [1, 2, 6, 8] {
            let path = dir.path().join(format!("tone_{rate}_{channels}.wav"));
            write_float_wav(&path, rate, channels, &tone(rate, channels, 0.3));
            let audio = load_audio_16k(&path).unwrap_or_else(|e| panic!("{e}"));
            let n = (0.3 * f64::from(rate)) as u64;
            assert_eq!(
                audio.samples.len() as u64,
                (n * 16_000).div_ceil(u64::from(rate)),
                "{rate} Hz, {channels} channels"
            );
            let f = frequency(&audio.samples[400..4400], 16_000);
            assert!((f - 440.0).abs() < 10.0, "{rate} Hz, {channels}: {f} Hz");
        }
    }
}

#[test]
fn rates_outside_1_to_768_khz_are_refused_naming_the_rate() {
    let dir = tempfile::tempdir().unwrap();
    for rate in [500, 1_000_000] {
        let path = dir.path().join(format!("odd_{rate}.wav"));
        write_float_wav(&path, rate, 1, &tone(rate, 1, 0.5));
        let err = load_audio_16k(&path).expect_err("an unsupported rate");
        assert!(matches!(err, AudioError::Unsupported { .. }), "{err}");
        let text = err.to_string();
        assert!(
            text.contains(&format!("odd_{rate}.wav")) && text.contains(&format!("{rate} Hz")),
            "{text}"
        );
    }
}

#[test]
fn a_nan_or_infinite_float_sample_is_an_error_giving_its_time() {
    let dir = tempfile::tempdir().unwrap();
    for (name, bad) in [("nan.wav", f32::NAN), ("inf.wav", f32::NEG_INFINITY)] {
        let mut samples = tone(16_000, 2, 1.0);
        samples[2 * 8_000 + 1] = bad; // the second channel, at 0.5 s
        let path = dir.path().join(name);
        write_float_wav(&path, 16_000, 2, &samples);
        let err = load_audio_16k(&path).expect_err(name);
        let AudioError::NotFinite { at_secs, .. } = err else {
            panic!("{name}: {err}");
        };
        assert_eq!(at_secs, 0.5, "{name}");
        assert!(err.to_string().contains(name) && err.to_string().contains("0.500 s"));
    }
}

#[test]
fn float_samples_beyond_one_are_clipped_and_silence_stays_silent() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("loud.wav");
    let loud: Vec<f32> = tone(48_000, 1, 0.5).iter().map(|s| s * 1e6).collect();
    write_float_wav(&path, 48_000, 1, &loud);
    let audio = load_audio_16k(&path).unwrap();
    // Clipped to ±1 before resampling; the resampler's ripple stays small.
    let peak = audio.samples.iter().fold(0.0f32, |m, s| m.max(s.abs()));
    assert!((0.95..1.2).contains(&peak), "peak {peak}");

    let path = dir.path().join("silence.wav");
    write_float_wav(&path, 44_100, 2, &vec![0.0; 2 * 44_100]);
    let audio = load_audio_16k(&path).unwrap();
    assert_eq!(audio.samples.len(), 16_000);
    assert!(audio.samples.iter().all(|&s| s == 0.0));
}

#[test]
fn bytes_decode_as_the_file_does() {
    for name in [
        "tone_8k_stereo.wav",
        "tone_48k_float.wav",
        "tone_44k.flac",
        "tone_44k.ogg",
        "tone_44k.mp3",
    ] {
        let path = fixture(name);
        let from_file = load_audio_16k(&path).unwrap();
        let from_bytes = decode_audio_16k(std::fs::read(&path).unwrap(), &path).unwrap();
        assert_eq!(from_file, from_bytes, "{name}");
    }
    let err = decode_audio_16k(
        b"not audio at all".to_vec(),
        std::path::Path::new("pack/x.wav"),
    )
    .expect_err("not audio");
    assert!(err.to_string().contains("pack/x.wav"), "{err}");
}
