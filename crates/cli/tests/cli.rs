//! The `facetalk` binary: every export format from phone timings, a user's avatar, and bad input
//! that must end in a clear error, a non-zero exit code and no output file.

mod common;
use common::{facetalk, repo};

use std::path::{Path, PathBuf};
use std::process::Output;

use facetalk_core::gltf_export::animation_glb;
use facetalk_core::import::load_gltf_rig;
use facetalk_core::{Material, Mesh, MorphRig, MorphTarget, Motion};

#[path = "../../../tests/support/khronos.rs"]
mod khronos;
use khronos::khronos_validate;

fn sample_phones() -> String {
    repo("assets/samples/hello.tsv").display().to_string()
}

fn animate_to(out: &Path, extra: &[&str]) -> Output {
    let phones = sample_phones();
    let out = out.display().to_string();
    let mut args = vec!["animate", "--phones", phones.as_str(), "-o", out.as_str()];
    args.extend_from_slice(extra);
    facetalk(&args)
}

fn assert_ok(output: &Output) {
    assert!(
        output.status.success(),
        "facetalk failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
}

#[test]
fn glb_of_the_default_head_is_valid_and_animated() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("talk.glb");
    let wav = repo("assets/samples/hello.wav").display().to_string();
    assert_ok(&animate_to(&out, &[&wav, "--style", "expressive"]));
    let (errors, warnings, messages) = khronos_validate(&out);
    assert_eq!((errors, warnings), (0, 0), "{messages:#?}");
    let doc = gltf::Gltf::open(&out).unwrap();
    assert_eq!(doc.animations().count(), 1);
    assert_eq!(load_gltf_rig(&out).unwrap().targets.len(), 52);
}

#[test]
fn json_csv_npy_and_obj_exports() {
    let dir = tempfile::tempdir().unwrap();

    let json = dir.path().join("talk.json");
    assert_ok(&animate_to(&json, &["--fps", "60"]));
    let value: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let motion: Motion = serde_json::from_value(value.clone()).unwrap();
    motion.validate().unwrap();
    assert_eq!(motion.fps, 60.0);
    assert_eq!(motion.names.len(), 52);
    assert!(value["audio"].is_null());
    let frames = motion.frames.len();

    let csv = dir.path().join("talk.csv");
    assert_ok(&animate_to(&csv, &["--fps", "60"]));
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert!(
        lines
            .next()
            .unwrap()
            .starts_with("Timecode,BlendShapeCount,EyeBlinkLeft,")
    );
    assert_eq!(lines.count(), frames);

    let npy = dir.path().join("weights.npy");
    assert_ok(&animate_to(&npy, &["--fps", "60"]));
    let file = npyz::NpyFile::new(std::fs::File::open(&npy).unwrap()).unwrap();
    assert_eq!(file.shape(), &[frames as u64, 52]);

    let vertices = dir.path().join("vertices.npy");
    assert_ok(&animate_to(&vertices, &["--vertices"]));
    let file = npyz::NpyFile::new(std::fs::File::open(&vertices).unwrap()).unwrap();
    let shape = file.shape().to_vec();
    assert_eq!((shape[1], shape[2]), (5067, 3));

    let objs = dir.path().join("frames/");
    assert_ok(&animate_to(&objs, &[]));
    let count = std::fs::read_dir(&objs).unwrap().count();
    assert_eq!(count as u64, shape[0]);
    let first = std::fs::read_to_string(objs.join("frame_000000.obj")).unwrap();
    assert_eq!(first.lines().filter(|l| l.starts_with("v ")).count(), 5067);
}

/// A one-triangle mesh.
fn triangle() -> Mesh {
    Mesh::from_triangles(
        vec![[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0]],
        vec![0, 1, 2],
        Material::new("skin", [0.8, 0.6, 0.5, 1.0], 0.5),
    )
    .unwrap()
}

/// A tiny avatar whose targets use other spellings, plus one that is not ARKit.
fn write_avatar(path: &Path) {
    let mesh = triangle();
    let target = |name: &str, v: u32| MorphTarget {
        name: name.into(),
        indices: vec![v],
        deltas: vec![[0.0, -0.01, 0.0]],
    };
    let rig = MorphRig::new(
        mesh,
        vec![
            target("JawOpen", 0),
            target("EyeBlink_L", 1),
            target("viseme_aa", 2),
        ],
    )
    .unwrap();
    std::fs::write(path, animation_glb(&rig, None).unwrap()).unwrap();
}

#[test]
fn drives_a_users_avatar_by_target_name() {
    let dir = tempfile::tempdir().unwrap();
    let avatar = dir.path().join("avatar.glb");
    write_avatar(&avatar);
    let out = dir.path().join("avatar_talking.glb");
    let output = animate_to(&out, &["--face", avatar.to_str().unwrap()]);
    assert_ok(&output);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("2 of 3 morph targets driven"), "{stderr}");
    assert!(stderr.contains("viseme_aa"), "{stderr}");
    let (errors, _, messages) = khronos_validate(&out);
    assert_eq!(errors, 0, "{messages:#?}");
    let doc = gltf::Gltf::open(&out).unwrap();
    let animation = doc.animations().next().expect("an animation");
    let output_count = animation.samplers().next().unwrap().output().count();
    let input_count = animation.samplers().next().unwrap().input().count();
    assert_eq!(output_count, input_count * 3);
    // The avatar's own content is still there.
    let rig = load_gltf_rig(&out).unwrap();
    assert_eq!(
        rig.target_names(),
        vec!["JawOpen", "EyeBlink_L", "viseme_aa"]
    );
}

