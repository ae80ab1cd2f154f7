//! One type for every speech model facetalk runs: the built-in default, a model exported by
//! facetalk's training (`model.json`), or a CodeTalker/FaceFormer checkpoint converted by
//! `training/convert_peer.py` (`config.json`). The CLI, the player, the examples and the engine
//! plugins all load and run models through it.

use std::path::Path;
use std::sync::Arc;

use facetalk_core::{Motion, Weights};

use crate::Error;
use crate::assets;
use crate::audio::{Audio, MODEL_SAMPLE_RATE};
use crate::intensity::Intensity;
use crate::models::two_stage::config::{ModelConfig, MotionSpace};
use crate::models::two_stage::{Animation, TwoStageModel};
use crate::models::{CodeTalkerMode, PeerModel, StyleSelection, VertexMotion};
use crate::resample::Resampler;
use crate::session::SpeechSession;

/// A loaded speech model.
///
/// ```
/// use facetalk::SpeechModel;
///
/// let model = SpeechModel::builtin()?;
/// assert_eq!(model.fps(), 30.0);
/// assert!(model.styles().iter().any(|s| s == "neutral"));
/// # Ok::<(), facetalk::Error>(())
/// ```
#[derive(Debug)]
#[non_exhaustive]
pub enum SpeechModel {
    /// facetalk's own two-stage (or `no_codebook`) model: the built-in default or an export.
    TwoStage(Box<TwoStageModel>),
    /// A converted CodeTalker or FaceFormer checkpoint (vertex motion on its template).
    Peer(Box<PeerModel>),
}

/// What a model predicts for one utterance.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum Prediction {
    /// ARKit blendshape motion (facetalk's ARKit models).
    Blendshapes(Motion),
    /// Vertex motion: positions with the template added (converted peers), or offsets from the
    /// template (facetalk's vertex-space models); see [`SpeechModel::neutral`].
    Vertices(VertexMotion),
}

impl Prediction {
    /// Motion frames.
    pub fn frame_count(&self) -> usize {
        match self {
            Self::Blendshapes(m) => m.frames.len(),
            Self::Vertices(v) => v.frame_count(),
        }
    }

    /// Frames per second.
    pub fn fps(&self) -> f32 {
        match self {
            Self::Blendshapes(m) => m.fps,
            Self::Vertices(v) => v.fps,
        }
    }

    /// Scales the motion about the neutral face ([`Intensity`]): weights clamped to [0, 1],
    /// vertex positions about `neutral` (the model's [`SpeechModel::neutral`]; `None` for offsets).
    pub fn scale(&mut self, intensity: Intensity, neutral: Option<&[f32]>) {
        match self {
            Self::Blendshapes(m) => intensity.scale_weights(m),
            Self::Vertices(v) => intensity.scale_vertices(&mut v.positions, neutral),
        }
    }
}

/// The neutral mesh a vertex model moves: the template positions (`[V, 3]` flattened) and, if
/// known, its triangles.
#[derive(Clone, Copy, Debug)]
pub struct VertexTopology<'a> {
    /// The template the predicted positions move about.
    pub template: &'a [f32],
    /// Three vertex indices per triangle, if the model directory holds them.
    pub triangles: Option<&'a [u32]>,
}

impl SpeechModel {
    /// The default model every install carries (`assets/model`, model card beside it): speech →
    /// ARKit-52 weights at 30 fps, streamable.
    pub fn builtin() -> Result<Self, Error> {
        Ok(Self::TwoStage(Box::new(assets::default_model()?)))
    }

    /// Loads the model directory `dir`: facetalk's own export if it holds `model.json`, else a
    /// converted peer (`config.json`). Every tensor's name and shape is checked.
    pub fn from_path(dir: impl AsRef<Path>) -> Result<Self, Error> {
        let dir = dir.as_ref();
        if dir.join("model.json").is_file() {
            Ok(Self::TwoStage(Box::new(TwoStageModel::load(dir)?)))
        } else {
            Ok(Self::Peer(Box::new(PeerModel::load(dir)?)))
        }
    }

    /// A model exported by facetalk's training, from the text of its `model.json` and the bytes
    /// of its safetensors file (a Whisper front end's weights must be inside it, as in every
    /// export). `name` identifies the model in errors.
    pub fn from_bytes(config_json: &str, weights: Vec<u8>, name: &str) -> Result<Self, Error> {
        let config = ModelConfig::from_json(config_json, Path::new(&format!("{name}/model.json")))?;
        let weights = Weights::from_bytes(weights, name)?;
        Ok(Self::TwoStage(Box::new(TwoStageModel::from_parts(
            config, &weights,
        )?)))
    }

    /// Motion frames per second.
    pub fn fps(&self) -> f32 {
        match self {
            Self::TwoStage(m) => m.config().fps as f32,
            Self::Peer(m) => m.config().fps,
        }
    }

