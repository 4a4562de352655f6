#!/usr/bin/env bash
# Builds rust/pystep, the MuJoCo bridge's step in native code, and installs it
# into the bridges' venv as the Python module hetbo_pystep. Without it the
# bridge serves steps in Python (slower per step; same replies).
#
#   scripts/build_pystep.sh     # after scripts/setup_venv.sh
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
target="${CARGO_TARGET_DIR:-$root/target}"
python="$root/.venv/bin/python"
[[ -x "$python" ]] || { echo "build_pystep: no venv at $root/.venv; run scripts/setup_venv.sh first" >&2; exit 1; }

PYO3_PYTHON="$python" cargo build --release --quiet -p hetbo-pystep --manifest-path "$root/Cargo.toml"
so="$target/release/libhetbo_pystep.so"
[[ -f "$so" ]] || { echo "build_pystep: $so was not built" >&2; exit 1; }
site="$("$python" -c 'import sysconfig; print(sysconfig.get_paths()["platlib"])')"
tmp="$(mktemp "$site/.hetbo_pystep.XXXXXX")"
cp "$so" "$tmp"
mv "$tmp" "$site/hetbo_pystep.abi3.so"
"$python" -c 'import hetbo_pystep; print("build_pystep: hetbo_pystep installed in", hetbo_pystep.__file__)'
