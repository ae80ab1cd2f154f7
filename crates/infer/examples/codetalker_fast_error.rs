//! Measures CodeTalker's fast mode against the exact one on a converted model:
//!
//! ```text
//! cargo run --release -p facetalk --example codetalker_fast_error -- \
//!     MODEL_DIR SPEECH.wav SECONDS WINDOW[,WINDOW…]
//! ```
//!
//! The 16 kHz WAV is repeated or cut to `SECONDS`. For each window it prints two errors of the
//! fed-back frame decode: *teacher-forced* (the windowed and the exact decode of the same exact code
//! prefix, at every step once the prefix exceeds the window: the approximation itself) and
//! *closed-loop* (the final motion of a whole fast run against the exact run, where a changed code
//! changes everything after it), with the times of each run.

use std::process::ExitCode;
use std::time::Instant;

use facetalk::audio::load_audio_16k;
use facetalk::models::audio::normalize;
use facetalk::models::codetalker::CodeTalkerTrace;
use facetalk::models::{CodeTalkerMode, PeerModel, PeerNet, StyleSelection};
use facetalk_core::Tensor;

fn mean_abs(values: impl Iterator<Item = f32>) -> f64 {
    let (sum, count) = values.fold((0.0f64, 0usize), |(s, n), v| {
        (s + f64::from(v.abs()), n + 1)
    });
    sum / count.max(1) as f64
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [dir, wav, seconds, windows] = &args[..] else {
        return Err(
            "usage: codetalker_fast_error MODEL_DIR SPEECH.wav SECONDS WINDOW[,WINDOW…]".into(),
        );
    };
    let seconds: f64 = seconds.parse().map_err(|e| format!("SECONDS: {e}"))?;
    let windows: Vec<usize> = windows
        .split(',')
        .map(|w| w.parse().map_err(|e| format!("WINDOW {w:?}: {e}")))
        .collect::<Result<_, String>>()?;
    let model = PeerModel::load(dir).map_err(|e| e.to_string())?;
    let PeerNet::CodeTalker(net) = model.net() else {
        return Err(format!("{dir} is not a CodeTalker model"));
    };
    let clip = load_audio_16k(wav.as_ref())
        .map_err(|e| e.to_string())?
        .samples;
    if clip.is_empty() {
        return Err(format!("{wav} has no samples"));
    }
    let samples: Vec<f32> = clip
        .iter()
        .cycle()
        .take((seconds * 16_000.0) as usize)
        .copied()
        .collect();
    let input = normalize(&samples);
    let style = StyleSelection::Subject(0);
    let forward = |mode| -> Result<(CodeTalkerTrace, f64), String> {
        let started = Instant::now();
        let trace = net
            .forward(&input, &style, mode)
            .map_err(|e| e.to_string())?;
        Ok((trace, started.elapsed().as_secs_f64()))
    };
    let (exact, exact_secs) = forward(CodeTalkerMode::Exact)?;
    let frames = exact.offsets.shape()[0];
    println!(
        "{frames} frames; exact {exact_secs:.2} s; mean |offset| {:.3e}",
        mean_abs(exact.offsets.data().iter().copied())
    );
    let vq = net.autoencoder();
    let fq = vq.config().face_quan_num;
    for window in windows {
        let mut windowed = vq.prefix_decoder(Some(window));
        let mut reference = vq.prefix_decoder(None);
        let (mut max, mut diffs) = (0.0f32, Vec::new());
        for t in 0..frames {
            let codes = vq
                .codebook()
                .lookup(&exact.code_indices[t * fq..(t + 1) * fq])
                .map_err(|e| e.to_string())?;
            windowed.push(codes.data()).map_err(|e| e.to_string())?;
            reference.push(codes.data()).map_err(|e| e.to_string())?;
            let approx = windowed.last_frame().map_err(|e| e.to_string())?;
            if t >= window {
                let want = reference.last_frame().map_err(|e| e.to_string())?;
                for (a, b) in approx.iter().zip(&want) {
                    max = max.max((a - b).abs());
                    diffs.push(a - b);
                }
            }
        }
        let (fast, fast_secs) = forward(CodeTalkerMode::Fast { window })?;
        let mut delta: Tensor = fast.offsets.clone();
        delta.scale(-1.0);
        delta
            .add_assign(&exact.offsets)
            .map_err(|e| e.to_string())?;
        let same = fast
            .code_indices
            .iter()
            .zip(&exact.code_indices)
            .filter(|(a, b)| a == b)
            .count();
        println!(
            "window {window}: teacher-forced max |Δ| {max:.3e} mean |Δ| {:.3e}; closed-loop max \
             |Δ| {:.3e} mean |Δ| {:.3e}, codes equal {:.1}%; fast {fast_secs:.2} s",
            mean_abs(diffs.into_iter()),
            fast.offsets
                .max_abs_diff(&exact.offsets)
                .map_err(|e| e.to_string())?,
            mean_abs(delta.data().iter().copied()),
            100.0 * same as f64 / exact.code_indices.len().max(1) as f64,
        );
    }
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("codetalker_fast_error: {e}");
            ExitCode::FAILURE
        }
    }
}
