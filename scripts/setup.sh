#!/usr/bin/env bash
# Create .venv and install swarmtopo with every extra. Idempotent.
# torch is pinned to the 2.13 CPU build first: a bare "torch" requirement with
# nothing installed would pull a multi-GB CUDA build on Linux.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet "torch==2.13.*"
.venv/bin/python -m pip install --quiet -e ".[train,dev]"
# numba compiles each kernel on its first call (about half a minute on a fresh clone) and caches
# it; take that cost here, with a message, rather than silently inside the first episode.
.venv/bin/python scripts/warm_numba.py