#[test]
fn bad_input_fails_cleanly_without_output() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, bytes: &[u8]| {
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        path.display().to_string()
    };
    let good = sample_phones();
    let good_wav = repo("assets/samples/hello.wav").display().to_string();
    let bad_tsv = write("bad.tsv", b"0.0\t0.1\tAA\n0.1\tzero\tB\n");
    let unknown_phone = write("unknown.tsv", b"0.0\t0.1\tXQ\n");
    let not_glb = write("not_avatar.glb", b"hello");
    let no_targets = {
        let path = dir.path().join("static.glb");
        let rig = MorphRig::new(triangle(), vec![]).unwrap();
        std::fs::write(&path, animation_glb(&rig, None).unwrap()).unwrap();
        path.display().to_string()
    };
    let other_targets = {
        let path = dir.path().join("other_targets.glb");
        let target = |name: &str| MorphTarget {
            name: name.into(),
            indices: vec![0],
            deltas: vec![[0.0, 0.01, 0.0]],
        };
        let rig = MorphRig::new(triangle(), vec![target("bigGrin"), target("angry")]).unwrap();
        std::fs::write(&path, animation_glb(&rig, None).unwrap()).unwrap();
        path.display().to_string()
    };
    let not_audio = write("noise.wav", b"RIFF....WAVEjunk");
    let a_file = write("a_file", b"");
    let not_json_model = {
        let dir = dir.path().join("not_json_model");
        std::fs::create_dir(&dir).unwrap();
        std::fs::write(dir.join("model.json"), b"{\"format\": ").unwrap();
        dir.display().to_string()
    };
    let one_sample = {
        let mut wav = b"RIFF".to_vec();
        wav.extend_from_slice(&38u32.to_le_bytes());
        wav.extend_from_slice(b"WAVEfmt ");
        wav.extend_from_slice(&16u32.to_le_bytes());
        wav.extend_from_slice(&1u16.to_le_bytes()); // PCM
        wav.extend_from_slice(&1u16.to_le_bytes()); // mono
        wav.extend_from_slice(&16_000u32.to_le_bytes());
        wav.extend_from_slice(&32_000u32.to_le_bytes());
        wav.extend_from_slice(&2u16.to_le_bytes());
        wav.extend_from_slice(&16u16.to_le_bytes());
        wav.extend_from_slice(b"data");
        wav.extend_from_slice(&2u32.to_le_bytes());
        wav.extend_from_slice(&1000i16.to_le_bytes());
        write("one_sample.wav", &wav)
    };
    let tiny_model = repo("tests/fixtures/model/tiny_two_stage");
    let corrupt_model = {
        let dir = dir.path().join("corrupt_model");
        std::fs::create_dir(&dir).unwrap();
        std::fs::copy(tiny_model.join("model.json"), dir.join("model.json")).unwrap();
        let weights = std::fs::read(tiny_model.join("model.safetensors")).unwrap();
        std::fs::write(dir.join("model.safetensors"), &weights[..weights.len() / 3]).unwrap();
        dir.display().to_string()
    };
    let tiny_model = tiny_model.display().to_string();
    let out_json = dir.path().join("out.json").display().to_string();
    let a_file_out = format!("{a_file}/out.glb");
    let out = dir.path().join("out.glb");
    let out_s = out.display().to_string();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["animate", "--phones", "missing.tsv", "-o", &out_s],
            "missing.tsv",
        ),
        (
            vec!["animate", "--phones", &bad_tsv, "-o", &out_s],
            "line 2",
        ),
        (
            vec!["animate", "--phones", &unknown_phone, "-o", &out_s],
            "XQ",
        ),
        (
            vec!["animate", "--phones", &good, "-o", "out.xyz"],
            "unknown output format",
        ),
        (
            vec![
                "animate",
                "--phones",
                &good,
                "-o",
                &out_s,
                "--style",
                "nonexistent",
            ],
            "unknown style",
        ),
        (
            vec!["animate", "--phones", &good, "-o", &out_s, "--fps", "0"],
            "fps",
        ),
        (
            vec![
                "animate", "--phones", &good, "-o", &out_s, "--face", &not_glb,
            ],
            "not_avatar.glb",
        ),
        (
            vec![
                "animate",
                "--phones",
                &good,
                "-o",
                &out_s,
                "--face",
                &no_targets,
            ],
            "has no morph targets",
        ),
        (
            vec![
                "animate",
                "--phones",
                &good,
                "-o",
                &out_s,
                "--face",
                &other_targets,
            ],
            "no morph target of the avatar matches an ARKit blendshape name",
        ),
        (
            vec!["animate", &not_audio, "--phones", &good, "-o", &out_s],
            "noise.wav",
        ),
        (
            vec!["animate", &not_audio, "-o", &out_s],
            "noise.wav: not a supported audio file",
        ),
        (vec!["animate", "-o", &out_s], "give the SPEECH"),
        (
            vec![
                "animate",
                &one_sample,
                "--model",
                &tiny_model,
                "-o",
                &out_json,
            ],
            "too few for one motion frame",
        ),
        (
            vec![
                "animate",
                &good_wav,
                "--model",
                &corrupt_model,
                "-o",
                &out_json,
            ],
            "not a valid safetensors file",
        ),
        (
            vec!["animate", "--model", "no_such_model", "-o", "out.npy"],
            "SPEECH",
        ),
        (
            vec![
                "animate",
                "--phones",
                &good,
                "-o",
                "/nonexistent-dir/out.glb",
            ],
            "out.glb",
        ),
        (
            vec!["animate", "--phones", &good, "-o", &out_s, "--vertices"],
            "--vertices",
        ),
        (
            vec![
                "animate",
                &good_wav,
                "--model",
                &not_json_model,
                "-o",
                &out_json,
            ],
            "model.json: invalid model config",
        ),
        (
            vec!["animate", "--phones", &good, "-o", &a_file_out],
            "is not a directory",
        ),
        (
            vec![
                "animate",
                "--phones",
                &good,
                "-o",
                &out_s,
                "--intensity",
                "5",
            ],
            "intensity must be greater than 0 and at most 3",
        ),
    ];
    // A directory no one may write in, even root (Linux: /proc).
    #[cfg(target_os = "linux")]
    let cases = {
        let mut cases = cases;
        cases.push((
            vec!["animate", "--phones", &good, "-o", "/proc/out.glb"],
            "/proc/out.glb: cannot write",
        ));
        cases
    };
    for (args, expected) in cases {
        let output = facetalk(&args);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(!output.status.success(), "{args:?} succeeded");
        assert!(
            stderr.to_lowercase().contains(&expected.to_lowercase()),
            "{args:?}: expected `{expected}` in: {stderr}"
        );
        assert!(!stderr.contains("panicked"), "{args:?} panicked: {stderr}");
        assert!(!out.exists(), "{args:?} left {out:?}");
        assert!(!Path::new(&out_json).exists(), "{args:?} left {out_json}");
    }
    // The parse error is told once (not again as the error's source).
    let output = facetalk(&[
        "animate",
        &good_wav,
        "--model",
        &not_json_model,
        "-o",
        &out_json,
    ]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(stderr.matches("EOF while parsing").count(), 1, "{stderr}");
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with(".facetalk"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}

#[test]
fn info_and_version() {
    let output = facetalk(&["info"]);
    assert_ok(&output);
    let text = String::from_utf8_lossy(&output.stdout);
    assert!(text.contains("blendshapes (52)") && text.contains("jawOpen"));
    let version = facetalk(&["--version"]);
    assert!(String::from_utf8_lossy(&version.stdout).contains(env!("CARGO_PKG_VERSION")));
}

fn shared_peers() -> PathBuf {
    std::env::var_os("FACETALK_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo("../shared"))
        .join("fixtures/peers")
}

/// `facetalk animate SPEECH --model DIR` reproduces the official FaceFormer `predict`.
#[test]
fn converted_model_from_the_command_line_matches_the_official_prediction() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("motion.npy");
    let clip = shared_peers().join("clips/clip_1p5s.wav");
    let model = repo("tests/fixtures/peers/faceformer_vocaset");
    let args = [
        "animate",
        clip.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
        "--style",
        "1",
        "-o",
        out.to_str().unwrap(),
    ];
    assert_ok(&facetalk(&args));
    let read = |path: &Path| -> (Vec<u64>, Vec<f32>) {
        let file = npyz::NpyFile::new(std::fs::File::open(path).unwrap()).unwrap();
        let shape = file.shape().to_vec();
        (shape, file.into_vec().unwrap())
    };
    let (shape, got) = read(&out);
    let (want_shape, want) =
        read(&shared_peers().join("faceformer_vocaset/clip_1p5s/style1/prediction.npy"));
    assert_eq!(shape, want_shape);
    let worst = got
        .iter()
        .zip(&want)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(worst <= 1e-5, "max |cli - official| = {worst}");

    let info = facetalk(&["info", "--model", model.to_str().unwrap()]);
    assert_ok(&info);
    assert!(String::from_utf8_lossy(&info.stdout).contains("FaceTalk_170904_00128_TA"));
}

/// A copy of the converted FaceFormer fixture whose template file also holds `faces` (a strip of
/// triangles over its vertices), as `convert_peer.py --topology` writes it.
fn peer_model_with_faces(dir: &Path) -> PathBuf {
    use safetensors::tensor::{Dtype, SafeTensors, TensorView};
    let src = repo("tests/fixtures/peers/faceformer_vocaset");
    let dst = dir.join("faceformer_with_faces");
    std::fs::create_dir(&dst).unwrap();
    for name in ["config.json", "model.safetensors"] {
        std::fs::copy(src.join(name), dst.join(name)).unwrap();
    }
    let bytes = std::fs::read(src.join("template.safetensors")).unwrap();
    let file = SafeTensors::deserialize(&bytes).unwrap();
    let template = file.tensor("template").unwrap();
    let v = template.shape()[0] as i32;
    let faces: Vec<u8> = (0..v - 2)
        .flat_map(|i| [i, i + 1, i + 2])
        .flat_map(|i| i.to_le_bytes())
        .collect();
    let views = vec![
        ("template".to_string(), template),
        (
            "faces".to_string(),
            TensorView::new(Dtype::I32, vec![(v - 2) as usize, 3], &faces).unwrap(),
        ),
    ];
    safetensors::serialize_to_file(views, None, &dst.join("template.safetensors")).unwrap();
    dst
}

/// A converted model with its template's triangles writes a GLB (a morph target per frame, the
/// speech beside it) whose frames are the `.npy` positions, and OBJ frames with faces; without
/// triangles a GLB is refused, naming the way out, and nothing is written.
#[test]
fn converted_model_writes_glb_and_obj_frames_with_its_topology() {
    let dir = tempfile::tempdir().unwrap();
    let model = peer_model_with_faces(dir.path());
    let clip = shared_peers().join("clips/clip_1p5s.wav");
    let run = |model: &Path, out: &Path| {
        facetalk(&[
            "animate",
            clip.to_str().unwrap(),
            "--model",
            model.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ])
    };
    let (glb, npy, frames) = (
        dir.path().join("talk.glb"),
        dir.path().join("talk.npy"),
        dir.path().join("frames"),
    );
    // A directory output is named with a trailing slash.
    let frames_dir = PathBuf::from(format!("{}/", frames.display()));
    for out in [&glb, &npy, &frames_dir] {
        assert_ok(&run(&model, out));
    }
    assert!(
        dir.path().join("talk.wav").is_file(),
        "the speech beside the GLB"
    );
    assert_eq!(khronos_validate(&glb).0, 0);

    let npy_file = npyz::NpyFile::new(std::fs::File::open(&npy).unwrap()).unwrap();
    let shape = npy_file.shape().to_vec();
    let positions: Vec<f32> = npy_file.into_vec().unwrap();
    let (t, v) = (shape[0] as usize, shape[1] as usize);
    let gltf = gltf::Gltf::open(&glb).unwrap();
    let blob = gltf.blob.as_deref().unwrap();
    let primitive = gltf.meshes().next().unwrap().primitives().next().unwrap();
    assert_eq!(primitive.morph_targets().count(), t);
    let base: Vec<[f32; 3]> = primitive
        .reader(|_| Some(blob))
        .read_positions()
        .unwrap()
        .collect();
    assert_eq!(base.len(), v);
    // The last frame's target plus the template is the last frame of the .npy.
    let last = primitive.morph_targets().last().unwrap();
    let deltas: Vec<[f32; 3]> =
        gltf::accessor::Iter::new(last.positions().unwrap(), |_| Some(blob))
            .unwrap()
            .collect();
    for (i, (b, d)) in base.iter().zip(&deltas).enumerate() {
        for c in 0..3 {
            let want = positions[((t - 1) * v + i) * 3 + c];
            assert!((b[c] + d[c] - want).abs() < 1e-5, "vertex {i}");
        }
    }
    let obj = std::fs::read_to_string(frames.join("frame_000000.obj")).unwrap();
    assert_eq!(obj.lines().filter(|l| l.starts_with("f ")).count(), v - 2);

    // The committed fixture has no faces: a GLB is refused and not written.
    let bare = dir.path().join("bare.glb");
    let refused = run(&repo("tests/fixtures/peers/faceformer_vocaset"), &bare);
    assert!(!refused.status.success());
    let text = String::from_utf8_lossy(&refused.stderr);
    assert!(
        text.contains("bare.glb") && text.contains("--topology"),
        "{text}"
    );
    assert!(!bare.exists() && !dir.path().join("bare.wav").exists());
}

/// `facetalk animate SPEECH --model DIR` with a model exported by facetalk's training: ARKit motion
/// that every blendshape output takes, equal to the library's.
#[test]
fn own_model_from_the_command_line() {
    use facetalk::models::two_stage::{Animation, TwoStageModel};
    let dir = tempfile::tempdir().unwrap();
    let model = repo("tests/fixtures/model/tiny_two_stage");
    let wav = repo("assets/samples/hello.wav");
    let json = dir.path().join("own.json");
    let glb = dir.path().join("own.glb");
    for out in [&json, &glb] {
        let args = [
            "animate",
            wav.to_str().unwrap(),
            "--model",
            model.to_str().unwrap(),
            "--style",
            "2",
            "-o",
            out.to_str().unwrap(),
        ];
        assert_ok(&facetalk(&args));
    }
    let motion: Motion = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let samples = facetalk::audio::load_audio_16k(&wav).unwrap().samples;
    let Animation::Blendshapes(want) = TwoStageModel::load(&model)
        .unwrap()
        .animate(&samples, 2)
        .unwrap()
    else {
        panic!("the tiny two-stage fixture is an ARKit model");
    };
    assert_eq!(motion.names, want.names);
    assert_eq!(motion.frames.len(), want.frames.len());
    for (a, b) in motion
        .frames
        .iter()
        .flatten()
        .zip(want.frames.iter().flatten())
    {
        assert!((a - b).abs() <= 1e-6);
    }
    assert_eq!(khronos_validate(&glb).0, 0);
    let bad_style = facetalk(&[
        "animate",
        wav.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
        "--style",
        "7",
        "-o",
        json.to_str().unwrap(),
    ]);
    assert!(!bad_style.status.success());
    assert!(
        String::from_utf8_lossy(&bad_style.stderr)
            .contains("--style: style `7`: the model's styles are style0, style1, style2")
    );
}

/// Writes 16-bit PCM `samples` (interleaved over `channels`) as a WAV file.
fn write_wav(path: &Path, rate: u32, channels: u16, samples: &[i16]) {
    let spec = hound::WavSpec {
        channels,
        sample_rate: rate,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let mut writer = hound::WavWriter::create(path, spec).unwrap();
    for &s in samples {
        writer.write_sample(s).unwrap();
    }
    writer.finalize().unwrap();
}

fn read_wav(path: &Path) -> (hound::WavSpec, Vec<i16>) {
    let mut reader = hound::WavReader::open(path).unwrap();
    let spec = reader.spec();
    (spec, reader.samples::<i16>().map(Result::unwrap).collect())
}

fn motion_of(path: &Path) -> Motion {
    Motion::from_json(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn tiny_model() -> String {
    repo("tests/fixtures/model/tiny_two_stage")
        .display()
        .to_string()
}

#[test]
fn glb_has_the_speech_beside_it_as_16_bit_16k_mono_wav() {
    let dir = tempfile::tempdir().unwrap();
    let wav = repo("assets/samples/hello.wav");
    let out = dir.path().join("talk.glb");
    assert_ok(&animate_to(&out, &[wav.to_str().unwrap()]));
    let (spec, samples) = read_wav(&dir.path().join("talk.wav"));
    assert_eq!(
        (spec.channels, spec.sample_rate, spec.bits_per_sample),
        (1, 16_000, 16)
    );
    let loaded = facetalk::audio::load_audio_16k(&wav).unwrap().samples;
    assert_eq!(samples.len(), loaded.len());
    for (&s, &l) in samples.iter().zip(&loaded) {
        assert!((f32::from(s) / 32767.0 - l).abs() <= 1.0 / 32767.0);
    }

    // Any input rate and channel count is written as loaded: 16 kHz mono.
    let stereo = repo("tests/fixtures/audio/tone_8k_stereo.wav");
    let out = dir.path().join("tone.glb");
    let model = tiny_model();
    let args = [
        "animate",
        stereo.to_str().unwrap(),
        "--model",
        &model,
        "-o",
        out.to_str().unwrap(),
    ];
    assert_ok(&facetalk(&args));
    let (spec, samples) = read_wav(&dir.path().join("tone.wav"));
    assert_eq!((spec.channels, spec.sample_rate), (1, 16_000));
    assert_eq!(samples.len(), 8_000);

    // Speech already beside the GLB under that name is left alone.
    let beside = dir.path().join("same.wav");
    std::fs::copy(&wav, &beside).unwrap();
    let before = std::fs::read(&beside).unwrap();
    let output = animate_to(&dir.path().join("same.glb"), &[beside.to_str().unwrap()]);
    assert_ok(&output);
    assert_eq!(std::fs::read(&beside).unwrap(), before);
    assert!(String::from_utf8_lossy(&output.stderr).contains("not rewritten"));

    // Without speech there is no WAV.
    assert_ok(&animate_to(&dir.path().join("silent.glb"), &[]));
    assert!(!dir.path().join("silent.wav").exists());
}

#[test]
fn intensity_scales_the_weights_and_clamps_them() {
    let dir = tempfile::tempdir().unwrap();
    let wav = repo("assets/samples/hello.wav");
    let wav = wav.to_str().unwrap();
    let at = |x: &str| {
        let out = dir.path().join(format!("x{x}.json"));
        assert_ok(&animate_to(&out, &[wav, "--intensity", x]));
        motion_of(&out)
    };
    let base = at("1");
    for x in ["0.5", "2", "3"] {
        let scaled = at(x);
        let factor: f32 = x.parse().unwrap();
        assert_eq!(scaled.frames.len(), base.frames.len());
        for (a, b) in scaled
            .frames
            .iter()
            .flatten()
            .zip(base.frames.iter().flatten())
        {
            assert!(
                (a - (b * factor).clamp(0.0, 1.0)).abs() <= 1e-6,
                "{x}: {a} vs {b}"
            );
        }
    }
    // At 3 the open vowels saturate: some weight is clamped at 1.
    assert!(at("3").frames.iter().flatten().any(|&w| w == 1.0));

    // The model path scales the same way.
    let model = tiny_model();
    let run = |intensity: &[&str]| {
        let out = dir.path().join(format!("model{}.json", intensity.len()));
        let mut args = vec![
            "animate",
            wav,
            "--model",
            &model,
            "-o",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(intensity);
        assert_ok(&facetalk(&args));
        motion_of(&out)
    };
    // The fixture's random weights leave [0, 1]: as made without --intensity, clamped with it.
    let (raw, half) = (run(&[]), run(&["--intensity", "0.5"]));
    assert!(
        raw.frames
            .iter()
            .flatten()
            .any(|w| !(0.0..=1.0).contains(w))
    );
    for (a, b) in half
        .frames
        .iter()
        .flatten()
        .zip(raw.frames.iter().flatten())
    {
        assert!((a - (b * 0.5).clamp(0.0, 1.0)).abs() <= 1e-6);
    }

    // Out of range: a usage error (exit code 2), nothing written.
    let out = dir.path().join("bad.json");
    for x in ["0", "-1", "3.5", "inf", "loud"] {
        let output = animate_to(&out, &["--intensity", x]);
        assert_eq!(output.status.code(), Some(2), "{x}");
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(stderr.contains("intensity"), "{x}: {stderr}");
        assert!(!out.exists());
    }
}

/// The index of the frame nearest `secs`.
fn frame_at(secs: f64, fps: f64) -> usize {
    (secs * fps).round() as usize
}

/// The phone segments of the sample sentence: (start, end, phone).
fn sample_segments() -> Vec<(f64, f64, String)> {
    std::fs::read_to_string(repo("assets/samples/hello.tsv"))
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split('\t').collect();
            (
                f[0].parse().unwrap(),
                f[1].parse().unwrap(),
                f[2].trim().to_string(),
            )
        })
        .collect()
}

#[test]
fn visemes_and_mouth_cues_follow_the_phone_timings() {
    let dir = tempfile::tempdir().unwrap();
    let wav = repo("assets/samples/hello.wav");
    let wav = wav.to_str().unwrap();
    let json = dir.path().join("talk.visemes.json");
    assert_ok(&animate_to(&json, &[wav]));
    let value: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let names: Vec<&str> = value["names"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "sil", "PP", "FF", "TH", "DD", "kk", "CH", "SS", "nn", "RR", "aa", "E", "ih", "oh",
            "ou"
        ]
    );
    let fps = value["fps"].as_f64().unwrap();
    assert_eq!(fps, 30.0);
    let frames: Vec<Vec<f64>> = value["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            f.as_array()
                .unwrap()
                .iter()
                .map(|w| w.as_f64().unwrap())
                .collect()
        })
        .collect();
    let motion_json = dir.path().join("talk.json");
    assert_ok(&animate_to(&motion_json, &[wav]));
    assert_eq!(frames.len(), motion_of(&motion_json).frames.len());
    for frame in &frames {
        assert_eq!(frame.len(), 15);
        assert!((frame.iter().sum::<f64>() - 1.0).abs() < 1e-4);
        assert!(frame.iter().all(|w| (0.0..=1.0).contains(w)));
    }
    let dominant = |k: usize| {
        let f = &frames[k];
        let best = (0..15).max_by(|&a, &b| f[a].total_cmp(&f[b])).unwrap();
        names[best]
    };

    let cues_path = dir.path().join("talk.rhubarb.tsv");
    assert_ok(&animate_to(&cues_path, &[wav]));
    let text = std::fs::read_to_string(&cues_path).unwrap();
    let cues: Vec<(f64, String)> = text
        .lines()
        .map(|l| {
            let (t, s) = l.split_once('\t').unwrap();
            (t.parse().unwrap(), s.to_string())
        })
        .collect();
    assert_eq!(cues[0].0, 0.0);
    let duration = frames.len() as f64 / fps;
    let (end, last) = cues.last().unwrap();
    assert_eq!(last, "X");
    assert!((end - (duration * 100.0).floor() / 100.0).abs() < 1e-9);
    for pair in cues[..cues.len() - 1].windows(2) {
        assert!(
            pair[1].0 - pair[0].0 >= 0.05 - 1e-9,
            "a cue under 50 ms: {pair:?}"
        );
        assert_ne!(pair[0].1, pair[1].1, "repeated cue: {pair:?}");
    }
    for (_, shape) in &cues {
        assert!(["A", "B", "C", "D", "E", "F", "G", "X"].contains(&shape.as_str()));
    }
    let shape_at = |secs: f64| {
        // Cue times are rounded to 0.01 s; look half a frame in.
        let t = secs;
        cues[..cues.len() - 1]
            .iter()
            .rev()
            .find(|(start, _)| *start <= t + 0.005)
            .map(|(_, s)| s.as_str())
            .unwrap()
    };

    let segments = sample_segments();
    let (first, last) = (0, segments.len() - 1);
    let mut checked = [0; 3];
    for (i, (start, end, phone)) in segments.iter().enumerate() {
        let mid = (start + end) / 2.0;
        let k = frame_at(mid, fps);
        let t = k as f64 / fps;
        match phone.as_str() {
            "P" | "B" | "M" => {
                assert_eq!(dominant(k), "PP", "{phone} at {mid:.3} s");
                assert_eq!(shape_at(t), "A", "{phone} at {mid:.3} s");
                checked[0] += 1;
            }
            "AA" => {
                assert_eq!(dominant(k), "aa", "{phone} at {mid:.3} s");
                assert!(["C", "D"].contains(&shape_at(t)), "{phone} at {mid:.3} s");
                checked[1] += 1;
            }
            // The pauses before and after the sentence, where the mouth comes to rest.
            "PAU" if i == first || i == last => {
                assert_eq!(dominant(k), "sil", "pause at {mid:.3} s");
                assert_eq!(shape_at(t), "X", "pause at {mid:.3} s");
                checked[2] += 1;
            }
            _ => {}
        }
    }
    assert_eq!(checked, [9, 2, 2]);

    // The CSV holds the same weights.
    let csv = dir.path().join("talk.visemes.csv");
    assert_ok(&animate_to(&csv, &[wav]));
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next().unwrap(), format!("time,{}", names.join(",")));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), frames.len());
    for (k, (row, frame)) in rows.iter().zip(&frames).enumerate() {
        assert!((row[0] - k as f64 / fps).abs() < 1e-4);
        for (a, b) in row[1..].iter().zip(frame) {
            assert!((a - b).abs() <= 5e-5 + 1e-9);
        }
    }
}

