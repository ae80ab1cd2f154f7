//! Speed and memory of the two-stage model, with PyTorch eager on the same model and audio in the
//! same run.
//!
//! ```sh
//! cargo bench -p facetalk --bench two_stage -- [--model DIR | --random-model] [--seconds 5,30,600]
//!     [--threads 1,2] [--stream-seconds 30] [--chunk-ms 10] [--pytorch-max-seconds 30]
//!     [--no-pytorch] [--python PATH]
//! ```
//!
//! Without `--model` it measures the shipped default model (`assets/model`); `--random-model`
//! builds the default architecture (`training/configs/stage1_arkit.json` + `stage2_arkit.json`)
//! with seeded random weights through `python -m facetalk_train.make_bench_model`; any exported
//! model directory works. The audio
//! is `assets/samples/hello.wav` repeated to each length. Every measurement runs in a child
//! process (this binary with `--child`), so that its peak resident memory (`VmHWM` of
//! `/proc/self/status`) is its own; "working memory" is that peak minus the resident size before
//! the run (model and input loaded). PyTorch runs `facetalk_train.bench_inference`
//! (`model.generate`, `torch.set_num_threads(N)`) with `$PYTHON` (else
//! `training/.venv/bin/python`, else `python3`).
//!
//! Printed: the machine and its load; the measured FMA peak of one core and the dense layers'
//! throughput (batch-invariant products on the model's shapes) as a share of it, both per CPU
//! second of the measuring thread; the Whisper encoder's products with `f32` and with `f16` panels
//! (GFLOP/s, GB/s of weight read, the ratio; same process, same values); offline real-time factors (audio seconds per second of wall
//! time, and per second of the process's CPU time, which a loaded machine does not inflate) on
//! each thread count and length, working memory, and the ratio to PyTorch; streaming in chunks of
//! `--chunk-ms` (the time of each push that completes a frame, CPU time per frame, the model's
//! look-ahead, the process's peak memory when the stream ends and its growth over the resident
//! size with model and audio loaded, and whether the frames equal `animate`'s).

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

mod common;

use common::{
    arg, fma_peak, list, load_average, machine, process_cpu_seconds, rate, repo_root, run_json,
    status_kib,
};
use facetalk::audio::load_audio_16k;
use facetalk::models::two_stage::{Animation, TwoStageModel};
use facetalk_core::Tensor;
use facetalk_core::ops::{InvariantLinear, f16};
use serde_json::{Value, json};

const SAMPLE_RATE: usize = 16000;

/// The first `seconds` of the raw little-endian `f32` samples at `path`, read a block at a time
/// (reading the whole file first would hold it twice, a peak the child's memory figures would
/// then include).
fn read_audio(path: &Path, seconds: f64) -> Vec<f32> {
    let file = std::fs::File::open(path).expect("the benchmark audio");
    let len = file.metadata().expect("the benchmark audio").len() as usize;
    let mut file = std::io::BufReader::new(file);
    let n = ((seconds * SAMPLE_RATE as f64) as usize).min(len / 4);
    let mut samples = Vec::with_capacity(n);
    let mut block = vec![0u8; 1 << 16];
    while samples.len() < n {
        let take = ((n - samples.len()) * 4).min(block.len());
        file.read_exact(&mut block[..take])
            .expect("the benchmark audio");
        samples.extend(
            block[..take]
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
        );
    }
    samples
}

fn frames_of(animation: Animation) -> Vec<Vec<f32>> {
    match animation {
        Animation::Blendshapes(m) => m.frames,
        Animation::Vertices(v) => v
            .offsets
            .chunks(v.vertex_count.max(1))
            .map(|f| f.iter().flatten().copied().collect())
            .collect(),
    }
}

/// CPU time of this process (all its threads) in seconds from `clock_gettime`, to the
/// nanosecond: per push of a stream, where `/proc`'s figures, updated at scheduler ticks, are too
/// coarse. On a loaded machine it leaves out the time other processes hold the core, which the
/// wall clock of a push includes.
#[cfg(target_os = "linux")]
fn process_cpu_now() -> f64 {
    #[repr(C)]
    struct Timespec {
        tv_sec: i64,
        tv_nsec: i64,
    }
    unsafe extern "C" {
        fn clock_gettime(clock: i32, tp: *mut Timespec) -> i32;
    }
    const CLOCK_PROCESS_CPUTIME_ID: i32 = 2;
    let mut t = Timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `t` is a valid, writable `struct timespec` (two 64-bit fields on 64-bit Linux).
    let rc = unsafe { clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &mut t) };
    if rc == 0 {
        t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
    } else {
        f64::NAN
    }
}

