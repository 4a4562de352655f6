#!/usr/bin/env bash
# Tuning for the bad days (docs/results.md): on each task's risk experiments
# (scripts/experiments/risk/TASK*.lua) — the quantile objective (BO-hetero,
# BO-homo, CMA-ES, random), the same with safety (BO-hetero, BO-homo), the
# mean-objective default — and Optuna's TPE on the empirical quantile
# through `hetbo evaluate`, seeds 0 … SEEDS−1, each final recommendation
# re-evaluated on REEVAL fresh episodes; then the report.
#
#   scripts/bench/setup_bench_venv.sh && cargo build --release
#   scripts/bench/risk_benchmark.sh [TASK …]     default: cartpole
#
# Environment: SEEDS (30), REEVAL (50), OUT (results/risk), HETBO (target/release/hetbo).
set -euo pipefail
cd "$(dirname "$0")/../.."
SEEDS=${SEEDS:-30}
REEVAL=${REEVAL:-50}
OUT=${OUT:-results/risk}
HETBO=${HETBO:-target/release/hetbo}
tasks=("$@")
[[ ${#tasks[@]} -gt 0 ]] || tasks=(cartpole)
args=()
for t in "${tasks[@]}"; do
    runs=()
    for v in "" -safe -mean; do
        exp=scripts/experiments/risk/$t$v.lua
        /usr/bin/time -f "$t$v run: %e s" "$HETBO" run "$exp" --seeds "$SEEDS" --reevaluate "$REEVAL" \
            --out "$OUT/$t$v" --plain
        runs+=("$OUT/$t$v")
    done
    /usr/bin/time -f "$t outside: %e s" .venv-bench/bin/python scripts/bench/outside_baselines.py --hetbo "$HETBO" \
        --tasks "scripts/experiments/risk/$t.lua" --methods optuna-tpe --seeds "$SEEDS" --reeval "$REEVAL" \
        --out "$OUT/outside_$t.json"
    args+=("$t=$(IFS=,; echo "${runs[*]}"),$OUT/outside_$t.json")
done
python3 scripts/bench/risk_report.py "${args[@]}"
