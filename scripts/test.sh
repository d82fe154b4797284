#!/usr/bin/env bash
# Run the test suite (sets up .venv first): ruff, then pytest. Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export MPLBACKEND=Agg
.venv/bin/ruff check slameval dslr scripts tests
.venv/bin/python -m pytest -q "$@"
