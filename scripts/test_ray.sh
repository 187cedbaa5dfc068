#!/usr/bin/env bash
# Run tests/distributed/ (the Ray backends: benchmark --ray, training.sweep, integrations/rllib.py) in
# .venv-ray, with one BLAS/torch/numba thread. Runs scripts/setup_ray.sh first (idempotent: it
# creates .venv-ray or brings it up to date); fails, saying so, when Ray cannot be imported
# there. Extra arguments go to pytest. Ray's state is under /tmp/ray; every test stops the Ray instance it started.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup_ray.sh
if ! .venv-ray/bin/python -c "import ray, ray.rllib, ray.tune" 2>/dev/null; then
  echo "test_ray: .venv-ray cannot import ray (ray.rllib, ray.tune); run" \
    "'bash scripts/setup_ray.sh' (or remove .venv-ray and rerun this script)" >&2
  exit 1
fi
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 NUMBA_NUM_THREADS=1 MPLBACKEND=Agg
# tests/distributed/conftest.py turns a missing Ray into a collection error instead of leaving the folder out.
export SWARMTOPO_REQUIRE_RAY=1
.venv-ray/bin/python -m pytest -q -p no:cacheprovider tests/distributed "$@"
