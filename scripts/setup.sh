#!/usr/bin/env bash
# Create or update the project's virtual env in .venv/ from nothing; idempotent (a second call is fast).
# Installs the Debian package Open3D needs, the CPU build of torch, the project + the test and ray extras, each
# at the exact version scripts/constraints.txt pins (pyproject.toml gives ranges).
set -euo pipefail
cd "$(dirname "$0")/.."

# grep without -q reads all of ldconfig's output (with pipefail, -q's early exit would fail the pipe)
if ! ldconfig -p 2>/dev/null | grep 'libusb-1.0.so.0' >/dev/null; then
    echo "setup: installing Debian package libusb-1.0-0 (needed by Open3D)"
    SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    $SUDO apt-get install -y -q libusb-1.0-0 >/dev/null 2>&1 \
        || { $SUDO apt-get update -q >/dev/null && $SUDO apt-get install -y -q libusb-1.0-0 >/dev/null; }
fi

PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    echo "setup: creating .venv"
    "$PY" -m venv .venv
fi

stamp=.venv/.slameval-setup
want=$(cat pyproject.toml scripts/setup.sh scripts/constraints.txt | sha256sum | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
    # The packages take about 3 GB in .venv; pip's own "No space left on device" comes mid-install.
    free_mb=$(df -Pm . | awk 'NR==2 {print $4}')
    if [ "$free_mb" -lt 3500 ]; then
        echo "setup: only ${free_mb} MB free on the disk of $(pwd); the packages need about 3500 MB" >&2
        exit 1
    fi
    echo "setup: installing packages into .venv (first time: about two minutes)"
    log=.venv/setup.log
    pipi() { .venv/bin/python -m pip install -q --no-cache-dir "$@" >>"$log" 2>&1 || { cat "$log" >&2; exit 1; }; }
    : >"$log"
    pipi --upgrade pip
    # The CPU build of torch first: an unpinned torch would pull a multi-GB CUDA build.
    pipi -c scripts/constraints.txt torch
    # ray: the tests run a grid through a local Ray instance
    pipi -c scripts/constraints.txt -e '.[test,ray]'
    .venv/bin/python -c "import slameval, dslr, open3d, kiss_icp, gtsam, evo, torch" \
        || { echo "setup: the install did not complete (pip log: .venv/setup.log)" >&2; exit 1; }
    echo "$want" > "$stamp"
fi
