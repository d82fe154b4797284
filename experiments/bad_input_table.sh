#!/usr/bin/env bash
# The bad-input corpus of issue 9 as a Markdown table: each case's command, exit code and the last stderr
# line. Builds every input in a temp folder from the real frames in ../shared/data/kitti-00-head (or
# $KITTI_HEAD); the read-only and full-disk cases need `unshare -m` and tmpfs mounts (root), else say so.
set -uo pipefail
cd "$(dirname "$0")/.."
S=$PWD/.venv/bin/slameval
H=$(realpath "${KITTI_HEAD:-../shared/data/kitti-00-head}")
W=$(mktemp -d)
trap 'rm -rf "$W"' EXIT
cd "$W"

copy() { mkdir -p "$1" && cp -r "$H"/* "$1"/ && chmod -R u+w "$1"; }
edit_line() {  # edit_line FILE PYTHON-EXPRESSION-OF-lines: rewrite a text file's lines
    python3 -c "import sys; p=sys.argv[1]; lines=open(p).read().splitlines(); $2; open(p,'w').write('\n'.join(lines)+'\n')" "$1"
}
row() {  # row NAME COMMAND...
    local name=$1; shift
    local err rc
    err=$("$@" 2>&1 >/dev/null); rc=$?
    printf '| %s | `%s` | %s | %s |\n' "$name" "$(echo "$*" | sed "s#$S#slameval#g; s#$H#kitti-00-head#g; s#$W/##g")" "$rc" \
        "$(printf '%s\n' "$err" | grep -v '^\s*$' | tail -n 1 | sed "s#$W/##g; s#|#\\\\|#g")"
}
in_mount() {  # in_mount OPTIONS DIR COMMAND...: COMMAND with a fresh tmpfs at DIR
    local options=$1 dir=$2; shift 2
    mkdir -p "$dir"
    unshare -m sh -c 'mount -t tmpfs -o "$0" none "$1" && shift 2 && exec "$@"' "$options" "$dir" x "$@"
}

echo "| case | command | exit | stderr (last line) |"
echo "|---|---|---|---|"
mkdir -p posesonly/poses && cp "$H/poses/00.txt" posesonly/poses/05.txt
row "simulate into a root holding only poses/" "$S" simulate --data posesonly --seq 05 --frames 20
mkdir -p plyfolder && echo ply > plyfolder/000000.ply
row "info on a folder of PLY files" "$S" info --data plyfolder --seq 00
row "run on a folder of PLY files" "$S" run --data plyfolder --seq 00 --out out
copy nonrigid && edit_line nonrigid/poses/00.txt "v=[float(x) for x in lines[2].split()]; v[0]*=1.05; lines[2]=' '.join(map(repr, v))"
row "non-rigid pose rotation" "$S" info --data nonrigid --seq 00 --check
touch afile
row "--out names a file (run)" "$S" run --data "$H" --seq 00 --out afile
row "--out names a file (render)" "$S" render --data "$H" --seq 00 --out afile
row "--out below a file" "$S" run --data "$H" --seq 00 --out afile/sub
row "--data names a file, built-in id" "$S" run --data afile --seq 05
if unshare -m true 2>/dev/null; then
    row "--out on a read-only file system" in_mount ro,size=1m "$W/ro" "$S" run --data "$H" --seq 00 --out "$W/ro"
    row "disk full while writing the run" in_mount size=8k "$W/full" "$S" run --data "$H" --seq 00 --out "$W/full"
else
    echo "| read-only / full file system | (skipped: unshare -m not permitted here) | | |"
fi
copy zerobyte && : > zerobyte/sequences/00/velodyne/000003.bin
row "zero-byte scan" "$S" run --data zerobyte --seq 00 --out out
copy threepoint && head -c 48 "$H/sequences/00/velodyne/000002.bin" > threepoint/sequences/00/velodyne/000002.bin
row "3-point scan" "$S" run --data threepoint --seq 00 --out out
copy times && edit_line times/sequences/00/times.txt "lines[3], lines[4] = lines[4], lines[3]"
row "decreasing timestamps" "$S" run --data times --seq 00 --out out
copy gaps && mv gaps/sequences/00/velodyne/000005.bin gaps/sequences/00/velodyne/000006.bin
row "frame files 0-4, 6 (a gap)" "$S" run --data gaps --seq 00 --out out
copy static && cp -r static/sequences/00/velodyne static/sequences/00/velodyne_static
python3 - static/sequences/00/velodyne_static/000004.bin <<'P'
import sys, numpy as np
d = np.fromfile(sys.argv[1], np.float32); d[401] = np.nan; d.tofile(sys.argv[1])
P
row "corrupt static scan, info --check" "$S" info --data static --seq 00 --check
copy far
python3 - far/sequences/00/velodyne/000002.bin <<'P'
import sys, numpy as np
az = np.random.default_rng(0).uniform(-np.pi, np.pi, 8000)
d = np.zeros((8000, 4), np.float32); d[:, 0], d[:, 1] = 150 * np.cos(az), 150 * np.sin(az)
d.tofile(sys.argv[1])
P
row "DSLR on a scan with no point within 120 m" "$S" run --data far --seq 00 --out out --preproc dslr
copy sensor && echo '{"sensor": {"preset": "ouster128"}}' > sensor/sequences/00/metadata.json
row "unknown sensor preset in metadata.json" "$S" run --data sensor --seq 00 --out out --preproc dslr
copy float64 && python3 -c "import numpy as np, sys; p=sys.argv[1]; np.fromfile(p, '<f4').astype('<f8').tofile(p)" \
    float64/sequences/00/velodyne/000003.bin
row "scan written as float64 (whole float32 points)" "$S" run --data float64 --seq 00 --out out
copy fivekm && python3 -c "import numpy as np, sys; p=sys.argv[1]; d=np.fromfile(p, '<f4'); d[0]=5000; d.tofile(p)" \
    fivekm/sequences/00/velodyne/000001.bin
row "a point 5 km from the sensor" "$S" run --data fivekm --seq 00 --out out
copy deskew && echo '{"sensor": {"preset": "hdl64", "motion_distortion": "true"}}' > deskew/sequences/00/metadata.json
row "metadata.json field of the wrong type" "$S" run --data deskew --seq 00 --out out
mkdir -p halfply && python3 - halfply/000000.ply "$H/sequences/00/velodyne/000000.bin" <<'P'
import sys, numpy as np
d = np.fromfile(sys.argv[2], "<f4").reshape(-1, 4)
header = f"ply\nformat binary_little_endian 1.0\nelement vertex {len(d)}\n"
header += "".join(f"property float {n}\n" for n in ("x", "y", "z", "intensity")) + "end_header\n"
open(sys.argv[1], "wb").write(header.encode() + d.tobytes()[: d.nbytes // 2])
P
row "PLY scan cut in half" "$S" info --data halfply --check
mkdir -p badruns/05/run && echo '{"sequence": ' > badruns/05/run/metrics.json && echo '{}' > badruns/05/run/config.json
row "report: corrupt metrics.json only" "$S" report badruns