    /// The styles the model can speak in: facetalk's style names, or a peer's training subjects
    /// (chosen by index).
    pub fn styles(&self) -> &[String] {
        match self {
            Self::TwoStage(m) => &m.config().styles,
            Self::Peer(m) => &m.config().train_subjects,
        }
    }

    /// The ARKit blendshape names of each predicted frame, in order (`None` for vertex models).
    pub fn blendshape_names(&self) -> Option<&[String]> {
        match self {
            Self::TwoStage(m) if m.config().motion_space == MotionSpace::Arkit52 => {
                m.config().blendshape_names.as_deref()
            }
            _ => None,
        }
    }

    /// The style `spec` names — for facetalk's models a style name or index (`None`: `neutral`
    /// if the model has it, else the first); for converted peers a training-subject index
    /// (`None`: 0).
    pub fn style(&self, spec: Option<&str>) -> Result<StyleSelection, Error> {
        let styles = self.styles();
        match self {
            Self::TwoStage(_) => {
                let name = spec.unwrap_or("neutral");
                styles
                    .iter()
                    .position(|s| s == name)
                    .or_else(|| match spec {
                        None => Some(0),
                        Some(s) => s.parse::<usize>().ok().filter(|&i| i < styles.len()),
                    })
                    .map(StyleSelection::Subject)
                    .ok_or_else(|| {
                        Error::Style(format!(
                            "style `{name}`: the model's styles are {}",
                            styles.join(", ")
                        ))
                    })
            }
            Self::Peer(_) => {
                let subject = spec.unwrap_or("0");
                let index = subject.parse::<usize>().map_err(|_| {
                    Error::Style(format!(
                        "style `{subject}`: a converted model's style is a training-subject index (0 to {})",
                        styles.len().saturating_sub(1)
                    ))
                })?;
                let selection = StyleSelection::Subject(index);
                selection.components(styles.len())?;
                Ok(selection)
            }
        }
    }

    /// A blend of two training subjects' styles, `FIRST:SECOND:WEIGHT` (`W·style(A) + (1 −
    /// W)·style(B)`): converted CodeTalker/FaceFormer models only.
    pub fn style_mix(&self, mix: &str) -> Result<StyleSelection, Error> {
        if matches!(self, Self::TwoStage(_)) {
            return Err(mix_unsupported());
        }
        let parts: Vec<&str> = mix.split(':').collect();
        let [a, b, w] = parts[..] else {
            return Err(Error::Style(format!(
                "style mix `{mix}`: expected FIRST:SECOND:WEIGHT, e.g. 0:3:0.5"
            )));
        };
        let parse = |s: &str| {
            s.parse::<usize>()
                .map_err(|_| Error::Style(format!("style mix: `{s}` is not a subject index")))
        };
        let weight: f32 = w
            .parse()
            .map_err(|_| Error::Style(format!("style mix: `{w}` is not a weight")))?;
        let selection = StyleSelection::Mix {
            first: parse(a)?,
            second: parse(b)?,
            weight,
        };
        selection.components(self.styles().len())?;
        Ok(selection)
    }

    /// The name of `style` for display: a style name, a subject, or `A:B:W` for a mix.
    pub fn style_name(&self, style: &StyleSelection) -> String {
        match *style {
            StyleSelection::Subject(i) => self
                .styles()
                .get(i)
                .cloned()
                .unwrap_or_else(|| i.to_string()),
            StyleSelection::Mix {
                first,
                second,
                weight,
            } => format!("{first}:{second}:{weight}"),
        }
    }

    /// The motion the model predicts from `audio` (at any sample rate: resampled to 16 kHz
    /// first), calling `on_progress(frames done, frames in all)` as frames are decoded (facetalk's
    /// models; peers report once at the end). `mode` matters only for CodeTalker.
    pub fn animate(
        &self,
        audio: &Audio,
        style: &StyleSelection,
        mode: CodeTalkerMode,
        on_progress: &mut dyn FnMut(usize, usize),
    ) -> Result<Prediction, Error> {
        let resampled;
        let samples = if audio.sample_rate == MODEL_SAMPLE_RATE {
            &audio.samples
        } else {
            let mut resampler = Resampler::new(audio.sample_rate)?;
            resampler.push(audio.samples.iter().copied())?;
            let mut out = resampler.take();
            out.extend(resampler.finish()?);
            resampled = out;
            &resampled
        };
        match self {
            Self::TwoStage(model) => {
                let index = own_style_index(style)?;
                Ok(
                    match model.animate_with_progress(samples, index, on_progress)? {
                        Animation::Blendshapes(motion) => Prediction::Blendshapes(motion),
                        Animation::Vertices(v) => Prediction::Vertices(VertexMotion {
                            fps: v.fps,
                            vertex_count: v.vertex_count,
                            positions: v.offsets,
                        }),
                    },
                )
            }
            Self::Peer(model) => {
                let motion = model.predict(samples, *style, mode)?;
                on_progress(motion.frame_count(), motion.frame_count());
                Ok(Prediction::Vertices(motion))
            }
        }
    }

