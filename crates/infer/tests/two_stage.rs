//! Parity of the two-stage runtime (`facetalk::models::two_stage`) with the PyTorch code of
//! `training/facetalk_train`, on every case of `tests/fixtures/model/` (written by
//! `make_parity_fixtures.py`): each intermediate within the case's tolerances, identical code
//! indices, final motion within 1e-4; plus determinism across thread counts and long inputs.

use facetalk::models::two_stage::config::FrontEnd;
use facetalk::models::two_stage::features::LogMel;
use facetalk::models::two_stage::{Animation, Trace, TwoStageModel};
use facetalk_core::{Tensor, Weights};
use serde_json::Value;

const CASES: [&str; 4] = [
    "tiny_two_stage",
    "tiny_causal_no_codebook",
    "tiny_wav2vec_two_stage",
    "tiny_whisper_two_stage",
];

mod common;

use common::case_dir;

struct Case {
    model: TwoStageModel,
    io: Weights,
    meta: Value,
}

fn load(name: &str) -> Case {
    let dir = case_dir(name);
    let meta: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("io.json")).unwrap()).unwrap();
    Case {
        model: TwoStageModel::load(&dir).unwrap_or_else(|e| panic!("{name}: {e}")),
        io: Weights::open(dir.join("io.safetensors")).unwrap(),
        meta,
    }
}

fn tensor(case: &Case, name: &str) -> Tensor {
    case.io.get_any_shape(name).unwrap()
}

fn rows_tensor(rows: &[Vec<f32>]) -> Tensor {
    let cols = rows.first().map_or(0, Vec::len);
    Tensor::from_vec([rows.len(), cols], rows.concat()).unwrap()
}

fn tol(case: &Case, key: &str) -> f32 {
    case.meta["tolerance"][key].as_f64().unwrap() as f32
}

/// Asserts `ours` within `tol` of the fixture's `name`, and prints the error.
fn check(case_name: &str, case: &Case, name: &str, ours: &Tensor, tol: f32) {
    let reference = tensor(case, name);
    let err = ours
        .max_abs_diff(&reference)
        .unwrap_or_else(|e| panic!("{case_name}/{name}: {e}"));
    println!("{case_name:>24} {name:<18} max abs err {err:.3e} (tol {tol:.0e})");
    assert!(
        err <= tol,
        "{case_name}/{name}: max abs error {err} > {tol}"
    );
}

fn check_trace(name: &str, case: &Case, trace: &Trace) {
    let act = tol(case, "activations");
    let feat = tol(case, "features");
    if let Some(logmel) = &trace.logmel {
        check(name, case, "logmel", logmel, feat);
    }
    if let Some(features) = &trace.features {
        check(name, case, "features", features, feat);
    }
    if let Some(audio) = &trace.normalized_audio {
        let t = Tensor::from_vec([audio.len()], audio.clone()).unwrap();
        check(name, case, "normalized_audio", &t, feat);
    }
    if let Some(cnn) = &trace.cnn_features {
        check(name, case, "cnn_features", cnn, act);
    }
    check(name, case, "encoder_output", &trace.encoder_output, act);
    check(name, case, "audio_features", &trace.audio_features, act);
    let d = &trace.decode;
    check(
        name,
        case,
        "decoder_input",
        &rows_tensor(&d.decoder_input),
        act,
    );
    check(
        name,
        case,
        "decoder_input_ppe",
        &rows_tensor(&d.decoder_input_ppe),
        act,
    );
    check(
        name,
        case,
        "decoder_output",
        &rows_tensor(&d.decoder_output),
        act,
    );
    if let Some(expected) = case.meta.get("code_indices") {
        check(
            name,
            case,
            "code_features",
            &rows_tensor(&d.code_features),
            act,
        );
        let expected: Vec<Vec<usize>> = serde_json::from_value(expected.clone()).unwrap();
        assert_eq!(trace.codes, expected, "{name}: code indices differ");
        println!(
            "{name:>24} code_indices       identical ({} frames)",
            expected.len()
        );
    } else {
        assert!(trace.codes.is_empty());
    }
    check(
        name,
        case,
        "motion",
        &rows_tensor(&trace.motion),
        tol(case, "motion"),
    );
    if case.io.names().iter().any(|n| n == "detectors") {
        let rows: Vec<Vec<f32>> = trace.detections.iter().map(|p| p.to_vec()).collect();
        check(name, case, "detectors", &rows_tensor(&rows), act);
    } else {
        assert!(
            trace.detections.is_empty(),
            "{name}: detections without detectors"
        );
    }
}