#[test]
fn unusual_speech_gives_a_valid_animation() {
    let dir = tempfile::tempdir().unwrap();
    let model = tiny_model();

    // Silence with its timings (one long pause): the mouth at rest, visemes `sil`, cues `X`.
    let silence = dir.path().join("silence.wav");
    write_wav(&silence, 16_000, 1, &vec![0; 32_000]);
    let pause = dir.path().join("pause.tsv");
    std::fs::write(&pause, "0.0\t2.0\tsil\n").unwrap();
    let json = dir.path().join("silence.json");
    let speech = silence.to_str().unwrap();
    let phones = pause.to_str().unwrap();
    let run = |out: &Path| {
        facetalk(&[
            "animate",
            speech,
            "--phones",
            phones,
            "-o",
            out.to_str().unwrap(),
        ])
    };
    assert_ok(&run(&json));
    let motion = motion_of(&json);
    assert_eq!(motion.frames.len(), 61);
    for (c, name) in motion.names.iter().enumerate() {
        if name.starts_with("jaw") || name.starts_with("mouth") || name == "tongueOut" {
            assert!(motion.frames.iter().all(|f| f[c] == 0.0), "{name} moves");
        }
    }
    let cues = dir.path().join("silence.rhubarb.tsv");
    assert_ok(&run(&cues));
    assert_eq!(
        std::fs::read_to_string(&cues).unwrap(),
        "0.00\tX\n2.03\tX\n"
    );

    // Silence with a sentence's timings: the timings drive the mouth, narrower than without
    // speech (silence is the quietest speech).
    let jaw_max = |m: &Motion| {
        let j = m.names.iter().position(|n| n == "jawOpen").unwrap();
        m.frames.iter().map(|f| f[j]).fold(0.0f32, f32::max)
    };
    let quiet = dir.path().join("quiet.json");
    assert_ok(&animate_to(&quiet, &[speech]));
    let plain = dir.path().join("plain.json");
    assert_ok(&animate_to(&plain, &[]));
    let (quiet, plain) = (motion_of(&quiet), motion_of(&plain));
    assert_eq!(quiet.frames.len(), plain.frames.len());
    assert!(jaw_max(&quiet) > 0.2 && jaw_max(&quiet) < jaw_max(&plain));

    // Silence through a model: a valid motion of the speech's length.
    let out = dir.path().join("silence_model.json");
    assert_ok(&facetalk(&[
        "animate",
        speech,
        "--model",
        &model,
        "-o",
        out.to_str().unwrap(),
    ]));
    let motion = motion_of(&out);
    assert_eq!(motion.frames.len(), 60);

    // One sample of speech with phone timings: the timings drive the animation.
    let one = dir.path().join("one.wav");
    write_wav(&one, 16_000, 1, &[1000]);
    let out = dir.path().join("one.json");
    assert_ok(&animate_to(&out, &[one.to_str().unwrap()]));
    assert_eq!(motion_of(&out).frames.len(), 100);

    // 8 kHz stereo and 48 kHz float reach the model as 16 kHz mono, as the library loads them.
    use facetalk::models::two_stage::{Animation, TwoStageModel};
    let loaded = TwoStageModel::load(&model).unwrap();
    for (name, secs) in [("tone_8k_stereo.wav", 0.5), ("tone_48k_float.wav", 0.25)] {
        let input = repo("tests/fixtures/audio").join(name);
        let out = dir.path().join(format!("{name}.json"));
        assert_ok(&facetalk(&[
            "animate",
            input.to_str().unwrap(),
            "--model",
            &model,
            "-o",
            out.to_str().unwrap(),
        ]));
        let motion = motion_of(&out);
        assert_eq!(motion.frames.len(), (secs * 30.0) as usize, "{name}");
        let samples = facetalk::audio::load_audio_16k(&input).unwrap().samples;
        let Animation::Blendshapes(want) = loaded.animate(&samples, 0).unwrap() else {
            panic!("an ARKit model");
        };
        assert_eq!(motion.frames, want.frames, "{name}");
    }
}

