//! What turns speech into motion: a [`SpeechModel`] on the audio, or the phone-driven animator on
//! phone timings (shaped by the audio's loudness and pitch when there is audio). The CLI, the
//! player and the engine plugins drive motion through [`Driver`], so each front end only reads
//! its inputs and shows or writes the result.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::Error;
use crate::animator::{
    PhoneSegment, Prosody, STYLE_PRESETS, Style, animate_phones, parse_phone_tsv,
};
use crate::audio::Audio;
use crate::models::{CodeTalkerMode, StyleSelection};
use crate::speech_model::{Prediction, SpeechModel};

/// Speech given to a driver: its decoded audio and the file it came from (named in errors and
/// recorded in outputs).
#[derive(Clone, Copy, Debug)]
pub struct Speech<'a> {
    /// The file.
    pub path: &'a Path,
    /// Its samples.
    pub audio: &'a Audio,
}

/// Phone timings read from a file: `start<TAB>end<TAB>phone` lines (ARPAbet, seconds).
#[derive(Clone, Debug, PartialEq)]
pub struct PhoneTimings {
    /// The file, named in errors.
    pub path: PathBuf,
    /// The segments, in time order.
    pub segments: Vec<PhoneSegment>,
}

impl PhoneTimings {
    /// Reads and parses `path`.
    pub fn load(path: &Path) -> Result<Self, Error> {
        let text = std::fs::read_to_string(path).map_err(|cause| Error::Read {
            path: path.to_path_buf(),
            what: "phone timings",
            cause,
        })?;
        Self::parse(&text, path)
    }

    /// Parses the text of a timing file; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self, Error> {
        let segments = parse_phone_tsv(text).map_err(|cause| Error::PhoneTimings {
            path: path.to_path_buf(),
            cause,
        })?;
        Ok(Self {
            path: path.to_path_buf(),
            segments,
        })
    }
}

/// How the phone-driven animator runs.
#[derive(Clone, Debug, PartialEq)]
pub struct PhoneSettings {
    /// The style.
    pub style: Style,
    /// Frames per second.
    pub fps: f32,
    /// Seed of blinks, gaze and other stochastic detail.
    pub seed: u64,
}

impl Default for PhoneSettings {
    fn default() -> Self {
        Self {
            style: Style::neutral(),
            fps: 30.0,
            seed: 0,
        }
    }
}

/// A style preset by name (see [`STYLE_PRESETS`]), or else a JSON file of style parameters.
pub fn load_style(spec: &str) -> Result<Style, Error> {
    if let Some(style) = Style::preset(spec) {
        return Ok(style);
    }
    let path = Path::new(spec);
    if !path.exists() {
        return Err(Error::Style(format!(
            "unknown style `{spec}`: use a preset ({}) or a JSON style file",
            STYLE_PRESETS.join(", ")
        )));
    }
    let text = std::fs::read_to_string(path).map_err(|cause| Error::Read {
        path: path.to_path_buf(),
        what: "the style",
        cause,
    })?;
    let style: Style = serde_json::from_str(&text)
        .map_err(|e| Error::Style(format!("{}: not a valid style: {e}", path.display())))?;
    if let Err((field, value)) = style.validate() {
        return Err(Error::Style(format!(
            "{}: style field `{field}` = {value} is out of range",
            path.display()
        )));
    }
    Ok(style)
}

/// What makes the motion.
///
/// ```
/// use std::path::Path;
/// use std::sync::Arc;
/// use facetalk::{Driver, PhoneTimings, SpeechModel};
///
/// // The phone-driven animator on timings from a TTS engine.
/// let tsv = "0.00\t0.10\tsil\n0.10\t0.25\tM\n0.25\t0.50\tAA\n0.50\t0.70\tsil\n";
/// let phones = PhoneTimings::parse(tsv, Path::new("ma.tsv"))?;
/// let motion = Driver::phones().animate(None, Some(&phones), &mut |_, _| {})?;
/// assert_eq!(motion.fps(), 30.0);
///
/// // The built-in model on audio.
/// let model = Arc::new(SpeechModel::builtin()?);
/// let driver = Driver::model(model)?;
/// assert!(driver.needs_audio());
/// # Ok::<(), facetalk::Error>(())
/// ```
#[derive(Clone, Debug)]
#[non_exhaustive]
pub enum Driver {
    /// A speech model (every input needs speech).
    Model {
        /// The model.
        model: Arc<SpeechModel>,
        /// The style, or a blend of two training subjects' styles.
        style: StyleSelection,
        /// CodeTalker's decoding mode.
        mode: CodeTalkerMode,
    },
    /// The phone-driven animator (every input needs phone timings).
    Phones(PhoneSettings),
}

