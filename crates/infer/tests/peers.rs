//! Parity of the FaceFormer and CodeTalker ports with the official code, on the peer fixtures in
//! `<repo>/../shared/fixtures/peers` (or `$FACETALK_SHARED/fixtures/peers`): the models converted
//! by `training/convert_peer.py` into `tests/fixtures/peers/<model>/` must reproduce every
//! intermediate the official `predict` computed, within the fixtures README's tolerances:
//! ≤ 1e-4 absolute on the audio encoder's stages, the decoder memory and the decoder inputs,
//! ≤ 1e-5 on the predicted vertices and the fed-back frames, identical code indices.

use std::path::{Path, PathBuf};
use std::time::Instant;

use facetalk::audio::load_audio_16k;
use facetalk::models::audio::normalize;
use facetalk::models::{CodeTalkerMode, PeerModel, PeerNet, StyleSelection};
use facetalk_core::Tensor;

const HIDDEN_TOL: f32 = 1e-4;
const VERTEX_TOL: f32 = 1e-5;
const CLIPS: [&str; 2] = ["clip_1p5s", "clip_3p0s"];
const STYLES: [usize; 2] = [0, 1];

fn shared_fixtures() -> PathBuf {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let beside = repo.join("../shared");
    let shared = if beside.is_dir() {
        beside
    } else {
        std::env::var_os("FACETALK_SHARED")
            .map(PathBuf::from)
            .unwrap_or_else(|| panic!("no shared/ beside the repository and FACETALK_SHARED unset"))
    };
    shared.join("fixtures/peers")
}

fn model_dir(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/fixtures/peers")
        .join(name)
}

/// A little-endian, C-order `.npy` array (format 1.0–3.0) of `<f4` or `<i8`.
enum Npy {
    F32(Vec<usize>, Vec<f32>),
    I64(Vec<usize>, Vec<i64>),
}

fn read_npy(path: &Path) -> Npy {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(
        &bytes[..6],
        b"\x93NUMPY",
        "{}: not an npy file",
        path.display()
    );
    let (header_len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        _ => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
    };
    let header = std::str::from_utf8(&bytes[start..start + header_len]).unwrap();
    assert!(header.contains("'fortran_order': False"), "{header}");
    let shape_text = header
        .split("'shape': (")
        .nth(1)
        .and_then(|s| s.split(')').next())
        .unwrap();
    let shape: Vec<usize> = shape_text
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().unwrap())
        .collect();
    let data = &bytes[start + header_len..];
    if header.contains("'<f4'") {
        Npy::F32(
            shape,
            data.chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect(),
        )
    } else if header.contains("'<i8'") {
        Npy::I64(
            shape,
            data.chunks_exact(8)
                .map(|b| i64::from_le_bytes(b.try_into().unwrap()))
                .collect(),
        )
    } else {
        panic!("{}: unsupported dtype in {header}", path.display())
    }
}

fn npy_f32(path: &Path) -> Tensor {
    match read_npy(path) {
        Npy::F32(shape, data) => Tensor::from_vec(shape, data).unwrap(),
        Npy::I64(..) => panic!("{}: expected float32", path.display()),
    }
}

fn npy_i64(path: &Path) -> Vec<i64> {
    match read_npy(path) {
        Npy::I64(shape, data) => {
            assert_eq!(
                shape,
                [data.len()],
                "{}: expected a 1-D array",
                path.display()
            );
            data
        }
        Npy::F32(..) => panic!("{}: expected int64", path.display()),
    }
}

/// Max |a − b| after viewing `want` with `got`'s shape (element counts must agree).
fn max_err(got: &Tensor, want: &Tensor, what: &str) -> f32 {
    assert_eq!(
        got.len(),
        want.len(),
        "{what}: {:?} vs {:?}",
        got.shape(),
        want.shape()
    );
    let want = want.clone().reshape(got.shape().to_vec()).unwrap();
    got.max_abs_diff(&want).unwrap()
}