/// The JSON events of a `batch --json` run, one per line of its stderr.
fn events(output: &Output) -> Vec<serde_json::Value> {
    String::from_utf8_lossy(&output.stderr)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON: {l}: {e}")))
        .collect()
}

fn count(events: &[serde_json::Value], kind: &str) -> usize {
    events.iter().filter(|e| e["event"] == kind).count()
}

/// A folder of speech files: `a.wav` and `sub/deep/b.wav` with phone timings beside them,
/// `sub/c.wav` without, a text file and a hidden WAV that are not speech to animate.
fn speech_folder(root: &Path) -> PathBuf {
    let input = root.join("in");
    std::fs::create_dir_all(input.join("sub/deep")).unwrap();
    let wav = repo("assets/samples/hello.wav");
    let tsv = repo("assets/samples/hello.tsv");
    for (name, with_phones) in [("a", true), ("sub/deep/b", true), ("sub/c", false)] {
        std::fs::copy(&wav, input.join(format!("{name}.wav"))).unwrap();
        if with_phones {
            std::fs::copy(&tsv, input.join(format!("{name}.tsv"))).unwrap();
        }
    }
    std::fs::write(input.join("notes.txt"), "not speech").unwrap();
    std::fs::copy(&wav, input.join(".hidden.wav")).unwrap();
    input
}