impl Driver {
    /// `model` with its default style ([`SpeechModel::style`]`(None)`), exact decoding.
    pub fn model(model: Arc<SpeechModel>) -> Result<Self, Error> {
        let style = model.style(None)?;
        Ok(Self::Model {
            model,
            style,
            mode: CodeTalkerMode::Exact,
        })
    }

    /// The phone-driven animator with the neutral style at 30 fps.
    pub fn phones() -> Self {
        Self::Phones(PhoneSettings::default())
    }

    /// Whether the driver needs the speech audio (a model) rather than phone timings.
    pub fn needs_audio(&self) -> bool {
        matches!(self, Self::Model { .. })
    }

    /// The model, if the driver is one.
    pub fn speech_model(&self) -> Option<&Arc<SpeechModel>> {
        match self {
            Self::Model { model, .. } => Some(model),
            Self::Phones(_) => None,
        }
    }

    /// The motion for `speech` and/or `phones`, calling `on_progress(frames done, frames in
    /// all)` as a model decodes.
    pub fn animate(
        &self,
        speech: Option<Speech<'_>>,
        phones: Option<&PhoneTimings>,
        on_progress: &mut dyn FnMut(usize, usize),
    ) -> Result<Prediction, Error> {
        match self {
            Self::Phones(settings) => {
                let Some(phones) = phones else {
                    return Err(Error::Unsupported(
                        "the phone-driven animator needs phone timings".into(),
                    ));
                };
                let prosody = match speech {
                    Some(speech) => Some(
                        Prosody::from_samples(
                            &speech.audio.samples,
                            speech.audio.sample_rate,
                            settings.fps,
                        )
                        .map_err(|cause| Error::Prosody {
                            path: speech.path.to_path_buf(),
                            cause,
                        })?,
                    ),
                    None => None,
                };
                let motion = animate_phones(
                    &phones.segments,
                    prosody.as_ref(),
                    &settings.style,
                    settings.fps,
                    settings.seed,
                )
                .map_err(|cause| Error::Animator {
                    path: phones.path.clone(),
                    cause,
                })?;
                on_progress(motion.frames.len(), motion.frames.len());
                Ok(Prediction::Blendshapes(motion))
            }
            Self::Model { model, style, mode } => {
                let Some(speech) = speech else {
                    return Err(Error::Unsupported(
                        "a speech model needs the speech to animate".into(),
                    ));
                };
                model.animate(speech.audio, style, *mode, on_progress)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn styles_come_from_presets_or_files() {
        assert_eq!(load_style("neutral").unwrap(), Style::neutral());
        let err = load_style("no-such-style").unwrap_err().to_string();
        assert!(
            err.contains("no-such-style") && err.contains("expressive"),
            "{err}"
        );
        let dir = tempfile::tempdir().unwrap();
        let bad = dir.path().join("bad.json");
        std::fs::write(&bad, r#"{"smile": 3.0}"#).unwrap();
        let err = load_style(bad.to_str().unwrap()).unwrap_err().to_string();
        assert!(err.contains("bad.json") && err.contains("smile"), "{err}");
    }

    #[test]
    fn each_driver_asks_for_its_input() {
        let err = Driver::phones()
            .animate(None, None, &mut |_, _| {})
            .unwrap_err();
        assert!(err.to_string().contains("phone timings"), "{err}");
        let driver = Driver::model(Arc::new(SpeechModel::builtin().unwrap())).unwrap();
        let err = driver.animate(None, None, &mut |_, _| {}).unwrap_err();
        assert!(err.to_string().contains("speech"), "{err}");
    }

    #[test]
    fn bad_timings_name_the_file_and_line() {
        let err = PhoneTimings::parse("0.0\t0.1\n", Path::new("talk.tsv")).unwrap_err();
        let text = err.to_string();
        assert!(
            text.contains("talk.tsv") && text.contains("line 1"),
            "{text}"
        );
        let err = PhoneTimings::load(Path::new("/no/such/talk.tsv")).unwrap_err();
        assert!(err.to_string().contains("/no/such/talk.tsv"));
    }
}
