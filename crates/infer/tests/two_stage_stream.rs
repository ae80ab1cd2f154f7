//! Streaming the two-stage model (`TwoStageModel::stream`): for every chunking of the audio
//! (one sample at a time, random sizes, all at once) and on 1 and 2 threads, the streamed frames
//! equal `animate`'s offline frames bit for bit; each frame comes out as soon as the audio up to
//! its look-ahead (`lookahead.total_ms` of `model.json`) has arrived; models that cannot stream
//! exactly are refused with the reason.

mod common;

use common::{case_audio, case_config, load_edited};
use facetalk::models::ModelError;
use facetalk::models::two_stage::config::FrontEnd;
use facetalk::models::two_stage::{Animation, NotStreamable, TwoStageModel};

/// `tiny_causal_no_codebook` (causal normalisation, look-ahead 2, alignment window ±1, windows
/// shorter than the input), `tiny_two_stage` switched to causal and to no normalisation (its
/// prior decoder, 4 heads, decoder self-attention unbounded), and `tiny_whisper_two_stage` (a
/// Whisper front end with causal normalisation, a band of 6 past and 1 future frames and cyclic
/// positions, read at 50 Hz).
fn streamable_models() -> Vec<(String, TwoStageModel, tempfile::TempDir)> {
    let mut out = Vec::new();
    for (name, norm) in [
        ("tiny_causal_no_codebook", "causal"),
        ("tiny_two_stage", "causal"),
        ("tiny_two_stage", "none"),
        ("tiny_whisper_two_stage", "causal"),
    ] {
        let (model, dir) = load_edited(name, |c| c["frontend"]["normalization"] = norm.into());
        out.push((format!("{name} ({norm})"), model.unwrap(), dir));
    }
    out
}

/// About 4.3 s: the fixture's clip three times, each repetition scaled differently, and a
/// ragged tail (not a whole number of frames).
fn long_audio() -> Vec<f32> {
    let clip = case_audio("tiny_causal_no_codebook");
    let mut audio = Vec::new();
    for gain in [1.0f32, 0.5, 1.5] {
        audio.extend(clip.iter().map(|v| v * gain));
    }
    audio.extend(clip[..7777].iter().map(|v| -v));
    audio
}

fn offline(model: &TwoStageModel, audio: &[f32], style: usize) -> Vec<Vec<f32>> {
    match model.animate(audio, style).unwrap() {
        Animation::Blendshapes(m) => m.frames,
        Animation::Vertices(_) => panic!("the fixtures are ARKit models"),
    }
}

/// Streams `audio` in chunks of the sizes `sizes` yields (cycled), checking that the frames come
/// in order.
fn streamed(
    model: &TwoStageModel,
    audio: &[f32],
    style: usize,
    mut sizes: impl FnMut() -> usize,
) -> Vec<Vec<f32>> {
    let mut stream = model.stream(style).unwrap();
    let mut frames = Vec::new();
    let mut at = 0;
    while at < audio.len() {
        let end = (at + sizes()).min(audio.len());
        frames.extend(stream.push(&audio[at..end]).unwrap());
        assert_eq!(stream.frames_emitted(), frames.len());
        at = end;
    }
    frames.extend(stream.finish().unwrap());
    frames
}

/// A small deterministic generator of chunk sizes (a 64-bit LCG).
struct Sizes(u64);

impl Sizes {
    fn next(&mut self, max: u64) -> usize {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((self.0 >> 33) % (max + 1)) as usize
    }
}

#[test]
fn stream_equals_offline_for_every_chunking_and_thread_count() {
    let audio = long_audio();
    for (name, model, _dir) in streamable_models() {
        let style = 1 % model.config().styles.len();
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let expected = offline(&model, &audio, style);
                assert_eq!(expected.len(), audio.len() * 30 / 16000);
                let fixed = [1usize, 2, 160, 533, 7919, 40_000, audio.len()];
                for size in fixed {
                    let got = streamed(&model, &audio, style, || size);
                    assert!(
                        got == expected,
                        "{name}, {threads} threads, chunks of {size}"
                    );
                }
                for seed in 1..=4u64 {
                    let mut sizes = Sizes(seed);
                    let max = [20u64, 700, 5000, 30_000][seed as usize - 1];
                    let got = streamed(&model, &audio, style, || sizes.next(max));
                    assert!(
                        got == expected,
                        "{name}, {threads} threads, random chunks up to {max}"
                    );
                }
            });
            println!("{name}: {threads} thread(s), 11 chunkings, identical to animate");
        }
    }
}