/// `facetalk batch` with `extra`; without `--model`, on the phone timings beside each file.
fn batch(input: &Path, output: &Path, extra: &[&str]) -> Output {
    let (i, o) = (input.display().to_string(), output.display().to_string());
    let mut args = vec!["batch", i.as_str(), "-o", o.as_str()];
    if !extra.contains(&"--model") {
        args.push("--phones-beside");
    }
    args.extend_from_slice(extra);
    facetalk(&args)
}

#[test]
fn batch_runs_the_built_in_model_by_default() {
    let dir = tempfile::tempdir().unwrap();
    let (input, output) = (dir.path().join("in"), dir.path().join("out"));
    std::fs::create_dir_all(&input).unwrap();
    std::fs::copy(repo("assets/samples/hello.wav"), input.join("hello.wav")).unwrap();
    let args = [
        "batch",
        input.to_str().unwrap(),
        "-o",
        output.to_str().unwrap(),
        "--format",
        "json",
    ];
    assert_ok(&facetalk(&args));
    let single = dir.path().join("single.json");
    let wav = input.join("hello.wav");
    assert_ok(&facetalk(&[
        "animate",
        wav.to_str().unwrap(),
        "-o",
        single.to_str().unwrap(),
    ]));
    let read = |p: &Path| serde_json::from_str::<Motion>(&std::fs::read_to_string(p).unwrap());
    assert_eq!(
        read(&output.join("hello.json")).unwrap().frames,
        read(&single).unwrap().frames
    );
}