/// Records an error, printing it, and fails if it exceeds `tol`.
fn check(report: &mut Vec<String>, what: &str, err: f32, tol: f32) {
    report.push(format!("{what}: {err:.2e}"));
    assert!(err <= tol, "{what}: max |Δ| {err:e} > {tol:e}");
}

fn with_template(offsets: &Tensor, template: &[f32]) -> Tensor {
    let mut out = offsets.clone();
    for row in out.data_mut().chunks_exact_mut(template.len()) {
        for (o, t) in row.iter_mut().zip(template) {
            *o += t;
        }
    }
    out
}

fn audio_checks(
    report: &mut Vec<String>,
    tag: &str,
    clip_dir: &Path,
    audio: &facetalk::models::wav2vec2::AudioEncoding,
    memory: &Tensor,
) {
    for (name, got) in [
        ("cnn_features", &audio.cnn_features),
        ("feature_projection", &audio.feature_projection),
        ("last_hidden_state", &audio.last_hidden_state),
        ("audio_feature_map", memory),
    ] {
        let want = npy_f32(&clip_dir.join(format!("{name}.npy")));
        assert_eq!(got.shape(), want.shape(), "{tag} {name}");
        check(
            report,
            &format!("{tag} {name}"),
            max_err(got, &want, name),
            HIDDEN_TOL,
        );
    }
}

fn decoder_input_checks(report: &mut Vec<String>, tag: &str, style_dir: &Path, inputs: &Tensor) {
    let step0 = npy_f32(&style_dir.join("decoder_input_step0.npy"));
    let last = npy_f32(&style_dir.join("decoder_input_last_step.npy"));
    let err0 = max_err(
        &inputs.slice_rows(0, 1).unwrap(),
        &step0,
        "decoder_input_step0",
    );
    check(
        report,
        &format!("{tag} decoder_input_step0"),
        err0,
        HIDDEN_TOL,
    );
    let err = max_err(inputs, &last, "decoder_input_last_step");
    check(
        report,
        &format!("{tag} decoder_input_last_step"),
        err,
        HIDDEN_TOL,
    );
}

/// Every clip's WAV, read and normalised here, is bit-identical to the official input values.
#[test]
fn wav_input_matches_the_official_normalisation() {
    let clips = shared_fixtures().join("clips");
    for clip in CLIPS {
        let samples = load_audio_16k(&clips.join(format!("{clip}.wav")))
            .unwrap()
            .samples;
        let want = npy_f32(&clips.join(format!("{clip}.input_values.npy")));
        assert_eq!(normalize(&samples), want.data(), "{clip}");
    }
}

fn faceformer_parity(name: &str) {
    let fixtures = shared_fixtures();
    let model = PeerModel::load(model_dir(name)).unwrap();
    let PeerNet::FaceFormer(net) = model.net() else {
        panic!("{name} is not a FaceFormer")
    };
    let mut report = Vec::new();
    for clip in CLIPS {
        let input = npy_f32(&fixtures.join(format!("clips/{clip}.input_values.npy")));
        let clip_dir = fixtures.join(name).join(clip);
        for style in STYLES {
            let tag = format!("{name}/{clip}/style{style}");
            let started = Instant::now();
            let trace = net
                .forward(input.data(), &StyleSelection::Subject(style))
                .unwrap();
            report.push(format!("{tag} forward: {:.2?}", started.elapsed()));
            if style == STYLES[0] {
                audio_checks(
                    &mut report,
                    &tag,
                    &clip_dir,
                    &trace.audio,
                    &trace.audio_feature_map,
                );
            }
            let style_dir = clip_dir.join(format!("style{style}"));
            decoder_input_checks(&mut report, &tag, &style_dir, &trace.decoder_inputs);
            let prediction = with_template(&trace.offsets, model.template());
            let want = npy_f32(&style_dir.join("prediction.npy"));
            check(
                &mut report,
                &format!("{tag} prediction"),
                max_err(&prediction, &want, "prediction"),
                VERTEX_TOL,
            );
        }
    }
    wav_prediction(&mut report, name, &model, CodeTalkerMode::Exact);
    println!("{}", report.join("\n"));
}

