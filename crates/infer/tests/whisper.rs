//! The Whisper front end (`facetalk::models::two_stage::whisper`):
//!
//! - against the reference implementation (`openai-whisper`, `tests/fixtures/whisper/`, written
//!   by `python -m facetalk_train.make_whisper_fixtures`): the log-mel of a real recording padded
//!   to 30 s, and the hidden states of the shipped front end's weights (`tiny.en`) on it with an
//!   unbounded band;
//! - against `whisper.py` on the random front end of `tests/fixtures/model/tiny_whisper_two_stage`
//!   (`make_parity_fixtures.py`): the causal log-mel and the banded hidden states, offline and
//!   streamed in any chunks (identical to the bit), each hidden state emitted exactly when the
//!   audio up to its look-ahead has arrived.

mod common;

use std::path::{Path, PathBuf};

use common::case_dir;
use facetalk::models::two_stage::config::{FrontEnd, Normalization};
use facetalk::models::two_stage::whisper::{WhisperConfig, WhisperEncoder, WhisperStream};
use facetalk_core::{Tensor, Weights};
use serde_json::Value;

/// The shipped model, whose weights hold its Whisper front end under [`MODEL_PREFIX`].
const MODEL_WEIGHTS: &str = "assets/model/model.safetensors";
/// The prefix of the front end's tensors in an exported model.
const MODEL_PREFIX: &str = "frontend.whisper";

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The shipped front end's weights, which the reference fixture was computed with.
fn shipped_weights() -> Weights {
    let w = Weights::open(root().join(MODEL_WEIGHTS)).unwrap();
    assert!(
        w.contains(&format!("{MODEL_PREFIX}.conv1.weight")),
        "{MODEL_WEIGHTS} holds no Whisper front end ({MODEL_PREFIX}.*)"
    );
    w
}

