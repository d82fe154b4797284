#!/usr/bin/env bash
# The one command that trains the shipped U-Net (dslr/weights/seg.pt) from SimTown training sequences only,
# with the seg stage's defaults (dslr.train.TrainConfig: a 4-level U-Net of every beam, random 128-column crops,
# unweighted BCE, static clutter and range noise; docs/results/seg-real-kitti/ says why):
#   1. generates train00-train05 (first 160 frames each, with their static counterparts) with
#      `slameval simulate` into the data root ($SLAMEVAL_DATA or the per-user cache); existing ones are reused;
#   2. trains the seg stage into runs/seg-weights/ on every second frame (one torch thread; an interrupted
#      run resumes from its last checkpoint);
#   3. measures it on the real labelled frames when they are there (../shared/data/semantickitti-frames;
#      never used for training) and on held-out SimTown 00 and 07 (`dslr eval-seg`);
#   4. copies seg.pt with its model card into dslr/weights/ (`dslr export --stages seg`).
# Extra arguments go to `dslr train` (e.g. --seg-steps 100 for a quick try).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
TRAIN=(train00 train01 train02 train03 train04 train05)
RUN=runs/seg-weights
REAL=../shared/data/semantickitti-frames
mkdir -p "$RUN"
start=$(date +%s)
.venv/bin/slameval simulate --seq "${TRAIN[@]}" --frames 160
.venv/bin/slameval simulate --seq 00 07
.venv/bin/dslr train seg --seq "${TRAIN[@]}" --stride 2 --run-dir "$RUN" --no-progress "$@"
echo "training wall time: $(( $(date +%s) - start )) s" | tee "$RUN/wall_time.txt"
.venv/bin/dslr eval-seg --seq 00 07 --stride 20 --weights "$RUN/seg.pt" --no-progress --json "$RUN/eval-simtown.json"
if [ -d "$REAL/sequences" ]; then
    .venv/bin/dslr eval-seg --data "$REAL" --seq 00 08 --weights "$RUN/seg.pt" --no-progress --json "$RUN/eval-real.json"
fi
.venv/bin/dslr export --run-dir "$RUN" --out dslr/weights --stages seg --command "bash scripts/train_seg.sh $*"
