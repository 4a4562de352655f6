#!/usr/bin/env bash
# Stage 2 of docs/benchmark.md: the shipped experiments' methods (the default
# bo{}, BO-homo, CMA-ES, random) and Optuna's TPE through `hetbo evaluate`, on
# the same episodes, seeds 0 … SEEDS−1, each recommendation re-evaluated on
# REEVAL fresh episodes; then the report.
#
#   scripts/bench/setup_bench_venv.sh && cargo build --release
#   scripts/bench/tuner_benchmark.sh [TASK …]     default: pendulum cartpole acrobot
#
# Environment: SEEDS (50), REEVAL (30), OUT (results/bench), HETBO (target/release/hetbo).
set -euo pipefail
cd "$(dirname "$0")/../.."
SEEDS=${SEEDS:-50}
REEVAL=${REEVAL:-30}
OUT=${OUT:-results/bench}
HETBO=${HETBO:-target/release/hetbo}
tasks=("$@")
[[ ${#tasks[@]} -gt 0 ]] || tasks=(pendulum cartpole acrobot)
args=()
for t in "${tasks[@]}"; do
    exp=scripts/experiments/$t.lua
    methods=()
    # pendulum.lua is the README's one-tuner experiment: its peers by alias.
    [[ $t == pendulum ]] && methods=(--method hetero --method homo --method cmaes --method random)
    /usr/bin/time -f "$t run: %e s" "$HETBO" run "$exp" "${methods[@]}" --seeds "$SEEDS" --reevaluate "$REEVAL" --out "$OUT/$t"
    /usr/bin/time -f "$t outside: %e s" .venv-bench/bin/python scripts/bench/outside_baselines.py --hetbo "$HETBO" \
        --tasks "$t" --methods optuna-tpe --seeds "$SEEDS" --reeval "$REEVAL" --out "$OUT/outside_$t.json"
    args+=("$t=$OUT/$t,$OUT/outside_$t.json")
done
python3 scripts/bench/benchmark_report.py "${args[@]}"