#[test]
fn every_case_matches_pytorch_per_intermediate() {
    for name in CASES {
        let case = load(name);
        let audio = tensor(&case, "audio").into_vec();
        let style = case.meta["style"].as_u64().unwrap() as usize;
        let trace = case.model.trace(&audio, style).unwrap();
        assert_eq!(
            trace.motion.len() as u64,
            case.meta["num_frames"].as_u64().unwrap()
        );
        check_trace(name, &case, &trace);
    }
}

#[test]
fn front_end_tables_match() {
    let case = load("tiny_two_stage");
    let FrontEnd::LogMel(fe) = &case.model.config().frontend else {
        panic!("tiny_two_stage has a log-mel front end");
    };
    let lm = LogMel::new(fe);
    let window = Tensor::from_vec([400], lm.window().iter().map(|&v| v as f32).collect()).unwrap();
    check("tiny_two_stage", &case, "window", &window, 0.0);
    let filters = Tensor::from_vec(
        [80, 201],
        lm.filters().iter().flatten().map(|&v| v as f32).collect(),
    )
    .unwrap();
    check("tiny_two_stage", &case, "mel_filters", &filters, 1e-7);
    assert_eq!(lm.num_frames(399), 0);
    assert_eq!(lm.num_frames(400), 1);
    assert_eq!(lm.num_frames(24000), 148);
}

#[test]
fn animate_returns_named_motion_in_data_units() {
    for name in CASES {
        let case = load(name);
        let audio = tensor(&case, "audio").into_vec();
        let style = case.meta["style"].as_u64().unwrap() as usize;
        let Animation::Blendshapes(motion) = case.model.animate(&audio, style).unwrap() else {
            panic!("{name}: an ARKit model gives blendshapes");
        };
        assert_eq!(motion.fps, 30.0);
        assert_eq!(motion.names.len(), 52);
        assert_eq!(motion.names[0], "eyeBlinkLeft");
        // Data units: floored by the detectors and the seal fraction decoded where the model
        // has them (`tiny_whisper_two_stage`), else the decoder's motion itself.
        let expected = tensor(&case, "output");
        let ours = rows_tensor(&motion.frames);
        assert!(ours.max_abs_diff(&expected).unwrap() <= 1e-4, "{name}");
        let n_styles = case.model.config().styles.len();
        assert!(case.model.animate(&audio, n_styles).is_err());
        assert!(case.model.animate(&audio[..500], style).is_err());
    }
}

#[test]
fn deterministic_across_thread_counts() {
    for name in ["tiny_two_stage", "tiny_wav2vec_two_stage"] {
        let case = load(name);
        let audio = tensor(&case, "audio").into_vec();
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| case.model.trace(&audio, 0).unwrap())
        };
        let (one, two) = (run(1), run(2));
        assert_eq!(one.encoder_output, two.encoder_output, "{name}");
        assert_eq!(one.motion, two.motion, "{name}");
        assert_eq!(one.codes, two.codes, "{name}");
    }
}

