//! Reading heads from files: glTF/GLB rigs with morph targets and their blendshape animations,
//! OBJ templates.

mod animation;
mod gltf;
mod obj;

use std::path::{Path, PathBuf};

use thiserror::Error;

pub use self::animation::{MAX_ANIMATION_WEIGHTS, RESAMPLE_FPS, parse_gltf_animation};
pub use self::gltf::{load_gltf_rig, open_gltf, parse_gltf_rig};
pub use self::obj::{load_obj_mesh, parse_obj_mesh};

/// A head file could not be read. Every variant names the file.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum ImportError {
    /// The file (or a buffer it refers to) could not be read.
    #[error("{}: cannot read: {cause}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        cause: std::io::Error,
    },
    /// The glTF parser rejected the file.
    #[error("{}: not a valid glTF/GLB file: {cause}", path.display())]
    Gltf {
        /// The file.
        path: PathBuf,
        /// The parser's error.
        cause: ::gltf::Error,
    },
    /// The OBJ parser rejected the file.
    #[error("{}: not a valid OBJ file: {cause}", path.display())]
    Obj {
        /// The file.
        path: PathBuf,
        /// The parser's error.
        cause: tobj::LoadError,
    },
    /// The file parsed but its content cannot be used (no mesh, bad buffers, bad geometry…).
    #[error("{}: {detail}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        detail: String,
    },
}

impl ImportError {
    pub(crate) fn invalid(path: &Path, detail: impl Into<String>) -> Self {
        Self::Invalid {
            path: path.to_path_buf(),
            detail: detail.into(),
        }
    }
}
