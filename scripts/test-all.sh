#!/usr/bin/env bash
# Runs every test of the repository: formatting and lints, the Rust workspace's unit, parity and
# integration tests (including the Khronos glTF validator on exported files), and the Python
# tests of training/ (corpus generator, checkpoint converter, training pipeline; CPU torch).
# Usage: scripts/test-all.sh   (from anywhere; needs cargo, node and npm, and for the Python tests
# flite, espeak-ng, sox and training/requirements-test.txt in $PYTHON, default python3)
set -euo pipefail
cd "$(dirname "$0")/.."

# Each step's heading carries the time since the start, so a slow step shows in any log (CI's
# 25-minute budget).
step() { printf '== [%d:%02d] %s\n' $((SECONDS / 60)) $((SECONDS % 60)) "$*"; }

step "installing the Khronos glTF validator (tools/gltf-validator)"
npm ci --prefix tools/gltf-validator --no-audit --no-fund --loglevel=error

step "cargo fmt --check"
cargo fmt --all -- --check

step "cargo clippy"
cargo clippy --workspace --all-targets --locked -- -D warnings

# The player without its default `audio` feature (no ALSA): the silent output must stay in step.
step "cargo clippy -p facetalk-viewer --no-default-features"
cargo clippy -p facetalk-viewer --no-default-features --all-targets --locked -- -D warnings

# The library a game embeds: without default features it builds on samples alone, and no CLI,
# window or GPU crate reaches it.
step "cargo clippy -p facetalk --no-default-features (the lean library)"
cargo clippy -p facetalk --no-default-features --lib --locked -- -D warnings
heavy=$(cargo tree -p facetalk -e normal --no-default-features --locked --prefix none \
  | grep -E '^(clap|indicatif|anyhow|egui|eframe|wgpu|rodio|symphonia) ' || true)
if [ -n "$heavy" ]; then
  echo "the library depends on crates it must not: $heavy" >&2
  exit 1
fi

step "cargo doc"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --locked

step "cargo test"
cargo test --workspace --locked

# Every crate packages, and the assets crate carries the default head and model
# (`scripts/package-check.sh` without --no-verify also installs the CLI from the packages).
step "cargo package"
scripts/package-check.sh --no-verify

# The corpus generator's tests drive the CLI that `cargo test` just built for its own CLI tests
# (a separate `cargo build -p facetalk-cli` resolves other features and rebuilds, ~2 min).
step "pytest training/ (corpus generator, which drives target/debug/facetalk; converter; training)"
FACETALK_BIN="${CARGO_TARGET_DIR:-$PWD/target}/debug/facetalk" "${PYTHON:-python3}" -m pytest -q training/

step "all tests passed"
