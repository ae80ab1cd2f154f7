//! Output paths and formats: the format an output path asks for ([`OutputFormat::of`]), and a
//! prediction written in it ([`write_prediction`]) — atomically (a temporary file renamed into
//! place), so an output is complete or absent.

use std::path::{Path, PathBuf};

use facetalk_core::gltf_export::animation_glb;
use facetalk_core::import::load_gltf_rig;
use facetalk_core::output::write_atomic;
use facetalk_core::{MorphRig, Motion};

use super::ExportError;
use super::avatar::animate_avatar;
use super::mouth_cues::{mouth_cues, rhubarb_tsv};
use super::obj_sequence::{write_obj_frames, write_obj_sequence};
use super::vertex_glb::vertex_motion_glb;
use super::visemes::ovr_visemes;
use super::wav::wav_bytes;
use super::{live_link, npy};
use crate::Error;
use crate::assets::default_head;
use crate::driver::Speech;
use crate::models::VertexMotion;
use crate::speech_model::{Prediction, SpeechModel, VertexTopology};

type Result<T> = std::result::Result<T, Error>;

/// The `.json` output: the motion and the speech it was made from.
#[derive(serde::Serialize)]
struct MotionFile<'a> {
    audio: Option<String>,
    fps: f32,
    frames: &'a [Vec<f32>],
    names: &'a [String],
}

/// Where and how the motion goes.
pub struct Target<'a> {
    /// The output file or directory.
    pub output: &'a Path,
    /// A user's avatar to drive instead of the built-in head.
    pub face: Option<&'a Path>,
    /// `.npy` of vertex positions rather than weights.
    pub vertices: bool,
}

/// Output formats, chosen by the output path.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum OutputFormat {
    /// `.glb`: the head (or avatar) with the animation, and the speech beside it as `.wav`.
    Glb,
    /// `.json`: facetalk motion.
    Json,
    /// `.csv`: Live Link Face.
    LiveLinkCsv,
    /// `.npy`: weights or vertex positions.
    Npy,
    /// `.visemes.json`: OVR viseme weights.
    VisemesJson,
    /// `.visemes.csv`: OVR viseme weights.
    VisemesCsv,
    /// `.rhubarb.tsv`: Rhubarb mouth cues.
    RhubarbTsv,
    /// A directory: one OBJ per frame.
    ObjDirectory,
}

/// The file formats and the ending of their names (longest first, so that `.visemes.json` is
/// not taken for `.json`).
const ENDINGS: [(&str, OutputFormat); 7] = [
    (".visemes.json", OutputFormat::VisemesJson),
    (".visemes.csv", OutputFormat::VisemesCsv),
    (".rhubarb.tsv", OutputFormat::RhubarbTsv),
    (".glb", OutputFormat::Glb),
    (".json", OutputFormat::Json),
    (".csv", OutputFormat::LiveLinkCsv),
    (".npy", OutputFormat::Npy),
];

impl OutputFormat {
    /// The format `path` asks for.
    ///
    /// ```
    /// use std::path::Path;
    /// use facetalk::export::write::OutputFormat;
    ///
    /// assert_eq!(OutputFormat::of(Path::new("talk.glb"))?, OutputFormat::Glb);
    /// assert_eq!(OutputFormat::of(Path::new("talk.visemes.json"))?, OutputFormat::VisemesJson);
    /// assert_eq!(OutputFormat::of(Path::new("frames/"))?, OutputFormat::ObjDirectory);
    /// assert!(OutputFormat::of(Path::new("talk.mp4")).is_err());
    /// # Ok::<(), facetalk::export::ExportError>(())
    /// ```
    pub fn of(path: &Path) -> std::result::Result<Self, ExportError> {
        let text = path.as_os_str().to_string_lossy();
        if path.is_dir() || text.ends_with('/') {
            return Ok(Self::ObjDirectory);
        }
        let name = text.to_ascii_lowercase();
        match ENDINGS.iter().find(|(ending, _)| name.ends_with(ending)) {
            Some((_, format)) => Ok(*format),
            None => Err(ExportError::Invalid {
                path: path.to_path_buf(),
                detail: "unknown output format (use .glb, .json, .csv, .npy, .visemes.json, \
                         .visemes.csv, .rhubarb.tsv, or a directory ending in /)"
                    .into(),
            }),
        }
    }

    /// The ending of this format's file names (`None` for a directory).
    pub fn ending(self) -> Option<&'static str> {
        ENDINGS
            .iter()
            .find(|(_, format)| *format == self)
            .map(|(ending, _)| *ending)
    }
}

