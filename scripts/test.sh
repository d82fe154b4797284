#!/usr/bin/env bash
# Run the test suite (sets up .venv first): ruff, pytest on the machine's own torch CPU kernels, then the
# tests marked `torch` again under torch's scalar (default) and AVX2 kernels, with oneDNN capped to SSE4.1
# and AVX2 likewise, whichever of those the machine's own run did not already use: float results differ by
# instruction set, so a test that holds on one only fails here, not on a user's machine. Extra arguments go
# to every pytest run.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export MPLBACKEND=Agg
# tests/test_report.py renders the HTML report in a real browser: Debian's chromium, headless
if ! command -v chromium >/dev/null 2>&1; then
    echo "test: installing Debian package chromium (the report's browser test)"
    SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    $SUDO apt-get install -y -q chromium >/dev/null 2>&1 \
        || { $SUDO apt-get update -q >/dev/null && $SUDO apt-get install -y -q chromium >/dev/null; } \
        || echo "test: chromium could not be installed; the report's browser test is skipped" >&2
fi
.venv/bin/ruff check slameval dslr scanio configtree scripts tests

kernels() {  # the kernels torch uses under the current ATEN_CPU_CAPABILITY, or "unsupported"
    # torch takes a capability the CPU lacks at its word (measured: avx512 on an AVX2-only EPYC)
    .venv/bin/python -c "
import os, torch
lacks_avx2 = os.environ.get('ATEN_CPU_CAPABILITY') == 'avx2' and not torch.cpu._is_avx2_supported()
print('unsupported' if lacks_avx2 else torch.backends.cpu.get_cpu_capability().lower())"
}

own=$(kernels)
echo "== all tests, torch CPU kernels: $own"
failed=()
.venv/bin/python -m pytest -q "$@" || failed+=("all tests ($own)")
for capability in default avx2; do
    got=$(ATEN_CPU_CAPABILITY=$capability kernels)
    if [ "$got" = unsupported ]; then
        echo "== torch tests under ATEN_CPU_CAPABILITY=$capability: skipped, this CPU lacks it"
        continue
    elif [ "$got" = "$own" ]; then
        echo "== torch tests under ATEN_CPU_CAPABILITY=$capability: the kernels of the run above, not rerun"
        continue
    fi
    # oneDNN (the packed autoencoders, dslr.packed) picks its kernels by its own switch: the same ISA cap
    isa=$([ "$capability" = avx2 ] && echo AVX2 || echo SSE41)
    echo "== torch tests under ATEN_CPU_CAPABILITY=$capability, ONEDNN_MAX_CPU_ISA=$isa (torch CPU kernels: $got)"
    status=0
    ATEN_CPU_CAPABILITY=$capability ONEDNN_MAX_CPU_ISA=$isa .venv/bin/python -m pytest -q -m torch "$@" \
        || status=$?
    # 5: the arguments selected no torch test
    if [ "$status" -ne 0 ] && [ "$status" -ne 5 ]; then
        failed+=("torch tests ($capability, oneDNN $isa)")
    fi
done
if [ ${#failed[@]} -gt 0 ]; then
    echo "test.sh: FAILED: ${failed[*]}" >&2
    exit 1
fi
