//! Embedding facetalk in an application: load the built-in model (or a model directory), animate
//! a speech file offline, then feed the same audio at its own sample rate to a live
//! [`SpeechSession`] in small chunks (as a microphone or a TTS engine would deliver it), print
//! each frame as it becomes final, and compare the live frames with the offline ones.
//!
//! ```sh
//! cargo run --release -p facetalk --example embed -- [MODEL_DIR] [SPEECH] [CHUNK_MS]
//! ```
//!
//! Defaults: the built-in model (pass `-` to keep it while giving SPEECH),
//! `assets/samples/hello.wav` and 20 ms chunks. At 16 kHz the live frames equal the offline ones
//! to the bit; at other rates the two resample differently (whole file against chunks), so they
//! differ by the resampler's rounding.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

use facetalk::audio::{Audio, load_audio_16k};
use facetalk::{CodeTalkerMode, Error, Prediction, SpeechModel, SpeechSession};

/// `name value` for the three largest weights of a frame.
fn strongest(names: &[String], frame: &[f32]) -> String {
    let mut order: Vec<usize> = (0..frame.len()).collect();
    order.sort_by(|&a, &b| frame[b].abs().total_cmp(&frame[a].abs()));
    order
        .iter()
        .take(3)
        .map(|&i| format!("{} {:+.3}", names[i], frame[i]))
        .collect::<Vec<_>>()
        .join(", ")
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("error: {message}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let model_dir = args.first().filter(|a| *a != "-").map(PathBuf::from);
    let speech = args
        .get(1)
        .map_or_else(|| root.join("assets/samples/hello.wav"), PathBuf::from);
    let chunk_ms: f64 = match args.get(2) {
        Some(v) => v
            .parse()
            .map_err(|_| format!("CHUNK_MS `{v}` is not a number"))?,
        None => 20.0,
    };
    if chunk_ms.is_nan() || chunk_ms <= 0.0 {
        return Err("CHUNK_MS must be positive".into());
    }
    let text = |e: Error| e.to_string();

    let model = Arc::new(match &model_dir {
        Some(dir) => SpeechModel::from_path(dir).map_err(text)?,
        None => SpeechModel::builtin().map_err(text)?,
    });
    let style = model.style(None).map_err(text)?;
    // Decoded at 16 kHz: the file's own rate is not kept, so the live half below feeds a
    // 16 kHz microphone. A game would pass its device's rate to `session`.
    let audio: Audio = load_audio_16k(&speech).map_err(|e| e.to_string())?;

    // Offline: the whole utterance at once.
    let Prediction::Blendshapes(motion) = model
        .animate(&audio, &style, CodeTalkerMode::Exact, &mut |_, _| {})
        .map_err(|e| format!("{}: cannot animate: {e}", speech.display()))?
    else {
        return Err("a vertex model; this example prints ARKit weights".into());
    };
    println!(
        "offline: {} frames at {} fps from {:.2} s of audio",
        motion.frames.len(),
        motion.fps,
        audio.duration_secs()
    );

    // Live: the same audio in chunks, each frame printed when it is final.
    let mut session: SpeechSession = match model.session(&style, audio.sample_rate) {
        Ok(session) => session,
        Err(why) => {
            println!("this model does not stream: {why}");
            return Ok(());
        }
    };
    println!(
        "streaming in {chunk_ms} ms chunks; a frame is final {:.1} ms after its time at most",
        session.lookahead_ms()
    );
    let chunk = ((chunk_ms * f64::from(audio.sample_rate) / 1000.0).round() as usize).max(1);
    let names = Arc::clone(session.names());
    let mut live = Vec::new();
    let mut heard = 0usize;
    for piece in audio.samples.chunks(chunk) {
        heard += piece.len();
        for frame in session.push(piece).map_err(text)? {
            println!(
                "frame {:4} ({:6.3} s) final after {:6.3} s of audio: {}",
                frame.index,
                frame.time_secs,
                heard as f64 / f64::from(audio.sample_rate),
                strongest(&names, &frame.weights)
            );
            live.push(frame.weights);
        }
    }
    for frame in session.finish().map_err(text)? {
        println!(
            "frame {:4} ({:6.3} s) final at the end: {}",
            frame.index,
            frame.time_secs,
            strongest(&names, &frame.weights)
        );
        live.push(frame.weights);
    }
    if live != motion.frames {
        return Err("the live frames differ from the offline frames".into());
    }
    println!(
        "streamed {} frames: identical to the offline frames",
        live.len()
    );
    Ok(())
}
