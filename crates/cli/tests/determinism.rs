//! The same input gives byte-identical outputs, run after run and whatever the number of threads
//! (1, 2, 4), in every output format, for the built-in speech model and for the phone-driven
//! animator.

mod common;
use common::{facetalk_command, repo};

use std::path::{Path, PathBuf};

/// Every output format, by the path that asks for it (a trailing `/`: one OBJ per frame).
const OUTPUTS: [&str; 8] = [
    "talk.glb",
    "talk.json",
    "talk.csv",
    "talk.npy",
    "talk.visemes.json",
    "talk.visemes.csv",
    "talk.rhubarb.tsv",
    "frames/",
];

/// The first 0.6 s of the sample sentence ("hel…") at 16 kHz, and phone timings for it.
fn short_speech(dir: &Path) -> (PathBuf, PathBuf) {
    let mut reader = hound::WavReader::open(repo("assets/samples/hello.wav")).unwrap();
    let spec = reader.spec();
    let keep = (spec.sample_rate as f32 * 0.6) as usize * usize::from(spec.channels);
    let samples: Vec<i16> = reader
        .samples::<i16>()
        .take(keep)
        .map(Result::unwrap)
        .collect();
    let wav = dir.join("speech.wav");
    let mut writer = hound::WavWriter::create(&wav, spec).unwrap();
    for s in samples {
        writer.write_sample(s).unwrap();
    }
    writer.finalize().unwrap();
    let tsv = dir.join("speech.tsv");
    std::fs::write(
        &tsv,
        "0.00\t0.12\tsil\n0.12\t0.20\tHH\n0.20\t0.32\tAH\n0.32\t0.42\tL\n0.42\t0.60\tOW\n",
    )
    .unwrap();
    (wav, tsv)
}

/// The bytes of `out` (a file, the WAV beside a GLB, or every file of a directory, by name).
fn contents(out: &Path) -> Vec<(String, Vec<u8>)> {
    if out.is_dir() {
        let mut names: Vec<PathBuf> = std::fs::read_dir(out)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        names.sort();
        return names
            .iter()
            .map(|p| {
                (
                    p.file_name().unwrap().to_string_lossy().into_owned(),
                    std::fs::read(p).unwrap(),
                )
            })
            .collect();
    }
    let mut all = vec![("file".into(), std::fs::read(out).unwrap())];
    if out.extension().is_some_and(|e| e == "glb") {
        all.push((
            "wav".into(),
            std::fs::read(out.with_extension("wav")).unwrap(),
        ));
    }
    all
}

/// Runs `facetalk animate` into `dir/<output>` on `threads` threads.
fn animate(
    args: &[&Path],
    extra: &[&str],
    dir: &Path,
    output: &str,
    threads: usize,
) -> Vec<(String, Vec<u8>)> {
    std::fs::create_dir_all(dir).unwrap();
    let out = dir.join(output);
    let status = facetalk_command()
        .arg("animate")
        .args(args)
        .args(extra)
        .arg("-o")
        .arg(&out)
        .env("RAYON_NUM_THREADS", threads.to_string())
        .output()
        .expect("the facetalk binary runs");
    assert!(
        status.status.success(),
        "{output} on {threads} threads: {}",
        String::from_utf8_lossy(&status.stderr)
    );
    contents(&out)
}

fn assert_deterministic(name: &str, inputs: &[&Path], extra: &[&str]) {
    let root = tempfile::tempdir().unwrap();
    for output in OUTPUTS {
        let reference = animate(
            inputs,
            extra,
            &root.path().join(format!("{name}-ref")),
            output,
            1,
        );
        assert!(
            !reference.is_empty() && !reference[0].1.is_empty(),
            "{output}"
        );
        for (run, threads) in [(1, 1), (2, 2), (3, 4)] {
            let dir = root.path().join(format!("{name}-{run}"));
            let again = animate(inputs, extra, &dir, output, threads);
            assert!(
                again == reference,
                "{name}: {output} differs on {threads} threads (run {run})"
            );
        }
    }
}

#[test]
fn the_built_in_model_writes_the_same_bytes_every_run_on_any_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let (wav, _) = short_speech(dir.path());
    assert_deterministic("model", &[&wav], &[]);
}

#[test]
fn the_phone_animator_writes_the_same_bytes_every_run_on_any_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let (wav, tsv) = short_speech(dir.path());
    let phones = tsv.display().to_string();
    assert_deterministic("phones", &[&wav], &["--phones", &phones, "--seed", "3"]);
}
