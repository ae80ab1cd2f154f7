//! `facetalk batch` under faults: several processes on the same folder, killed with `SIGKILL` at
//! random moments, twenty times, then resumed. At every moment each output that exists must be
//! complete and valid (outputs are renamed into place whole), and after the resumed run every
//! speech file has exactly its outputs: none missing, none extra, no temporary left behind.

#![cfg(unix)]

mod common;
use common::{facetalk_command, repo};

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::Duration;

/// Speech files in the folder.
const FILES: usize = 10;
/// Kill rounds.
const ROUNDS: usize = 20;
/// Processes per round.
const PROCESSES: usize = 3;

/// A small deterministic generator (the test must reproduce its own schedule).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        self.0 >> 33
    }

    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

/// `in/` with `FILES` speech files, some in a subfolder, each with phone timings beside it.
fn speech_folder(root: &Path) -> PathBuf {
    let input = root.join("in");
    std::fs::create_dir_all(input.join("sub")).unwrap();
    for i in 0..FILES {
        let name = if i % 3 == 0 {
            format!("sub/s{i:02}")
        } else {
            format!("s{i:02}")
        };
        std::fs::copy(
            repo("assets/samples/hello.wav"),
            input.join(format!("{name}.wav")),
        )
        .unwrap();
        std::fs::copy(
            repo("assets/samples/hello.tsv"),
            input.join(format!("{name}.tsv")),
        )
        .unwrap();
    }
    input
}

fn start_batch(input: &Path, output: &Path, extra: &[&str]) -> Child {
    facetalk_command()
        .arg("batch")
        .arg(input)
        .arg("-o")
        .arg(output)
        .args(["--jobs", "2", "--json"])
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("the facetalk binary runs")
}

/// Every file under `dir`, relative to it.
fn files(dir: &Path) -> BTreeSet<PathBuf> {
    let mut found = BTreeSet::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for entry in entries.flatten() {
            let path = entry.path();
            if path.is_dir() {
                stack.push(path);
            } else {
                found.insert(path.strip_prefix(dir).unwrap().to_path_buf());
            }
        }
    }
    found
}

fn is_temporary(path: &Path) -> bool {
    path.file_name()
        .and_then(|n| n.to_str())
        .is_some_and(|n| n.starts_with(".facetalk-"))
}

/// Checks that every output present is whole: a GLB that parses with its animation, a WAV with
/// all its samples (the sample's 3.27 s at 16 kHz).
fn assert_outputs_whole(output: &Path, when: &str) {
    for relative in files(output) {
        let path = output.join(&relative);
        if is_temporary(&relative) {
            continue;
        }
        match relative.extension().and_then(|e| e.to_str()) {
            Some("glb") => {
                let bytes = std::fs::read(&path).unwrap();
                let doc = gltf::Gltf::from_slice(&bytes).unwrap_or_else(|e| {
                    panic!("{when}: {} is not a whole GLB: {e}", relative.display())
                });
                assert_eq!(
                    doc.animations().count(),
                    1,
                    "{when}: {}",
                    relative.display()
                );
            }
            Some("wav") => {
                let reader = hound::WavReader::open(&path).unwrap_or_else(|e| {
                    panic!("{when}: {} is not a whole WAV: {e}", relative.display())
                });
                assert_eq!(reader.len(), 52_320, "{when}: {}", relative.display());
            }
            _ => panic!("{when}: unexpected output {}", relative.display()),
        }
    }
}

#[test]
fn killed_and_resumed_batches_leave_every_output_whole_and_none_extra() {
    let dir = tempfile::tempdir().unwrap();
    let input = speech_folder(dir.path());
    let output = dir.path().join("out");
    let mut random = Lcg(0x5eed_f00d);
    let mut interrupted = 0;
    for round in 0..ROUNDS {
        // Every fourth round redoes finished files, so that kills also land while an output is
        // being replaced.
        let extra: &[&str] = if round % 4 == 3 {
            &["--phones-beside", "--force"]
        } else {
            &["--phones-beside"]
        };
        let mut children: Vec<Child> = (0..PROCESSES)
            .map(|_| start_batch(&input, &output, extra))
            .collect();
        std::thread::sleep(Duration::from_millis(20 + random.below(400)));
        for child in &mut children {
            if child.try_wait().unwrap().is_none() {
                interrupted += 1;
            }
            // SIGKILL: no handler runs, no temporary is cleaned up.
            let _ = child.kill();
            child.wait().unwrap();
        }
        assert_outputs_whole(&output, &format!("after round {round}"));
    }
    assert!(
        interrupted >= ROUNDS,
        "the kills must interrupt running batches: {interrupted} of {} processes were still running",
        ROUNDS * PROCESSES
    );

    // Resumed, two at once to completion.
    let mut last: Vec<Child> = (0..2)
        .map(|_| start_batch(&input, &output, &["--phones-beside"]))
        .collect();
    for child in &mut last {
        assert!(
            child.wait().unwrap().success(),
            "the resumed batch succeeds"
        );
    }
    assert_outputs_whole(&output, "after resuming");
    let expected: BTreeSet<PathBuf> = files(&input)
        .into_iter()
        .filter(|p| p.extension().is_some_and(|e| e == "wav"))
        .flat_map(|p| [p.with_extension("glb"), p.with_extension("wav")])
        .collect();
    assert_eq!(
        files(&output),
        expected,
        "every speech file has its GLB and WAV, and nothing else (no temporaries) is left"
    );
}
