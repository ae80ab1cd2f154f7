//! The crate's error type.

use facetalk_core::MotionError;
use thiserror::Error;

/// Why a lip-sync driver could not be made.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum Error {
    /// The clip is not a consistent motion (frame rate, names, frame widths, finite weights).
    #[error(transparent)]
    InvalidClip(#[from] MotionError),
    /// None of the clip's channels is an ARKit blendshape, so it would drive nothing.
    #[error("the clip has no ARKit channel (its channels: {0})")]
    NoArkitChannels(String),
    /// The prediction is vertex motion (a converted CodeTalker/FaceFormer model), not ARKit
    /// blendshapes.
    #[error("the model predicts vertex motion; lip-sync needs ARKit blendshapes")]
    NotBlendshapes,
    /// facetalk failed: loading the model or starting a session.
    #[error(transparent)]
    Facetalk(#[from] facetalk::Error),
}