fn max_abs(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

#[test]
fn the_shipped_front_end_matches_the_reference_implementation() {
    let dir = root().join("tests/fixtures/whisper");
    let meta = json(&dir.join("io.json"));
    let io = Weights::open(dir.join("io.safetensors")).unwrap();
    let tol = |k: &str| meta["tolerance"][k].as_f64().unwrap() as f32;
    let weights = shipped_weights();
    let cfg = WhisperConfig {
        left_context: None,
        lookahead_frames: None,
        ..WhisperConfig::default()
    };
    let encoder = WhisperEncoder::load(&weights.prefix(MODEL_PREFIX), &cfg).unwrap();

    // The reference mel of the audio padded to 30 s: the frames past the audio are all `mel_tail`.
    let head = io.get_any_shape("mel_head").unwrap();
    let tail = io.get_any_shape("mel_tail").unwrap().into_vec();
    let frames = meta["mel_frames"].as_u64().unwrap() as usize;
    let mut mel = head.data().to_vec();
    while mel.len() < frames * 80 {
        mel.extend_from_slice(&tail);
    }
    let reference_mel = Tensor::from_vec([frames, 80], mel).unwrap();

    let mut audio = io.get_any_shape("audio").unwrap().into_vec();
    audio.resize(480_000, 0.0);
    let ours = encoder.log_mel().log_mel(&audio, Normalization::Utterance);
    let err = ours.max_abs_diff(&reference_mel).unwrap();
    println!(
        "log-mel (utterance) vs reference: max abs err {err:.3e} (tol {:.1e})",
        tol("mel")
    );
    assert!(err <= tol("mel"), "log-mel: {err}");

    let t = std::time::Instant::now();
    let hidden = encoder.forward(&reference_mel).unwrap();
    println!("1500 frames in {:.2} s", t.elapsed().as_secs_f64());
    assert_eq!(hidden.shape(), &[1500, 384]);
    let expected = io.get_any_shape("hidden").unwrap();
    let at = io.get_any_shape("hidden_frames").unwrap().into_vec();
    let mut err = 0.0f32;
    for (r, &j) in at.iter().enumerate() {
        let j = j as usize;
        err = err.max(max_abs(
            &hidden.data()[j * 384..(j + 1) * 384],
            &expected.data()[r * 384..(r + 1) * 384],
        ));
    }
    println!(
        "hidden states vs reference ({} frames): max abs err {err:.3e} (tol {:.1e})",
        at.len(),
        tol("hidden")
    );
    assert!(err <= tol("hidden"), "hidden states: {err}");
}

struct TinyCase {
    encoder: WhisperEncoder,
    normalization: Normalization,
    io: Weights,
    meta: Value,
}

/// The random front end of `tiny_whisper_two_stage`, loaded from the model's weights as the
/// model does (`frontend.whisper.weights`).
fn tiny_case() -> TinyCase {
    let dir = case_dir("tiny_whisper_two_stage");
    let config: Value = json(&dir.join("model.json"));
    let frontend: FrontEnd = serde_json::from_value(config["frontend"].clone()).unwrap();
    let FrontEnd::Whisper(fe) = frontend else {
        panic!("tiny_whisper_two_stage has a whisper front end");
    };
    let (file, prefix) = fe.whisper.weights_spec();
    assert_eq!((file, prefix), ("model.safetensors", MODEL_PREFIX));
    let weights = Weights::open(dir.join(file)).unwrap();
    TinyCase {
        encoder: WhisperEncoder::load(&weights.prefix(prefix), &fe.whisper).unwrap(),
        normalization: fe.normalization,
        io: Weights::open(dir.join("io.safetensors")).unwrap(),
        meta: json(&dir.join("io.json")),
    }
}

/// The features of `audio` streamed in chunks of the sizes `sizes` yields, with the log-mel.
fn streamed(
    case: &TinyCase,
    audio: &[f32],
    mut sizes: impl FnMut() -> usize,
) -> (Vec<f32>, Vec<f32>) {
    let mut stream = WhisperStream::new(&case.encoder, case.normalization).unwrap();
    let (mut hidden, mut mel) = (Vec::new(), Vec::new());
    let mut at = 0;
    while at < audio.len() {
        let end = (at + sizes()).min(audio.len());
        hidden.extend(stream.push(&audio[at..end], false, Some(&mut mel)).unwrap());
        at = end;
    }
    hidden.extend(stream.push(&[], true, Some(&mut mel)).unwrap());
    (hidden, mel)
}

#[test]
fn tiny_front_end_matches_pytorch_offline_and_streamed() {
    let case = tiny_case();
    let tol = case.meta["tolerance"]["features"].as_f64().unwrap() as f32;
    let audio = case.io.get_any_shape("audio").unwrap().into_vec();
    let cfg = case.encoder.config();
    assert!(
        cfg.n_ctx < WhisperConfig::num_frames(audio.len()),
        "positions wrap"
    );

    let mel = case.encoder.log_mel().log_mel(&audio, case.normalization);
    let err = mel
        .max_abs_diff(&case.io.get_any_shape("logmel").unwrap())
        .unwrap();
    println!("tiny log-mel (causal): max abs err {err:.3e} (tol {tol:.0e})");
    assert!(err <= tol, "logmel: {err}");
    let offline = case.encoder.forward(&mel).unwrap();
    let expected = case.io.get_any_shape("features").unwrap();
    assert_eq!(offline.shape(), expected.shape());
    let err = offline.max_abs_diff(&expected).unwrap();
    println!("tiny hidden states: max abs err {err:.3e} (tol {tol:.0e})");
    assert!(err <= tol, "features: {err}");

    for size in [1usize, 7, 160, 161, 333, 4001, audio.len()] {
        let (hidden, rows) = streamed(&case, &audio, || size);
        assert!(rows == mel.data(), "log-mel, chunks of {size}");
        assert!(hidden == offline.data(), "hidden states, chunks of {size}");
    }
    // Lengths around the edges: short, odd, and the reflection's 201 samples.
    for n in [0usize, 100, 160, 200, 201, 330, 481, 5555] {
        let clip = &audio[..n];
        let whole = case
            .encoder
            .forward(&case.encoder.log_mel().log_mel(clip, case.normalization))
            .unwrap();
        assert_eq!(
            whole.shape()[0],
            WhisperConfig::num_frames(n),
            "{n} samples"
        );
        let (hidden, _) = streamed(&case, clip, || 97);
        assert!(hidden == whole.data(), "{n} samples");
    }
}

#[test]
fn tiny_hidden_states_come_out_as_soon_as_they_are_final() {
    let case = tiny_case();
    let cfg = case.encoder.config().clone();
    let audio = case.io.get_any_shape("audio").unwrap().into_vec();
    let d = cfg.d_model;
    let mut stream = WhisperStream::new(&case.encoder, case.normalization).unwrap();
    let mut emitted = 0;
    for n in 1..=audio.len() {
        emitted += stream.push(&audio[n - 1..n], false, None).unwrap().len() / d;
        let finals = (0..)
            .take_while(|&j| cfg.samples_needed(j).unwrap() <= n)
            .count();
        assert_eq!(emitted, finals, "after {n} samples");
    }
    // Frame 0 needs mel frame 2·(n_layers·L) + 2: 160·6 + 200 samples for 2 layers and L = 1.
    assert_eq!(cfg.samples_needed(0), Some(1160));
    assert_eq!(cfg.lookahead_ms(), Some(72.5));
    let held = stream.held();
    let bound = 2 * (cfg.left_context.unwrap() + cfg.lookahead_frames.unwrap() + 1);
    assert!(held.iter().all(|&h| h <= bound), "{held:?}");
}

#[test]
fn missing_or_misshaped_tensors_are_named() {
    let dir = case_dir("tiny_whisper_two_stage");
    let weights = Weights::open(dir.join("model.safetensors")).unwrap();
    let cfg = tiny_case().encoder.config().clone();
    let err = WhisperEncoder::load(
        &weights.prefix(MODEL_PREFIX),
        &WhisperConfig {
            n_layers: 3,
            ..cfg.clone()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("frontend.whisper.blocks.2"), "{err}");
    let err = WhisperEncoder::load(
        &weights.prefix(MODEL_PREFIX),
        &WhisperConfig {
            n_ctx: 41,
            ..cfg.clone()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("frontend.whisper.positional_embedding"),
        "{err}"
    );
    let err = WhisperEncoder::load(&weights.prefix("speech_encoder"), &cfg)
        .unwrap_err()
        .to_string();
    assert!(err.contains("speech_encoder.mel_filters"), "{err}");
}
