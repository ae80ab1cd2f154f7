//! Test support shared by the workspace's crates: the Khronos glTF validator
//! (`tools/gltf-validator`, installed by `npm ci --prefix tools/gltf-validator`).

use std::path::{Path, PathBuf};
use std::process::Command;

fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Runs the Khronos validator on `file`; returns (errors, warnings, messages).
pub fn khronos_validate(file: &Path) -> (u64, u64, Vec<String>) {
    let tool = repo_root().join("tools/gltf-validator");
    assert!(
        tool.join("node_modules/gltf-validator").exists(),
        "the Khronos glTF validator is not installed: run `npm ci --prefix tools/gltf-validator`"
    );
    let out = Command::new("node")
        .arg(tool.join("validate.mjs"))
        .arg(file)
        .output()
        .expect("node must be on PATH to run the glTF validator");
    let report: serde_json::Value = serde_json::from_slice(
        out.stdout
            .split(|&b| b == b'\n')
            .next()
            .expect("validator printed nothing"),
    )
    .unwrap_or_else(|e| panic!("validator output unreadable ({e}): {out:?}"));
    let messages = report["messages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m.as_str().unwrap().to_string())
        .collect();
    (
        report["errors"].as_u64().unwrap(),
        report["warnings"].as_u64().unwrap(),
        messages,
    )
}
