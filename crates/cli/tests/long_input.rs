//! An hour of speech through the `facetalk` binary (the phone-driven animator, with the audio's
//! prosody): every frame is written, and the process's peak memory stays within a bound set by
//! the audio itself. The hour is silence, which the prosody analysis skips quickly (about 2 s in
//! a debug build on the project's 2-core machine); an hour of tone takes the pitch tracker
//! through every frame (20–50 s there, depending on the load), which is why the test does not
//! use one.

#![cfg(target_os = "linux")]

mod common;
use common::{facetalk_command, repo};

use std::path::Path;
use std::process::Stdio;

/// Seconds of speech.
const SECONDS: u32 = 3600;
/// Its sample rate.
const RATE: u32 = 16_000;

/// An hour of 16 kHz mono silence, written a second at a time.
fn write_silence(path: &Path) {
    let spec = hound::WavSpec {
        channels: 1,
        sample_rate: RATE,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let mut writer = hound::WavWriter::create(path, spec).unwrap();
    for _ in 0..SECONDS {
        let mut second = writer.get_i16_writer(RATE);
        for _ in 0..RATE {
            second.write_sample(0);
        }
        second.flush().unwrap();
    }
    writer.finalize().unwrap();
}

/// The sample sentence's phone timings, repeated to fill the hour.
fn write_timings(path: &Path) -> f64 {
    let sentence: Vec<(f64, f64, String)> =
        std::fs::read_to_string(repo("assets/samples/hello.tsv"))
            .unwrap()
            .lines()
            .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
            .map(|l| {
                let f: Vec<&str> = l.split('\t').collect();
                (
                    f[0].parse().unwrap(),
                    f[1].parse().unwrap(),
                    f[2].trim().to_string(),
                )
            })
            .collect();
    let length = sentence.last().unwrap().1;
    let mut text = String::new();
    let mut offset = 0.0;
    while offset + length <= f64::from(SECONDS) {
        for (start, end, phone) in &sentence {
            text.push_str(&format!(
                "{:.3}\t{:.3}\t{phone}\n",
                offset + start,
                offset + end
            ));
        }
        offset += length;
    }
    std::fs::write(path, text).unwrap();
    offset
}

/// Runs the binary and returns whether it succeeded and its peak resident memory in bytes:
/// `getrusage(RUSAGE_CHILDREN)`'s `ru_maxrss` (in KiB on Linux), the largest of the children this
/// process has waited for — here only this one, as this file holds a single test.
fn run_measured(args: &[&str]) -> (bool, u64) {
    let status = facetalk_command()
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .status()
        .expect("the facetalk binary runs");
    // SAFETY: `rusage` is plain data for which all zeros is a valid value, and `getrusage` only
    // writes into the struct it is given.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let done = unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut usage) };
    assert_eq!(done, 0, "getrusage failed");
    (status.success(), usage.ru_maxrss as u64 * 1024)
}

#[test]
fn an_hour_of_speech_animates_in_bounded_memory() {
    let dir = tempfile::tempdir().unwrap();
    let speech = dir.path().join("hour.wav");
    let phones = dir.path().join("hour.tsv");
    let out = dir.path().join("hour.npy");
    write_silence(&speech);
    let end = write_timings(&phones);
    let (succeeded, peak) = run_measured(&[
        "animate",
        speech.to_str().unwrap(),
        "--phones",
        phones.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(succeeded);
    let file = npyz::NpyFile::new(std::fs::File::open(&out).unwrap()).unwrap();
    let frames = (end * 30.0 - 1e-9).ceil() as u64 + 1;
    assert_eq!(file.shape(), &[frames, 52]);
    // The decoded samples (4 bytes each) must be in memory once; the motion, its NumPy copy and
    // everything else are under 100 MB more.
    let samples = u64::from(SECONDS) * u64::from(RATE) * 4;
    let bound = samples + (100 << 20);
    assert!(
        peak < bound,
        "peak memory {} MB for {} MB of samples",
        peak >> 20,
        samples >> 20
    );
}
