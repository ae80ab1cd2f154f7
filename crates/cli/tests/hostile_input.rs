//! Files made to break the CLI — audio with NaN samples or impossible rates, weights whose
//! headers lie about shapes, dtypes or sizes, avatars that point outside themselves — and a disk
//! that fills up mid-write: each ends with an error naming the file and the problem, exit code 1,
//! no panic, and no output or temporary file left (docs/cli.md, "Bad input").

mod common;
use common::{facetalk, facetalk_command, repo};

use std::path::Path;

/// A float WAV of `samples` at `rate` Hz, mono.
fn float_wav(path: &Path, rate: u32, samples: &[f32]) {
    let spec = hound::WavSpec {
        channels: 1,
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

/// A safetensors file's header (JSON) and data.
fn split_safetensors(bytes: &[u8]) -> (serde_json::Value, Vec<u8>) {
    let len = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header = serde_json::from_slice(&bytes[8..8 + len]).unwrap();
    (header, bytes[8 + len..].to_vec())
}

fn join_safetensors(header: &serde_json::Value, data: &[u8]) -> Vec<u8> {
    let text = serde_json::to_vec(header).unwrap();
    let mut out = (text.len() as u64).to_le_bytes().to_vec();
    out.extend_from_slice(&text);
    out.extend_from_slice(data);
    out
}

/// A copy of the tiny two-stage model in `dir/name` whose weights `edit` rewrites.
fn edited_model(
    dir: &Path,
    name: &str,
    edit: impl FnOnce(&mut serde_json::Value, &mut Vec<u8>) -> Vec<u8>,
) -> String {
    let tiny = repo("tests/fixtures/model/tiny_two_stage");
    let out = dir.join(name);
    std::fs::create_dir(&out).unwrap();
    std::fs::copy(tiny.join("model.json"), out.join("model.json")).unwrap();
    let (mut header, mut data) =
        split_safetensors(&std::fs::read(tiny.join("model.safetensors")).unwrap());
    let bytes = edit(&mut header, &mut data);
    std::fs::write(out.join("model.safetensors"), bytes).unwrap();
    out.display().to_string()
}

/// The name of the first tensor of `header` with a 2-D shape.
fn a_matrix(header: &serde_json::Value) -> String {
    header
        .as_object()
        .unwrap()
        .iter()
        .find(|(name, info)| {
            *name != "__metadata__" && info["shape"].as_array().unwrap().len() == 2
        })
        .map(|(name, _)| name.clone())
        .unwrap()
}

#[test]
fn hostile_files_fail_cleanly_without_output() {
    let dir = tempfile::tempdir().unwrap();
    let path = |name: &str| dir.path().join(name).display().to_string();

    let nan = path("nan.wav");
    let mut speech: Vec<f32> = (0..16_000).map(|i| (i as f32 * 0.05).sin() * 0.3).collect();
    speech[8_000] = f32::NAN;
    float_wav(Path::new(&nan), 16_000, &speech);
    let slow = path("odd_rate.wav");
    float_wav(Path::new(&slow), 500, &[0.1; 500]);
    let empty = path("empty.wav");
    std::fs::write(&empty, b"").unwrap();

    let wrong_shape = edited_model(dir.path(), "wrong_shape", |header, data| {
        let name = a_matrix(header);
        let shape = header[&name]["shape"].as_array().unwrap();
        let flat = shape[0].as_u64().unwrap() * shape[1].as_u64().unwrap();
        header[&name]["shape"] = serde_json::json!([flat]);
        join_safetensors(header, data)
    });
    let wrong_dtype = edited_model(dir.path(), "wrong_dtype", |header, data| {
        let name = a_matrix(header);
        header[&name]["dtype"] = serde_json::json!("I32");
        join_safetensors(header, data)
    });
    let huge_tensor = edited_model(dir.path(), "huge_tensor", |header, data| {
        // 10^12 elements, offsets that claim 4 TB of data.
        let name = a_matrix(header);
        header[&name]["shape"] = serde_json::json!([1_000_000, 1_000_000]);
        header[&name]["data_offsets"] = serde_json::json!([0, 4_000_000_000_000u64]);
        join_safetensors(header, data)
    });
    let huge_header = edited_model(dir.path(), "huge_header", |_, _| {
        let mut bytes = (1u64 << 40).to_le_bytes().to_vec();
        bytes.extend_from_slice(b"{}");
        bytes
    });
    // A text glTF avatar whose buffer is a file outside it (the rig importer refuses such URIs;
    // writing an avatar back needs a GLB with its buffer inside).
    let escaping = path("escaping.gltf");
    let mut avatar: serde_json::Value = serde_json::from_slice(
        &std::fs::read(repo("fuzz/seeds/gltf_import/data_uri.gltf")).unwrap(),
    )
    .unwrap();
    avatar["buffers"][0]["uri"] = serde_json::json!("/etc/passwd");
    std::fs::write(&escaping, serde_json::to_vec(&avatar).unwrap()).unwrap();

    let wav = repo("assets/samples/hello.wav").display().to_string();
    let out = path("out.json");
    let out_glb = path("out.glb");
    let cases: Vec<(Vec<&str>, String)> = vec![
        (
            vec!["animate", &nan, "-o", &out],
            "nan.wav: the audio has a NaN or infinite sample at 0.500 s".into(),
        ),
        (
            vec!["animate", &slow, "-o", &out],
            "odd_rate.wav: not a supported audio file: the sample rate 500 Hz is outside".into(),
        ),
        (vec!["animate", &empty, "-o", &out], "empty.wav".into()),
        (
            vec!["animate", &wav, "--model", &wrong_shape, "-o", &out],
            "wrong_shape/model.safetensors".into(),
        ),
        (
            vec!["animate", &wav, "--model", &wrong_dtype, "-o", &out],
            "wrong_dtype/model.safetensors".into(),
        ),
        (
            vec!["animate", &wav, "--model", &huge_tensor, "-o", &out],
            "huge_tensor/model.safetensors: not a valid safetensors file".into(),
        ),
        (
            vec!["animate", &wav, "--model", &huge_header, "-o", &out],
            "huge_header/model.safetensors: not a valid safetensors file".into(),
        ),
        (
            vec!["animate", &wav, "--face", &escaping, "-o", &out_glb],
            "escaping.gltf: only binary glTF (.glb) avatars can be written back".into(),
        ),
    ];
    for (args, expected) in &cases {
        let output = facetalk(args);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(
            stderr.contains(expected.as_str()),
            "{args:?}: expected `{expected}` in: {stderr}"
        );
        assert!(!stderr.contains("panicked"), "{args:?} panicked: {stderr}");
        assert!(
            !Path::new(&out).exists() && !Path::new(&out_glb).exists(),
            "{args:?} wrote"
        );
    }
    // The shape and dtype errors name the tensor and what was expected.
    for (model, what) in [(&wrong_shape, "shape"), (&wrong_dtype, "I32")] {
        let output = facetalk(&["animate", &wav, "--model", model, "-o", &out]);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(stderr.contains('`') && stderr.contains(what), "{stderr}");
    }
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with(".facetalk"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}

/// A disk that fills up mid-write, made with a file-size limit (`RLIMIT_FSIZE`, SIGXFSZ
/// ignored, so a write past it fails with EFBIG as one on a full disk fails with ENOSPC): the
/// command fails naming the output, and neither the output nor its temporary file is left.
#[cfg(unix)]
#[test]
fn a_disk_that_fills_up_leaves_no_partial_output() {
    use std::os::unix::process::CommandExt;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("talk.json");
    let wav = repo("assets/samples/hello.wav");
    let mut command = facetalk_command();
    command.arg("animate").arg(&wav).arg("-o").arg(&out);
    // SAFETY: only async-signal-safe libc calls between fork and exec.
    unsafe {
        command.pre_exec(|| {
            libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
            let limit = libc::rlimit {
                rlim_cur: 4096,
                rlim_max: 4096,
            };
            if libc::setrlimit(libc::RLIMIT_FSIZE, &limit) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let output = command.output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("talk.json: cannot write: file too large"),
        "expected a write error naming the output: {stderr}"
    );
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert!(left.is_empty(), "left behind: {left:?}");
    // Without the limit the same command writes the motion (the JSON is well over 4 KB).
    let output = facetalk(&[
        "animate",
        &wav.display().to_string(),
        "-o",
        &out.display().to_string(),
    ]);
    assert!(output.status.success());
    assert!(std::fs::metadata(&out).unwrap().len() > 4096);
}
