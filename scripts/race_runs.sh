#!/usr/bin/env bash
# N pairs (default 20) of identical `slameval run` started together into one --out, on the real frames of
# ../shared/data/kitti-00-head (or $KITTI_HEAD): every published run must hold all its files, no staging
# folder may be left, and both runs of a pair exit 0 (one computes, the other waits, then reuses).
set -uo pipefail
cd "$(dirname "$0")/.."
N=${1:-20}
DATA=$(realpath "${KITTI_HEAD:-../shared/data/kitti-00-head}")
W=$(mktemp -d)
trap 'rm -rf "$W"' EXIT
export MPLBACKEND=Agg
FILES="config.json metrics.json loop_closures.csv trajectory.png"
for name in poses odometry gt; do
    for fmt in kitti kitti_lidar tum; do FILES="$FILES pure-dynamic_${name}_${fmt}.txt"; done
done
incomplete=0 failed=0
for i in $(seq 1 "$N"); do
    out=$W/out-$i
    for who in a b; do
        .venv/bin/slameval run --data "$DATA" --seq 00 --out "$out" >"$W/$who.out" 2>"$W/$who.err" &
        eval "pid_$who=$!"
    done
    wait "$pid_a"; ra=$?; wait "$pid_b"; rb=$?
    run=$(ls -d "$out"/00/pure-dynamic-???????? 2>/dev/null | head -n 1)
    missing=$(for f in $FILES; do [ -f "$run/$f" ] || printf '%s ' "$f"; done)
    stray=$(find "$out/00" -maxdepth 1 -name '.*partial-*' -o -maxdepth 1 -name '.*old-*' | wc -l)
    [ -n "$missing" ] && incomplete=$((incomplete + 1))
    [ "$ra" -ne 0 ] || [ "$rb" -ne 0 ] || [ "$stray" -ne 0 ] && failed=$((failed + 1))
    said() { grep -oE "reused the finished run|waiting for another run|run directory|error.*" "$W/$1.err" | tr '\n' ';'; }
    echo "pair $i: exits $ra $rb; missing [${missing}]; stray temp folders $stray; a: $(said a) b: $(said b)"
done
echo "incomplete published runs: $incomplete of $N; pairs with a failed exit or stray folder: $failed"
[ "$incomplete" -eq 0 ] && [ "$failed" -eq 0 ]
