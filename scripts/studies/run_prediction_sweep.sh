#!/usr/bin/env bash
# Success at frame steps 1..4 (every k-th frame of the step-1 sequences) with motion prediction off
# and on, RBOT protocol, SRT3D preset; one report folder per run under docs/results/sweep/.
set -euo pipefail
ROOT="${1:-data/rbot_step1}"
cd "$(dirname "$0")/../.."
for k in 1 2 3 4; do
  .venv/bin/rbot evaluate "$ROOT" --preset srt3d --frame-step "$k" --variants a_regular b_dynamiclight c_noisy d_occlusion \
      --out "docs/results/sweep/step$k-plain" --quiet | tail -2
  .venv/bin/rbot evaluate "$ROOT" --preset srt3d --frame-step "$k" --variants a_regular b_dynamiclight c_noisy d_occlusion \
      --prediction --out "docs/results/sweep/step$k-prediction" --quiet | tail -2
done