#[cfg(not(target_os = "linux"))]
fn process_cpu_now() -> f64 {
    f64::NAN
}

/// One measurement in this process, printed as a JSON line.
fn child(args: &[String]) {
    let model = TwoStageModel::load(arg(args, "--model").expect("--model")).expect("the model");
    let seconds: f64 = arg(args, "--seconds").expect("--seconds").parse().unwrap();
    let threads: usize = arg(args, "--threads").expect("--threads").parse().unwrap();
    let audio = read_audio(Path::new(&arg(args, "--audio").expect("--audio")), seconds);
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()
        .expect("a rayon pool");
    let rss_before = status_kib("VmRSS:");
    let result = match arg(args, "--child").as_deref() {
        Some("offline") => {
            let repeat: usize = arg(args, "--repeat").map_or(1, |r| r.parse().unwrap());
            let (mut best, mut best_cpu) = (f64::INFINITY, f64::INFINITY);
            let mut frames = 0;
            for _ in 0..repeat {
                let (start, start_cpu) = (Instant::now(), process_cpu_seconds());
                let out = model.animate(&audio, 0).expect("animate");
                best = best.min(start.elapsed().as_secs_f64());
                best_cpu = best_cpu.min(process_cpu_seconds() - start_cpu);
                frames = frames_of(out).len();
            }
            json!({"seconds": best, "cpu_seconds": best_cpu, "frames": frames})
        }
        Some("stream") => {
            let chunk: usize = arg(args, "--chunk").expect("--chunk").parse().unwrap();
            let mut stream = model.stream(0).expect("a streamable model");
            let lookahead_ms = stream.lookahead_ms();
            // The frames, flattened into one buffer (one allocation per frame would add the
            // allocator's overhead to the peak).
            let (mut frames, mut frame_count) = (Vec::new(), 0);
            let mut per_frame_push = Vec::new();
            let mut per_frame_cpu = Vec::new();
            let (start, start_cpu) = (Instant::now(), process_cpu_seconds());
            for piece in audio.chunks(chunk) {
                let (t, cpu) = (Instant::now(), process_cpu_now());
                let out = stream.push(piece).expect("push");
                let dt = t.elapsed().as_secs_f64();
                let d_cpu = process_cpu_now() - cpu;
                if !out.is_empty() {
                    per_frame_push.push(dt);
                    per_frame_cpu.push(d_cpu);
                }
                frame_count += out.len();
                frames.extend(out.into_iter().flatten());
            }
            let last = stream.finish().expect("finish");
            frame_count += last.len();
            frames.extend(last.into_iter().flatten());
            let total = start.elapsed().as_secs_f64();
            let total_cpu = process_cpu_seconds() - start_cpu;
            // The peak so far is the stream's own (the offline run below, for the comparison,
            // raises it).
            let stream_hwm = status_kib("VmHWM:");
            let offline: Vec<f32> = frames_of(model.animate(&audio, 0).expect("animate"))
                .into_iter()
                .flatten()
                .collect();
            per_frame_push.sort_by(f64::total_cmp);
            per_frame_cpu.sort_by(f64::total_cmp);
            let pick = |q: f64| per_frame_push[((per_frame_push.len() - 1) as f64 * q) as usize];
            let pick_cpu = |q: f64| per_frame_cpu[((per_frame_cpu.len() - 1) as f64 * q) as usize];
            json!({
                "seconds": total, "cpu_seconds": total_cpu, "frames": frame_count,
                "identical": frames == offline,
                "lookahead_ms": lookahead_ms, "push_p50": pick(0.5), "push_p99": pick(0.99),
                "push_cpu_p50": pick_cpu(0.5), "push_cpu_p99": pick_cpu(0.99),
                "push_cpu_max": pick_cpu(1.0),
                "push_max": pick(1.0), "stream_hwm_kib": stream_hwm,
            })
        }
        other => panic!("unknown child mode {other:?}"),
    };
    let mut result = result;
    result["rss_before_kib"] = json!(rss_before);
    result["hwm_kib"] = json!(status_kib("VmHWM:"));
    println!("{result}");
}

fn python() -> PathBuf {
    if let Some(p) = std::env::var_os("PYTHON") {
        return p.into();
    }
    let venv = repo_root().join("training/.venv/bin/python");
    if venv.exists() {
        venv
    } else {
        "python3".into()
    }
}

