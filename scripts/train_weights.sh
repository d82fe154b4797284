#!/usr/bin/env bash
# The one command that trains the shipped DSLR weights (dslr/weights/) from SimTown training sequences only:
#   1. generates the training and target-domain sequences (first 160 frames each, with their static
#      counterparts) and the held-out evaluation sequences (whole) with `slameval simulate`, into the data
#      root ($SLAMEVAL_DATA or the per-user cache); existing sequences are reused;
#   2. trains every stage into runs/dslr-weights/ in two processes of one torch thread each (measured: on
#      the shared 2 cores one thread is ~5x faster per step than two): ae -> disc -> adv -> uda, and
#      chcp-ae -> seg -> lqi -> (once disc is done) dslr++. An interrupted run resumes where it stopped.
#      The 64-beam U-Net has its own recipe (scripts/train_seg.sh ships it): here it is the shipped seg.pt;
#   3. evaluates on held-out SimTown evaluation sequences and the held-out target sequence (`dslr eval`);
#   4. copies the weights with their model cards into dslr/weights/ (`dslr export`).
# Extra arguments go to every `dslr train` call (e.g. --ae-steps 100 for a quick try).
# DSLR_SENSOR=vlp16 trains the 16-beam weights instead (16 x 512 window): the same sequences simulated with
# the vlp16 preset into their own data root (<data root>-vlp16), run dir runs/dslr-weights-vlp16, exported to
# dslr/weights/vlp16/ (where the preprocessors look for a vlp16 sequence's weights). The shipped vlp16 weights:
#   DSLR_SENSOR=vlp16 bash scripts/train_weights.sh --ae-steps 4000 --chcp-steps 4500     (813 s here)
# (the 16-beam autoencoder's loss still fell at 1200 steps: 36.4 there, 24.4 at 4000).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
TRAIN=(train00 train01 train02 train03 train04 train05)
TARGET=(uda00 uda01)
HELD_OUT_TARGET=uda02
read -r -a EVAL <<< "${DSLR_EVAL_SEQ:-05 00}"
SENSOR=${DSLR_SENSOR:-hdl64}
DATA=$(.venv/bin/python -c "from slameval.data.location import data_root; print(data_root())")
RUN=runs/dslr-weights
OUT=dslr/weights
if [ "$SENSOR" != hdl64 ]; then
    DATA=$DATA-$SENSOR
    RUN=$RUN-$SENSOR
    OUT=$OUT/$SENSOR
fi
STAGES=(adv dslr++ uda chcp-ae disc seg lqi)
if [ "$SENSOR" = hdl64 ]; then
    STAGES=(adv dslr++ uda chcp-ae disc lqi)
    mkdir -p "$RUN" && { [ -f "$RUN/seg.pt" ] || cp "$OUT/seg.pt" "$RUN/seg.pt"; }
fi
SIM=(--sensor "$SENSOR" --data "$DATA")
COMMON=(--data "$DATA" --seq "${TRAIN[@]}" --uda-seq "${TARGET[@]}" --stride 2 --run-dir "$RUN" --no-progress)
mkdir -p "$RUN"
start=$(date +%s)

.venv/bin/slameval simulate "${SIM[@]}" --seq "${TRAIN[@]}" "${TARGET[@]}" "$HELD_OUT_TARGET" --frames 160
.venv/bin/slameval simulate "${SIM[@]}" --seq "${EVAL[@]}"

train() { .venv/bin/dslr train "$1" "${COMMON[@]}" "${@:2}"; }
( train adv "$@" && train uda "$@" ) > "$RUN/chain.log" 2>&1 &
chain=$!
( train chcp-ae "$@" && train seg "$@" && train lqi "$@" \
    && while [ ! -f "$RUN/disc.pt" ]; do sleep 10; done && train dslr++ "$@" ) > "$RUN/side.log" 2>&1 &
side=$!
wait "$chain" || { echo "training failed: see $RUN/chain.log" >&2; exit 1; }
wait "$side" || { echo "training failed: see $RUN/side.log" >&2; exit 1; }
train all "$@"   # nothing left to train: checks every stage is there
echo "training wall time: $(( $(date +%s) - start )) s" | tee "$RUN/wall_time.txt"

.venv/bin/dslr eval --data "$DATA" --seq "${EVAL[@]}" --uda-seq "$HELD_OUT_TARGET" --weights-dir "$RUN" \
    --json "$RUN/eval.json"
.venv/bin/dslr export --run-dir "$RUN" --out "$OUT" --report "$RUN/eval.json" \
    --stages "${STAGES[@]}" --command "DSLR_SENSOR=$SENSOR bash scripts/train_weights.sh $*"
