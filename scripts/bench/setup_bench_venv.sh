#!/usr/bin/env bash
# Creates (or refreshes) the Python venv of hetbo's outside-baseline benchmark
# (scripts/bench/outside_baselines.py: Optuna's samplers) at <repo>/.venv-bench
# from scripts/bench/requirements.txt, with scripts/setup_venv.sh's rules
# (idempotent, sha256 stamp, --force, PYTHON=…). Only the benchmark needs it;
# hetbo's tests never do.
#
#   scripts/bench/setup_bench_venv.sh            # create or update
#   scripts/bench/setup_bench_venv.sh --force    # rebuild from scratch
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
HETBO_VENV="$root/.venv-bench" \
HETBO_REQUIREMENTS="$root/scripts/bench/requirements.txt" \
HETBO_VENV_CHECK='import optuna, numpy; print("setup_bench_venv: optuna", optuna.__version__, "numpy", numpy.__version__)' \
    exec "$root/scripts/setup_venv.sh" "$@"
