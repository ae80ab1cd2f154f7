//! What a glTF avatar may refer to, and how much it may claim: buffer URIs are data URIs or
//! percent-encoded paths beside the file (never absolute paths, other schemes or devices), and an
//! animation too long to hold is refused before it is allocated. The seed is the fuzz target's
//! `.gltf` with its buffer in a data URI (fuzz/seeds/gltf_import/data_uri.gltf).

use std::path::{Path, PathBuf};

use base64::Engine as _;
use facetalk_core::import::{
    ImportError, MAX_ANIMATION_WEIGHTS, load_gltf_rig, parse_gltf_animation, parse_gltf_rig,
};
use serde_json::Value;

fn seed() -> Value {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/seeds/gltf_import/data_uri.gltf");
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

/// The seed's buffer bytes.
fn buffer(document: &Value) -> Vec<u8> {
    let uri = document["buffers"][0]["uri"].as_str().unwrap();
    let (_, data) = uri.split_once(";base64,").unwrap();
    base64::engine::general_purpose::STANDARD
        .decode(data)
        .unwrap()
}

/// Writes `document` with its buffer at `uri` into `dir` as `avatar.gltf`.
fn with_uri(dir: &Path, mut document: Value, uri: &str) -> PathBuf {
    document["buffers"][0]["uri"] = Value::String(uri.into());
    let path = dir.join("avatar.gltf");
    std::fs::write(&path, serde_json::to_vec(&document).unwrap()).unwrap();
    path
}

fn invalid_detail(err: ImportError) -> String {
    match err {
        ImportError::Invalid { detail, .. } => detail,
        other => panic!("expected an invalid-file error, got {other}"),
    }
}

#[test]
fn buffers_beside_the_file_are_read_percent_decoded() {
    let dir = tempfile::tempdir().unwrap();
    let document = seed();
    let embedded =
        parse_gltf_rig(&serde_json::to_vec(&document).unwrap(), Path::new("a.gltf")).unwrap();
    std::fs::create_dir(dir.path().join("bin dir")).unwrap();
    std::fs::write(dir.path().join("bin dir/head #1.bin"), buffer(&document)).unwrap();
    let path = with_uri(dir.path(), document, "bin%20dir/head%20%231.bin");
    let beside = load_gltf_rig(&path).unwrap();
    assert_eq!(beside.mesh.positions, embedded.mesh.positions);
    assert_eq!(beside.target_names(), embedded.target_names());
}

#[test]
fn absolute_paths_schemes_and_non_files_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("folder")).unwrap();
    #[cfg(unix)]
    std::os::unix::fs::symlink("/dev/zero", dir.path().join("zero.bin")).unwrap();
    for (uri, expected) in [
        (
            "/etc/hostname",
            "only data: URIs and paths relative to the file",
        ),
        (
            "file:///etc/hostname",
            "only data: URIs and paths relative to the file",
        ),
        (
            "https://example.com/head.bin",
            "only data: URIs and paths relative to the file",
        ),
        (
            "C:\\head.bin",
            "only data: URIs and paths relative to the file",
        ),
        ("folder", "not a regular file"),
        #[cfg(unix)]
        ("zero.bin", "not a regular file"),
    ] {
        let path = with_uri(dir.path(), seed(), uri);
        let detail = invalid_detail(load_gltf_rig(&path).expect_err(uri));
        assert!(
            detail.contains(uri) && detail.contains(expected),
            "{uri}: {detail}"
        );
    }
    let path = with_uri(dir.path(), seed(), "absent.bin");
    match load_gltf_rig(&path).expect_err("a missing buffer") {
        ImportError::Io { path, .. } => assert!(path.ends_with("absent.bin")),
        other => panic!("{other}"),
    }
}

#[test]
fn an_animation_too_long_to_hold_is_refused() {
    let mut document = seed();
    let mut bytes = buffer(&document);
    // The keyframe times (accessor 4, buffer view 5: 0, 0.5, 1 s) become 0, 1 s and 4 months.
    let offset = document["bufferViews"][5]["byteOffset"].as_u64().unwrap() as usize;
    for (i, t) in [0.0f32, 1.0, 1e7].iter().enumerate() {
        bytes[offset + 4 * i..offset + 4 * i + 4].copy_from_slice(&t.to_le_bytes());
    }
    document["accessors"][4]["max"] = serde_json::json!([1e7]);
    document["buffers"][0]["uri"] = Value::String(format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(&bytes)
    ));
    let text = serde_json::to_vec(&document).unwrap();
    let detail =
        invalid_detail(parse_gltf_animation(&text, Path::new("long.gltf")).expect_err("too long"));
    assert!(
        detail.contains("too long") && detail.contains(&MAX_ANIMATION_WEIGHTS.to_string()),
        "{detail}"
    );
    // The seed itself reads back.
    let seed = serde_json::to_vec(&seed()).unwrap();
    let motion = parse_gltf_animation(&seed, Path::new("a.gltf"))
        .unwrap()
        .unwrap();
    assert_eq!(motion.names, ["jawOpen", "mouthClose"]);
}
