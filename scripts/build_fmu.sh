#!/usr/bin/env bash
# Builds rust/fmu (one shared library for all built-in models, exporting both
# the FMI 2.0 and the FMI 3.0 co-simulation API) and packs models/fmu/<name>.fmu
# for each FMU hetbo-fmu-describe --list names:
#   modelDescription.xml            generated from the model code (fmiVersion 2.0 or 3.0)
#   binaries/linux64/<id>.so        FMI 2.0: the same libhetbo_fmu.so under each modelIdentifier
#   binaries/<arch>-linux/<id>.so   FMI 3.0: the same library (FMI 3.0 platform tuple)
# <model>.fmu declares FMI 2.0, <model>_fmi3.fmu FMI 3.0 (an archive has one
# fmiVersion); pendulum_nostate[_fmi3].fmu is the pendulum without FMU state support.
# The same library is the binary of the MPPI controller FMUs `hetbo export-fmu`
# packs (docs/fmu.md); it finds it at $CARGO_TARGET_DIR/release/libhetbo_fmu.so.
#
#   scripts/build_fmu.sh            # release build into $CARGO_TARGET_DIR (default <repo>/target)
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
target="${CARGO_TARGET_DIR:-$root/target}"
out="$root/models/fmu"
python="${PYTHON:-python3}"
# The venv's python unless PYTHON names one (scripts/test.sh packs while the
# venv is being made).
if [[ -z "${PYTHON:-}" && -x "$root/.venv/bin/python" ]]; then python="$root/.venv/bin/python"; fi

# native_master: the compiled FMI master the tests and the benchmark also run.
cargo build --release --quiet -p hetbo-fmu --lib --bins --example native_master --manifest-path "$root/Cargo.toml"
so="$target/release/libhetbo_fmu.so"
describe="$target/release/hetbo-fmu-describe"
for f in "$so" "$describe"; do
    [[ -f "$f" ]] || { echo "build_fmu: $f was not built" >&2; exit 1; }
done

mkdir -p "$out"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
"$describe" --list | while read -r stem model id kind version; do
    dir="$work/$stem"
    flag=()
    [[ "$kind" == nostate ]] && flag+=(--nostate)
    case "$version" in
        2.0) platform=linux64 ;;
        3.0) platform="$(uname -m)-linux"; flag+=(--fmi3) ;;
        *) echo "build_fmu: unknown FMI version '$version' for $stem" >&2; exit 1 ;;
    esac
    mkdir -p "$dir/binaries/$platform"
    "$describe" "$model" "${flag[@]}" >"$dir/modelDescription.xml"
    cp "$so" "$dir/binaries/$platform/$id.so"
    tmp="$out/.$stem.fmu.tmp"
    (cd "$dir" && "$python" -m zipfile -c "$tmp" modelDescription.xml binaries)
    mv "$tmp" "$out/$stem.fmu"
    echo "build_fmu: $out/$stem.fmu ($id, $kind, FMI $version)"
done
