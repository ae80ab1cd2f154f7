//! What facetalk's fuzz targets check on each input, one module per input format a user may
//! bring. The cargo-fuzz targets in `fuzz/` call these functions on libFuzzer's inputs;
//! `tests/replay.rs` runs the committed seeds and every past finding (`fuzz/regressions/`)
//! through them in the ordinary test suite, with seeded mutants of every seed ([`mutate`]). Each function panics only on a bug: an input either
//! gives a result that satisfies the stated property or an error, never a panic, a hang or a
//! runaway allocation.

pub mod audio_decode;
pub mod gltf_import;
pub mod model_load;
pub mod motion_json;
pub mod mutate;
pub mod obj_import;
pub mod phone_tsv;
pub mod resample_stream;

/// What a target runs on one input.
pub type Check = fn(&[u8]);

/// The targets, by the name of their folders under `fuzz/seeds` and `fuzz/regressions`.
pub const TARGETS: [(&str, Check); 7] = [
    ("audio_decode", audio_decode::check),
    ("resample_stream", resample_stream::check),
    ("model_load", model_load::check),
    ("gltf_import", gltf_import::check),
    ("obj_import", obj_import::check),
    ("phone_tsv", phone_tsv::check),
    ("motion_json", motion_json::check),
];
