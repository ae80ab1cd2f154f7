//! Output paths and formats: where a motion goes and how it is written.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use facetalk_core::gltf_export::write_animation_glb;
use facetalk_core::import::load_gltf_rig;
use facetalk_core::output::write_atomic;
use facetalk_core::{MorphRig, Motion};
use facetalk_infer::assets::default_head;
use facetalk_infer::export::avatar::animate_avatar;
use facetalk_infer::export::obj_sequence::{write_obj_frames, write_obj_sequence};
use facetalk_infer::export::{live_link, npy};
use facetalk_infer::models::VertexMotion;

/// Where and how the motion goes.
pub struct Target {
    /// The output file or directory.
    pub output: PathBuf,
    /// A user's avatar to drive instead of the built-in head.
    pub face: Option<PathBuf>,
    /// `.npy` of vertex positions rather than weights.
    pub vertices: bool,
}

/// Output formats, chosen by the output path.
pub enum OutputFormat {
    Glb,
    Json,
    LiveLinkCsv,
    Npy,
    ObjDirectory,
}

impl OutputFormat {
    /// The format `path` asks for.
    pub fn of(path: &Path) -> Result<Self> {
        let is_dir = path.is_dir() || path.as_os_str().to_string_lossy().ends_with('/');
        if is_dir {
            return Ok(Self::ObjDirectory);
        }
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("glb") => Ok(Self::Glb),
            Some("json") => Ok(Self::Json),
            Some("csv") => Ok(Self::LiveLinkCsv),
            Some("npy") => Ok(Self::Npy),
            _ => bail!(
                "{}: unknown output format (use .glb, .json, .csv, .npy, or a directory ending in /)",
                path.display()
            ),
        }
    }
}

/// Writes ARKit blendshape motion (`audio`: the speech it came from, recorded in JSON).
pub fn write_motion(
    motion: &Motion,
    format: OutputFormat,
    target: &Target,
    audio: Option<&Path>,
) -> Result<()> {
    let out = target.output.as_path();
    let write = |bytes: &[u8]| {
        write_atomic(out, bytes).with_context(|| format!("{}: cannot write", out.display()))
    };
    match format {
        OutputFormat::Json => {
            let mut value = serde_json::to_value(motion)?;
            value["audio"] = serde_json::json!(audio.map(|a| a.display().to_string()));
            write(serde_json::to_string(&value)?.as_bytes())
        }
        OutputFormat::LiveLinkCsv => write(live_link::to_csv(motion).as_bytes()),
        OutputFormat::Npy if !target.vertices => write(&npy::weights_npy(motion)?),
        OutputFormat::Npy => {
            let rig = load_rig(target.face.as_deref())?;
            write(&npy::vertices_npy(&rig, motion)?)
        }
        OutputFormat::ObjDirectory => {
            let rig = load_rig(target.face.as_deref())?;
            Ok(write_obj_sequence(out, &rig, motion)?)
        }
        OutputFormat::Glb => match &target.face {
            None => {
                let head = load_rig(None)?;
                Ok(write_animation_glb(out, &head, Some(motion))?)
            }
            Some(avatar) => {
                let bytes = std::fs::read(avatar)
                    .with_context(|| format!("{}: cannot read the avatar", avatar.display()))?;
                let (glb, reports) = animate_avatar(&bytes, avatar, motion)?;
                for report in &reports {
                    let r = &report.retarget;
                    let matched = r.source.iter().filter(|s| s.is_some()).count();
                    eprintln!(
                        "{}: {matched} of {} morph targets driven",
                        report.mesh,
                        r.source.len()
                    );
                    if !r.unmatched_targets.is_empty() {
                        eprintln!(
                            "  not ARKit (left at 0): {}",
                            r.unmatched_targets.join(", ")
                        );
                    }
                    if !r.missing_arkit.is_empty() {
                        eprintln!("  ARKit shapes it lacks: {}", r.missing_arkit.join(", "));
                    }
                }
                write(&glb)
            }
        },
    }
}

/// The built-in head, or the avatar's morph rig.
fn load_rig(face: Option<&Path>) -> Result<MorphRig> {
    match face {
        None => default_head().context("the built-in head is damaged"),
        Some(path) => Ok(load_gltf_rig(path)?),
    }
}

/// Writes vertex motion (a FLAME/VOCASET-style model's output): `.npy` of `T × V × 3` positions
/// or one OBJ per frame (a point cloud: peer templates carry no faces).
pub fn write_vertex_motion(motion: &VertexMotion, format: OutputFormat, out: &Path) -> Result<()> {
    match format {
        OutputFormat::Npy => {
            let bytes = npy::positions_npy(&motion.positions, motion.vertex_count)?;
            write_atomic(out, &bytes).with_context(|| format!("{}: cannot write", out.display()))
        }
        OutputFormat::ObjDirectory => Ok(write_obj_frames(
            out,
            motion.frame_count(),
            motion.fps,
            &[],
            |t| Ok(motion.frame(t).to_vec()),
        )?),
        _ => bail!(
            "{}: a vertex model writes .npy (T×V×3 positions) or a directory of OBJ frames",
            out.display()
        ),
    }
}
