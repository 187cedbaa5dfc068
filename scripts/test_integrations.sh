#!/usr/bin/env bash
# Set up (idempotent) and run each library adapter's tests in the venv that holds the library:
#   torchrl, tianshou -> .venv;  benchmarl -> .venv-benchmarl;  agilerl -> .venv-agilerl
# Usage: bash scripts/test_integrations.sh [torchrl|tianshou|benchmarl|agilerl ...] (default:
# all). A library missing from its venv is a failure, never a skip.
set -euo pipefail
cd "$(dirname "$0")/.."
LIBS=("$@")
[ ${#LIBS[@]} -eq 0 ] && LIBS=(torchrl tianshou benchmarl agilerl)
bash scripts/setup_integrations.sh "${LIBS[@]}"
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 NUMBA_NUM_THREADS=1 MPLBACKEND=Agg

venv_of() {
  case "$1" in
    torchrl | tianshou) echo .venv ;;
    benchmarl) echo .venv-benchmarl ;;
    agilerl) echo .venv-agilerl ;;
    *) echo "test_integrations: unknown library '$1'" >&2; exit 2 ;;
  esac
}

for lib in "${LIBS[@]}"; do
  venv=$(venv_of "$lib")
  if ! "$venv/bin/python" -c "import $lib" 2>/dev/null; then
    echo "test_integrations: $lib is not importable in $venv" \
      "(bash scripts/setup_integrations.sh $lib)" >&2
    exit 1
  fi
  echo "== $lib ($venv)"
  "$venv/bin/python" -m pytest -q "tests/integrations/test_$lib.py" -p no:cacheprovider
done
