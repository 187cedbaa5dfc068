#!/usr/bin/env bash
# Set up (idempotent) and run the lint and the test suite with one BLAS/torch thread.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 NUMBA_NUM_THREADS=1 MPLBACKEND=Agg
.venv/bin/ruff check .
.venv/bin/python -m pytest -q "$@"
bash scripts/test_integrations.sh
bash scripts/test_ray.sh