/// The whole path from the WAV file through [`PeerModel::predict`] gives the official prediction.
fn wav_prediction(report: &mut Vec<String>, name: &str, model: &PeerModel, mode: CodeTalkerMode) {
    let fixtures = shared_fixtures();
    let samples = load_audio_16k(&fixtures.join("clips/clip_1p5s.wav"))
        .unwrap()
        .samples;
    let motion = model
        .predict(&samples, StyleSelection::Subject(1), mode)
        .unwrap();
    let want = npy_f32(&fixtures.join(name).join("clip_1p5s/style1/prediction.npy"));
    assert_eq!(
        [motion.frame_count(), motion.vertex_count, 3],
        want.shape(),
        "{name} wav prediction shape"
    );
    assert_eq!(motion.fps, model.config().fps);
    let flat: Vec<f32> = motion.positions.iter().flatten().copied().collect();
    let got = Tensor::from_vec(want.shape().to_vec(), flat).unwrap();
    let err = max_err(&got, &want, "wav prediction");
    check(
        report,
        &format!("{name}/clip_1p5s.wav/style1 prediction"),
        err,
        VERTEX_TOL,
    );
}

fn codetalker_parity(name: &str) {
    let fixtures = shared_fixtures();
    let model = PeerModel::load(model_dir(name)).unwrap();
    let PeerNet::CodeTalker(net) = model.net() else {
        panic!("{name} is not a CodeTalker")
    };
    let mut report = Vec::new();
    for clip in CLIPS {
        let input = npy_f32(&fixtures.join(format!("clips/{clip}.input_values.npy")));
        let clip_dir = fixtures.join(name).join(clip);
        for style in STYLES {
            let tag = format!("{name}/{clip}/style{style}");
            let started = Instant::now();
            let trace = net
                .forward(
                    input.data(),
                    &StyleSelection::Subject(style),
                    CodeTalkerMode::Exact,
                )
                .unwrap();
            report.push(format!("{tag} forward (exact): {:.2?}", started.elapsed()));
            if style == STYLES[0] {
                audio_checks(
                    &mut report,
                    &tag,
                    &clip_dir,
                    &trace.audio,
                    &trace.audio_feature_map,
                );
            }
            let style_dir = clip_dir.join(format!("style{style}"));
            decoder_input_checks(&mut report, &tag, &style_dir, &trace.decoder_inputs);
            let want_codes = npy_i64(&style_dir.join("code_indices.npy"));
            let got_codes: Vec<i64> = trace.code_indices.iter().map(|&c| c as i64).collect();
            assert_eq!(got_codes, want_codes, "{tag} code indices");
            report.push(format!(
                "{tag} code_indices: identical ({})",
                got_codes.len()
            ));
            let feedback = style_dir.join("feedback_offsets.npy");
            if feedback.exists() {
                let err = max_err(&trace.feedback_offsets, &npy_f32(&feedback), "feedback");
                check(
                    &mut report,
                    &format!("{tag} feedback_offsets"),
                    err,
                    VERTEX_TOL,
                );
            }
            let prediction = with_template(&trace.offsets, model.template());
            let want = npy_f32(&style_dir.join("prediction.npy"));
            check(
                &mut report,
                &format!("{tag} prediction"),
                max_err(&prediction, &want, "prediction"),
                VERTEX_TOL,
            );
        }
    }
    stage1_roundtrip(&mut report, name, net.autoencoder(), model.template());
    wav_prediction(&mut report, name, &model, CodeTalkerMode::Exact);
    println!("{}", report.join("\n"));
}

