//! glTF/GLB avatar bytes (JSON or binary, data URIs, sparse accessors, any target names): the
//! rig import and the blendshape-animation import give a result or an error; a rig that imports
//! poses and exports (with an animation if it has targets) to valid glTF; an avatar that can be driven gets a valid animated GLB back.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use facetalk::export::avatar::animate_avatar;
use facetalk_core::Motion;
use facetalk_core::gltf_export::animation_glb;
use facetalk_core::import::{parse_gltf_animation, parse_gltf_rig};

/// The avatar's path, in an empty folder, so that relative buffer URIs find nothing.
fn avatar_path() -> &'static Path {
    static PATH: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    let (_, path) = PATH.get_or_init(|| {
        let dir = tempfile::tempdir().expect("a temporary folder");
        let path = dir.path().join("avatar.glb");
        (dir, path)
    });
    path
}

/// A short motion on two ARKit channels.
fn motion() -> Motion {
    let names = vec!["jawOpen".to_string(), "mouthClose".to_string()];
    let frames = vec![vec![0.0, 0.0], vec![0.7, 0.1], vec![0.2, 0.5]];
    Motion::new(30.0, names, frames).expect("a valid motion")
}

/// Imports `data` as a rig and as an animation, and drives it as an avatar.
pub fn check(data: &[u8]) {
    let path = avatar_path();
    if let Ok(rig) = parse_gltf_rig(data, path) {
        let weights: Vec<f32> = (0..rig.targets.len())
            .map(|i| (i % 3) as f32 * 0.4)
            .collect();
        rig.pose(&weights)
            .expect("a rig poses with one weight per target");
        // A head without targets exports without the animation, which it cannot play.
        let motion = motion();
        let animation = (!rig.targets.is_empty()).then_some(&motion);
        let glb = animation_glb(&rig, animation).expect("an imported rig exports");
        gltf::Gltf::from_slice(&glb).expect("the exported GLB parses");
    }
    if let Ok(Some(animation)) = parse_gltf_animation(data, path) {
        animation
            .validate()
            .expect("an imported animation is valid");
    }
    if let Ok((glb, _)) = animate_avatar(data, path, &motion()) {
        gltf::Gltf::from_slice(&glb).expect("the animated avatar parses");
    }
}
