//! Opening files: `.glb`/`.gltf` animations, `.json` motions, and audio (which still needs a
//! speech model or phone timings to become a clip, see [`crate::speech`]).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use facetalk::audio::{AudioError, load_audio_16k};
use facetalk_core::import::{ImportError, parse_gltf_animation, parse_gltf_rig};
use facetalk_core::{MorphRig, Motion, MotionError};
use thiserror::Error;

use crate::clip::{Clip, Provenance};

/// Extensions of the audio formats the player decodes.
pub const AUDIO_EXTENSIONS: [&str; 4] = ["wav", "flac", "mp3", "ogg"];

/// A file could not be opened. Every variant names the file.
#[derive(Debug, Error)]
pub enum OpenError {
    /// The file could not be read.
    #[error("{}: cannot read: {cause}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        cause: std::io::Error,
    },
    /// Not a kind of file the player opens.
    #[error("{}: the player opens .glb/.gltf animations, .json motions and audio (.wav, .flac, .mp3, .ogg)", .0.display())]
    UnknownKind(PathBuf),
    /// A glTF file that cannot be used.
    #[error(transparent)]
    Gltf(#[from] ImportError),
    /// A JSON motion that cannot be used.
    #[error("{}: {cause}", path.display())]
    Motion {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        cause: MotionError,
    },
    /// An audio file that cannot be decoded.
    #[error(transparent)]
    Audio(#[from] AudioError),
    /// The built-in head could not be read (a damaged build).
    #[error("the built-in head is damaged: {0}")]
    DefaultHead(String),
}

/// What a path holds, judged by its extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FileKind {
    /// A glTF file: a head, usually with an animation.
    Gltf,
    /// facetalk's JSON motion.
    MotionJson,
    /// Speech.
    Audio,
}

impl FileKind {
    /// The kind of `path`, if the player opens it.
    pub fn of(path: &Path) -> Option<Self> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "glb" | "gltf" => Some(Self::Gltf),
            "json" => Some(Self::MotionJson),
            e if AUDIO_EXTENSIONS.contains(&e) => Some(Self::Audio),
            _ => None,
        }
    }
}

/// The result of opening a file.
pub enum Opened {
    /// A clip ready to play.
    Clip(Clip),
    /// Speech to animate, with the phone timings found beside it (same stem, `.tsv`), if any.
    Speech {
        /// The audio file.
        path: PathBuf,
        /// Its samples, 16 kHz mono.
        audio: facetalk::audio::Audio,
        /// `STEM.tsv` beside it, if it exists.
        timings: Option<PathBuf>,
    },
}

/// The built-in head.
pub fn default_rig() -> Result<Arc<MorphRig>, OpenError> {
    facetalk::assets::default_head()
        .map(Arc::new)
        .map_err(|e| OpenError::DefaultHead(e.to_string()))
}

/// Opens `path` (see [`FileKind`]). JSON motions play on the built-in head; a glTF file plays on
/// its own mesh.
pub fn open_path(path: &Path) -> Result<Opened, OpenError> {
    let kind = FileKind::of(path).ok_or_else(|| OpenError::UnknownKind(path.to_path_buf()))?;
    match kind {
        FileKind::Audio => {
            let audio = load_audio_16k(path)?;
            let timings = path.with_extension("tsv");
            Ok(Opened::Speech {
                path: path.to_path_buf(),
                audio,
                timings: timings.is_file().then_some(timings),
            })
        }
        FileKind::Gltf => {
            let bytes = read(path)?;
            let rig = parse_gltf_rig(&bytes, path)?;
            let rig = Arc::new(rig);
            let name = file_name(path);
            let clip = match parse_gltf_animation(&bytes, path)? {
                Some(motion) => Clip::new(name, rig, motion, Provenance::File(path.to_path_buf())),
                None => {
                    let mut clip = Clip::rest(name, rig);
                    clip.notes
                        .push("the file has no blendshape animation".into());
                    clip
                }
            };
            Ok(Opened::Clip(attach_audio(clip, path, None)))
        }
        FileKind::MotionJson => {
            let bytes = read(path)?;
            let text = String::from_utf8_lossy(&bytes);
            let motion = Motion::from_json(&text).map_err(|cause| OpenError::Motion {
                path: path.to_path_buf(),
                cause,
            })?;
            let audio_field = serde_json::from_str::<serde_json::Value>(&text)
                .ok()
                .and_then(|v| v.get("audio")?.as_str().map(PathBuf::from));
            let clip = Clip::new(
                file_name(path),
                default_rig()?,
                motion,
                Provenance::File(path.to_path_buf()),
            );
            Ok(Opened::Clip(attach_audio(clip, path, audio_field)))
        }
    }
}

fn read(path: &Path) -> Result<Vec<u8>, OpenError> {
    std::fs::read(path).map_err(|cause| OpenError::Io {
        path: path.to_path_buf(),
        cause,
    })
}

/// The last component of `path`, for display.
pub fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string())
}

/// The audio a motion file goes with: the path recorded in it (as written, then relative to the
/// file's folder), else an audio file of the same stem beside it.
pub fn companion_audio(path: &Path, recorded: Option<PathBuf>) -> Option<PathBuf> {
    let folder = path.parent().unwrap_or(Path::new("."));
    let from_record = recorded.into_iter().flat_map(|r| {
        let beside = folder.join(r.file_name().unwrap_or_default());
        [r.clone(), folder.join(&r), beside]
    });
    let same_stem = AUDIO_EXTENSIONS.iter().map(|ext| path.with_extension(ext));
    from_record.chain(same_stem).find(|p| p.is_file())
}

fn attach_audio(mut clip: Clip, path: &Path, recorded: Option<PathBuf>) -> Clip {
    let Some(audio_path) = companion_audio(path, recorded) else {
        return clip;
    };
    match load_audio_16k(&audio_path) {
        Ok(audio) => clip.with_audio(audio, audio_path),
        Err(e) => {
            clip.notes.push(format!("no sound: {e}"));
            clip
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_follow_extensions() {
        assert_eq!(FileKind::of(Path::new("a/talk.GLB")), Some(FileKind::Gltf));
        assert_eq!(
            FileKind::of(Path::new("t.json")),
            Some(FileKind::MotionJson)
        );
        assert_eq!(FileKind::of(Path::new("s.flac")), Some(FileKind::Audio));
        assert_eq!(FileKind::of(Path::new("notes.txt")), None);
        assert_eq!(FileKind::of(Path::new("noext")), None);
    }

    #[test]
    fn unknown_and_missing_files_are_errors_naming_them() {
        let err = open_path(Path::new("x/notes.txt")).err().unwrap();
        assert!(err.to_string().contains("notes.txt"));
        let err = open_path(Path::new("/nonexistent/talk.json"))
            .err()
            .unwrap();
        assert!(err.to_string().contains("/nonexistent/talk.json"), "{err}");
    }
}