fn run_python(python: &Path, module_args: &[&str]) -> Result<String, String> {
    let out = Command::new(python)
        .arg("-m")
        .args(module_args)
        .current_dir(repo_root().join("training"))
        .output()
        .map_err(|e| format!("{}: {e}", python.display()))?;
    if !out.status.success() {
        return Err(String::from_utf8_lossy(&out.stderr).into_owned());
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

fn filled(len: usize, seed: f32) -> Vec<f32> {
    (0..len)
        .map(|i| ((i as f32) * 0.618 + seed).sin() * 0.1)
        .collect()
}

/// The Whisper encoder's products (`tiny.en`: d = 384, 4 blocks of four 384 → 384 projections,
/// 384 → 1536 and 1536 → 384) on 1 and 2 rows, as a streamed frame runs them, with the weights in
/// `f32` panels and in `f16` panels (the same values, so the same bits), in this process, one
/// after the other: GFLOP/s, GB/s of packed weight read, and the ratio.
fn whisper_panels(peak: f64) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let halves = |len: usize, seed: f32| -> Vec<f16> {
        filled(len, seed).into_iter().map(f16::from_f32).collect()
    };
    let layer = |k: usize, n: usize, seed: f32| {
        let bias = Tensor::from_vec([n], filled(n, seed + 0.5)).unwrap();
        let f16_layer = InvariantLinear::from_f16(n, k, &halves(n * k, seed), Some(&bias)).unwrap();
        (f16_layer.widened(), f16_layer)
    };
    // GFLOP/s and GB/s of running `layers` on `m` rows each, in turn.
    let time = |layers: &[&InvariantLinear], m: usize| -> (f64, f64) {
        let inputs: Vec<Vec<f32>> = layers
            .iter()
            .map(|l| filled(m * l.in_features(), 0.1))
            .collect();
        let mut outs: Vec<Vec<f32>> = layers
            .iter()
            .map(|l| vec![0.0; m * l.out_features()])
            .collect();
        let flops: usize = layers
            .iter()
            .map(|l| 2 * m * l.in_features() * l.out_features())
            .sum();
        let bytes: usize = layers.iter().map(|l| l.weight_bytes()).sum();
        let g = pool.install(|| {
            rate(flops as f64, Duration::from_millis(300), || {
                for ((l, x), out) in layers.iter().zip(&inputs).zip(outs.iter_mut()) {
                    l.forward_into(x, out).unwrap();
                }
                std::hint::black_box(&outs);
            })
        });
        (g, g / flops as f64 * bytes as f64)
    };
    let blocks: Vec<(InvariantLinear, InvariantLinear)> = (0..4)
        .flat_map(|b| {
            let seed = 10.0 * b as f32;
            [
                layer(384, 384, seed),
                layer(384, 384, seed + 1.0),
                layer(384, 384, seed + 2.0),
                layer(384, 384, seed + 3.0),
                layer(384, 1536, seed + 4.0),
                layer(1536, 384, seed + 5.0),
            ]
        })
        .collect();
    let wide: Vec<&InvariantLinear> = blocks.iter().map(|(w, _)| w).collect();
    let half: Vec<&InvariantLinear> = blocks.iter().map(|(_, h)| h).collect();
    println!("\n## The Whisper encoder's products: f32 against f16 panels (1 thread)\n");
    let mib = |layers: &[&InvariantLinear]| {
        layers.iter().map(|l| l.weight_bytes()).sum::<usize>() as f64 / 1048576.0
    };
    println!(
        "Same values in both (f16 weights; the f32 panels hold them widened), so the same bits. \
         GB/s: bytes of packed weight read per second (each product reads its panels once). \
         \"one layer\" repeats one product, whose weights stay in cache where they fit; \
         \"encoder pass\" runs the 24 products of the 4 blocks in turn (f32 {:.1} MiB, f16 \
         {:.1} MiB), as each streamed frame does.\n",
        mib(&wide),
        mib(&half),
    );
    println!(
        "| rows × in → out | f32 GFLOP/s (GB/s) | f16 GFLOP/s (GB/s) | f16 speed-up | f16 share of peak |"
    );
    println!("|---|---|---|---|---|");
    let shapes = [(384, 384), (384, 1536), (1536, 384)];
    for m in [1, 2] {
        for (i, &(k, n)) in shapes.iter().enumerate() {
            let (wide, half) = layer(k, n, 0.3 + i as f32);
            let (g32, b32) = time(&[&wide], m);
            let (g16, b16) = time(&[&half], m);
            println!(
                "| {m} × {k} → {n}, one layer | {g32:.1} ({b32:.1}) | {g16:.1} ({b16:.1}) | {:.2}× | {:.0} % |",
                g16 / g32,
                100.0 * g16 / peak
            );
        }
    }
    for m in [1, 2] {
        let (g32, b32) = time(&wide, m);
        let (g16, b16) = time(&half, m);
        println!(
            "| {m} × encoder pass (24 layers) | {g32:.1} ({b32:.1}) | {g16:.1} ({b16:.1}) | {:.2}× | {:.0} % |",
            g16 / g32,
            100.0 * g16 / peak
        );
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.iter().any(|a| a == "--child") {
        child(&args);
        return;
    }
    let exe = std::env::current_exe().expect("this benchmark's path");
    let python = python();
    let use_pytorch = !args.iter().any(|a| a == "--no-pytorch");
    let work = tempfile::tempdir().expect("a temporary directory");
    let model_dir = match arg(&args, "--model") {
        Some(dir) => PathBuf::from(dir),
        None if !args.iter().any(|a| a == "--random-model") => repo_root().join("assets/model"),
        None => {
            let dir = work.path().join("bench_model");
            let dir_text = dir.to_string_lossy().into_owned();
            run_python(&python, &["facetalk_train.make_bench_model", &dir_text])
                .expect("building the benchmark model (give --model DIR, or a Python with torch)");
            dir
        }
    };
    let seconds = list(&args, "--seconds", "5,30,600");
    let threads: Vec<usize> = list(&args, "--threads", "1,2")
        .into_iter()
        .map(|t| t as usize)
        .collect();
    let stream_seconds: f64 = arg(&args, "--stream-seconds").map_or(30.0, |s| s.parse().unwrap());
    let chunk_ms: f64 = arg(&args, "--chunk-ms").map_or(10.0, |s| s.parse().unwrap());
    let pytorch_max: f64 = arg(&args, "--pytorch-max-seconds").map_or(30.0, |s| s.parse().unwrap());

    let longest = seconds.iter().copied().fold(stream_seconds, f64::max);
    let clip = load_audio_16k(&repo_root().join("assets/samples/hello.wav"))
        .expect("assets/samples/hello.wav")
        .samples;
    let total = (longest * SAMPLE_RATE as f64) as usize;
    let audio_path = work.path().join("audio.f32");
    let mut file = std::fs::File::create(&audio_path).expect("the audio file");
    let bytes: Vec<u8> = clip
        .iter()
        .cycle()
        .take(total)
        .flat_map(|v| v.to_le_bytes())
        .collect();
    file.write_all(&bytes).expect("writing the audio");
    drop(file);

    let model = TwoStageModel::load(&model_dir).expect("the model");
    let arch = &model.config().architecture;
    println!("# two-stage model benchmark\n");
    println!(
        "machine: {}; load average before: {}",
        machine(),
        load_average()
    );
    println!(
        "model: {} (decoder d={} × {} layers, self_attn_window {:?}; encoder {:?})\n",
        model_dir.display(),
        arch.d_model,
        arch.n_layers,
        arch.self_attn_window,
        arch.encoder
    );

    // One core's FMA peak and the dense layers' share of it.
    let (peak, isa) = fma_peak();
    println!("## Dense layers (1 thread)\n");
    println!("measured FMA peak of one core ({isa}): {peak:.1} GFLOP/s\n");
    println!("| rows × in → out | GFLOP/s | share of peak |");
    println!("|---|---|---|");
    for (m, k, n) in [
        (60, 640, 128),
        (60, 128, 128),
        (60, 128, 512),
        (60, 512, 128),
        (1, 128, 128),
        (1, 128, 256),
        (1, 640, 128),
    ] {
        let w = Tensor::from_vec([n, k], filled(n * k, 0.3)).unwrap();
        let b = Tensor::from_vec([n], filled(n, 0.7)).unwrap();
        let lin = InvariantLinear::new(&w, Some(&b)).unwrap();
        let x = filled(m * k, 0.1);
        let mut out = vec![0.0; m * n];
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let g = pool.install(|| {
            rate((2 * m * n * k) as f64, Duration::from_millis(200), || {
                lin.forward_into(&x, &mut out).unwrap();
                std::hint::black_box(&out);
            })
        });
        println!("| {m} × {k} → {n} | {g:.1} | {:.0} % |", 100.0 * g / peak);
    }
    whisper_panels(peak);

    println!("\n## Offline `animate`\n");
    println!(
        "Each cell \"wall / CPU\": wall-clock time, and CPU time of the process (all its threads), \
         which other processes on a loaded machine do not inflate.\n"
    );
    println!(
        "| audio | threads | Rust s | real time × | working memory MiB (peak) | PyTorch s | real time × | Rust speed-up |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let model_text = model_dir.to_string_lossy().into_owned();
    let audio_text = audio_path.to_string_lossy().into_owned();
    for &s in &seconds {
        for &t in &threads {
            let repeat = if s <= 5.0 {
                "5"
            } else if s <= 30.0 {
                "2"
            } else {
                "1"
            };
            let secs = s.to_string();
            let threads_text = t.to_string();
            let r = run_json(
                &exe,
                &[
                    "--child",
                    "offline",
                    "--model",
                    &model_text,
                    "--audio",
                    &audio_text,
                    "--seconds",
                    &secs,
                    "--threads",
                    &threads_text,
                    "--repeat",
                    repeat,
                ],
            );
            let rust = r["seconds"].as_f64().unwrap();
            let rust_cpu = r["cpu_seconds"].as_f64().unwrap();
            let work_mib =
                (r["hwm_kib"].as_f64().unwrap() - r["rss_before_kib"].as_f64().unwrap()) / 1024.0;
            let peak_mib = r["hwm_kib"].as_f64().unwrap() / 1024.0;
            let torch = if use_pytorch && s <= pytorch_max {
                let segment = work.path().join(format!("audio_{s}.f32"));
                let n = (s * SAMPLE_RATE as f64) as usize * 4;
                std::fs::write(&segment, &bytes[..n.min(bytes.len())]).unwrap();
                let seg_text = segment.to_string_lossy().into_owned();
                let torch_repeat = if s <= 5.0 { "3" } else { "1" };
                match run_python(
                    &python,
                    &[
                        "facetalk_train.bench_inference",
                        &model_text,
                        &seg_text,
                        "--threads",
                        &threads_text,
                        "--repeat",
                        torch_repeat,
                    ],
                ) {
                    Ok(out) => serde_json::from_str::<Value>(out.lines().last().unwrap_or(""))
                        .ok()
                        .and_then(|v| Some((v["seconds"].as_f64()?, v["cpu_seconds"].as_f64()?))),
                    Err(e) => {
                        eprintln!("PyTorch failed: {e}");
                        None
                    }
                }
            } else {
                None
            };
            let (torch_s, torch_rt, ratio) = match torch {
                Some((p, p_cpu)) => (
                    format!("{p:.3} / {p_cpu:.3}"),
                    format!("{:.1} / {:.1}", s / p, s / p_cpu),
                    format!("{:.1}× / {:.1}×", p / rust, p_cpu / rust_cpu),
                ),
                None => ("—".into(), "—".into(), "—".into()),
            };
            println!(
                "| {s} s | {t} | {rust:.3} / {rust_cpu:.3} | {:.0} / {:.0} | {work_mib:.1} ({peak_mib:.0}) | {torch_s} | {torch_rt} | {ratio} |",
                s / rust,
                s / rust_cpu
            );
        }
    }

    println!("\n## Streaming ({chunk_ms} ms chunks, {stream_seconds} s of audio)\n");
    println!(
        "| threads | real time × (wall / CPU) | CPU µs per frame | push completing a frame (wall): median / p99 / max ms | its CPU time: median / p99 / max ms | look-ahead ms | peak memory MiB (growth while streaming) | equals animate |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let chunk = ((chunk_ms / 1000.0) * SAMPLE_RATE as f64).round().max(1.0) as usize;
    for &t in &threads {
        let threads_text = t.to_string();
        let secs = stream_seconds.to_string();
        let chunk_text = chunk.to_string();
        let r = run_json(
            &exe,
            &[
                "--child",
                "stream",
                "--model",
                &model_text,
                "--audio",
                &audio_text,
                "--seconds",
                &secs,
                "--threads",
                &threads_text,
                "--chunk",
                &chunk_text,
            ],
        );
        let ms = |k: &str| r[k].as_f64().unwrap() * 1000.0;
        let cpu = r["cpu_seconds"].as_f64().unwrap();
        println!(
            "| {t} | {:.0} / {:.0} | {:.0} | {:.3} / {:.3} / {:.3} | {:.3} / {:.3} / {:.3} | {:.1} | {:.0} ({:.1}) | {} |",
            stream_seconds / r["seconds"].as_f64().unwrap(),
            stream_seconds / cpu,
            cpu * 1e6 / r["frames"].as_f64().unwrap(),
            ms("push_p50"),
            ms("push_p99"),
            ms("push_max"),
            ms("push_cpu_p50"),
            ms("push_cpu_p99"),
            ms("push_cpu_max"),
            r["lookahead_ms"].as_f64().unwrap(),
            r["stream_hwm_kib"].as_f64().unwrap() / 1024.0,
            (r["stream_hwm_kib"].as_f64().unwrap() - r["rss_before_kib"].as_f64().unwrap())
                / 1024.0,
            r["identical"]
        );
    }
    println!("\nload average after: {}", load_average());
}