/// The stage-1 VQ-VAE alone: `VQAutoEncoder.forward(motion, template)`.
fn stage1_roundtrip(
    report: &mut Vec<String>,
    name: &str,
    vq: &facetalk::models::codetalker::stage1::VqAutoEncoder,
    template: &[f32],
) {
    let dir = shared_fixtures().join(name).join("stage1_roundtrip");
    let motion = npy_f32(&dir.join("motion.npy"));
    let frames = motion.shape()[0];
    let mut offsets = motion.reshape([frames, template.len()]).unwrap();
    for row in offsets.data_mut().chunks_exact_mut(template.len()) {
        for (o, t) in row.iter_mut().zip(template) {
            *o -= t;
        }
    }
    let z = vq.encode(&offsets).unwrap();
    let want_z = npy_f32(&dir.join("encoder_output.npy"));
    check(
        report,
        &format!("{name} stage1 encoder_output"),
        max_err(&z, &want_z, "encoder_output"),
        HIDDEN_TOL,
    );
    let q = vq.quantize(&z).unwrap();
    let codes: Vec<i64> = q.indices.iter().map(|&c| c as i64).collect();
    assert_eq!(
        codes,
        npy_i64(&dir.join("code_indices.npy")),
        "{name} stage1 codes"
    );
    let recon = with_template(&vq.decode(&q.vectors).unwrap(), template);
    let want = npy_f32(&dir.join("reconstruction.npy"));
    check(
        report,
        &format!("{name} stage1 reconstruction"),
        max_err(&recon, &want, "reconstruction"),
        VERTEX_TOL,
    );
}

#[test]
fn faceformer_vocaset_matches_official() {
    faceformer_parity("faceformer_vocaset");
}

#[test]
fn faceformer_biwi_matches_official() {
    faceformer_parity("faceformer_biwi");
}

#[test]
fn codetalker_vocaset_matches_official() {
    codetalker_parity("codetalker_vocaset");
}

#[test]
fn codetalker_biwi_matches_official() {
    codetalker_parity("codetalker_biwi");
}

/// 40 s of speech (clip_3p0s repeated): 2000 CNN frames, so 1200 frames at 30 fps and 1000 at
/// 25 fps, past the official code's 600-frame limit.
fn long_input() -> Vec<f32> {
    let clip = load_audio_16k(&shared_fixtures().join("clips/clip_3p0s.wav"))
        .unwrap()
        .samples;
    let samples: Vec<f32> = clip.iter().cycle().take(2000 * 320 + 80).copied().collect();
    normalize(&samples)
}

fn assert_motion(motion: &facetalk::models::VertexMotion, frames: usize, what: &str) {
    assert_eq!(motion.frame_count(), frames, "{what}");
    assert!(
        motion.positions.iter().flatten().all(|v| v.is_finite()),
        "{what}: non-finite vertices"
    );
}

#[test]
fn faceformer_runs_past_600_frames() {
    let input = long_input();
    for (name, frames) in [("faceformer_vocaset", 1200), ("faceformer_biwi", 1000)] {
        let model = PeerModel::load(model_dir(name)).unwrap();
        let started = Instant::now();
        let motion = model
            .predict_input_values(&input, StyleSelection::Subject(2), CodeTalkerMode::Exact)
            .unwrap();
        println!("{name}: {frames} frames in {:.2?}", started.elapsed());
        assert_motion(&motion, frames, name);
    }
}

#[test]
fn codetalker_fast_runs_past_600_frames() {
    let input = long_input();
    for (name, frames) in [("codetalker_vocaset", 1200), ("codetalker_biwi", 1000)] {
        let model = PeerModel::load(model_dir(name)).unwrap();
        let started = Instant::now();
        let motion = model
            .predict_input_values(&input, StyleSelection::Subject(3), CodeTalkerMode::fast())
            .unwrap();
        println!("{name} fast: {frames} frames in {:.2?}", started.elapsed());
        assert_motion(&motion, frames, name);
    }
}

/// Exact CodeTalker re-decodes the whole prefix at every frame (quadratic in the length): about
/// 25 s for 1200 frames even at the fixture sizes, the slowest test of the suite.
#[test]
fn codetalker_exact_runs_past_600_frames() {
    let input = long_input();
    let model = PeerModel::load(model_dir("codetalker_vocaset")).unwrap();
    let motion = model
        .predict_input_values(&input, StyleSelection::Subject(0), CodeTalkerMode::Exact)
        .unwrap();
    assert_motion(&motion, 1200, "codetalker_vocaset exact");
}