    /// A live session on this model: push samples at `sample_rate` as they arrive, get ARKit
    /// frames back as soon as they are final (see [`SpeechSession`]).
    pub fn session(
        self: &Arc<Self>,
        style: &StyleSelection,
        sample_rate: u32,
    ) -> Result<SpeechSession, Error> {
        SpeechSession::new(Arc::clone(self), style, sample_rate)
    }

    /// The neutral face that [`Prediction::Vertices`] moves about: the template (flattened
    /// `[V, 3]`) for a converted peer, whose positions include it; `None` for facetalk's vertex
    /// models, whose output is offsets from it.
    pub fn neutral(&self) -> Option<&[f32]> {
        match self {
            Self::TwoStage(_) => None,
            Self::Peer(model) => Some(model.template()),
        }
    }

    /// The template and triangles that [`Prediction::Vertices`] of a converted peer move (`None`
    /// for facetalk's own models).
    pub fn topology(&self) -> Option<VertexTopology<'_>> {
        match self {
            Self::TwoStage(_) => None,
            Self::Peer(model) => Some(VertexTopology {
                template: model.template(),
                triangles: model.faces(),
            }),
        }
    }

    /// The model's architecture and styles, for `facetalk info --model`.
    pub fn describe(&self) -> String {
        match self {
            Self::TwoStage(model) => format!("{:#?}", model.config()),
            Self::Peer(model) => format!(
                "{:#?}\nvertices: {}",
                model.config(),
                model.template().len() / 3
            ),
        }
    }
}

/// The style index of a selection for facetalk's own models, which have no style mixes.
pub(crate) fn own_style_index(style: &StyleSelection) -> Result<usize, Error> {
    match *style {
        StyleSelection::Subject(index) => Ok(index),
        StyleSelection::Mix { .. } => Err(mix_unsupported()),
    }
}

/// A style mix asked of a model that has none.
fn mix_unsupported() -> Error {
    Error::Style("a style mix applies to converted CodeTalker/FaceFormer models only".into())
}

impl From<TwoStageModel> for SpeechModel {
    fn from(model: TwoStageModel) -> Self {
        Self::TwoStage(Box::new(model))
    }
}

impl From<PeerModel> for SpeechModel {
    fn from(model: PeerModel) -> Self {
        Self::Peer(Box::new(model))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn styles_are_chosen_by_name_or_index_and_checked() {
        let model = SpeechModel::builtin().unwrap();
        let neutral = model.styles().iter().position(|s| s == "neutral").unwrap();
        assert_eq!(model.style(None).unwrap(), StyleSelection::Subject(neutral));
        assert_eq!(model.style(Some("0")).unwrap(), StyleSelection::Subject(0));
        let err = model.style(Some("grumpy")).unwrap_err().to_string();
        assert!(err.contains("grumpy") && err.contains("neutral"), "{err}");
        assert!(model.style_mix("0:1:0.5").is_err(), "own models do not mix");
        assert_eq!(
            model.style_name(&StyleSelection::Subject(neutral)),
            "neutral"
        );
    }

    #[test]
    fn from_bytes_gives_the_built_in_model() {
        let model = SpeechModel::from_bytes(
            assets::DEFAULT_MODEL_JSON,
            assets::DEFAULT_MODEL_WEIGHTS.to_vec(),
            "copy",
        )
        .unwrap();
        assert_eq!(
            model.blendshape_names().unwrap(),
            SpeechModel::builtin().unwrap().blendshape_names().unwrap()
        );
        let err = SpeechModel::from_bytes("{}", vec![1, 2, 3], "broken").unwrap_err();
        assert!(err.to_string().contains("broken"), "{err}");
    }

    #[test]
    fn any_sample_rate_is_resampled_first() {
        let model = SpeechModel::builtin().unwrap();
        let style = model.style(None).unwrap();
        let tone = |rate: u32| Audio {
            samples: (0..rate / 2)
                .map(|i| (i as f32 * 0.05).sin() * 0.3)
                .collect(),
            sample_rate: rate,
        };
        let at_16k = model
            .animate(&tone(16_000), &style, CodeTalkerMode::Exact, &mut |_, _| {})
            .unwrap();
        let at_48k = model
            .animate(&tone(48_000), &style, CodeTalkerMode::Exact, &mut |_, _| {})
            .unwrap();
        assert_eq!(at_16k.frame_count(), 15);
        assert_eq!(at_48k.frame_count(), 15, "half a second at either rate");
    }
}
