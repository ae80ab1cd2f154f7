//! The shipped default model (`assets/model`, compiled in by `facetalk::assets`): it loads
//! from the binary, says what it is, matches PyTorch on the shipped sample
//! (`tests/fixtures/model/default_model`, written by `make_parity_fixtures.py`), and moves the
//! default head's lips the way speech does on that sample and on a real recording.

use std::path::Path;

use facetalk::assets::{default_head, default_head_regions, default_model};
use facetalk::audio::load_audio_16k;
use facetalk::models::two_stage::Animation;
use facetalk::models::two_stage::config::{FrontEnd, MotionSpace, MouthClose, Normalization};
use facetalk::parse_phone_tsv;
use facetalk_core::arkit::ARKIT_NAMES;
use facetalk_core::{Motion, Tensor, Weights};
use serde_json::Value;

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

fn rows(rows: &[Vec<f32>]) -> Tensor {
    let cols = rows.first().map_or(0, Vec::len);
    Tensor::from_vec([rows.len(), cols], rows.concat()).unwrap()
}

#[test]
fn describes_itself() {
    let model = default_model().unwrap();
    let c = model.config();
    assert_eq!(c.system, "two_stage");
    assert_eq!(c.fps, 30);
    assert_eq!(c.motion_space, MotionSpace::Arkit52);
    assert_eq!(c.mouth_close, Some(MouthClose::SealFraction));
    let names = c.blendshape_names.as_ref().unwrap();
    assert_eq!(
        names.iter().map(String::as_str).collect::<Vec<_>>(),
        ARKIT_NAMES
    );
    assert!(c.styles.iter().any(|s| s == "neutral"), "{:?}", c.styles);
    let FrontEnd::Whisper(fe) = &c.frontend else {
        panic!("the default model hears speech through the Whisper front end");
    };
    assert_eq!(
        fe.normalization,
        Normalization::Causal,
        "streaming must equal offline"
    );
    // A bounded band, and the total look-ahead within the 200 ms budget of the model card.
    assert_eq!(fe.whisper.lookahead_frames, Some(1));
    assert_eq!(fe.whisper.left_context, Some(100));
    let total = model.stream(0).unwrap().lookahead_ms();
    assert!(total <= 200.0, "look-ahead {total} ms");
}

#[test]
fn matches_pytorch_on_the_sample() {
    let dir = root().join("tests/fixtures/model/default_model");
    let meta: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("io.json")).unwrap()).unwrap();
    let io = Weights::open(dir.join("io.safetensors")).unwrap();
    let model = default_model().unwrap();
    let audio = io.get_any_shape("audio").unwrap().into_vec();
    let style = meta["style"].as_u64().unwrap() as usize;
    let trace = model.trace(&audio, style).unwrap();
    let tol = |key: &str| meta["tolerance"][key].as_f64().unwrap() as f32;
    let check = |name: &str, ours: &Tensor, tol: f32| {
        let err = ours.max_abs_diff(&io.get_any_shape(name).unwrap()).unwrap();
        println!("{name:<16} max abs err {err:.3e} (tol {tol:.0e})");
        assert!(err <= tol, "{name}: max abs error {err} > {tol}");
    };
    check(
        "features",
        trace.features.as_ref().unwrap(),
        tol("features"),
    );
    check("encoder_output", &trace.encoder_output, tol("activations"));
    check("audio_features", &trace.audio_features, tol("activations"));
    check(
        "code_features",
        &rows(&trace.decode.code_features),
        tol("activations"),
    );
    let codes: Vec<Vec<usize>> = serde_json::from_value(meta["code_indices"].clone()).unwrap();
    assert_eq!(trace.codes, codes, "code indices differ from PyTorch");
    check("motion", &rows(&trace.motion), tol("motion"));
    if io.names().iter().any(|n| n == "detectors") {
        let detections: Vec<Vec<f32>> = trace.detections.iter().map(|p| p.to_vec()).collect();
        check("detectors", &rows(&detections), tol("activations"));
    }
    // What `animate` returns: data units, floored by the detectors, the seal fraction decoded.
    let Animation::Blendshapes(output) = model.animate(&audio, style).unwrap() else {
        panic!("an ARKit model");
    };
    check("output", &rows(&output.frames), tol("motion"));
}

/// Vertical opening between the midline vertices of the lip edges, in millimetres.
fn lip_gaps_mm(weights: &[Vec<f32>]) -> Vec<f32> {
    let rig = default_head().unwrap();
    let regions = default_head_regions().unwrap();
    weights
        .iter()
        .map(|w| {
            let p = rig.pose(w).unwrap();
            let midline = |set: &[u32]| {
                set.iter()
                    .map(|&i| p[i as usize])
                    .min_by(|a, b| a[0].abs().total_cmp(&b[0].abs()))
                    .unwrap()
            };
            1000.0 * (midline(&regions.lip_upper)[1] - midline(&regions.lip_lower)[1])
        })
        .collect()
}

/// The default model's ARKit motion of a speech file in the `neutral` style (the CLI's default),
/// with the number of 16 kHz samples it was made from.
fn animate_neutral(path: &Path) -> (Motion, usize) {
    let model = default_model().unwrap();
    let neutral = model
        .config()
        .styles
        .iter()
        .position(|s| s == "neutral")
        .unwrap();
    let audio = load_audio_16k(path).unwrap();
    let Animation::Blendshapes(motion) = model.animate(&audio.samples, neutral).unwrap() else {
        panic!("an ARKit model");
    };
    (motion, audio.samples.len())
}

