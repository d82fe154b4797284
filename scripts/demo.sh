#!/usr/bin/env bash
# The main job on the built-in default (sets up .venv first): SimTown sequence 05 through SLAM, scored.
# Extra arguments go to `slameval run`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export MPLBACKEND=Agg
.venv/bin/slameval run --preproc pure-dynamic --seq 05 "$@"
