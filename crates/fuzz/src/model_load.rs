//! A model directory — facetalk's export (`model.json` + `model.safetensors`) or a converted
//! CodeTalker/FaceFormer (`config.json` + `model.safetensors` + `template.safetensors`) — loaded
//! with every name and shape check and, when it loads, run on a quarter second of speech: a model
//! and a prediction, or an error naming the problem.

use std::path::Path;
use std::sync::OnceLock;

use facetalk::SpeechModel;
use facetalk::audio::Audio;
use facetalk::models::CodeTalkerMode;

/// The input format: one byte (even: facetalk's model, odd: a converted peer), the config's
/// length (u32 LE) and text, the weights' length (u32 LE) and bytes, then the template's bytes.
pub fn pack(peer: bool, config: &[u8], weights: &[u8], template: &[u8]) -> Vec<u8> {
    let mut out = vec![u8::from(peer)];
    for part in [config, weights] {
        out.extend_from_slice(&(part.len() as u32).to_le_bytes());
        out.extend_from_slice(part);
    }
    out.extend_from_slice(template);
    out
}

/// Splits off a part prefixed by its u32 LE length.
fn part(data: &[u8]) -> Option<(&[u8], &[u8])> {
    let (len, rest) = data.split_first_chunk::<4>()?;
    let len = u32::from_le_bytes(*len) as usize;
    (len <= rest.len()).then(|| rest.split_at(len))
}

/// One folder for the whole run, refilled for each input.
fn folder() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| tempfile::tempdir().expect("a temporary folder"))
        .path()
}

/// Writes the packed directory (see [`pack`]) and loads it with [`check_dir`].
pub fn check(data: &[u8]) {
    if let Some(dir) = unpack(data) {
        // An error is a fine outcome: only a panic (or a hang, or a runaway allocation) is a bug.
        let _ = check_dir(dir);
    }
}

/// Writes the packed directory `data` (see [`pack`]) into the run's folder, which it returns;
/// `None` if `data` is not packed in that format.
pub fn unpack(data: &[u8]) -> Option<&'static Path> {
    let (&kind, rest) = data.split_first()?;
    let (config, rest) = part(rest)?;
    let (weights, template) = part(rest)?;
    let dir = folder();
    for entry in std::fs::read_dir(dir).expect("the folder") {
        std::fs::remove_file(entry.expect("an entry").path()).expect("removing a file");
    }
    let peer = kind % 2 == 1;
    let config_name = if peer { "config.json" } else { "model.json" };
    std::fs::write(dir.join(config_name), config).expect("writing the config");
    std::fs::write(dir.join("model.safetensors"), weights).expect("writing the weights");
    if peer {
        std::fs::write(dir.join("template.safetensors"), template).expect("writing the template");
    }
    Some(dir)
}

/// Loads the model in `dir` and, if it loads, animates a quarter second of a tone; the error
/// is the first step that refused.
pub fn check_dir(dir: &Path) -> Result<(), facetalk::Error> {
    let model = SpeechModel::from_path(dir)?;
    let audio = Audio {
        samples: (0..4000).map(|i| (i as f32 * 0.07).sin() * 0.3).collect(),
        sample_rate: 16_000,
    };
    let style = model.style(None)?;
    model.animate(
        &audio,
        &style,
        CodeTalkerMode::Fast { window: 8 },
        &mut |_, _| {},
    )?;
    Ok(())
}