/// Writes ARKit blendshape motion made from `speech`, if any (recorded in JSON; copied beside a
/// GLB as `<stem>.wav`). Returns notes for the user (what an avatar's retargeting matched, a
/// WAV not written).
pub fn write_motion(
    motion: &Motion,
    format: OutputFormat,
    target: &Target<'_>,
    speech: Option<Speech<'_>>,
) -> Result<Vec<String>> {
    let out = target.output;
    let write = |bytes: &[u8]| {
        write_atomic(out, bytes).map_err(|cause| ExportError::Write {
            path: out.to_path_buf(),
            cause,
        })
    };
    let mut notes = Vec::new();
    match format {
        OutputFormat::Json => {
            let invalid = |e: serde_json::Error| ExportError::Invalid {
                path: out.to_path_buf(),
                detail: e.to_string(),
            };
            // Written straight from the motion: a `serde_json::Value` of it would take about
            // 40 bytes per weight (an hour of speech: over 200 MB).
            let file = MotionFile {
                audio: speech.map(|s| s.path.display().to_string()),
                fps: motion.fps,
                frames: &motion.frames,
                names: &motion.names,
            };
            write(&serde_json::to_vec(&file).map_err(invalid)?)?;
        }
        OutputFormat::LiveLinkCsv => write(live_link::to_csv(motion).as_bytes())?,
        OutputFormat::Npy if !target.vertices => {
            write(&npy::weights_npy(motion).map_err(|e| npy_failed(out, e))?)?
        }
        OutputFormat::Npy => {
            let rig = load_rig(target.face)?;
            write(&npy::vertices_npy(&rig, motion)?)?;
        }
        OutputFormat::VisemesJson => write(ovr_visemes(motion).to_json().as_bytes())?,
        OutputFormat::VisemesCsv => write(ovr_visemes(motion).to_csv().as_bytes())?,
        OutputFormat::RhubarbTsv => write(rhubarb_tsv(&mouth_cues(motion)).as_bytes())?,
        OutputFormat::ObjDirectory => {
            let rig = load_rig(target.face)?;
            write_obj_sequence(out, &rig, motion)?;
        }
        OutputFormat::Glb => {
            let glb = match target.face {
                None => animation_glb(&load_rig(None)?, Some(motion)).map_err(ExportError::from)?,
                Some(avatar) => {
                    let bytes = std::fs::read(avatar).map_err(|cause| ExportError::Io {
                        path: avatar.to_path_buf(),
                        cause,
                    })?;
                    let (glb, reports) = animate_avatar(&bytes, avatar, motion)?;
                    for report in &reports {
                        let r = &report.retarget;
                        let matched = r.source.iter().filter(|s| s.is_some()).count();
                        notes.push(format!(
                            "{}: {matched} of {} morph targets driven",
                            report.mesh,
                            r.source.len()
                        ));
                        if !r.unmatched_targets.is_empty() {
                            notes.push(format!(
                                "  not ARKit (left at 0): {}",
                                r.unmatched_targets.join(", ")
                            ));
                        }
                        if !r.missing_arkit.is_empty() {
                            notes.push(format!(
                                "  ARKit shapes it lacks: {}",
                                r.missing_arkit.join(", ")
                            ));
                        }
                    }
                    glb
                }
            };
            write_glb_with_speech(out, &glb, speech, &mut notes)?;
        }
    }
    Ok(notes)
}

/// Writes the GLB bytes `glb` to `out` with the speech, if any, beside it as `<stem>.wav`: the
/// speech first, so that a complete GLB always has its WAV beside it, and the WAV removed again
/// if the GLB cannot be written.
fn write_glb_with_speech(
    out: &Path,
    glb: &[u8],
    speech: Option<Speech<'_>>,
    notes: &mut Vec<String>,
) -> Result<()> {
    let wav = match speech {
        Some(speech) => write_speech_beside(out, speech, notes)?,
        None => None,
    };
    if let Err(e) = write_atomic(out, glb) {
        if let Some(wav) = wav {
            // Best effort: the error about the GLB is the one to report.
            let _ = std::fs::remove_file(wav);
        }
        return Err(ExportError::Write {
            path: out.to_path_buf(),
            cause: e,
        }
        .into());
    }
    Ok(())
}

