//! Motion out, in the formats engines and pipelines read: the default head as GLB (in
//! `facetalk_core::gltf_export`) with the speech beside it ([`wav`]), a user's own glTF avatar
//! ([`avatar`]), Epic's Live Link Face CSV ([`live_link`]), NumPy arrays ([`npy`]), one OBJ per
//! frame ([`obj_sequence`]), vertex motion (CodeTalker/FaceFormer) as GLB ([`vertex_glb`]), and the mouth as Oculus visemes ([`visemes`]) or Rhubarb mouth cues
//! ([`mouth_cues`]), both read from the mouth's measures ([`mouth`]); [`write`](mod@write) picks the format
//! by the output path and writes a prediction in it.

pub mod avatar;
pub mod live_link;
pub mod mouth;
pub mod mouth_cues;
pub mod npy;
pub mod obj_sequence;
pub mod retarget;
pub mod vertex_glb;
pub mod visemes;
pub mod wav;
pub mod write;

use std::path::PathBuf;

use facetalk_core::MeshError;
use facetalk_core::gltf_export::GltfError;
use facetalk_core::import::ImportError;
use thiserror::Error;

/// A motion could not be written in the requested format. Variants name the file.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum ExportError {
    /// Writing the output failed (nothing is left at the destination).
    #[error("{}: cannot write: {cause}", path.display())]
    Write {
        /// The file or directory.
        path: PathBuf,
        /// The I/O error.
        cause: std::io::Error,
    },
    /// Reading an input (an avatar) failed.
    #[error("{}: {cause}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The I/O error.
        cause: std::io::Error,
    },
    /// The input (an avatar, a motion) cannot be used for this export.
    #[error("{}: {detail}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        detail: String,
    },
    /// The GLB could not be built.
    #[error(transparent)]
    Gltf(#[from] GltfError),
    /// The head or avatar could not be imported.
    #[error(transparent)]
    Import(#[from] ImportError),
    /// The rig could not be posed.
    #[error(transparent)]
    Mesh(#[from] MeshError),
}
