#!/usr/bin/env bash
# The whole test suite of hetbo, runnable on a fresh machine with nothing but
# cargo and python3: it makes the Python venv and the FMUs it needs itself.
#
#   scripts/test.sh            everything (what CI runs)
#   scripts/test.sh --quick    Rust tests only, no lint, no Python
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
quick=0
[[ "${1:-}" == "--quick" ]] && quick=1

# Each step says how long the suite has run, so a slow step shows in the log.
start=$SECONDS
step() { printf '\n==> [%d s] %s\n' "$((SECONDS - start))" "$*"; }

# A one-off build (CI, a fresh clone) gains nothing from incremental caches,
# which would double the disk the build needs.
if [[ -n "${CI:-}" ]]; then export CARGO_INCREMENTAL=0; fi
TARGET_DIR=${CARGO_TARGET_DIR:-$ROOT/target}
# The TLS transport is a non-default feature (it lengthens the first build);
# the suite builds and tests with it, so the TLS test runs. Without it,
# `cargo nextest run -p hetbo-link --test ros2_tls` tests the error a
# tls/ setting gets instead. Test binaries are one per crate (e.g.
# `--test link`, `--test cli`) with a module per area: select one with a
# filter, e.g. `cargo nextest run -p hetbo -E 'test(/^robot_run::/)'`.
FEATURES=(--features hetbo-link/tls)

if [[ $quick == 0 ]]; then
    # The venv's install waits on the package index and the FMU build on
    # the CPU, so they run side by side (the FMUs pack with the system
    # python3's zipfile, which needs nothing from the venv).
    step "Python venv (.venv) from scripts/requirements.txt, beside the FMUs from rust/fmu into models/fmu/"
    mkdir -p "$TARGET_DIR"
    PYTHON=python3 scripts/build_fmu.sh > "$TARGET_DIR/build_fmu.log" 2>&1 &
    fmu=$!
    if ! scripts/setup_venv.sh; then
        kill "$fmu" 2>/dev/null || true
        exit 1
    fi
    if ! wait "$fmu"; then
        cat "$TARGET_DIR/build_fmu.log"
        echo "scripts/build_fmu.sh failed (its output is above)" >&2
        exit 1
    fi
    cat "$TARGET_DIR/build_fmu.log"
    step "The bridges' native step (rust/pystep) into the venv"
    scripts/build_pystep.sh
    step "cargo fmt --check"
    cargo fmt --all -- --check
    step "cargo clippy -D warnings"
    cargo clippy --workspace --all-targets "${FEATURES[@]}" -- -D warnings
    step "cargo doc (warnings are errors)"
    RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --quiet "${FEATURES[@]}"
fi

step "Rust tests (nextest, with hang timeouts from .config/nextest.toml)"
export HETBO_PYTHON="$ROOT/.venv/bin/python"
if cargo nextest --version >/dev/null 2>&1; then
    cargo nextest run --workspace --no-fail-fast "${FEATURES[@]}"
    # nextest does not run doctests: the examples in the docs run here.
    step "Doctests (cargo test --doc)"
    cargo test --doc --workspace --no-fail-fast "${FEATURES[@]}"
else
    cargo test --workspace --no-fail-fast "${FEATURES[@]}"
fi

if [[ $quick == 0 ]]; then
    step "hetbo check scripts/experiments/*.lua scripts/experiments/*/*.lua"
    # The binary the tests just built: `cargo run -p hetbo` would resolve
    # features for hetbo alone and build zenoh and the rest a second time.
    # The benchmarks' experiments (risk/, select/, weights/) too.
    "$TARGET_DIR/debug/hetbo" check scripts/experiments/*.lua scripts/experiments/*/*.lua
    step "Python tests of the bridges and FMUs (pytest)"
    # The controller-FMU tests export with the hetbo just built and the
    # release libhetbo_fmu.so scripts/build_fmu.sh made above.
    HETBO_BIN="$TARGET_DIR/debug/hetbo" .venv/bin/python -m pytest -q tests/python tests/ros2
    step "hetbo dashboard in headless Chromium (tests/dashboard)"
    have_browser() { command -v chromium >/dev/null && command -v chromedriver >/dev/null; }
    if ! have_browser && [[ $(id -u) == 0 ]] && command -v apt-get >/dev/null; then
        echo "installing Debian's chromium and chromium-driver"
        { apt-get update -qq && apt-get install -y -qq chromium chromium-driver >/dev/null; } ||
            echo "apt-get could not install chromium"
    fi
    if have_browser; then
        HETBO_BIN="$TARGET_DIR/debug/hetbo" .venv/bin/python -m pytest -q -rs tests/dashboard
    else
        echo "SKIPPED: the browser tests of hetbo dashboard need chromium and chromium-driver (Debian: apt-get install -y chromium chromium-driver, as root); not installed and not installable here"
    fi
fi
step "all tests passed"