/// Writes the speech as `<stem>.wav` beside the GLB `out`; returns its path, or `None` (with a
/// note) where that path is the speech file itself.
fn write_speech_beside(
    out: &Path,
    speech: Speech<'_>,
    notes: &mut Vec<String>,
) -> Result<Option<PathBuf>> {
    let wav = out.with_extension("wav");
    if is_same_file(&wav, speech.path) {
        notes.push(format!(
            "{}: the speech is already beside the GLB; not rewritten",
            wav.display()
        ));
        return Ok(None);
    }
    let bytes = wav_bytes(speech.audio, &wav)?;
    write_atomic(&wav, &bytes).map_err(|cause| ExportError::Write {
        path: wav.clone(),
        cause,
    })?;
    Ok(Some(wav))
}

/// Whether `a` and `b` name the same existing file.
fn is_same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}

/// An in-memory NPY encoding that failed.
fn npy_failed(out: &Path, e: std::io::Error) -> ExportError {
    ExportError::Invalid {
        path: out.to_path_buf(),
        detail: format!("cannot encode NPY: {e}"),
    }
}

/// The built-in head, or the avatar's morph rig.
fn load_rig(face: Option<&Path>) -> Result<MorphRig> {
    match face {
        None => Ok(default_head()?),
        Some(path) => Ok(load_gltf_rig(path)?),
    }
}

/// Writes vertex motion (a FLAME/VOCASET-style model's output, positions with the template
/// added): `.npy` of `T × V × 3` positions, one OBJ per frame (with the template's triangles when
/// known, else a point cloud), or a `.glb` of the template with a morph target per frame and the
/// speech beside it as `.wav` (needs the triangles).
pub fn write_vertex_motion(
    motion: &VertexMotion,
    mesh: Option<VertexTopology<'_>>,
    format: OutputFormat,
    out: &Path,
    speech: Option<Speech<'_>>,
) -> Result<Vec<String>> {
    let mut notes = Vec::new();
    match format {
        OutputFormat::Npy => {
            let bytes = npy::positions_npy(&motion.positions, motion.vertex_count)
                .map_err(|e| npy_failed(out, e))?;
            write_atomic(out, &bytes).map_err(|cause| ExportError::Write {
                path: out.to_path_buf(),
                cause,
            })?;
        }
        OutputFormat::ObjDirectory => {
            let triangles: Vec<[u32; 3]> = mesh
                .and_then(|m| m.triangles)
                .unwrap_or_default()
                .chunks_exact(3)
                .map(|t| [t[0], t[1], t[2]])
                .collect();
            write_obj_frames(out, motion.frame_count(), motion.fps, &triangles, |t| {
                Ok(motion.frame(t).to_vec())
            })?;
        }
        OutputFormat::Glb => {
            let Some(VertexTopology {
                template,
                triangles: Some(triangles),
            }) = mesh
            else {
                return Err(ExportError::Invalid {
                    path: out.to_path_buf(),
                    detail: "a GLB needs the template's triangles, which this model directory \
                             lacks: convert it again with --topology MESH.obj|.ply (e.g. \
                             FLAME_sample.ply), or write .npy or a directory of OBJ frames"
                        .into(),
                }
                .into());
            };
            let template: Vec<[f32; 3]> = template
                .chunks_exact(3)
                .map(|c| [c[0], c[1], c[2]])
                .collect();
            let glb = vertex_motion_glb(out, &template, triangles, &motion.positions, motion.fps)?;
            write_glb_with_speech(out, &glb, speech, &mut notes)?;
        }
        _ => {
            return Err(ExportError::Invalid {
                path: out.to_path_buf(),
                detail: "a vertex model writes .glb, .npy (T×V×3 positions) or a directory of \
                         OBJ frames"
                    .into(),
            }
            .into());
        }
    }
    Ok(notes)
}

/// Writes what a model or the phone-driven animator predicted, in `format` at `target`: blendshape
/// motion on the built-in head or `target.face`, vertex motion on `model`'s template (which a
/// vertex prediction needs). Returns notes for the user.
pub fn write_prediction(
    prediction: &Prediction,
    model: Option<&SpeechModel>,
    format: OutputFormat,
    target: &Target<'_>,
    speech: Option<Speech<'_>>,
) -> Result<Vec<String>> {
    match prediction {
        Prediction::Blendshapes(motion) => write_motion(motion, format, target, speech),
        Prediction::Vertices(motion) => {
            if target.face.is_some() {
                return Err(Error::Unsupported(
                    "an avatar (--face) needs a blendshape model; this one predicts vertices"
                        .into(),
                ));
            }
            write_vertex_motion(
                motion,
                model.and_then(SpeechModel::topology),
                format,
                target.output,
                speech,
            )
        }
    }
}