#[test]
fn batch_animates_a_folder_resumably_and_reports_failures() {
    let dir = tempfile::tempdir().unwrap();
    let input = speech_folder(dir.path());
    let out = dir.path().join("out");

    let first = batch(&input, &out, &["--format", "json", "--jobs", "2", "--json"]);
    assert_eq!(first.status.code(), Some(1), "{first:?}");
    let e = events(&first);
    assert_eq!(
        (count(&e, "start"), count(&e, "done"), count(&e, "failed")),
        (2, 2, 1)
    );
    let failed = e.iter().find(|e| e["event"] == "failed").unwrap();
    assert!(failed["input"].as_str().unwrap().ends_with("sub/c.wav"));
    assert!(
        failed["error"]
            .as_str()
            .unwrap()
            .contains("no phone timings")
    );
    let summary = e.last().unwrap();
    assert_eq!(summary["event"], "summary");
    assert_eq!(
        (
            &summary["files"],
            &summary["done"],
            &summary["skipped"],
            &summary["failed"]
        ),
        (&3.into(), &2.into(), &0.into(), &1.into())
    );
    assert!(summary["seconds"].as_f64().unwrap() >= 0.0);

    // The outputs mirror the folder and equal what `animate` writes for the same file.
    for name in ["a", "sub/deep/b"] {
        let got = motion_of(&out.join(format!("{name}.json")));
        let single = dir.path().join("single.json");
        let speech = input.join(format!("{name}.wav"));
        let phones = input.join(format!("{name}.tsv"));
        assert_ok(&facetalk(&[
            "animate",
            speech.to_str().unwrap(),
            "--phones",
            phones.to_str().unwrap(),
            "-o",
            single.to_str().unwrap(),
        ]));
        assert_eq!(got, motion_of(&single), "{name}");
    }
    assert!(!out.join("sub/c.json").exists());
    assert!(!out.join(".hidden.json").exists() && !out.join("notes.json").exists());

    // Again: the finished outputs are skipped; the failure is reported again.
    let stamp = std::fs::metadata(out.join("a.json"))
        .unwrap()
        .modified()
        .unwrap();
    let again = batch(&input, &out, &["--format", "json", "--json"]);
    assert_eq!(again.status.code(), Some(1));
    let e = events(&again);
    assert_eq!(
        (count(&e, "skipped"), count(&e, "done"), count(&e, "failed")),
        (2, 0, 1)
    );
    assert_eq!(
        std::fs::metadata(out.join("a.json"))
            .unwrap()
            .modified()
            .unwrap(),
        stamp
    );
    // --force redoes them.
    let forced = batch(&input, &out, &["--format", "json", "--json", "--force"]);
    assert_eq!(count(&events(&forced), "done"), 2);

    // Without --json: no progress bar off a terminal, a summary that names each failure.
    std::fs::copy(repo("assets/samples/hello.tsv"), input.join("sub/c.tsv")).unwrap();
    let plain = batch(&input, &out, &["--format", "json"]);
    assert_eq!(plain.status.code(), Some(0), "{plain:?}");
    let stderr = String::from_utf8_lossy(&plain.stderr);
    assert!(
        stderr.contains("3 files: 1 done, 2 skipped") && stderr.contains("0 failed"),
        "{stderr}"
    );
    std::fs::write(input.join("sub/deep/b.tsv"), "0.0\tzero\tB\n").unwrap();
    let plain = batch(&input, &out, &["--format", "json", "--force"]);
    assert_eq!(plain.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&plain.stderr);
    assert!(
        stderr.contains("2 done") && stderr.contains("1 failed"),
        "{stderr}"
    );
    assert!(
        stderr.contains("failed: ") && stderr.contains("b.wav") && stderr.contains("line 1"),
        "{stderr}"
    );
}

