#!/usr/bin/env bash
# Creates (or refreshes) the venv of HEBO, an outside baseline of its own (it pins numpy < 1.25 and pymoo 0.6.0)
# for scripts/bench/outside_baselines.py at <repo>/.venv-hebo from
# scripts/bench/requirements-hebo.txt, with scripts/setup_venv.sh's rules
# (idempotent, sha256 stamp, --force, PYTHON=…). torch's PyPI wheel brings
# several GiB of CUDA libraries even for CPU use, so only the benchmark needs
# this venv and no test installs it.
#
#   scripts/bench/setup_hebo_venv.sh            # create or update
#   scripts/bench/setup_hebo_venv.sh --force    # rebuild from scratch
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
HETBO_VENV="$root/.venv-hebo" \
HETBO_REQUIREMENTS="$root/scripts/bench/requirements-hebo.txt" \
HETBO_VENV_CHECK='import torch, hebo, numpy; from hebo.optimizers.hebo import HEBO; print("setup_hebo_venv: torch", torch.__version__, "numpy", numpy.__version__)' \
    exec "$root/scripts/setup_venv.sh" "$@"
