#!/usr/bin/env bash
# Trains the default model (two-stage on the Whisper front end distilled for streaming, its
# checkpoint chosen on real speech: needs training/data/real_speech from
# `python -m training.real_speech.fetch`) and the
# ablations from a fixed seed, exports them and writes
# training/results/ablations.json. Builds the corpus first when CORPUS_DIR does not exist.
#
# Usage: training/reproduce.sh [CORPUS_DIR] [--set KEY=VALUE ...]
#   CORPUS_DIR  the issue-3 corpus (default training/data/corpus); it must hold rig.npz (the
#               evaluation head's rig) and regions.json (lips, upper_face, lip_upper, lip_lower).
#               Missing: built with `python -m training.corpus.build --hours 3.1 --seed 1
#               --vertices float16` (vertices are 3.3 GB an hour in float16, read per item from
#               the memory-mapped files)
#               (needs the system packages of training/requirements.txt and target/release/facetalk)
#   --set …     config overrides applied to every training run (e.g. --set train.max_steps=20)
# Environment: OUT (default training/out), RESULTS (default training/results/ablations.json),
# PRIOR_RESULTS (default training/results/prior_reconstruction.json: the two priors' reconstruction
# of the ground truth, the floor under their two-stage models), DEFAULT_ONLY=1 to train and export
# the default model only (stage 1 + stage 2, ARKit).
#
# Independent chains run side by side: the default model (stage 1 → stage 2), the one-stage
# ablations (no_codebook → voca_style) and the vertex-space model (stage 1 → stage 2). The runs are
# single-threaded (train.num_threads = 1) except those on the distilled front end
# (configs/stage2_whisper_quiet*.json and the *_whisper_quiet_lead ablations: 2 threads, as their
# recorded runs were trained).
set -euo pipefail
cd "$(dirname "$0")/.."
CORPUS=${1:-training/data/corpus}
[ $# -gt 0 ] && shift
RESULTS=${RESULTS:-training/results/ablations.json}
PRIOR_RESULTS=${PRIOR_RESULTS:-training/results/prior_reconstruction.json}
. training/pipeline.sh
build_corpus_if_missing

whisper_quiet_if_missing
default_chain() {
  stage stage1 stage1_arkit stage1_arkit "$@"
  # stage 2 on the distilled front end, a quarter of its utterances led in by quiet
  STAGE1=stage1_arkit stage stage2 stage2_whisper_quiet_lead two_stage_whisper_quiet_lead \
    --set train.keep_checkpoints=true "$@"
  select_on_real_speech two_stage_whisper_quiet_lead
  # The chosen checkpoint fine-tuned with the frames weighted by their seal (data.closure_weight
  # 10) and jawOpen (data.open_weight 40), that run's checkpoint chosen on real speech.
  stage stage2 stage2_whisper_quiet_lead_cw10_ow40 two_stage_whisper_quiet_lead_cw10_ow40 \
    --set "init_checkpoint=$(chosen_checkpoint two_stage_whisper_quiet_lead)" "$@"
  select_on_real_speech two_stage_whisper_quiet_lead_cw10_ow40
  # What ships (assets/model): that checkpoint with frame detectors whose floors keep the corpus's
  # validation LVE, the floors chosen on real speech.
  "$PY" -m facetalk_train.fit_detectors --checkpoint "$(chosen_checkpoint two_stage_whisper_quiet_lead_cw10_ow40)" \
    --out "$OUT/two_stage_whisper_quiet_lead_cw10_ow40_detectors" --threads 2 \
    > "$OUT/two_stage_whisper_quiet_lead_cw10_ow40_detectors.log" 2>&1 \
    || { echo "fit_detectors failed: see $OUT/two_stage_whisper_quiet_lead_cw10_ow40_detectors.log" >&2; return 1; }
  select_on_real_speech two_stage_whisper_quiet_lead_cw10_ow40_detectors
  # the log-mel front end (assets/model_logmel, the fast option) against the same prior
  [ "${DEFAULT_ONLY:-0}" = 1 ] || { STAGE1=stage1_arkit stage stage2 stage2_arkit two_stage "$@" && export_model two_stage; }
}
if [ "${DEFAULT_ONLY:-0}" = 1 ]; then
  time default_chain "$@"
  echo "default model (assets/model): $OUT/export/two_stage_whisper_quiet_lead_cw10_ow40_detectors"
  exit 0
fi
ablation_chain() {
  # the ablations on the default's front end and data (quiet lead-ins), chosen the same way
  stage stage2 stage2_whisper_quiet_lead no_codebook_whisper_quiet_lead --set model.system=no_codebook \
    --set train.keep_checkpoints=true "$@" && select_on_real_speech no_codebook_whisper_quiet_lead
  stage stage2 voca_style_whisper_quiet_lead voca_style_whisper_quiet_lead "$@" \
    && select_on_real_speech voca_style_whisper_quiet_lead
  stage stage2 no_codebook no_codebook "$@" && export_model no_codebook
  stage stage2 voca_style voca_style "$@" && export_model voca_style
}
vertex_chain() {
  stage stage1 stage1_vertex stage1_vertex "$@"
  STAGE1=stage1_vertex stage stage2 stage2_vertex two_stage_vertex "$@"
  export_model two_stage_vertex
  # the vertex-space ablation on the default's front end and data, chosen the same way
  STAGE1=stage1_vertex stage stage2 stage2_vertex_whisper_quiet_lead two_stage_vertex_whisper_quiet_lead "$@" \
    && select_on_real_speech two_stage_vertex_whisper_quiet_lead
}
SECONDS=0
default_chain "$@" & a=$!
ablation_chain "$@" & b=$!
vertex_chain "$@" & c=$!
status=0
for pid in $a $b $c; do wait "$pid" || status=1; done
echo "training: ${SECONDS} s"
[ $status = 0 ] || exit 1
"$PY" -m facetalk_train.evaluate --data "$CORPUS" --out "$RESULTS" \
  --system "two_stage_whisper=$OUT/export/two_stage_whisper_quiet_lead_cw10_ow40_detectors" \
  --system "no_codebook_whisper=$OUT/export/no_codebook_whisper_quiet_lead" \
  --system "voca_style_whisper=$OUT/export/voca_style_whisper_quiet_lead" \
  --system "two_stage_vertex_whisper=$OUT/export/two_stage_vertex_whisper_quiet_lead" \
  --system "two_stage=$OUT/export/two_stage" --system "no_codebook=$OUT/export/no_codebook" \
  --system "voca_style=$OUT/export/voca_style" --system "two_stage_vertex=$OUT/export/two_stage_vertex"
"$PY" -m facetalk_train.evaluate --data "$CORPUS" --out "$PRIOR_RESULTS" \
  --prior "stage1_arkit=$OUT/stage1_arkit/best.pt" --prior "stage1_vertex=$OUT/stage1_vertex/best.pt"
