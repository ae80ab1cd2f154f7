//! One animation, from speech and/or phone timings to an output file: what `facetalk animate`
//! does once and `facetalk batch` does per file. The library does the work
//! ([`Driver::animate`], [`write_prediction`]); this reads the inputs and names them in errors.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use facetalk::audio::load_audio_16k;
use facetalk::export::write::{OutputFormat, Target, write_prediction};
use facetalk::intensity::Intensity;
use facetalk::{Driver, PhoneTimings, Speech};

/// How every motion is finished and written.
pub struct Finish {
    /// Drive this avatar instead of the built-in head.
    pub face: Option<PathBuf>,
    /// `.npy` of vertex positions rather than weights.
    pub vertices: bool,
    /// Motion scale about the neutral face (`None`: the motion as made).
    pub intensity: Option<Intensity>,
}

/// One animation to make.
pub struct Job<'a> {
    /// The speech, if any.
    pub speech: Option<&'a Path>,
    /// Phone timings (for the phone-driven animator).
    pub phones: Option<&'a Path>,
    /// The output.
    pub output: &'a Path,
    /// Its format.
    pub format: OutputFormat,
}

/// What was written.
pub struct Written {
    /// Motion frames.
    pub frames: usize,
    /// Their rate.
    pub fps: f32,
    /// Notes for the user (an avatar's retargeting, a WAV not rewritten).
    pub notes: Vec<String>,
}

/// Makes and writes one animation.
pub fn animate(job: &Job<'_>, driver: &Driver, finish: &Finish) -> Result<Written> {
    let audio = job.speech.map(load_audio_16k).transpose()?;
    let speech = job
        .speech
        .zip(audio.as_ref())
        .map(|(path, audio)| Speech { path, audio });
    // `main` and `batch` give each driver its input; the library names what is missing.
    let phones = match (driver, job.phones) {
        (Driver::Phones(_), Some(path)) => Some(PhoneTimings::load(path)?),
        _ => None,
    };
    let animated = driver.animate(speech, phones.as_ref(), &mut |_, _| {});
    // The animator's errors name the timing file already; a model's name the speech here.
    let mut prediction = match speech {
        Some(s) if driver.needs_audio() => {
            animated.with_context(|| format!("{}: cannot animate", s.path.display()))?
        }
        _ => animated?,
    };
    let model = driver.speech_model().map(|m| m.as_ref());
    if let Some(intensity) = finish.intensity {
        prediction.scale(intensity, model.and_then(|m| m.neutral()));
    }
    let target = Target {
        output: job.output,
        face: finish.face.as_deref(),
        vertices: finish.vertices,
    };
    let notes = write_prediction(&prediction, model, job.format, &target, speech)?;
    Ok(Written {
        frames: prediction.frame_count(),
        fps: prediction.fps(),
        notes,
    })
}
