//! Speech to motion for the player: a speech model when one is loaded (the built-in default
//! unless the user chose another or none), else the phone-driven animator when phone timings lie
//! beside the audio — and the clip says which one ran.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use facetalk::audio::Audio;
use facetalk::intensity::Intensity;
use facetalk::{
    Driver, Error as FacetalkError, PhoneSettings, PhoneTimings, Prediction, Speech, SpeechModel,
    Style, StyleSelection,
};
use thiserror::Error;

use crate::clip::{Clip, Provenance};
use crate::job::Progress;
use crate::open::{default_rig, file_name};

/// Frame rate of phone-driven motion in the player.
pub const ANIMATOR_FPS: f32 = 30.0;

/// Speech could not be animated. Every variant names the file concerned.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum SpeechError {
    /// No speech model is in use and there are no phone timings for the animator.
    #[error(
        "{}: the phone-driven animator needs phone timings ({}) beside it: put them there, or animate with a speech model (Model → Use the built-in model or Open model…; on the command line, leave out --animator or give --model DIR)",
        audio.display(),
        audio.with_extension("tsv").display()
    )]
    NoDriver {
        /// The audio file.
        audio: PathBuf,
    },
    /// The model or the animator failed (the message names the file).
    #[error("{}: {cause}", path.display())]
    Animate {
        /// The audio file.
        path: PathBuf,
        /// What went wrong.
        cause: Box<FacetalkError>,
    },
    /// The model predicts vertices, which the player does not play.
    #[error("model `{0}` predicts vertex offsets; the player plays ARKit blendshape models")]
    VertexModel(String),
    /// The built-in head is damaged.
    #[error(transparent)]
    Open(#[from] crate::open::OpenError),
}

/// A speech model, loaded, with the name the player shows.
pub struct LoadedModel {
    /// Its directory name, or "default".
    pub name: String,
    /// The model.
    pub model: Arc<SpeechModel>,
}

impl LoadedModel {
    /// Loads the model in `dir` (facetalk's export or a converted peer).
    pub fn load(dir: &Path) -> Result<Self, FacetalkError> {
        Ok(Self {
            name: file_name(dir),
            model: Arc::new(SpeechModel::from_path(dir)?),
        })
    }

    /// The model's style names (training subjects).
    pub fn styles(&self) -> &[String] {
        self.model.styles()
    }

    /// The style used unless the user picks another (the library's default, as `facetalk
    /// animate` uses).
    pub fn default_style(&self) -> usize {
        match self.model.style(None) {
            Ok(StyleSelection::Subject(i)) => i,
            _ => 0,
        }
    }
}

/// The name the player shows for the built-in model.
pub const BUILT_IN_MODEL: &str = "built-in default";

/// The speech model built into facetalk ([`SpeechModel::builtin`]).
pub fn default_model() -> Result<LoadedModel, FacetalkError> {
    Ok(LoadedModel {
        name: BUILT_IN_MODEL.into(),
        model: Arc::new(SpeechModel::builtin()?),
    })
}

/// Which speech model the player starts with.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum ModelChoice {
    /// The built-in default model.
    #[default]
    BuiltIn,
    /// The model exported to this directory.
    Dir(PathBuf),
    /// None: audio is animated by the phone-driven animator on timings beside it.
    Animator,
}

/// What turns the speech into motion.
#[derive(Clone)]
pub enum Source {
    /// A speech model.
    Model(Arc<LoadedModel>),
    /// The phone-driven animator on these timings.
    PhoneAnimator(PathBuf),
}

impl Source {
    /// The model if one is loaded, else the animator if there are timings.
    pub fn choose(
        model: Option<&Arc<LoadedModel>>,
        timings: Option<&Path>,
        audio: &Path,
    ) -> Result<Self, SpeechError> {
        match (model, timings) {
            (Some(model), _) => Ok(Self::Model(Arc::clone(model))),
            (None, Some(timings)) => Ok(Self::PhoneAnimator(timings.to_path_buf())),
            (None, None) => Err(SpeechError::NoDriver {
                audio: audio.to_path_buf(),
            }),
        }
    }

    /// A short name for the UI.
    pub fn label(&self) -> String {
        match self {
            Self::Model(m) => format!("model `{}`", m.name),
            Self::PhoneAnimator(_) => "phone-driven animator".into(),
        }
    }
}

/// How speech is animated.
#[derive(Clone, Debug, PartialEq)]
pub struct SpeechSettings {
    /// The model's style (an index into [`LoadedModel::styles`]).
    pub model_style: usize,
    /// The animator's style preset (see `facetalk::animator::STYLE_PRESETS`).
    pub animator_style: String,
    /// Scales every weight about the neutral face, then clamps it to 0–1 (as `facetalk animate
    /// --intensity`): 1 is as predicted; (0, 3].
    pub intensity: f32,
}

impl Default for SpeechSettings {
    fn default() -> Self {
        Self {
            model_style: 0,
            animator_style: "neutral".into(),
            intensity: 1.0,
        }
    }
}

