#!/usr/bin/env bash
# Checks that the crates work as published: packages every crate (`cargo package --workspace`,
# which builds each from its tarball against the others), then installs the `facetalk` CLI from
# the packaged sources alone — no path into the workspace — and animates the shipped sample with
# the built-in model and head.
#
# Usage: scripts/package-check.sh [--no-verify]   (from anywhere; about 10 minutes on 2 cores)
#   --no-verify   only build the tarballs and check their contents (seconds; what CI runs)
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
verify=1
[ "${1:-}" = "--no-verify" ] && verify=0

version=$(sed -n 's/^version = "\(.*\)"/\1/p' Cargo.toml | head -1)
echo "== cargo package --workspace"
if [ $verify = 1 ]; then
  # Cargo verifies each crate against the others' fresh tarballs, but takes a registry crate of
  # the same version for unchanged: sources it unpacked, and builds of them, from an earlier run
  # would be reused. Remove those, and verify in a target folder of its own.
  rm -rf "${CARGO_HOME:-$HOME/.cargo}"/registry/src/-*/facetalk*-"$version" target/package-verify
  cargo package --workspace --locked --allow-dirty --target-dir target/package-verify
  packages="$root/target/package-verify/package"
else
  cargo package --workspace --locked --allow-dirty --no-verify
  packages="$root/target/package"
fi

# The assets crate must carry the files the library compiles in (through its links to assets/).
listing=$(tar tzf "$packages/facetalk-assets-$version.crate")
for member in face/default_head.glb face/regions.json face/ATTRIBUTION.md model/model.json \
              model/model.safetensors model/MODEL_CARD.md; do
  grep -qx "facetalk-assets-$version/$member" <<<"$listing" \
    || { echo "facetalk-assets is missing $member" >&2; exit 1; }
done
echo "facetalk-assets carries the default head and model ($(du -h "$packages/facetalk-assets-$version.crate" | cut -f1))"
[ $verify = 1 ] || exit 0

echo "== cargo install facetalk-cli from the packaged crates"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
for crate in facetalk-assets facetalk-core facetalk facetalk-cli; do
  tar xzf "$packages/$crate-$version.crate" -C "$work"
done
# The unpublished crates resolve to their unpacked tarballs, as they would from the registry.
patch=()
for crate in facetalk-assets facetalk-core facetalk; do
  patch+=(--config "patch.crates-io.$crate.path=\"$work/$crate-$version\"")
done
(cd "$work" && cargo install --locked --path "facetalk-cli-$version" --root "$work/install" \
  --target-dir "$work/target" "${patch[@]}")
"$work/install/bin/facetalk" animate "$root/assets/samples/hello.wav" -o "$work/hello.glb"
test -s "$work/hello.glb" && test -s "$work/hello.wav"
echo "the packaged CLI animated the sample: $(du -h "$work/hello.glb" | cut -f1) GLB"
