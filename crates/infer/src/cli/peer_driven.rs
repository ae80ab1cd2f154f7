//! `facetalk animate SPEECH --model DIR`: a converted CodeTalker or FaceFormer checkpoint.

use std::path::Path;

use anyhow::{Context, Result, bail};
use facetalk_infer::audio::load_audio_16k;
use facetalk_infer::models::{CodeTalkerMode, PeerModel, StyleSelection, VertexMotion};

/// How the model's speaking style is chosen on the command line.
pub struct StyleArgs<'a> {
    /// `--style N`: a training subject's index.
    pub subject: &'a str,
    /// `--style-mix A:B:W`: `W·style(A) + (1 − W)·style(B)`.
    pub mix: Option<&'a str>,
}

impl StyleArgs<'_> {
    fn selection(&self) -> Result<StyleSelection> {
        if let Some(mix) = self.mix {
            let parts: Vec<&str> = mix.split(':').collect();
            let [a, b, w] = parts[..] else {
                bail!("--style-mix `{mix}`: expected FIRST:SECOND:WEIGHT, e.g. 0:3:0.5");
            };
            let parse = |s: &str| {
                s.parse::<usize>()
                    .with_context(|| format!("--style-mix: `{s}` is not a subject index"))
            };
            let weight: f32 = w
                .parse()
                .with_context(|| format!("--style-mix: `{w}` is not a weight"))?;
            return Ok(StyleSelection::Mix {
                first: parse(a)?,
                second: parse(b)?,
                weight,
            });
        }
        let index = self.subject.parse::<usize>().with_context(|| {
            format!(
                "--style `{}`: a converted model's style is a training-subject index (see `facetalk info --model DIR`)",
                self.subject
            )
        })?;
        Ok(StyleSelection::Subject(index))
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

/// Vertex motion predicted from `speech` by the model in `model_dir`.
pub fn animate(
    model_dir: &Path,
    speech: &Path,
    style: &StyleArgs<'_>,
    mode: CodeTalkerMode,
) -> Result<VertexMotion> {
    let model = PeerModel::load(model_dir)?;
    let audio = load_audio_16k(speech)?;
    model
        .predict(&audio.samples, style.selection()?, mode)
        .with_context(|| format!("{}: cannot animate", speech.display()))
}

/// Prints a converted model's architecture and styles.
pub fn info(model_dir: &Path) -> Result<()> {
    let model = PeerModel::load(model_dir)?;
    let config = model.config();
    println!("model: {}", model_dir.display());
    println!("{config:#?}");
    println!("vertices: {}", model.template().len() / 3);
    Ok(())
}
