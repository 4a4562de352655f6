#!/usr/bin/env bash
# Creates (or refreshes) the Python venv of hetbo's outside-baseline benchmark
# (scripts/bench/outside_baselines.py: Optuna's samplers) at <repo>/.venv-bench
# from scripts/bench/requirements.txt. Idempotent: when the venv exists and was
# built from the same requirements (sha256 recorded in
# .venv-bench/.hetbo-requirements.sha256) it does nothing. Only the benchmark
# needs it; hetbo's tests never do.
#
#   scripts/bench/setup_bench_venv.sh            # create or update
#   scripts/bench/setup_bench_venv.sh --force    # rebuild from scratch
#   PYTHON=python3.11 scripts/bench/setup_bench_venv.sh
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
venv="$root/.venv-bench"
req="$root/scripts/bench/requirements.txt"
stamp="$venv/.hetbo-requirements.sha256"
python="${PYTHON:-python3}"

if ! command -v "$python" >/dev/null 2>&1; then
    echo "setup_bench_venv: '$python' not found; install Python >= 3.10 or set PYTHON" >&2
    exit 1
fi
if ! "$python" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 10) else 1)'; then
    echo "setup_bench_venv: $("$python" --version 2>&1) is too old; optuna 5 needs Python >= 3.10" >&2
    exit 1
fi

want="$(sha256sum "$req" | cut -d' ' -f1)"
if [[ "${1:-}" == "--force" ]]; then
    rm -rf "$venv"
elif [[ -x "$venv/bin/python" && -f "$stamp" && "$(cat "$stamp")" == "$want" ]]; then
    echo "setup_bench_venv: $venv is up to date"
    exit 0
fi

if [[ ! -x "$venv/bin/python" ]]; then
    echo "setup_bench_venv: creating $venv with $("$python" --version 2>&1)"
    "$python" -m venv "$venv"
fi
# The stamp is written only after a complete install, so an interrupted run
# is redone next time.
rm -f "$stamp"
"$venv/bin/python" -m pip install --disable-pip-version-check -q --upgrade pip
"$venv/bin/python" -m pip install --disable-pip-version-check -q -r "$req"
"$venv/bin/python" -c 'import optuna, numpy; print("setup_bench_venv: optuna", optuna.__version__, "numpy", numpy.__version__)'
tmp="$(mktemp "$venv/.stamp.XXXXXX")"
echo "$want" >"$tmp"
mv "$tmp" "$stamp"
echo "setup_bench_venv: $venv ready"
