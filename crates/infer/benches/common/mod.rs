//! What the benchmarks share: argument parsing, the repository's paths, child processes,
//! readings of the machine and of this process from `/proc`, and one core's measured FMA peak.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use serde_json::Value;

/// The repository's root folder.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// `--name value` from `args`.
pub fn arg(args: &[String], name: &str) -> Option<String> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1).cloned())
}

/// `--name a,b,c` from `args` as numbers, else `default`.
pub fn list(args: &[String], name: &str, default: &str) -> Vec<f64> {
    arg(args, name)
        .unwrap_or_else(|| default.into())
        .split(',')
        .map(|v| v.trim().parse().expect("a comma-separated list of numbers"))
        .collect()
}

/// A `kB` field of `/proc/self/status` (`VmRSS:`, `VmHWM:`), 0 where it cannot be read.
pub fn status_kib(field: &str) -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix(field))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
        .unwrap_or(0)
}

/// CPU time of this process (all threads) in seconds, from `/proc/self/task/*/schedstat`.
pub fn process_cpu_seconds() -> f64 {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return f64::NAN;
    };
    tasks
        .filter_map(|t| std::fs::read_to_string(t.ok()?.path().join("schedstat")).ok())
        .filter_map(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .sum::<f64>()
        / 1e9
}

/// Runs `exe args…` and parses the last line it prints as JSON; panics with its stderr if it
/// fails.
pub fn run_json(exe: &Path, args: &[&str]) -> Value {
    let out = Command::new(exe)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{}: {e}", exe.display()));
    assert!(
        out.status.success(),
        "{} {args:?} failed: {}",
        exe.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.lines().last().unwrap_or("")).expect("a JSON line")
}

/// The CPU model and the number of CPUs.
pub fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|c| {
            c.lines().find_map(|l| {
                l.strip_prefix("model name")
                    .map(|v| v.trim_start_matches([' ', '\t', ':']).to_string())
            })
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    format!("{cpu}, {cores} vCPUs")
}

/// The 1, 5 and 15-minute load averages.
pub fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|l| l.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "?".into())
}

/// CPU time of the calling thread in seconds.
fn thread_cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(f64::NAN, |ns| ns / 1e9)
}

/// The GFLOP/s of `f`, which performs `flops` floating-point operations, over at least `min` of
/// this thread's CPU time (so that other processes on the machine do not count). The clock (a
/// `/proc` read of some microseconds) is read once per batch of calls lasting at least 2 ms, so
/// that reading it does not count against small products.
pub fn rate(flops: f64, min: Duration, mut f: impl FnMut()) -> f64 {
    f();
    let mut batch = 1u32;
    loop {
        let t = thread_cpu_seconds();
        for _ in 0..batch {
            f();
        }
        if thread_cpu_seconds() - t >= 2e-3 {
            break;
        }
        batch *= 2;
    }
    let mut runs = 0u32;
    let start = thread_cpu_seconds();
    while thread_cpu_seconds() - start < min.as_secs_f64() {
        for _ in 0..batch {
            f();
        }
        runs += batch;
    }
    flops * f64::from(runs) / (thread_cpu_seconds() - start) / 1e9
}

/// Independent fused multiply-adds in registers: one core's FMA peak (GFLOP/s) and its width.
pub fn fma_peak() -> (f64, &'static str) {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx512f")]
        fn avx512(iterations: usize) -> f32 {
            use std::arch::x86_64::*;
            let mut acc = [_mm512_set1_ps(0.0); 12];
            let a = _mm512_set1_ps(0.999_999);
            let b = _mm512_set1_ps(1e-7);
            for _ in 0..iterations {
                for v in acc.iter_mut() {
                    *v = _mm512_fmadd_ps(*v, a, b);
                }
            }
            acc.iter().map(|v| _mm512_reduce_add_ps(*v)).sum()
        }
        #[target_feature(enable = "avx2,fma")]
        fn avx2(iterations: usize) -> f32 {
            use std::arch::x86_64::*;
            let mut acc = [_mm256_set1_ps(0.0); 12];
            let a = _mm256_set1_ps(0.999_999);
            let b = _mm256_set1_ps(1e-7);
            for _ in 0..iterations {
                for v in acc.iter_mut() {
                    *v = _mm256_fmadd_ps(*v, a, b);
                }
            }
            let mut lanes = [0.0f32; 8];
            let mut sum = 0.0;
            for v in acc {
                // SAFETY: `lanes` holds 8 floats.
                unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), v) };
                sum += lanes.iter().sum::<f32>();
            }
            sum
        }
        let iterations = 2_000_000;
        if std::arch::is_x86_feature_detected!("avx512f") {
            let flops = (iterations * 12 * 16 * 2) as f64;
            // SAFETY: AVX-512F was detected.
            let g = rate(flops, Duration::from_millis(300), || {
                std::hint::black_box(unsafe { avx512(std::hint::black_box(iterations)) });
            });
            return (g, "AVX-512");
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            let flops = (iterations * 12 * 8 * 2) as f64;
            // SAFETY: AVX2 and FMA were detected.
            let g = rate(flops, Duration::from_millis(300), || {
                std::hint::black_box(unsafe { avx2(std::hint::black_box(iterations)) });
            });
            return (g, "AVX2");
        }
    }
    (0.0, "none")
}
