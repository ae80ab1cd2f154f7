//! Speed of the FaceFormer and CodeTalker ports at the official VOCASET sizes, against the
//! official `predict` run in the same session on the same machine.
//!
//! ```sh
//! cargo bench -p facetalk --bench peers -- --official DIR [--official-python PY]
//!     [--seconds 5,20] [--threads 1,2] [--models faceformer,codetalker] [--modes exact,fast]
//!     [--work DIR]
//! ```
//!
//! `DIR` holds checkouts of `EvelynFan/FaceFormer` and `Doubiiu/CodeTalker` (as `DIR/FaceFormer`,
//! `DIR/CodeTalker`), run unmodified by `training/bench_peers.py` with `PY` (default
//! `$OFFICIAL_PYTHON`, else `python3`), a Python with torch and the `transformers` both pin
//! (docs/peers.md says how to make one). On its first run in `--work` (default
//! `target/peer-bench`) that script builds both models at the official sizes with seeded random
//! weights, saves them as the official training code does and converts them with
//! `convert_peer.py`; later runs reuse them.
//!
//! The speech is `assets/samples/hello.wav` repeated to each length, written as a 16-bit WAV
//! that both sides read. Each measurement runs in its own process: the official `predict` with
//! `torch.set_num_threads(N)`, and the port (this binary with `--child`) on a rayon pool of N
//! threads. Printed per model, mode, length and thread count: wall seconds of `predict` (model
//! loading excluded), the ratio official / port, the port's multiply-adds and its arithmetic
//! floor (those multiply-adds at one core's measured FMA peak on every thread) with the share of
//! it the port reaches, peak resident memory of each process, and, at the first thread count,
//! the port's largest and mean absolute difference from the official prediction.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

mod common;

use common::{
    arg, fma_peak, list, load_average, machine, process_cpu_seconds, repo_root, run_json,
    status_kib,
};
use facetalk::audio::load_audio_16k;
use facetalk::models::{CodeTalkerMode, PeerModel, StyleSelection};
use facetalk_core::ops::multiply_adds;
use serde_json::{Value, json};

const SAMPLE_RATE: usize = 16000;
const MODELS: [&str; 2] = ["faceformer", "codetalker"];

/// One run of the port in this process, printed as a JSON line.
fn child(args: &[String]) {
    let threads: usize = arg(args, "--threads").expect("--threads").parse().unwrap();
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()
        .expect("a rayon pool");
    let model = PeerModel::load(arg(args, "--model").expect("--model")).expect("the model");
    let audio = load_audio_16k(Path::new(&arg(args, "--audio").expect("--audio")))
        .expect("the benchmark audio")
        .samples;
    let mode = match arg(args, "--mode").as_deref() {
        Some("exact") => CodeTalkerMode::Exact,
        Some("fast") => CodeTalkerMode::fast(),
        other => panic!("--mode exact|fast, got {other:?}"),
    };
    let (start, start_cpu, start_macs) = (Instant::now(), process_cpu_seconds(), multiply_adds());
    let motion = model
        .predict(&audio, StyleSelection::Subject(0), mode)
        .expect("predict");
    let seconds = start.elapsed().as_secs_f64();
    let cpu_seconds = process_cpu_seconds() - start_cpu;
    let mut result = json!({
        "seconds": seconds, "cpu_seconds": cpu_seconds, "frames": motion.frame_count(),
        "hwm_kib": status_kib("VmHWM:"), "multiply_adds": multiply_adds() - start_macs,
    });
    if let Some(reference) = arg(args, "--compare") {
        let file = std::fs::File::open(&reference).expect("the official prediction");
        let official: Vec<f32> = npyz::NpyFile::new(file)
            .and_then(|f| f.into_vec())
            .expect("an official prediction .npy");
        let ours = motion.positions.iter().flatten();
        let (mut max, mut sum) = (0.0f64, 0.0f64);
        for (a, b) in ours.zip(&official) {
            let d = f64::from((a - b).abs());
            max = max.max(d);
            sum += d;
        }
        result["same_shape"] = json!(official.len() == motion.positions.len() * 3);
        result["max_abs_diff"] = json!(max);
        result["mean_abs_diff"] = json!(sum / official.len().max(1) as f64);
    }
    println!("{result}");
}

