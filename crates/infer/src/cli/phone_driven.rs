//! `facetalk animate --phones`: the phone-driven animator.

use std::path::Path;

use anyhow::{Context, Result, bail};
use facetalk_core::Motion;
use facetalk_infer::animator::STYLE_PRESETS;
use facetalk_infer::audio::load_audio_16k;
use facetalk_infer::{Prosody, Style, animate_phones, parse_phone_tsv};

/// Motion from phone timings, shaped by the loudness and pitch of `speech` if given.
pub fn animate(
    phones_path: &Path,
    speech: Option<&Path>,
    fps: f32,
    style: &str,
    seed: u64,
) -> Result<Motion> {
    let text = std::fs::read_to_string(phones_path)
        .with_context(|| format!("{}: cannot read phone timings", phones_path.display()))?;
    let phones = parse_phone_tsv(&text).with_context(|| format!("{}", phones_path.display()))?;
    let style = load_style(style)?;
    let prosody = match speech {
        Some(path) => {
            let audio = load_audio_16k(path)?;
            Some(
                Prosody::from_samples(&audio.samples, audio.sample_rate, fps)
                    .with_context(|| format!("{}: cannot analyse the speech", path.display()))?,
            )
        }
        None => None,
    };
    animate_phones(&phones, prosody.as_ref(), &style, fps, seed)
        .with_context(|| format!("{}: cannot animate", phones_path.display()))
}

/// A preset name, or a path to a JSON style file.
fn load_style(spec: &str) -> Result<Style> {
    if let Some(style) = Style::preset(spec) {
        return Ok(style);
    }
    let path = Path::new(spec);
    if !path.exists() {
        bail!(
            "unknown style `{spec}`: use a preset ({}) or a JSON style file",
            STYLE_PRESETS.join(", ")
        );
    }
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read the style", path.display()))?;
    let style: Style = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a valid style", path.display()))?;
    if let Err((field, value)) = style.validate() {
        bail!(
            "{}: style field `{field}` = {value} is out of range",
            path.display()
        );
    }
    Ok(style)
}
