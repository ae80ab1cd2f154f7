//! One Wavefront OBJ per frame (`frame_000000.obj`, …) of a rig posed by a motion, for tools that
//! read mesh sequences. The directory is assembled beside the destination and renamed into place,
//! so a failure leaves no partial output.

use std::fmt::Write as _;
use std::path::Path;

use facetalk_core::{MorphRig, Motion};

use super::ExportError;

/// Writes `dir/frame_NNNNNN.obj` for every frame of `rig` posed by `motion` (channels matched by
/// name). `dir` must not exist, or be empty.
pub fn write_obj_sequence(dir: &Path, rig: &MorphRig, motion: &Motion) -> Result<(), ExportError> {
    let (frames, _) = motion.remap(&rig.target_names());
    let triangles: Vec<[u32; 3]> = rig.mesh.triangles().collect();
    let mut posed = Vec::new();
    write_obj_frames(dir, frames.len(), motion.fps, &triangles, |t| {
        rig.pose_into(&frames[t], &mut posed)
            .map_err(|e| ExportError::Invalid {
                path: dir.to_path_buf(),
                detail: e.to_string(),
            })?;
        Ok(posed.clone())
    })
}

/// Writes `dir/frame_NNNNNN.obj` for `frame_count` frames whose positions `frame(t)` gives, with
/// the same `triangles` in every file (none: a point cloud, as for a template without faces).
/// `dir` must not exist, or be empty.
pub fn write_obj_frames(
    dir: &Path,
    frame_count: usize,
    fps: f32,
    triangles: &[[u32; 3]],
    mut frame: impl FnMut(usize) -> Result<Vec<[f32; 3]>, ExportError>,
) -> Result<(), ExportError> {
    let io = |path: &Path, source| ExportError::Io {
        path: path.to_path_buf(),
        cause: source,
    };
    if dir.exists() {
        let mut entries = std::fs::read_dir(dir).map_err(|e| io(dir, e))?;
        if entries.next().is_some() {
            return Err(ExportError::Invalid {
                path: dir.to_path_buf(),
                detail: "the output directory is not empty".into(),
            });
        }
    }
    let parent = match dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let staging = tempfile::Builder::new()
        .prefix(&format!(".facetalk-frames-{}-", std::process::id()))
        .tempdir_in(parent)
        .map_err(|e| io(parent, e))?;
    let mut faces = String::new();
    for [a, b, c] in triangles {
        let _ = writeln!(faces, "f {} {} {}", a + 1, b + 1, c + 1);
    }
    for t in 0..frame_count {
        let positions = frame(t)?;
        let mut text = String::with_capacity(positions.len() * 32 + faces.len());
        let _ = writeln!(text, "# facetalk frame {t} ({:.4} s)", t as f32 / fps);
        for p in &positions {
            let _ = writeln!(text, "v {:.6} {:.6} {:.6}", p[0], p[1], p[2]);
        }
        text.push_str(&faces);
        let path = staging.path().join(format!("frame_{t:06}.obj"));
        std::fs::write(&path, text).map_err(|e| io(&path, e))?;
    }
    if dir.exists() {
        std::fs::remove_dir(dir).map_err(|e| io(dir, e))?;
    }
    let staged = staging.keep();
    std::fs::rename(&staged, dir).map_err(|e| {
        let _ = std::fs::remove_dir_all(&staged);
        io(dir, e)
    })
}