#[test]
fn batch_output_is_the_same_whatever_the_job_count() {
    let dir = tempfile::tempdir().unwrap();
    let input = speech_folder(dir.path());
    std::fs::remove_file(input.join("sub/c.wav")).unwrap();
    let (one, three) = (dir.path().join("one"), dir.path().join("three"));
    for (out, jobs) in [(&one, "1"), (&three, "3")] {
        assert_ok(&batch(&input, out, &["--jobs", jobs, "--seed", "7"]));
    }
    for name in ["a.glb", "a.wav", "sub/deep/b.glb", "sub/deep/b.wav"] {
        let a = std::fs::read(one.join(name)).unwrap();
        assert_eq!(a, std::fs::read(three.join(name)).unwrap(), "{name}");
    }
    let (spec, _) = read_wav(&one.join("a.wav"));
    assert_eq!((spec.channels, spec.sample_rate), (1, 16_000));
}

#[test]
fn batch_with_a_model_needs_no_phone_timings() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in");
    std::fs::create_dir_all(input.join("tones")).unwrap();
    let fixture = |name: &str| repo("tests/fixtures/audio").join(name);
    std::fs::copy(repo("assets/samples/hello.wav"), input.join("hello.wav")).unwrap();
    // Same folder, same stem: both would write hello.rhubarb.tsv.
    std::fs::copy(fixture("tone_44k.flac"), input.join("hello.flac")).unwrap();
    for (from, to) in [
        ("tone_8k_stereo.wav", "eight.wav"),
        ("tone_44k.ogg", "vorbis.OGG"),
        ("tone_44k.mp3", "mpeg.mp3"),
    ] {
        std::fs::copy(fixture(from), input.join("tones").join(to)).unwrap();
    }
    let out = dir.path().join("out");
    let model = tiny_model();
    let output = batch(
        &input,
        &out,
        &["--model", &model, "--format", "rhubarb.tsv", "--json"],
    );
    assert_eq!(output.status.code(), Some(1), "{output:?}");
    let e = events(&output);
    assert_eq!((count(&e, "done"), count(&e, "failed")), (4, 1), "{e:?}");
    for name in ["hello", "tones/eight", "tones/vorbis", "tones/mpeg"] {
        let text = std::fs::read_to_string(out.join(format!("{name}.rhubarb.tsv"))).unwrap();
        assert!(text.starts_with("0.00\t"), "{name}: {text}");
    }
    // The first in name order (hello.flac) takes the output; hello.wav is refused.
    let failed = e.iter().find(|e| e["event"] == "failed").unwrap();
    assert!(failed["input"].as_str().unwrap().ends_with("hello.wav"));
    let reason = failed["error"].as_str().unwrap();
    assert!(
        reason.contains("already that of") && reason.contains("hello.flac"),
        "{reason}"
    );
}