#[test]
fn frames_come_out_as_soon_as_their_lookahead_has_arrived() {
    let audio = long_audio();
    for (name, model, _dir) in streamable_models() {
        let cfg = model.config();
        let arch = &cfg.architecture;
        let facetalk::models::two_stage::config::EncoderConfig::LogMel(enc) = &arch.encoder else {
            panic!("{name} has a log-mel encoder");
        };
        // The newest audio frame `i` depends on, and the newest feature frame that one reads:
        // a mel frame's window (log-mel), or a Whisper frame with the Whisper encoder's own
        // look-ahead (its convolutions read mel frame `2q + 2`, `q = w + n_layers·L`).
        let ahead = enc.lookahead_frames.unwrap() + arch.align_right;
        let whisper = match &cfg.frontend {
            FrontEnd::Whisper(fe) => Some(fe.whisper.clone()),
            _ => None,
        };
        let needed = |i: usize| {
            let g = (i + ahead) as i64;
            let for_frame = ((g + 1) * 16000 + 29) / 30;
            let rate = i64::from(enc.feature_rate);
            let newest = g * rate / 30 + enc.right_frames;
            let for_features = match (&whisper, newest < 0) {
                (_, true) => 0,
                (None, false) => 160 * newest + 400,
                (Some(w), false) => {
                    let q = newest + (w.n_layers * w.lookahead_frames.unwrap()) as i64;
                    160 * (2 * q + 2) + 200
                }
            };
            for_frame.max(for_features) as usize
        };
        let total_ms = case_config(name.split(' ').next().unwrap())["lookahead"]["total_ms"]
            .as_f64()
            .unwrap();
        let mut stream = model.stream(0).unwrap();
        assert!((stream.lookahead_ms() - total_ms).abs() < 1e-9, "{name}");
        for i in 0..100 {
            assert_eq!(stream.samples_needed(i), needed(i), "{name} frame {i}");
            let frame_time = i as f64 * 16000.0 / 30.0;
            assert!(stream.samples_needed(i) as f64 <= frame_time + total_ms * 16.0 + 1e-6);
        }
        // Every third motion frame starts exactly on a mel frame: where the frame `ahead` later
        // does, the bound is reached.
        let i = 30 + (3 - ahead % 3) % 3;
        let bound = i as f64 * 16000.0 / 30.0 + total_ms * 16.0;
        assert!(
            (stream.samples_needed(i) as f64 - bound).abs() < 1e-6,
            "{name}"
        );
        for n in 1..=audio.len().min(30_000) {
            let got = stream.push(&audio[n - 1..n]).unwrap();
            let final_now = (0..).take_while(|&i| needed(i) <= n).count();
            assert_eq!(
                stream.frames_emitted(),
                final_now,
                "{name} after {n} samples"
            );
            assert!(got.len() <= 1);
        }
        println!("{name}: look-ahead {total_ms:.2} ms, frames emitted on time");
    }
}

#[test]
fn models_that_cannot_stream_exactly_are_refused_with_the_reason() {
    let refused = |name: &str, edit: &dyn Fn(&mut serde_json::Value)| {
        let (model, _dir) = load_edited(name, edit);
        match model.unwrap().stream(0) {
            Err(ModelError::NotStreamable(why)) => {
                (why, ModelError::NotStreamable(why).to_string())
            }
            other => panic!("{name}: expected a refusal, got {other:?}"),
        }
    };
    let (why, message) = refused("tiny_two_stage", &|_| {});
    assert_eq!(why, NotStreamable::UtteranceNormalization);
    assert!(
        message.contains("utterance") && message.contains("causal"),
        "{message}"
    );
    let (why, message) = refused("tiny_causal_no_codebook", &|c| {
        c["architecture"]["encoder"]["lookahead_frames"] = serde_json::Value::Null;
    });
    assert_eq!(why, NotStreamable::UnboundedLookahead);
    assert!(message.contains("lookahead_frames"), "{message}");
    let (why, _) = refused("tiny_wav2vec_two_stage", &|_| {});
    assert_eq!(why, NotStreamable::Wav2Vec2Encoder);
    let (why, _) = refused("tiny_whisper_two_stage", &|c| {
        c["frontend"]["normalization"] = "utterance".into();
    });
    assert_eq!(why, NotStreamable::UtteranceNormalization);
    let (why, message) = refused("tiny_whisper_two_stage", &|c| {
        c["frontend"]["whisper"]["lookahead_frames"] = serde_json::Value::Null;
    });
    assert_eq!(why, NotStreamable::UnboundedFrontEndLookahead);
    assert!(
        message.contains("frontend.whisper.lookahead_frames"),
        "{message}"
    );
    let (why, _) = refused("tiny_whisper_two_stage", &|c| {
        c["architecture"]["encoder"]["lookahead_frames"] = serde_json::Value::Null;
    });
    assert_eq!(why, NotStreamable::UnboundedLookahead);

    let (model, _dir) = load_edited("tiny_causal_no_codebook", |_| {});
    let model = model.unwrap();
    assert!(matches!(model.stream(2), Err(ModelError::Style(_))));
    // Offline, the same models still animate (bounded look-ahead or not).
    let (unbounded, _d) = load_edited("tiny_causal_no_codebook", |c| {
        c["architecture"]["encoder"]["lookahead_frames"] = serde_json::Value::Null;
    });
    assert!(unbounded.unwrap().animate(&long_audio(), 0).is_ok());
}

#[test]
fn short_and_empty_streams_finish_cleanly() {
    let (model, _dir) = load_edited("tiny_causal_no_codebook", |_| {});
    let model = model.unwrap();
    let stream = model.stream(0).unwrap();
    assert!(stream.finish().unwrap().is_empty());
    let mut stream = model.stream(0).unwrap();
    assert!(stream.push(&[0.1; 500]).unwrap().is_empty());
    assert!(stream.push(&[]).unwrap().is_empty());
    assert_eq!(stream.samples_received(), 500);
    assert!(
        stream.finish().unwrap().is_empty(),
        "500 samples make no frame"
    );
    let mut stream = model.stream(0).unwrap();
    let mut frames = stream.push(&[0.0; 534]).unwrap();
    frames.extend(stream.finish().unwrap());
    assert_eq!(frames.len(), 1);
    assert!(frames[0].iter().all(|v| v.is_finite()));
}
