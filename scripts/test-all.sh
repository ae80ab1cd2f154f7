#!/usr/bin/env bash
# Runs every test of the repository: formatting and lints, the Rust workspace's unit, parity and
# integration tests (including the Khronos glTF validator on exported files), and the training
# pipeline's pytest suite (CPU torch).
# Usage: scripts/test-all.sh   (from anywhere; needs cargo, node, npm and training/requirements.txt)
set -euo pipefail
cd "$(dirname "$0")/.."

echo "== installing the Khronos glTF validator (tools/gltf-validator)"
npm ci --prefix tools/gltf-validator --no-audit --no-fund --loglevel=error

echo "== cargo fmt --check"
cargo fmt --all -- --check

echo "== cargo clippy"
cargo clippy --workspace --all-targets --locked -- -D warnings

echo "== cargo test"
cargo test --workspace --locked

echo "== pytest training/"
python -m pytest -q training/