/// `hello.wav` repeated to `seconds`, as 16 kHz 16-bit PCM.
fn write_speech(path: &Path, clip: &[f32], seconds: f64) {
    let spec = hound::WavSpec {
        channels: 1,
        sample_rate: SAMPLE_RATE as u32,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let mut wav = hound::WavWriter::create(path, spec).expect("the benchmark WAV");
    let total = (seconds * SAMPLE_RATE as f64) as usize;
    for &v in clip.iter().cycle().take(total) {
        let pcm = (v * 32768.0).round().clamp(-32768.0, 32767.0) as i16;
        wav.write_sample(pcm).expect("writing the benchmark WAV");
    }
    wav.finalize().expect("writing the benchmark WAV");
}

/// The official side of the benchmark.
fn official_script() -> PathBuf {
    repo_root().join("training/bench_peers.py")
}

fn run_official(python: &Path, args: &[&str]) -> Value {
    let script = official_script();
    let mut all = vec![script.to_str().expect("a UTF-8 path")];
    all.extend_from_slice(args);
    run_json(python, &all)
}

fn mib(kib: &Value) -> f64 {
    kib.as_f64().unwrap_or(f64::NAN) / 1024.0
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.iter().any(|a| a == "--child") {
        child(&args);
        return;
    }
    let exe = std::env::current_exe().expect("this benchmark's path");
    let official = PathBuf::from(arg(&args, "--official").expect(
        "--official DIR: the folder holding the FaceFormer and CodeTalker checkouts (see docs/peers.md)",
    ));
    let python: PathBuf = arg(&args, "--official-python")
        .or_else(|| std::env::var("OFFICIAL_PYTHON").ok())
        .unwrap_or_else(|| "python3".into())
        .into();
    let work =
        arg(&args, "--work").map_or_else(|| repo_root().join("target/peer-bench"), PathBuf::from);
    let seconds = list(&args, "--seconds", "5,20");
    let threads: Vec<usize> = list(&args, "--threads", "1,2")
        .into_iter()
        .map(|t| t as usize)
        .collect();
    let models: Vec<String> = arg(&args, "--models")
        .unwrap_or_else(|| MODELS.join(","))
        .split(',')
        .map(str::to_owned)
        .collect();
    let modes: Vec<String> = arg(&args, "--modes")
        .unwrap_or_else(|| "exact,fast".into())
        .split(',')
        .map(str::to_owned)
        .collect();
    let (official_text, work_text) = (
        official.to_str().expect("a UTF-8 path"),
        work.to_str().expect("a UTF-8 path"),
    );

    if !MODELS
        .iter()
        .all(|m| work.join(m).join("config.json").exists())
    {
        println!(
            "building the models at the official sizes in {} …",
            work.display()
        );
        std::fs::create_dir_all(&work).expect("the work folder");
        let status = Command::new(&python)
            .arg(official_script())
            .args(["prepare", "--official", official_text, "--work", work_text])
            .status()
            .expect("the official Python");
        assert!(status.success(), "bench_peers.py prepare failed");
    }
    let clip = load_audio_16k(&repo_root().join("assets/samples/hello.wav"))
        .expect("assets/samples/hello.wav")
        .samples;

    println!("# FaceFormer and CodeTalker: the ports against the official `predict`\n");
    println!(
        "machine: {}; load average before: {}",
        machine(),
        load_average()
    );
    println!(
        "official code: {} (FaceFormer {}, CodeTalker {}); models: {} (VOCASET sizes, random weights)\n",
        official.display(),
        git_head(&official.join("FaceFormer")),
        git_head(&official.join("CodeTalker")),
        work.display()
    );
    // Other tenants of a shared machine only ever lower a reading: the best of three.
    let (peak, isa) = (0..3)
        .map(|_| fma_peak())
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .unwrap_or((f64::NAN, "none"));
    println!(
        "one core's FMA peak ({isa}, best of three readings): {peak:.1} GFLOP/s. The port's floor: its multiply-adds (counted by `facetalk_core::ops::multiply_adds`) at that peak on every thread.\n"
    );
    println!(
        "| model | mode | audio | frames | threads | official s | port s | speed-up | port GMAC | port floor s | floor / port | official peak MiB | port peak MiB | port max / mean \\|Δ\\| vs official |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for model in &models {
        let model_dir = work.join(model);
        let model_text = model_dir.to_str().expect("a UTF-8 path");
        for &s in &seconds {
            let wav = work.join(format!("speech_{s}s.wav"));
            write_speech(&wav, &clip, s);
            let wav_text = wav.to_str().expect("a UTF-8 path");
            let prediction = work.join(format!("{model}_{s}s_official.npy"));
            let prediction_text = prediction.to_str().expect("a UTF-8 path");
            for (i, &t) in threads.iter().enumerate() {
                let t_text = t.to_string();
                let mut official_args = vec![
                    "predict",
                    "--official",
                    official_text,
                    "--work",
                    work_text,
                    "--model",
                    model,
                    "--audio",
                    wav_text,
                    "--threads",
                    &t_text,
                ];
                if i == 0 {
                    official_args.extend(["--save", prediction_text]);
                }
                let reference = run_official(&python, &official_args);
                let model_modes: Vec<&str> = if model == "codetalker" {
                    modes.iter().map(String::as_str).collect()
                } else {
                    vec!["exact"]
                };
                for mode in model_modes {
                    let mut port_args = vec![
                        "--child",
                        "predict",
                        "--model",
                        model_text,
                        "--audio",
                        wav_text,
                        "--threads",
                        &t_text,
                        "--mode",
                        mode,
                    ];
                    if i == 0 {
                        port_args.extend(["--compare", prediction_text]);
                    }
                    let port = run_json(&exe, &port_args);
                    let (official_s, port_s) = (
                        reference["seconds"].as_f64().unwrap_or(f64::NAN),
                        port["seconds"].as_f64().unwrap_or(f64::NAN),
                    );
                    let diff = if i == 0 {
                        format!(
                            "{:.1e} / {:.1e}{}",
                            port["max_abs_diff"].as_f64().unwrap_or(f64::NAN),
                            port["mean_abs_diff"].as_f64().unwrap_or(f64::NAN),
                            if port["same_shape"] == json!(true) {
                                ""
                            } else {
                                " (shapes differ)"
                            }
                        )
                    } else {
                        "–".into()
                    };
                    let mode_text = if model == "codetalker" { mode } else { "–" };
                    let gmac = port["multiply_adds"].as_f64().unwrap_or(f64::NAN) / 1e9;
                    let floor = 2.0 * gmac / (peak * t as f64);
                    println!(
                        "| {model} | {mode_text} | {s} s | {} | {t} | {official_s:.2} | {port_s:.2} | {:.1}× | {gmac:.1} | {floor:.2} | {:.0} % | {:.0} | {:.0} | {diff} |",
                        port["frames"],
                        official_s / port_s,
                        100.0 * floor / port_s,
                        mib(&reference["peak_kib"]),
                        mib(&port["hwm_kib"]),
                    );
                }
            }
        }
    }
    println!("\nload average after: {}", load_average());
}

/// The commit a checkout is at, or "?".
fn git_head(dir: &Path) -> String {
    Command::new("git")
        .arg("-C")
        .arg(dir)
        .args(["rev-parse", "--short", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map_or_else(
            || "?".into(),
            |o| String::from_utf8_lossy(&o.stdout).trim().to_owned(),
        )
}