#[test]
fn batch_usage_errors_exit_with_code_2() {
    let dir = tempfile::tempdir().unwrap();
    let input = speech_folder(dir.path());
    let out = dir.path().join("out");
    let missing = dir.path().join("missing");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["--format", "xyz"], "--format"),
        (vec!["--format", "json", "--vertices"], "--vertices"),
        (vec!["--jobs", "0"], "--jobs"),
        (vec!["--intensity", "4"], "intensity"),
        (vec!["--style", "nonexistent"], "unknown style"),
    ];
    for (extra, expected) in cases {
        let output = batch(&input, &out, &extra);
        assert_eq!(output.status.code(), Some(2), "{extra:?}");
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(stderr.contains(expected), "{extra:?}: {stderr}");
    }
    let output = batch(&missing, &out, &[]);
    assert_eq!(output.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&output.stderr).contains("not a directory"));
    let output = batch(&input, &input, &[]);
    assert_eq!(output.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&output.stderr).contains("another folder"));
    // A model that does not load stops the batch before any file (exit code 1).
    let output = batch(&input, &out, &["--model", missing.to_str().unwrap()]);
    assert_eq!(output.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&output.stderr).contains("missing"));
    let produced: Vec<_> = walk(&out);
    assert!(produced.is_empty(), "{produced:?}");
}

/// Every file under `dir` (none if it does not exist).
fn walk(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    entries
        .filter_map(|e| e.ok())
        .flat_map(|e| {
            let path = e.path();
            if path.is_dir() {
                walk(&path)
            } else {
                vec![path]
            }
        })
        .collect()
}

#[test]
fn speech_alone_runs_the_built_in_model() {
    use facetalk::models::two_stage::Animation;
    let dir = tempfile::tempdir().unwrap();
    let wav = repo("assets/samples/hello.wav");
    let (json, glb) = (dir.path().join("talk.json"), dir.path().join("talk.glb"));
    for out in [&json, &glb] {
        assert_ok(&facetalk(&[
            "animate",
            wav.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ]));
    }
    let motion: Motion = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let model = facetalk::assets::default_model().unwrap();
    let neutral = model.config().styles.iter().position(|s| s == "neutral");
    let samples = facetalk::audio::load_audio_16k(&wav).unwrap().samples;
    let Animation::Blendshapes(want) = model.animate(&samples, neutral.unwrap()).unwrap() else {
        panic!("the default model is an ARKit model");
    };
    assert_eq!(
        motion.frames, want.frames,
        "the CLI runs the default model, style neutral"
    );
    assert_eq!(khronos_validate(&glb).0, 0);
    let bad = facetalk(&[
        "animate",
        wav.to_str().unwrap(),
        "--style",
        "grumpy",
        "-o",
        json.to_str().unwrap(),
    ]);
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("grumpy") && err.contains("neutral"), "{err}");
}
