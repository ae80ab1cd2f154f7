//! What the player plays: a clip is a rig, a motion laid onto it, the audio it goes with (if
//! any) and where it came from.

use std::path::PathBuf;
use std::sync::Arc;

use facetalk::audio::Audio;
use facetalk_core::{MorphRig, Motion};

use crate::open::file_name;
use facetalk_core::RigMotion;

/// What produced a clip's motion.
#[derive(Clone, Debug, PartialEq)]
pub enum Provenance {
    /// Read from a `.glb`/`.gltf` animation or a `.json` motion.
    File(PathBuf),
    /// A speech model run on the audio.
    Model {
        /// The model's name (its directory, or "default").
        name: String,
        /// The style used.
        style: String,
    },
    /// The phone-driven animator run on phone timings beside the audio.
    PhoneAnimator {
        /// The timing file.
        timings: PathBuf,
        /// The style preset used.
        style: String,
    },
    /// No motion: the rig at rest, posed by hand.
    RestPose,
}

impl Provenance {
    /// One line for the user: what ran, or what was read.
    pub fn describe(&self) -> String {
        match self {
            Self::File(path) => format!("motion read from {}", file_name(path)),
            Self::Model { name, style } => format!("speech model `{name}` (style {style})"),
            Self::PhoneAnimator { timings, style } => format!(
                "phone-driven animator on {} (style {style}; no speech model was run)",
                file_name(timings)
            ),
            Self::RestPose => "rest pose (no motion)".into(),
        }
    }
}

/// A playable clip.
pub struct Clip {
    /// A short name (the file name).
    pub name: String,
    /// The head.
    pub rig: Arc<MorphRig>,
    /// The motion as read or produced, with its own channel names.
    pub motion: Motion,
    /// The motion in the rig's target order.
    pub rig_motion: RigMotion,
    /// The sound, mono.
    pub audio: Option<Arc<Audio>>,
    /// Where the audio came from.
    pub audio_path: Option<PathBuf>,
    /// What produced the motion.
    pub provenance: Provenance,
    /// Things the user should know (audio that could not be read, channels with no target).
    pub notes: Vec<String>,
}

impl Clip {
    /// A clip of `motion` on `rig`; channels the rig lacks are noted.
    pub fn new(
        name: impl Into<String>,
        rig: Arc<MorphRig>,
        motion: Motion,
        provenance: Provenance,
    ) -> Self {
        let rig_motion = RigMotion::new(&motion, &rig);
        let mut notes = Vec::new();
        if !rig_motion.unused_channels.is_empty() {
            notes.push(format!(
                "{} channel(s) have no morph target on this head: {}",
                rig_motion.unused_channels.len(),
                rig_motion.unused_channels.join(", ")
            ));
        }
        Self {
            name: name.into(),
            rig,
            motion,
            rig_motion,
            audio: None,
            audio_path: None,
            provenance,
            notes,
        }
    }

    /// The rig at rest: one frame of zeros.
    pub fn rest(name: impl Into<String>, rig: Arc<MorphRig>) -> Self {
        let names: Vec<String> = rig.target_names().iter().map(|n| n.to_string()).collect();
        let zeros = vec![vec![0.0; names.len()]];
        let motion = Motion {
            fps: 30.0,
            names,
            frames: zeros,
        };
        Self::new(name, rig, motion, Provenance::RestPose)
    }

    /// Attaches the sound.
    pub fn with_audio(mut self, audio: Audio, path: PathBuf) -> Self {
        self.audio = Some(Arc::new(audio));
        self.audio_path = Some(path);
        self
    }

    /// Playing time: the longer of the motion and the audio.
    pub fn duration_secs(&self) -> f64 {
        let motion = f64::from(self.motion.duration_secs());
        let audio = self.audio.as_ref().map_or(0.0, |a| a.duration_secs());
        motion.max(audio)
    }
}
