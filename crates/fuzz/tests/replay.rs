//! Every committed seed of the fuzz targets, every past finding (`fuzz/regressions/<target>/`,
//! each a crash or hang libFuzzer found, since fixed) and the model fixtures, run through the
//! targets' checks, and seeded mutants of them: none may panic.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

use facetalk_fuzz::mutate::Mutator;
use facetalk_fuzz::{Check, TARGETS, model_load};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The files of `dir` (none if it does not exist), sorted.
fn files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|entries| entries.map(|e| e.expect("a folder entry").path()).collect())
        .unwrap_or_default();
    files.retain(|f| f.is_file());
    files.sort();
    files
}

/// Runs `check` on `input`, returning the panic message if it panics.
fn run(check: Check, input: &[u8]) -> Result<(), String> {
    catch_unwind(AssertUnwindSafe(|| check(input))).map_err(|panic| {
        panic
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_default()
    })
}

#[test]
fn seeds_and_past_findings_pass_every_check() {
    let mut failures = Vec::new();
    for (target, check) in TARGETS {
        let seeds = files(&repo().join("fuzz/seeds").join(target));
        if target != "model_load" {
            assert!(!seeds.is_empty(), "fuzz/seeds/{target} has no seeds");
        }
        let regressions = files(&repo().join("fuzz/regressions").join(target));
        for file in seeds.iter().chain(&regressions) {
            let input = std::fs::read(file).expect("a seed");
            if let Err(message) = run(check, &input) {
                failures.push(format!("{}: {message}", file.display()));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The model target's seeds, packed from the fixtures as `fuzz/make_seeds.py models` packs them:
/// each loads and animates through the target's own unpacking.
#[test]
fn the_model_fixtures_load_and_animate_through_the_model_target() {
    let fixtures = repo().join("tests/fixtures");
    let read = |dir: &Path, name: &str| std::fs::read(dir.join(name)).expect("a fixture file");
    let mut cases = 0;
    for dir in subfolders(&fixtures.join("model")) {
        if !dir.join("model.json").is_file() {
            continue;
        }
        let packed = model_load::pack(
            false,
            &read(&dir, "model.json"),
            &read(&dir, "model.safetensors"),
            &[],
        );
        let unpacked = model_load::unpack(&packed).expect("a packed directory");
        model_load::check_dir(unpacked).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
        cases += 1;
    }
    for name in ["faceformer_biwi", "codetalker_biwi"] {
        let dir = fixtures.join("peers").join(name);
        let packed = model_load::pack(
            true,
            &read(&dir, "config.json"),
            &read(&dir, "model.safetensors"),
            &read(&dir, "template.safetensors"),
        );
        let unpacked = model_load::unpack(&packed).expect("a packed directory");
        model_load::check_dir(unpacked).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
        cases += 1;
    }
    assert!(cases >= 5, "only {cases} model fixtures found");
}

/// The sub-folders of `dir`, sorted.
fn subfolders(dir: &Path) -> Vec<PathBuf> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(dir)
        .expect("the fixtures folder")
        .map(|e| e.expect("a folder entry").path())
        .filter(|p| p.is_dir())
        .collect();
    dirs.sort();
    dirs
}

/// Mutants of each target's inputs (seeds, past findings; for models, two packed fixtures), the
/// same on every run: what CI can afford of fuzzing on every change. A failing mutant is saved
/// under the test's temporary folder and named in the failure.
#[test]
fn seeded_mutants_of_every_input_pass_every_check() {
    let fixtures = repo().join("tests/fixtures");
    let read = |path: PathBuf| std::fs::read(path).expect("a fixture file");
    let saved = Path::new(env!("CARGO_TARGET_TMPDIR")).join("fuzz-mutants");
    let mut failures = Vec::new();
    for (t, (target, check)) in TARGETS.into_iter().enumerate() {
        let mut inputs: Vec<Vec<u8>> = files(&repo().join("fuzz/seeds").join(target))
            .into_iter()
            .chain(files(&repo().join("fuzz/regressions").join(target)))
            .map(read)
            .collect();
        let mutants = if target == "model_load" {
            let ours = fixtures.join("model/tiny_whisper_two_stage");
            let peer = fixtures.join("peers/faceformer_biwi");
            inputs.push(model_load::pack(
                false,
                &read(ours.join("model.json")),
                &read(ours.join("model.safetensors")),
                &[],
            ));
            inputs.push(model_load::pack(
                true,
                &read(peer.join("config.json")),
                &read(peer.join("model.safetensors")),
                &read(peer.join("template.safetensors")),
            ));
            40
        } else {
            600
        };
        let mut mutator = Mutator::new(t as u64);
        for n in 0..mutants {
            let input = &inputs[n % inputs.len()];
            let other = &inputs[(n / inputs.len() + n) % inputs.len()];
            let mutant = mutator.mutate(input, other);
            if let Err(message) = run(check, &mutant) {
                std::fs::create_dir_all(&saved).unwrap();
                let file = saved.join(format!("{target}-{n}"));
                std::fs::write(&file, &mutant).unwrap();
                failures.push(format!("{}: {message}", file.display()));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
