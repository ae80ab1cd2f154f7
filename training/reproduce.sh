#!/usr/bin/env bash
# Trains the default model and the ablations from a fixed seed, exports them and writes
# training/results/ablations.json.
#
# Usage: training/reproduce.sh [CORPUS_DIR] [--set KEY=VALUE ...]
#   CORPUS_DIR  the issue-3 corpus (default training/data/corpus); it must hold rig.npz (the
#               evaluation head's rig) and regions.json (lips, upper_face, lip_upper, lip_lower)
#   --set …     config overrides applied to every training run (e.g. --set train.max_steps=20)
# Environment: OUT (default training/out), RESULTS (default training/results/ablations.json),
# DEFAULT_ONLY=1 to train and export the default model only (stage 1 + stage 2, ARKit).
set -euo pipefail
cd "$(dirname "$0")/.."
CORPUS=${1:-training/data/corpus}
[ $# -gt 0 ] && shift
export PYTHONPATH=training${PYTHONPATH:+:$PYTHONPATH}
OUT=${OUT:-training/out}                                   # checkpoints and exports
RESULTS=${RESULTS:-training/results/ablations.json}
stage() {  # stage STAGE CONFIG NAME [overrides]
  local s=$1 c=$2 n=$3; shift 3
  python -m "facetalk_train.train_$s" --config "training/configs/$c.json" --out "$OUT/$n" \
    --set "data.root=$CORPUS" --set "stage1_checkpoint=$OUT/${STAGE1:-stage1_arkit}/best.pt" "$@"
}

time stage stage1 stage1_arkit stage1_arkit "$@"
time STAGE1=stage1_arkit stage stage2 stage2_arkit two_stage "$@"
python -m facetalk_train.export "$OUT/two_stage/best.pt" "$OUT/export/two_stage"
[ "${DEFAULT_ONLY:-0}" = 1 ] && exit 0

time stage stage2 no_codebook no_codebook "$@"
time stage stage2 voca_style voca_style "$@"
time stage stage1 stage1_vertex stage1_vertex "$@"
time STAGE1=stage1_vertex stage stage2 stage2_vertex two_stage_vertex "$@"
for s in no_codebook voca_style two_stage_vertex; do
  python -m facetalk_train.export "$OUT/$s/best.pt" "$OUT/export/$s"
done
python -m facetalk_train.evaluate --data "$CORPUS" --out "$RESULTS" \
  --system "two_stage=$OUT/export/two_stage" --system "no_codebook=$OUT/export/no_codebook" \
  --system "voca_style=$OUT/export/voca_style" --system "two_stage_vertex=$OUT/export/two_stage_vertex"
