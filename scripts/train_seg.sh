#!/usr/bin/env bash
# The one command that trains the shipped U-Net (dslr/weights/seg.pt): SimTown pre-training, then fine-tuning
# on the real labelled training scans of ../shared/data/semantickitti-mini (KITTI 01 02 03 05 06 07 09 10,
# SemanticKITTI labels, CC BY-NC-SA 3.0), with the recipe, steps and threshold that leave-one-sequence-out over
# those training sequences chose (scripts/select_seg.py; docs/results/seg-real-kitti/):
#   1. generates train00-train05 (first 160 frames each, with their static counterparts) and the held-out 00
#      and 07 with `slameval simulate` into the data root ($SLAMEVAL_DATA or the per-user cache);
#   2. trains the seg stage on SimTown alone into runs/seg-weights/simtown/ (the seg stage's defaults: a
#      4-level U-Net of every beam, 128-column crops, unweighted BCE, static clutter and range noise);
#   3. fine-tunes it three times (training seeds 0 1 2) into runs/seg-weights/seed<K>/: 400 steps, batches
#      half real, half SimTown, mirrored and turned about z, beams dropped, threshold 0.4;
#   4. measures each once on what it never saw: semantickitti-mini 00 + 08 and semantickitti-frames (real),
#      SimTown 00 + 07 (`dslr eval-seg --json`);
#   5. copies seed 0's seg.pt (declared before measuring, not picked) with its model card into dslr/weights/.
# Each step resumes where it stopped. Extra arguments go to the fine-tuning `dslr train` calls.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
TRAIN=(train00 train01 train02 train03 train04 train05)
REAL=../shared/data/semantickitti-mini
REAL_TRAIN=(01 02 03 05 06 07 09 10)
FRAMES=../shared/data/semantickitti-frames
RUN=runs/seg-weights
LICENCE="CC BY-NC-SA 3.0 (SemanticKITTI labels, Behley et al. 2019; KITTI scans, Geiger et al.)"
RECIPE=(seg.real.fraction=0.5 seg.augment.mirror=true seg.augment.rotate=true seg.augment.beam_dropout=0.05
        unet.threshold=0.4 "seg.real.licence=$LICENCE")
mkdir -p "$RUN"
start=$(date +%s)
.venv/bin/slameval simulate --seq "${TRAIN[@]}" --frames 160
.venv/bin/slameval simulate --seq 00 07
.venv/bin/dslr train seg --seq "${TRAIN[@]}" --stride 2 --run-dir "$RUN/simtown" --no-progress
for seed in 0 1 2; do
    .venv/bin/dslr train seg --seq "${TRAIN[@]}" --stride 2 --run-dir "$RUN/seed$seed" --no-progress \
        --real-data "$REAL" --real-seq "${REAL_TRAIN[@]}" --seg-steps 400 --seed "$seed" \
        --set "seg.init=$RUN/simtown/seg.pt" "${RECIPE[@]}" "$@"
done
echo "training wall time: $(( $(date +%s) - start )) s" | tee "$RUN/wall_time.txt"
for seed in 0 1 2; do
    weights=(--weights "$RUN/seed$seed/seg.pt" --no-progress)
    .venv/bin/dslr eval-seg --data "$REAL" --seq 00 08 "${weights[@]}" --json "$RUN/seed$seed/eval-real.json"
    .venv/bin/dslr eval-seg --data "$FRAMES" --seq 00 08 "${weights[@]}" --json "$RUN/seed$seed/eval-frames.json"
    .venv/bin/dslr eval-seg --seq 00 07 --stride 20 "${weights[@]}" --json "$RUN/seed$seed/eval-simtown.json"
done
.venv/bin/dslr export --run-dir "$RUN/seed0" --out dslr/weights --stages seg --command "bash scripts/train_seg.sh${*:+ $*}"