/// Animates `audio` (16 kHz mono, from `path`) with `source` into a clip on the built-in head,
/// reporting progress.
pub fn animate_speech(
    path: &Path,
    audio: Arc<Audio>,
    source: &Source,
    settings: &SpeechSettings,
    progress: &Progress,
) -> Result<Clip, SpeechError> {
    let failed = |cause: FacetalkError| SpeechError::Animate {
        path: path.to_path_buf(),
        cause: Box::new(cause),
    };
    let speech = Speech {
        path,
        audio: &audio,
    };
    let (prediction, provenance) = match source {
        Source::Model(loaded) => {
            progress.report("encoding the speech", 0.0);
            let styles = loaded.styles();
            let style =
                StyleSelection::Subject(settings.model_style.min(styles.len().saturating_sub(1)));
            let driver = Driver::Model {
                model: Arc::clone(&loaded.model),
                style,
                mode: facetalk::CodeTalkerMode::Exact,
            };
            let prediction = driver
                .animate(Some(speech), None, &mut |done, total| {
                    progress.report(
                        "running the speech model",
                        done as f32 / total.max(1) as f32,
                    );
                })
                .map_err(failed)?;
            (
                prediction,
                Provenance::Model {
                    name: loaded.name.clone(),
                    style: loaded.model.style_name(&style),
                },
            )
        }
        Source::PhoneAnimator(timings) => {
            progress.report("animating the phones", 0.0);
            let phones = PhoneTimings::load(timings).map_err(failed)?;
            let driver = Driver::Phones(PhoneSettings {
                style: Style::preset(&settings.animator_style).unwrap_or_default(),
                fps: ANIMATOR_FPS,
                seed: 0,
            });
            let prediction = driver
                .animate(Some(speech), Some(&phones), &mut |_, _| {})
                .map_err(failed)?;
            (
                prediction,
                Provenance::PhoneAnimator {
                    timings: timings.clone(),
                    style: settings.animator_style.clone(),
                },
            )
        }
    };
    let Prediction::Blendshapes(mut motion) = prediction else {
        let name = match source {
            Source::Model(loaded) => loaded.name.clone(),
            Source::PhoneAnimator(_) => "phone animator".into(),
        };
        return Err(SpeechError::VertexModel(name));
    };
    if settings.intensity != 1.0 {
        let intensity = Intensity::new(settings.intensity).map_err(|e| failed(e.into()))?;
        intensity.scale_weights(&mut motion);
    }
    progress.report("done", 1.0);
    let mut clip = Clip::new(file_name(path), default_rig()?, motion, provenance);
    clip.audio = Some(audio);
    clip.audio_path = Some(path.to_path_buf());
    Ok(clip)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn samples_dir() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/samples")
    }

    #[test]
    fn without_model_or_timings_the_error_says_what_to_do() {
        let err = Source::choose(None, None, Path::new("talk.wav"))
            .err()
            .unwrap();
        let text = err.to_string();
        assert!(
            text.contains("talk.wav") && text.contains("talk.tsv"),
            "{text}"
        );
        assert!(text.contains("model"));
    }

    #[test]
    fn the_animator_runs_on_timings_and_says_so() {
        let wav = samples_dir().join("hello.wav");
        let audio = Arc::new(facetalk::audio::load_audio_16k(&wav).unwrap());
        let driver = Source::choose(None, Some(&wav.with_extension("tsv")), &wav).unwrap();
        let clip = animate_speech(
            &wav,
            audio,
            &driver,
            &SpeechSettings::default(),
            &Progress::default(),
        )
        .unwrap();
        assert!(clip.provenance.describe().contains("phone-driven animator"));
        assert!(clip.motion.frames.len() > 10);
        assert!(clip.audio.is_some());
        let jaw = clip.rig.target_index("jawOpen").unwrap();
        let peak = clip
            .rig_motion
            .frames
            .iter()
            .map(|f| f[jaw])
            .fold(0.0, f32::max);
        assert!(peak > 0.1, "the jaw moves: {peak}");
    }

    #[test]
    fn intensity_scales_and_clamps_as_the_cli_does() {
        let wav = samples_dir().join("hello.wav");
        let audio = Arc::new(facetalk::audio::load_audio_16k(&wav).unwrap());
        let source = Source::choose(None, Some(&wav.with_extension("tsv")), &wav).unwrap();
        let animate = |intensity| {
            let settings = SpeechSettings {
                intensity,
                ..SpeechSettings::default()
            };
            animate_speech(
                &wav,
                Arc::clone(&audio),
                &source,
                &settings,
                &Progress::default(),
            )
            .unwrap()
            .motion
        };
        let plain = animate(1.0);
        let mut expected = plain.clone();
        Intensity::new(2.5).unwrap().scale_weights(&mut expected);
        assert_eq!(animate(2.5), expected);
        assert!(
            expected
                .frames
                .iter()
                .flatten()
                .all(|w| (0.0..=1.0).contains(w))
        );
        assert_ne!(expected, plain);
    }
}
