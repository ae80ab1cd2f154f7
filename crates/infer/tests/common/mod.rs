//! Helpers shared by the two-stage model tests: the fixture directories of
//! `tests/fixtures/model/` and edited copies of them.

// Each test crate that includes this module uses part of it.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use facetalk::models::ModelError;
use facetalk::models::two_stage::TwoStageModel;
use facetalk_core::Weights;
use serde_json::Value;

/// The directory of fixture case `name`.
pub fn case_dir(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/fixtures/model")
        .join(name)
}

/// The 16 kHz input audio of fixture case `name`.
pub fn case_audio(name: &str) -> Vec<f32> {
    Weights::open(case_dir(name).join("io.safetensors"))
        .unwrap()
        .get_any_shape("audio")
        .unwrap()
        .into_vec()
}

/// Case `name`'s `model.json` as JSON.
pub fn case_config(name: &str) -> Value {
    serde_json::from_str(&std::fs::read_to_string(case_dir(name).join("model.json")).unwrap())
        .unwrap()
}

/// A copy of case `name` with its `model.json` edited by `edit`, loaded (the directory lives as
/// long as the returned guard).
pub fn load_edited(
    name: &str,
    edit: impl Fn(&mut Value),
) -> (Result<TwoStageModel, ModelError>, tempfile::TempDir) {
    let src = case_dir(name);
    let dir = tempfile::tempdir().unwrap();
    std::fs::copy(
        src.join("model.safetensors"),
        dir.path().join("model.safetensors"),
    )
    .unwrap();
    let mut config = case_config(name);
    edit(&mut config);
    std::fs::write(dir.path().join("model.json"), config.to_string()).unwrap();
    (TwoStageModel::load(dir.path()), dir)
}
