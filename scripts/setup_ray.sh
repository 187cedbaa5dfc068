#!/usr/bin/env bash
# Create / update (idempotently) .venv-ray, the venv of the Ray backends (docs/ray.md):
# `--ray` of evaluation.benchmark, training.sweep (Ray Tune) and integrations/rllib.py.
# It is a venv of its own because ray[rllib] pins gymnasium to 1.2.x, older than the main
# venv's (DESIGN §8). torch is pinned to the 2.13 CPU build first (a bare "torch" would pull
# a multi-GB CUDA build); the script fails if any nvidia-* (CUDA) package ended up in it.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
VENV=.venv-ray
pipq() { "$VENV"/bin/python -m pip install --quiet "$@"; }

if [ ! -x "$VENV/bin/python" ]; then
  "$PY" -m venv "$VENV"
fi
pipq --upgrade pip
pipq "torch==2.13.*"
pipq -e ".[train,dev]"
# The ray extra last: its gymnasium pin moves gymnasium down, nothing else.
pipq -e ".[train,dev,ray]"
"$VENV"/bin/python -m pip check
if "$VENV"/bin/python -m pip list 2>/dev/null | grep -i nvidia; then
  echo "setup_ray: CUDA packages (nvidia-*) were installed in $VENV; remove $VENV and check" \
    "the torch pin" >&2
  exit 1
fi
"$VENV"/bin/python -c "import torch, sys; sys.exit(torch.version.cuda is not None)" || {
  echo "setup_ray: $VENV has a CUDA torch build; remove $VENV" >&2
  exit 1
}
"$VENV"/bin/python -c "import ray, gymnasium; print('setup_ray: ray', ray.__version__, \
'gymnasium', gymnasium.__version__)"
# numba's cache is per interpreter path: warm it here too (see scripts/setup.sh).
"$VENV"/bin/python scripts/warm_numba.py
