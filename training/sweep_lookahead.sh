#!/usr/bin/env bash
# The look-ahead sweep: stage 2 of the default model (training/configs/stage2_arkit.json) retrained
# against one stage-1 prior at each audio look-ahead, exported, and evaluated on the held-out sets
# into training/results/lookahead.json (the ablations' format; each system's look-ahead in ms is in
# lookahead.meta.json).
#
# Usage: training/sweep_lookahead.sh [CORPUS_DIR] [--set KEY=VALUE ...]
#   CORPUS_DIR  as for training/reproduce.sh (default training/data/corpus; built when missing)
#   --set …     overrides applied to every stage-2 run (e.g. --set train.max_steps=1000)
# Environment: OUT (default training/out), RESULTS (default training/results/lookahead.json),
# JOBS (runs side by side, default 2), STAGE1 (the prior: $OUT/$STAGE1/best.pt, default
# stage1_arkit, trained first when missing).
#
# Total look-ahead = 10·right_frames + 25 ms (the mel gather) + lookahead_frames/fps (the encoder's
# first layer); the points (right_frames, lookahead_frames):
#   lookahead_-5ms  (-3, 0)     no audio past the frame's time (the nominal 0 ms)
#   lookahead_45ms  (2, 0)      the nominal 50 ms
#   lookahead_78ms  (2, 1)      the shipped default
#   lookahead_98ms  (4, 1)      the nominal 100 ms
#   lookahead_195ms (7, 3)      the nominal 200 ms
#   lookahead_unbounded (2, null)  every encoder layer bidirectional (offline only)
set -euo pipefail
cd "$(dirname "$0")/.."
CORPUS=${1:-training/data/corpus}
[ $# -gt 0 ] && shift
RESULTS=${RESULTS:-training/results/lookahead.json}
JOBS=${JOBS:-2}
export STAGE1=${STAGE1:-stage1_arkit}
. training/pipeline.sh
build_corpus_if_missing
[ -f "$OUT/$STAGE1/best.pt" ] || stage stage1 stage1_arkit "$STAGE1" "$@"

POINTS=("-5ms -3 0" "45ms 2 0" "78ms 2 1" "98ms 4 1" "195ms 7 3" "unbounded 2 null")
point() {  # point NAME RIGHT_FRAMES LOOKAHEAD_FRAMES [--set …]
  local n=lookahead_$1 r=$2 f=$3; shift 3
  stage stage2 stage2_arkit "$n" --set "model.encoder.right_frames=$r" \
    --set "model.encoder.lookahead_frames=$f" "$@" && export_model "$n"
}
SECONDS=0
pids=() status=0
for p in "${POINTS[@]}"; do
  # shellcheck disable=SC2086  # a point is three words
  point $p "$@" & pids+=($!)
  if [ ${#pids[@]} -ge "$JOBS" ]; then wait "${pids[0]}" || status=1; pids=("${pids[@]:1}"); fi
done
for pid in "${pids[@]}"; do wait "$pid" || status=1; done
echo "training: ${SECONDS} s"
[ $status = 0 ] || exit 1
systems=()
for p in "${POINTS[@]}"; do n=lookahead_${p%% *}; systems+=(--system "$n=$OUT/export/$n"); done
"$PY" -m facetalk_train.evaluate --data "$CORPUS" --out "$RESULTS" "${systems[@]}"
