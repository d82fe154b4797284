#!/usr/bin/env bash
# The main job on the built-in default (sets up .venv first): SimTown sequence 05 cleaned by DSLR-Seg
# (shipped weights, GT segmentation) through KISS-ICP + loop-closure SLAM, scored against ground truth.
# Extra arguments go to `slameval run`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export MPLBACKEND=Agg
.venv/bin/slameval run --preproc dslr-seg --seq 05 "$@"
