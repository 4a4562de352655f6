#!/usr/bin/env bash
# Creates (or refreshes) the venv of the model-based outside baselines (BoTorch's SingleTaskGP + LogEI, Optuna's GPSampler)
# for scripts/bench/outside_baselines.py at <repo>/.venv-gp from
# scripts/bench/requirements-gp.txt, with scripts/setup_venv.sh's rules
# (idempotent, sha256 stamp, --force, PYTHON=…). torch's PyPI wheel brings
# several GiB of CUDA libraries even for CPU use, so only the benchmark needs
# this venv and no test installs it.
#
#   scripts/bench/setup_gp_venv.sh            # create or update
#   scripts/bench/setup_gp_venv.sh --force    # rebuild from scratch
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
HETBO_VENV="$root/.venv-gp" \
HETBO_REQUIREMENTS="$root/scripts/bench/requirements-gp.txt" \
HETBO_VENV_CHECK='import torch, botorch, optuna; print("setup_gp_venv: torch", torch.__version__, "botorch", botorch.__version__, "optuna", optuna.__version__)' \
    exec "$root/scripts/setup_venv.sh" "$@"
