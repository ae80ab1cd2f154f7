//! The options `animate` and `batch` share: what makes the motion and how it is finished.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use clap::Args;
use facetalk::intensity::Intensity;
use facetalk::{CodeTalkerMode, Driver, PhoneSettings, SpeechModel, load_style};

use super::animate::Finish;

/// How motion is made and written.
#[derive(Args, Clone, Debug)]
pub struct MotionOptions {
    /// A model directory: exported by facetalk's training (`model.json`), or converted from a
    /// CodeTalker or FaceFormer checkpoint by `training/convert_peer.py`.
    #[arg(long, value_name = "DIR")]
    pub model: Option<PathBuf>,
    /// Drive this glTF avatar (`.glb`) instead of the built-in head; its morph targets are
    /// matched to ARKit names.
    #[arg(long, value_name = "AVATAR.glb")]
    pub face: Option<PathBuf>,
    /// With `.npy` output: vertex positions (T×V×3) instead of blendshape weights.
    #[arg(long)]
    pub vertices: bool,
    /// Frames per second of phone-driven motion (a model has its own rate).
    #[arg(long, default_value_t = 30.0)]
    pub fps: f32,
    /// Phone-driven: a style preset (see `facetalk info`; default `neutral`) or a JSON file of
    /// style parameters. With a model: a style name or index (default `neutral`), or for a
    /// converted model the index of the training subject whose style to use (default 0).
    #[arg(long)]
    pub style: Option<String>,
    /// With `--model`: blend two training subjects' styles, `FIRST:SECOND:WEIGHT`.
    #[arg(long, value_name = "A:B:W", requires = "model")]
    pub style_mix: Option<String>,
    /// With a CodeTalker model: `exact` (as the official code) or `fast[:WINDOW]`.
    #[arg(long, default_value = "exact", requires = "model")]
    pub mode: String,
    /// Phone-driven: seed for blinks, gaze and other stochastic detail.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Scale the motion about the neutral face, X in (0, 3]: blendshape weights become
    /// clamp(w·X, 0, 1), vertex motion n + X·(p − n) about the neutral face n. Without it the
    /// motion is written as made.
    #[arg(long, value_name = "X", allow_negative_numbers = true)]
    pub intensity: Option<Intensity>,
}

impl MotionOptions {
    /// The model `--model` names, else the built-in one.
    pub fn load_model(&self) -> Result<SpeechModel> {
        match &self.model {
            Some(dir) => Ok(SpeechModel::from_path(dir)?),
            None => SpeechModel::builtin().context("the built-in model is damaged"),
        }
    }

    /// The driver: `model` with `--style`/`--style-mix` and `--mode`, or without one the
    /// phone-driven animator with `--style`, `--fps` and `--seed`.
    pub fn driver(&self, model: Option<SpeechModel>) -> Result<Driver> {
        match model {
            Some(model) => {
                let style = match &self.style_mix {
                    Some(mix) => model.style_mix(mix).context("--style-mix")?,
                    None => model.style(self.style.as_deref()).context("--style")?,
                };
                let mode = parse_mode(&self.mode)?;
                Ok(Driver::Model {
                    model: Arc::new(model),
                    style,
                    mode,
                })
            }
            None => Ok(Driver::Phones(PhoneSettings {
                style: load_style(self.style.as_deref().unwrap_or("neutral"))?,
                fps: self.fps,
                seed: self.seed,
            })),
        }
    }

    /// How every motion is finished and written.
    pub fn finish(&self) -> Finish {
        Finish {
            face: self.face.clone(),
            vertices: self.vertices,
            intensity: self.intensity,
        }
    }
}

/// Parses `--mode exact|fast[:WINDOW]`.
pub fn parse_mode(mode: &str) -> Result<CodeTalkerMode> {
    match mode.split_once(':') {
        None if mode == "exact" => Ok(CodeTalkerMode::Exact),
        None if mode == "fast" => Ok(CodeTalkerMode::fast()),
        Some(("fast", window)) => {
            let window: usize = window
                .parse()
                .with_context(|| format!("--mode `{mode}`: `{window}` is not a frame count"))?;
            if window < 2 {
                bail!("--mode `{mode}`: the window must be at least 2 frames");
            }
            Ok(CodeTalkerMode::Fast { window })
        }
        _ => bail!("--mode `{mode}`: use exact, fast or fast:WINDOW"),
    }
}
