#!/usr/bin/env bash
# Create / update (idempotently) the venvs of the researcher-library adapters (integrations/):
#   .venv           torchrl, tianshou   (they share the main venv: pip check stays clean)
#   .venv-benchmarl benchmarl           (needs torchrl < 0.12, older than the torchrl extra)
#   .venv-agilerl   agilerl             (its pettingzoo < 1.27 pin conflicts with the env's)
# Usage: bash scripts/setup_integrations.sh [torchrl|tianshou|benchmarl|agilerl ...]
# (default: all). torch is pinned to the 2.13 CPU build first in every venv; the script fails
# if any nvidia-* (CUDA) package ended up in one.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
TORCH="torch==2.13.*"
# torchvision (a benchmarl dependency) must match torch 2.13, else pip swaps torch for another
# release, with CUDA libraries.
TORCHVISION="torchvision==0.28.*"
LIBS=("$@")
[ ${#LIBS[@]} -eq 0 ] && LIBS=(torchrl tianshou benchmarl agilerl)

pipq() { "$1"/bin/python -m pip install --quiet "${@:2}"; }

make_venv() {  # make_venv DIR: a venv with pip upgraded and the CPU torch in it
  if [ ! -x "$1/bin/python" ]; then
    "$PY" -m venv "$1"
  fi
  pipq "$1" --upgrade pip
  pipq "$1" "$TORCH"
}

check_venv() {  # check_venv DIR: no CUDA packages, consistent requirements
  if "$1"/bin/python -m pip list 2>/dev/null | grep -i '^nvidia'; then
    echo "setup_integrations: CUDA packages (nvidia-*) were installed in $1; remove $1 and" \
      "check the torch pin" >&2
    exit 1
  fi
  "$1"/bin/python -c "import torch, sys; sys.exit(torch.version.cuda is not None)" || {
    echo "setup_integrations: $1 has a CUDA torch build; remove $1" >&2
    exit 1
  }
}

for lib in "${LIBS[@]}"; do
  case "$lib" in
    torchrl | tianshou)
      [ -x .venv/bin/python ] || bash scripts/setup.sh
      pipq .venv "$TORCH"
      pipq .venv -e ".[train,dev,$lib]"
      .venv/bin/python -m pip check
      check_venv .venv
      ;;
    benchmarl)
      make_venv .venv-benchmarl
      pipq .venv-benchmarl "$TORCHVISION"
      pipq .venv-benchmarl -e ".[dev,benchmarl]"
      .venv-benchmarl/bin/python -m pip check
      check_venv .venv-benchmarl
      ;;
    agilerl)
      # agilerl 2.58 pins pettingzoo < 1.27; the env needs >= 1.27 (PettingZoo's registry).
      # The extra holds agilerl's other dependencies; agilerl itself goes in without its pins,
      # and pip check may then report that one pin and nothing else.
      make_venv .venv-agilerl
      pipq .venv-agilerl -e ".[dev,agilerl]"
      pipq .venv-agilerl --no-deps "agilerl==2.58.*"
      problems=$(.venv-agilerl/bin/python -m pip check 2>&1 | grep -v '^No broken' \
        | grep -v '^agilerl 2\.58\.[0-9]* has requirement pettingzoo<1\.27' || true)
      if [ -n "$problems" ]; then
        echo "setup_integrations: pip check in .venv-agilerl: $problems" >&2
        exit 1
      fi
      check_venv .venv-agilerl
      ;;
    *)
      echo "setup_integrations: unknown library '$lib' (torchrl, tianshou, benchmarl, agilerl)" >&2
      exit 2
      ;;
  esac
done
