#!/usr/bin/env bash
# Runs every fuzz target (fuzz/fuzz_targets: audio decoding and resampling, model directories,
# glTF/GLB avatars, OBJ templates, phone timings, JSON motions) for SECONDS each under libFuzzer,
# starting from the committed seeds (fuzz/seeds), the past findings (fuzz/regressions) and the
# corpus earlier runs grew (fuzz/corpus, not committed), then prints one line per target.
#
# Usage: scripts/fuzz.sh [SECONDS]   (default 60; CI runs 20, the release check 600)
#   FUZZ_JOBS=N        targets run N at a time (default 1)
#   FUZZ_TARGETS="a b" only these targets
# Needs cargo-fuzz (`cargo install cargo-fuzz --locked`) and, for AddressSanitizer, the nightly
# toolchain; on stable the targets run without a sanitizer (panics, hangs and runaway memory are
# still caught). A finding is written to fuzz/artifacts/<target>/ and fails the run: reproduce it
# with `cargo +nightly fuzz run <target> <file>` (from fuzz/), fix it, and commit the file under
# fuzz/regressions/<target>/ with a name that says what it was (crates/fuzz/tests/replay.rs runs
# them all in the test suite).
set -euo pipefail
cd "$(dirname "$0")/../fuzz"
seconds=${1:-60}
jobs=${FUZZ_JOBS:-1}
targets=${FUZZ_TARGETS:-"audio_decode resample_stream model_load gltf_import obj_import phone_tsv motion_json"}

cargo fuzz --version >/dev/null 2>&1 \
  || { echo "cargo-fuzz is missing: cargo install cargo-fuzz --locked" >&2; exit 1; }
if cargo +nightly --version >/dev/null 2>&1; then
  fuzz=(cargo +nightly fuzz)
  sanitizer=address
else
  echo "no nightly toolchain: fuzzing without AddressSanitizer" >&2
  fuzz=(cargo fuzz)
  sanitizer=none
fi

echo "== building the fuzz targets (sanitizer: $sanitizer)"
"${fuzz[@]}" build --sanitizer "$sanitizer"

# The model target's seeds are the committed model fixtures, packed (see fuzz/make_seeds.py).
python3 make_seeds.py models corpus/model_load_seeds

logs=$(mktemp -d)
trap 'rm -rf "$logs"' EXIT
run_target() {
  local target=$1
  local seeds=seeds/$target
  [ "$target" = model_load ] && seeds=corpus/model_load_seeds
  mkdir -p "corpus/$target" "artifacts/$target" "regressions/$target"
  # -timeout: one input taking longer is a finding (a hang); -rss_limit_mb: so is using more.
  "${fuzz[@]}" run --sanitizer "$sanitizer" "$target" "corpus/$target" "$seeds" "regressions/$target" -- \
    -max_total_time="$seconds" -timeout=25 -rss_limit_mb=2048 -print_final_stats=1 \
    >"$logs/$target.log" 2>&1
}

failed=0
running=0
for target in $targets; do
  run_target "$target" &
  running=$((running + 1))
  if [ "$running" -ge "$jobs" ]; then
    wait -n || true
    running=$((running - 1))
  fi
done
wait || true

printf '%-16s %8s %10s %8s  %s\n' target seconds runs corpus result
for target in $targets; do
  log=$logs/$target.log
  runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  secs=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -1)
  corpus=$(find "corpus/$target" -type f | wc -l)
  finding=$(sed -n 's/.*Test unit written to \(.*\)/\1/p' "$log" | tail -1)
  if [ -n "$finding" ] || ! grep -q '^stat::number_of_executed_units' "$log"; then
    failed=1
    printf '%-16s %8s %10s %8s  %s\n' "$target" "$seconds" "${runs:-?}" "$corpus" "FINDING ${finding:-(see below)}"
    grep -E 'panicked|ERROR|SUMMARY' "$log" | head -5 | sed 's/^/    /'
  else
    printf '%-16s %8s %10s %8s  %s\n' "$target" "$seconds" "$runs" "$corpus" "ok (${secs} exec/s)"
  fi
done
exit $failed
