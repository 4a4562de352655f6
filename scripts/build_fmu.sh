#!/usr/bin/env bash
# Builds rust/fmu (one shared library for all built-in models) and packs
# models/fmu/<name>.fmu for each model hetbo-fmu-describe --list names:
#   modelDescription.xml            generated from the model code
#   binaries/linux64/<id>.so        the same libhetbo_fmu.so under each modelIdentifier
# pendulum_nostate.fmu is the pendulum without FMU state support.
#
#   scripts/build_fmu.sh            # release build into $CARGO_TARGET_DIR (default <repo>/target)
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
target="${CARGO_TARGET_DIR:-$root/target}"
out="$root/models/fmu"
python="${PYTHON:-python3}"
if [[ -x "$root/.venv/bin/python" ]]; then python="$root/.venv/bin/python"; fi

cargo build --release --quiet -p hetbo-fmu --manifest-path "$root/Cargo.toml"
so="$target/release/libhetbo_fmu.so"
describe="$target/release/hetbo-fmu-describe"
for f in "$so" "$describe"; do
    [[ -f "$f" ]] || { echo "build_fmu: $f was not built" >&2; exit 1; }
done

mkdir -p "$out"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
"$describe" --list | while read -r stem model id kind; do
    dir="$work/$stem"
    mkdir -p "$dir/binaries/linux64"
    flag=()
    [[ "$kind" == nostate ]] && flag=(--nostate)
    "$describe" "$model" "${flag[@]}" >"$dir/modelDescription.xml"
    cp "$so" "$dir/binaries/linux64/$id.so"
    tmp="$out/.$stem.fmu.tmp"
    (cd "$dir" && "$python" -m zipfile -c "$tmp" modelDescription.xml binaries)
    mv "$tmp" "$out/$stem.fmu"
    echo "build_fmu: $out/$stem.fmu ($id, $kind)"
done