#[test]
fn speaks_the_sample_sentence() {
    let (motion, samples) = animate_neutral(&root().join("assets/samples/hello.wav"));
    assert_eq!(motion.frames.len(), samples * 30 / 16000);
    let column = |name: &str| motion.names.iter().position(|n| n == name).unwrap();
    let (jaw, close) = (column("jawOpen"), column("mouthClose"));
    for f in &motion.frames {
        assert!(f.iter().all(|v| v.is_finite()));
        assert!(f[close] >= 0.0 && f[close] <= f[jaw].clamp(0.0, 1.0) + 1e-6);
    }
    let gaps = lip_gaps_mm(&motion.frames);
    let phones = parse_phone_tsv(include_str!("../../../assets/samples/hello.tsv")).unwrap();
    let span = |start: f64, end: f64| {
        let a = ((start * 30.0).floor() as usize).saturating_sub(1);
        let b = ((end * 30.0).ceil() as usize + 1).min(gaps.len());
        &gaps[a..b]
    };
    let (mut bilabials, mut closed, mut open_vowels, mut opened) = (0, 0, 0, 0);
    let mut bilabial_gaps = Vec::new();
    for p in &phones {
        let label = p.phone.to_string();
        let window = span(p.start_secs, p.end_secs);
        let min = window.iter().copied().fold(f32::INFINITY, f32::min);
        let max = window.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        if ["P", "B", "M"].contains(&label.as_str()) {
            bilabials += 1;
            closed += usize::from(min <= 1.0);
            bilabial_gaps.push(format!("{label} {min:.2}"));
        } else if ["AA", "AE", "AO", "AY", "AW"].contains(&label.as_str()) {
            open_vowels += 1;
            opened += usize::from(max >= 4.0);
        }
    }
    println!(
        "bilabials closed {closed}/{bilabials} (smallest gap, mm: {}), open vowels opened \
         {opened}/{open_vowels}",
        bilabial_gaps.join(", ")
    );
    // Measured when the model shipped (2026-12-24, thirteenth session, with its frame
    // detectors): all 9 bilabials seal (≤ 1 mm at the midline; the least sealed, a B, at
    // 0.25 mm), all 7 open vowels open ≥ 4 mm. A retrained model must not do worse.
    assert!(
        closed >= 9,
        "lips closed at only {closed} of {bilabials} bilabials"
    );
    assert!(
        opened == open_vowels,
        "mouth opened at only {opened} of {open_vowels} open vowels"
    );
}

/// A real recording (`tests/fixtures/real_speech`, a person saying "go forward ten meters",
/// never trained on): the lips seal on its /m/, open on its open vowel and rest in its pauses.
#[test]
fn seals_on_a_real_recording() {
    let dir = root().join("tests/fixtures/real_speech");
    let (motion, _) = animate_neutral(&dir.join("pocketsphinx_goforward.wav"));
    let gaps = lip_gaps_mm(&motion.frames);
    let jaw = motion.names.iter().position(|n| n == "jawOpen").unwrap();
    let tsv = std::fs::read_to_string(dir.join("pocketsphinx_goforward.tsv")).unwrap();
    let phones = parse_phone_tsv(&tsv).unwrap();
    let frames = |start: f64, end: f64| {
        let a = ((start * 30.0).floor() as usize).saturating_sub(1);
        let b = ((end * 30.0).ceil() as usize + 1).min(gaps.len());
        a..b
    };
    let (mut checked_m, mut checked_ao, mut pause_frames) = (false, false, 0);
    for p in &phones {
        let label = p.phone.to_string();
        let window = &gaps[frames(p.start_secs, p.end_secs)];
        let min = window.iter().copied().fold(f32::INFINITY, f32::min);
        let max = window.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        match label.as_str() {
            "M" => {
                assert!(
                    min <= 1.0,
                    "the lips stay {min:.2} mm apart on the /m/ of 'meters'"
                );
                checked_m = true;
            }
            "AO" => {
                assert!(
                    max >= 6.0,
                    "the mouth opens only {max:.2} mm on the /ao/ of 'forward'"
                );
                checked_ao = true;
            }
            _ if p.phone.is_silence() && p.end_secs - p.start_secs >= 0.15 => {
                // as validate_real: the pause less its first 100 ms, gap ≤ 2 mm, jawOpen ≤ 0.1
                let a = ((p.start_secs + 0.1) * 30.0).ceil() as usize;
                let b = ((p.end_secs * 30.0).ceil() as usize).min(gaps.len());
                for (f, (gap, weights)) in
                    gaps.iter().zip(&motion.frames).enumerate().take(b).skip(a)
                {
                    assert!(
                        *gap <= 2.0 && weights[jaw] <= 0.1,
                        "frame {f} of a pause: gap {gap:.2} mm, jawOpen {:.3}",
                        weights[jaw]
                    );
                    pause_frames += 1;
                }
            }
            _ => {}
        }
    }
    assert!(
        checked_m && checked_ao && pause_frames > 20,
        "{pause_frames} pause frames"
    );
}

#[test]
fn streams_exactly_what_it_animates_offline() {
    let model = default_model().unwrap();
    let audio = load_audio_16k(&root().join("assets/samples/hello.wav")).unwrap();
    let Animation::Blendshapes(offline) = model.animate(&audio.samples, 2).unwrap() else {
        panic!("an ARKit model");
    };
    let mut stream = model.stream(2).unwrap();
    let mut frames = Vec::new();
    for chunk in audio.samples.chunks(1234) {
        frames.extend(stream.push(chunk).unwrap());
    }
    frames.extend(stream.finish().unwrap());
    assert_eq!(
        frames, offline.frames,
        "streamed frames differ from offline"
    );
}
