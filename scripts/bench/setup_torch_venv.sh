#!/usr/bin/env bash
# Creates (or refreshes) the venv of the MPPI comparison with pytorch_mppi
# (scripts/bench/mppi_vs_pytorch.py) at <repo>/.venv-torch from
# scripts/bench/requirements-torch.txt, with scripts/setup_venv.sh's rules
# (idempotent, sha256 stamp, --force, PYTHON=…). torch is large (its PyPI
# wheel brings CUDA libraries even for CPU use), so nothing else in hetbo
# needs this venv and no test installs it.
#
#   scripts/bench/setup_torch_venv.sh            # create or update
#   scripts/bench/setup_torch_venv.sh --force    # rebuild from scratch
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
HETBO_VENV="$root/.venv-torch" \
HETBO_REQUIREMENTS="$root/scripts/bench/requirements-torch.txt" \
HETBO_VENV_CHECK='import torch, pytorch_mppi; print("setup_torch_venv: torch", torch.__version__)' \
    exec "$root/scripts/setup_venv.sh" "$@"