/// Fast mode with a window covering the clip is the exact computation; a window below 2 frames is
/// refused; the default window's deviation from exact on the fixture clips is reported.
#[test]
fn codetalker_fast_mode_against_exact() {
    let fixtures = shared_fixtures();
    let input = npy_f32(&fixtures.join("clips/clip_3p0s.input_values.npy"));
    let mut report = Vec::new();
    for name in ["codetalker_vocaset", "codetalker_biwi"] {
        let model = PeerModel::load(model_dir(name)).unwrap();
        let PeerNet::CodeTalker(net) = model.net() else {
            panic!("{name} is not a CodeTalker")
        };
        let style = StyleSelection::Subject(0);
        let exact = net
            .forward(input.data(), &style, CodeTalkerMode::Exact)
            .unwrap();
        let whole = CodeTalkerMode::Fast { window: 1000 };
        let covering = net.forward(input.data(), &style, whole).unwrap();
        assert_eq!(covering.offsets, exact.offsets, "{name}: covering window");
        assert_eq!(covering.code_indices, exact.code_indices);
        assert!(
            net.forward(input.data(), &style, CodeTalkerMode::Fast { window: 1 })
                .is_err()
        );
        let fast = net
            .forward(input.data(), &style, CodeTalkerMode::fast())
            .unwrap();
        let same = fast
            .code_indices
            .iter()
            .zip(&exact.code_indices)
            .filter(|(a, b)| a == b)
            .count();
        let mean = |t: &Tensor| t.data().iter().map(|v| v.abs()).sum::<f32>() / t.len() as f32;
        let diff = {
            let mut d = fast.offsets.clone();
            d.scale(-1.0);
            d.add_assign(&exact.offsets).unwrap();
            d
        };
        report.push(format!(
            "{name} fast (window {}): max |Δ| {:.2e}, mean |Δ| {:.2e} (mean |offset| {:.2e}), \
             codes equal {:.1}%",
            CodeTalkerMode::DEFAULT_WINDOW,
            fast.offsets.max_abs_diff(&exact.offsets).unwrap(),
            mean(&diff),
            mean(&exact.offsets),
            100.0 * same as f64 / exact.code_indices.len() as f64
        ));
    }
    println!("{}", report.join("\n"));
}

/// Loading fails with an error that names what is wrong: a size that does not fit a tensor, a
/// missing file, a foreign format.
#[test]
fn load_errors_name_the_problem() {
    let src = model_dir("faceformer_biwi");
    let dir = tempfile::tempdir().unwrap();
    for name in ["model.safetensors", "template.safetensors"] {
        std::fs::copy(src.join(name), dir.path().join(name)).unwrap();
    }
    let config: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(src.join("config.json")).unwrap()).unwrap();
    let write = |value: &serde_json::Value| {
        std::fs::write(dir.path().join("config.json"), value.to_string()).unwrap();
    };
    let mut wrong = config.clone();
    wrong["faceformer"]["feature_dim"] = 48.into();
    write(&wrong);
    let err = PeerModel::load(dir.path()).unwrap_err().to_string();
    assert!(
        err.contains("audio_feature_map.weight") && err.contains("[48, 64]"),
        "{err}"
    );

    let mut foreign = config.clone();
    foreign["format"] = "something-else".into();
    write(&foreign);
    let err = PeerModel::load(dir.path()).unwrap_err().to_string();
    assert!(err.contains("something-else"), "{err}");

    write(&config);
    PeerModel::load(dir.path()).unwrap();
    std::fs::remove_file(dir.path().join("template.safetensors")).unwrap();
    let err = PeerModel::load(dir.path()).unwrap_err().to_string();
    assert!(err.contains("template.safetensors"), "{err}");

    let style = StyleSelection::Subject(9);
    let model = PeerModel::load(src).unwrap();
    let err = model
        .predict(&[0.0; 16_000], style, CodeTalkerMode::Exact)
        .unwrap_err();
    assert!(err.to_string().contains("subject 9"), "{err}");
    let err = model.predict(
        &[0.0; 300],
        StyleSelection::Subject(0),
        CodeTalkerMode::Exact,
    );
    assert!(err.unwrap_err().to_string().contains("too few"));
}
