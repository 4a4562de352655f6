#!/usr/bin/env bash
# Creates (or refreshes) the Python venv of hetbo's simulator bridges at
# <repo>/.venv from scripts/requirements.txt. Idempotent: when the venv exists
# and was built from the same requirements (sha256 recorded in
# .venv/.hetbo-requirements.sha256) it does nothing.
#
#   scripts/setup_venv.sh            # create or update
#   scripts/setup_venv.sh --force    # rebuild from scratch
#   PYTHON=python3.11 scripts/setup_venv.sh
#
# Another venv from another requirements file (scripts/bench/setup_bench_venv.sh):
#   HETBO_VENV=dir HETBO_REQUIREMENTS=file HETBO_VENV_CHECK='import …' scripts/setup_venv.sh
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${HETBO_VENV:-$root/.venv}"
req="${HETBO_REQUIREMENTS:-$root/scripts/requirements.txt}"
default_check='import zenoh, mujoco, gymnasium, fmpy, numpy, pythonfmu; print("setup_venv: mujoco", mujoco.__version__, "numpy", numpy.__version__)'
check="${HETBO_VENV_CHECK:-$default_check}"
stamp="$venv/.hetbo-requirements.sha256"
python="${PYTHON:-python3}"

if ! command -v "$python" >/dev/null 2>&1; then
    echo "setup_venv: '$python' not found; install Python >= 3.11 or set PYTHON" >&2
    exit 1
fi
if ! "$python" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else 1)'; then
    echo "setup_venv: $("$python" --version 2>&1) is too old; the bridges need Python >= 3.11 (tomllib)" >&2
    exit 1
fi

want="$(sha256sum "$req" | cut -d' ' -f1)"
if [[ "${1:-}" == "--force" ]]; then
    rm -rf "$venv"
elif [[ -x "$venv/bin/python" && -f "$stamp" && "$(cat "$stamp")" == "$want" ]]; then
    echo "setup_venv: $venv is up to date"
    exit 0
fi

if [[ ! -x "$venv/bin/python" ]]; then
    echo "setup_venv: creating $venv with $("$python" --version 2>&1)"
    "$python" -m venv "$venv"
fi
# The stamp is written only after a complete install, so an interrupted run
# is redone next time.
rm -f "$stamp"
"$venv/bin/python" -m pip install --disable-pip-version-check -q --upgrade pip
"$venv/bin/python" -m pip install --disable-pip-version-check -q -r "$req"
"$venv/bin/python" -c "$check"
tmp="$(mktemp "$venv/.stamp.XXXXXX")"
echo "$want" >"$tmp"
mv "$tmp" "$stamp"
echo "setup_venv: $venv ready"
