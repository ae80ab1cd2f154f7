//! The assets every facetalk install carries: the default CC0 head (built from MakeHuman's hm08 base
//! mesh and the "Face Units" ARKit targets by `training/assets/make_default_head.py`), its vertex
//! regions, and the default speech model (trained by `training/reproduce.sh`, model card in
//! `assets/model/MODEL_CARD.md`). Their bytes come from the `facetalk-assets` crate, compiled into
//! the program, so `cargo install` needs no data files.

use std::path::Path;

use facetalk_core::import::{ImportError, parse_gltf_rig};
use facetalk_core::{MorphRig, Weights};
use serde::Deserialize;

use crate::models::ModelError;
use crate::models::two_stage::TwoStageModel;
use crate::models::two_stage::config::ModelConfig;

pub use facetalk_assets::{
    DEFAULT_HEAD_GLB, DEFAULT_HEAD_REGIONS_JSON, DEFAULT_MODEL_JSON, DEFAULT_MODEL_WEIGHTS,
};

/// The default speech model: speech → ARKit-52 weights at 30 fps, for [`default_head`] or any
/// ARKit-rigged avatar.
pub fn default_model() -> Result<TwoStageModel, ModelError> {
    let config = ModelConfig::from_json(
        DEFAULT_MODEL_JSON,
        Path::new("<built-in default model>.json"),
    )?;
    let weights = Weights::from_static(DEFAULT_MODEL_WEIGHTS, "<built-in default model>")?;
    TwoStageModel::from_parts(config, &weights)
}

/// The default head: 52 ARKit morph targets on a head with eyes, teeth and tongue, in metres, +Y up,
/// facing +Z.
pub fn default_head() -> Result<MorphRig, ImportError> {
    parse_gltf_rig(DEFAULT_HEAD_GLB, Path::new("<built-in default head>"))
}

/// Named vertex sets of the default head (indices into [`default_head`]'s vertices), used by the
/// lip-sync metrics and the rig's tests.
#[derive(Clone, Debug, Deserialize)]
pub struct HeadRegions {
    /// Both lips (the lip vertex error is measured on these).
    pub lips: Vec<u32>,
    /// The upper lip's edge along the mouth slit, left corner to right.
    pub lip_upper: Vec<u32>,
    /// The lower lip's edge along the mouth slit, left corner to right.
    pub lip_lower: Vec<u32>,
    /// Forehead, brows and eyelids (the upper-face dynamics metric is measured on these).
    pub upper_face: Vec<u32>,
    /// The back of the skull, which no expression may move.
    pub skull_back: Vec<u32>,
}

/// The default head's vertex regions.
pub fn default_head_regions() -> Result<HeadRegions, serde_json::Error> {
    serde_json::from_str(DEFAULT_HEAD_REGIONS_JSON)
}
