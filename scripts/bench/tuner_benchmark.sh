#!/usr/bin/env bash
# Stage 2 of docs/benchmark.md: the shipped experiments' methods (the default
# bo{}, BO-homo, CMA-ES, random), Optuna's TPE and GPSampler, BoTorch's
# SingleTaskGP + LogEI and (on the tasks of HEBO_TASKS) HEBO through `hetbo
# evaluate`, on the same episodes, seeds 0 … SEEDS−1, each recommendation
# re-evaluated on REEVAL fresh episodes; then the report.
#
#   scripts/bench/setup_bench_venv.sh && scripts/bench/setup_gp_venv.sh && cargo build --release
#   scripts/bench/setup_hebo_venv.sh                # for HEBO_TASKS
#   scripts/bench/tuner_benchmark.sh [TASK …]     default: pendulum cartpole acrobot
#
# Environment: SEEDS (50), REEVAL (30), OUT (results/bench), HETBO (target/release/hetbo),
# GP (1: run the PyTorch peers), HEBO_TASKS (none; e.g. "cartpole": HEBO takes
# about 3 min a seed here, two orders of magnitude above the others).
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
    files="$OUT/outside_$t.json"
    # The model-based peers, each in its own venv (PyTorch; HEBO pins old numpy).
    if [[ ${GP:-1} == 1 ]]; then
        /usr/bin/time -f "$t gp: %e s" .venv-gp/bin/python scripts/bench/outside_baselines.py --hetbo "$HETBO" \
            --tasks "$t" --methods botorch-logei,optuna-gp --seeds "$SEEDS" --reeval "$REEVAL" --out "$OUT/outside_gp_$t.json"
        files+=",$OUT/outside_gp_$t.json"
    fi
    if [[ " ${HEBO_TASKS:-} " == *" $t "* ]]; then
        /usr/bin/time -f "$t hebo: %e s" .venv-hebo/bin/python scripts/bench/outside_baselines.py --hetbo "$HETBO" \
            --tasks "$t" --methods hebo --seeds "$SEEDS" --reeval "$REEVAL" --out "$OUT/outside_hebo_$t.json"
        files+=",$OUT/outside_hebo_$t.json"
    fi
    args+=("$t=$OUT/$t,$files")
done
python3 scripts/bench/benchmark_report.py "${args[@]}"