/// 1200 motion frames (40 s): no length limit, and with causal normalisation and bounded
/// look-ahead the frames of the fixture's audio are unchanged by what follows it.
#[test]
fn long_input_runs_and_keeps_its_causal_prefix() {
    let case = load("tiny_causal_no_codebook");
    let short = tensor(&case, "audio").into_vec();
    let mut long = Vec::with_capacity(640_000);
    while long.len() < 640_000 {
        long.extend_from_slice(&short);
    }
    long.truncate(640_000);
    let t = std::time::Instant::now();
    let trace = case.model.trace(&long, 0).unwrap();
    println!("1200 frames in {:.2} s", t.elapsed().as_secs_f64());
    assert_eq!(trace.motion.len(), 1200);
    assert!(trace.motion.iter().flatten().all(|v| v.is_finite()));
    let expected = tensor(&case, "motion");
    let keep = expected.shape()[0] - 4;
    let prefix = rows_tensor(&trace.motion[..keep]);
    let err = prefix
        .max_abs_diff(&expected.slice_rows(0, keep).unwrap())
        .unwrap();
    assert!(err <= 1e-4, "prefix changed by {err}");

    let two_stage = load("tiny_two_stage");
    let out = two_stage.model.trace(&long, 1).unwrap();
    assert_eq!(out.motion.len(), 1200);
    assert!(out.motion.iter().flatten().all(|v| v.is_finite()));
}

/// A copy of `tiny_two_stage` with its `model.json` edited by `edit`, loaded.
fn load_edited(edit: impl Fn(&mut Value)) -> Result<TwoStageModel, String> {
    common::load_edited("tiny_two_stage", edit)
        .0
        .map_err(|e| e.to_string())
}

#[test]
fn load_errors_name_the_problem() {
    assert!(load_edited(|_| {}).is_ok());
    let err = load_edited(|c| c["architecture"]["d_model"] = 40.into()).unwrap_err();
    assert!(
        err.contains("`feat_map.weight` has shape [16, 32]"),
        "{err}"
    );
    let err = load_edited(|c| c["architecture"]["encoder"]["n_layers"] = 3.into()).unwrap_err();
    assert!(err.contains("speech_encoder.layers.2"), "{err}");
    let err = load_edited(|c| {
        c["system"] = "voca_style".into();
        c["architecture"]["system"] = "voca_style".into();
    })
    .unwrap_err();
    assert!(err.contains("unsupported"), "{err}");
    let err = load_edited(|c| c["styles"] = serde_json::json!(["a"])).unwrap_err();
    assert!(err.contains("n_styles"), "{err}");
    let err = load_edited(|c| c["frontend"]["n_fft"] = 512.into()).unwrap_err();
    assert!(err.contains("n_fft"), "{err}");
    let err = load_edited(|c| c["tensors"]["count"] = 1.into()).unwrap_err();
    assert!(err.contains("tensors"), "{err}");
}

#[test]
fn unnormalised_front_end_is_the_log_mel() {
    let case = load("tiny_two_stage");
    let FrontEnd::LogMel(fe) = &case.model.config().frontend else {
        panic!("tiny_two_stage has a log-mel front end");
    };
    let mut plain = (**fe).clone();
    plain.normalization = facetalk::models::two_stage::config::Normalization::None;
    let audio = tensor(&case, "audio").into_vec();
    let out = LogMel::new(&plain).features(&audio);
    check("tiny_two_stage", &case, "logmel", &out, 0.0);
}

/// The frame detectors: refused on a model whose mouthClose is not a seal fraction, with a ramp
/// that is not one, or where the weights lack them (the tensor named).
#[test]
fn detector_errors_name_the_problem() {
    let edited = |edit: &dyn Fn(&mut Value)| {
        common::load_edited("tiny_whisper_two_stage", edit)
            .0
            .map_err(|e| e.to_string())
    };
    assert!(edited(&|_| {}).is_ok());
    let err = edited(&|c| c["mouth_close"] = "weight".into()).unwrap_err();
    assert!(err.contains("frame detectors need"), "{err}");
    let err = edited(&|c| c["architecture"]["detectors"]["seal"]["from"] = 0.8.into()).unwrap_err();
    assert!(err.contains("detectors.seal"), "{err}");
    let err =
        edited(&|c| c["architecture"]["detectors"]["open"]["jaw_open"] = 2.into()).unwrap_err();
    assert!(err.contains("detectors.open"), "{err}");
    let err = load_edited(|c| {
        c["mouth_close"] = "seal_fraction".into();
        c["architecture"]["detectors"] = serde_json::json!({"seal": {"from": 0.2, "to": 0.4}});
    })
    .unwrap_err();
    assert!(err.contains("detectors.weight"), "{err}");
}
