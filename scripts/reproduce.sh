#!/usr/bin/env bash
# The paper's two questions, measured per task, and docs/results.md made
# again from what they wrote:
#
#   scripts/reproduce.sh [TASK …]        default: pendulum cartpole acrobot
#
# Per task:
#   1. Q1  `hetbo grid` over Table II's box, GRID_POINTS² cells × GRID_REPEATS
#          episodes: the spread per cell and the Brown–Forsythe test.
#   2.     The grid's episodes become scripts/experiments/data/TASK_grid.csv,
#          the data BO-hetero-grid fits its noise model on (the paper's
#          pipeline, TASK-paper.lua).
#   3. Q2  `hetbo run TASK-paper.lua`: BO-hetero (online), BO-hetero-grid,
#          BO-homo, CMA-ES and random search over SEEDS seeds, every seed's
#          recommendation re-evaluated on REEVAL fresh episodes; then
#          TASK-paper-extra.lua where there is one (methods added later, on
#          the same episodes, merged into the same table).
#   4.     Optuna's TPE on the same episodes (scripts/bench/outside_baselines.py,
#          in .venv-bench; skipped with OPTUNA=0 or without that venv).
#   5.     The summaries, the figures and the wall times into
#          docs/results/runs/TASK/ and docs/results/, then
#          scripts/results_doc.py writes docs/results.md and
#          docs/results/summary.json from everything under docs/results/runs/.
#
# Half-cheetah and reacher need their MuJoCo bridge running
# (`.venv/bin/python scripts/sim/mujoco_bridge.py --gym HalfCheetah-v5`);
# this script starts WORKERS of them when the task's plant is a bridge and
# stops them when the task is done. robot_circle runs against ROBOTS
# scripts/sim/robot_sim.py processes on their lockstep clock, a fleet of
# identical robots (namespaces robot1 … robotN, one worker each: an episode
# is a function of its seed, whichever robot drives it), reached through
# DIR/pubsub.toml, which this script writes; its default is 5 trials
# (SEEDS_ROBOT).
#
# Environment: SEEDS (30), REEVAL (20), GRID_POINTS (12), GRID_REPEATS (10),
# WORKERS (1), BRIDGE_THREADS (cores / WORKERS), OPTUNA (1), OUT (results/repro), SEEDS_ROBOT (5), ROBOTS
# (2), ROBOT_PORT (7611: the first robot's; the others the next ports), ROBOT_ARGS (robot_sim's localiser, default
# `--odom-delay 10 --odom-noise 0.02 0.03`), GRID (1; 0 skips step 1 and 2:
# Q2 then uses the committed scripts/experiments/data/TASK_grid.csv, and
# docs/results/runs/TASK keeps the grid summary, command and commit it has),
# RESUME (0; 1 continues a killed grid or Q2 run in OUT/TASK from its journal
# with `hetbo resume`, e.g. a 20-seed half-cheetah run over several
# sittings: `GRID=0 RESUME=1 SEEDS=20 WORKERS=2 scripts/reproduce.sh
# half_cheetah`; the wall time given is that of all attempts), FIRST_SEED
# (0; K > 0 runs seeds K … K+SEEDS−1 of Q2 alone into OUT/TASK/run_fromK,
# exactly as a run of all seeds would, and results_doc.py adds them to the
# committed run's seeds: a comparison too long for one sitting, in parts,
# e.g. `GRID=0 FIRST_SEED=4 SEEDS=4 WORKERS=2 scripts/reproduce.sh
# half_cheetah` after a 4-seed run; needs GRID=0).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
SEEDS=${SEEDS:-30}
REEVAL=${REEVAL:-20}
GRID_POINTS=${GRID_POINTS:-12}
GRID_REPEATS=${GRID_REPEATS:-10}
WORKERS=${WORKERS:-1}
OPTUNA=${OPTUNA:-1}
OUT=${OUT:-results/repro}
GRID=${GRID:-1}
RESUME=${RESUME:-0}
FIRST_SEED=${FIRST_SEED:-0}
if [[ $FIRST_SEED != 0 && $GRID != 0 ]]; then
    echo "reproduce.sh: FIRST_SEED=$FIRST_SEED runs more seeds of a committed comparison; set GRID=0 (its grid is the committed one)" >&2
    exit 2
fi
# The robot analogue's localiser: 0.2 s of odometry lag (10 periods of
# 0.02 s), 2 cm and 0.03 rad of noise, as a particle filter gives them.
ROBOT_ARGS=${ROBOT_ARGS---odom-delay 10 --odom-noise 0.02 0.03}
HETBO=$ROOT/target/release/hetbo
tasks=("$@")
[[ ${#tasks[@]} == 0 ]] && tasks=(pendulum cartpole acrobot)

step() { printf '\n==> %s\n' "$*"; }
now() { date +%s.%N; }
since() { python3 -c "import sys; print(round(float(sys.argv[2]) - float(sys.argv[1]), 1))" "$1" "$(now)"; }

# One journaled phase, `hetbo grid` or `hetbo run` CMD writing $dir/NAME;
# appends its wall time and command (with the simulator it ran against) to
# parts. The wall time survives a kill: $dir/NAME_wall holds the seconds of
# earlier attempts (a killed one ends at its journal's last write) and the
# start of the current one; RESUME=1 continues the journal.
phase() {
    local name=$1 cmd=$2 wall_file=$dir/${1}_wall done_s started t0 wall
    if [[ $RESUME == 1 && -f $dir/$name/journal.jsonl ]]; then
        if [[ -f $wall_file ]]; then
            read -r done_s started < "$wall_file"
        else
            # A run this script did not start: from its journal's first session.
            done_s=0
            started=$(python3 -c "import json, sys; print(next(r['unix_time'] for r in map(json.loads, open(sys.argv[1])) if r.get('kind') == 'session'))" "$dir/$name/journal.jsonl")
        fi
        done_s=$(python3 -c "import os, sys; print(float(sys.argv[1]) + os.path.getmtime(sys.argv[3]) - float(sys.argv[2]))" \
            "$done_s" "$started" "$dir/$name/journal.jsonl")
        step "$t $name (RESUME=1, ${done_s%.*} s run before): target/release/hetbo resume $dir/$name"
        echo "$done_s $(now)" > "$wall_file"
        t0=$(now)
        target/release/hetbo resume "$dir/$name" --workers "$workers" $link --plain | tail -n 12
    else
        step "$t $name: $cmd"
        rm -rf "${dir:?}/$name"
        done_s=0
        echo "0 $(now)" > "$wall_file"
        t0=$(now)
        $cmd --plain | tail -n 12
    fi
    wall=$(python3 -c "import sys; print(round(float(sys.argv[1]) + float(sys.argv[2]), 1))" "$done_s" "$(since "$t0")")
    parts+=(--wall "$name=$wall" --command "$name=$cmd$plant_note")
}

bridge_pids=()
stop_bridge() {
    for p in "${bridge_pids[@]}"; do kill "$p" 2>/dev/null || true; done
    bridge_pids=()
}
trap stop_bridge EXIT

step "cargo build --release"
cargo build --release
for t in "${tasks[@]}"; do
    case $t in
        half_cheetah | reacher | robot_circle)
            # The bridges' venv and their native step (rust/pystep): without
            # the latter a bridge serves steps in Python, several times slower.
            step "Python venv and the bridges' native step"
            scripts/setup_venv.sh
            scripts/build_pystep.sh
            break
            ;;
    esac
done

for t in "${tasks[@]}"; do
    exp=scripts/experiments/$t.lua
    paper=scripts/experiments/$t-paper.lua
    for f in "$exp" "$paper"; do
        [[ -f $f ]] || { echo "reproduce.sh: no experiment $f for task $t" >&2; exit 2; }
    done
    dir=$OUT/$t
    mkdir -p "$dir"
    case $t in
        half_cheetah) gym=HalfCheetah-v5 ;;
        reacher) gym=Reacher-v5 ;;
        *) gym="" ;;
    esac
    seeds=$SEEDS
    workers=$WORKERS
    link=""
    plant_note=""
    if [[ $t == robot_circle ]]; then
        seeds=${SEEDS_ROBOT:-5}
        robots=${ROBOTS:-2}
        workers=$robots
        port=${ROBOT_PORT:-7611}
        # The repository's pubsub.toml, connecting to the robots, plus
        # [robot] with their fleet.
        python3 - "$port" "$robots" pubsub.toml "$dir/pubsub.toml" <<'PY'
import sys
port, robots, src, dst = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], sys.argv[4]
text = open(src).read()
head = "[session.runtime]\n"
i = text.index(head) + len(head)
j = text.index("connect = []", i)
ends = ", ".join(f'"tcp/127.0.0.1:{port + r}"' for r in range(robots))
text = text[:j] + f"connect = [{ends}]" + text[j + len("connect = []"):]
text = text.replace('listen = ["tcp/127.0.0.1:7447"]', "listen = []", 1)
fleet = ", ".join(f'"robot{r + 1}"' for r in range(robots))
text += (
    "\n# Written by scripts/reproduce.sh: robot_sim on its lockstep clock.\n"
    f'[robot]\nclock = "lockstep"\nstart = "query"\nfleet = [{fleet}]\n'
    "# Wall seconds, generous: other work may share the machine; the robot's\n"
    "# own watchdog (--cmd-timeout) stays the last line of defence.\n"
    "state_timeout = 2.0\n"
)
open(dst, "w").write(text)
PY
        # ROBOT_ARGS: the localiser robot_sim imitates (odometry lag and
        # noise); words, so no quoting inside.
        robot_cmd=".venv/bin/python scripts/sim/robot_sim.py --listen tcp/127.0.0.1:PORT --namespace robotR --clock lockstep --period 0.02 --cmd-timeout 5 --max-wall 1000000 $ROBOT_ARGS"
        plant_note="   # with $robots × $robot_cmd (R = 1 … $robots, PORT = $port + R − 1) running, and that pubsub.toml connecting to them ([robot] clock = lockstep, start = query, fleet = robot1 … robot$robots)"
        step "$t: $robots × $robot_cmd"
        for r in $(seq 1 "$robots"); do
            cmd=${robot_cmd/PORT/$((port + r - 1))}
            ${cmd/robotR/robot$r} >"$dir/robot$r.log" 2>&1 &
            bridge_pids+=($!)
        done
        for r in $(seq 1 "$robots"); do
            for _ in $(seq 1 60); do
                grep -q '"ready"' "$dir/robot$r.log" 2>/dev/null && break
                sleep 0.5
            done
            grep -q '"ready"' "$dir/robot$r.log" || { echo "reproduce.sh: robot_sim $r did not start; see $dir/robot$r.log" >&2; exit 1; }
        done
        link="--pubsub $dir/pubsub.toml"
    fi
    if [[ -n $gym ]]; then
        # One bridge per worker: --workers N needs N simulators of that name.
        # They share the cores: a bridge with a thread per core each
        # oversubscribes them (two such bridges served fewer episodes per
        # second than one on this 2-core machine).
        bridge_threads=${BRIDGE_THREADS:-$(( $(nproc) / WORKERS > 0 ? $(nproc) / WORKERS : 1 ))}
        step "$t: $WORKERS MuJoCo bridge(s) for $gym, $bridge_threads rollout thread(s) each"
        plant_note="   # with $WORKERS × .venv/bin/python scripts/sim/mujoco_bridge.py --gym $gym --threads $bridge_threads running"
        for w in $(seq 1 "$WORKERS"); do
            .venv/bin/python scripts/sim/mujoco_bridge.py --gym "$gym" --threads "$bridge_threads" >"$dir/bridge$w.log" 2>&1 &
            bridge_pids+=($!)
        done
        sleep 5
    fi

    parts=()
    if [[ $GRID == 1 ]]; then
        phase grid "target/release/hetbo grid $exp --points $GRID_POINTS --repeats $GRID_REPEATS --workers $workers $link --out $dir/grid"
        cp "$dir/grid/grid_episodes.csv" "scripts/experiments/data/${t}_grid.csv"
    else
        step "$t Q1: skipped (GRID=0), Q2 uses the committed scripts/experiments/data/${t}_grid.csv"
        rm -rf "$dir/grid"
    fi

    # A range of seeds (FIRST_SEED > 0) goes to run_fromK, run_extra_fromK.
    suffix="" seed_args="--seeds $seeds"
    if [[ $FIRST_SEED != 0 ]]; then
        suffix=_from$FIRST_SEED seed_args="--first-seed $FIRST_SEED --seeds $seeds"
    fi
    phase "run$suffix" "target/release/hetbo run $paper $seed_args --reevaluate $REEVAL --workers $workers $link --out $dir/run$suffix"
    # Methods added later on the same episodes (TASK-paper-extra.lua):
    # results_doc.py merges them into the table after checking the protocol.
    extra=scripts/experiments/${t}-paper-extra.lua
    if [[ -f $extra ]]; then
        phase "run_extra$suffix" "target/release/hetbo run $extra $seed_args --reevaluate $REEVAL --workers $workers $link --out $dir/run_extra$suffix"
    fi
    if [[ $OPTUNA == 1 && $FIRST_SEED == 0 && -x .venv-bench/bin/python && -z $gym && -z $link ]]; then
        outside_cmd=".venv-bench/bin/python scripts/bench/outside_baselines.py --tasks $paper --seeds $seeds --reeval $REEVAL --methods optuna-tpe --out $dir/outside.json"
        step "$t Q2, Optuna: $outside_cmd"
        t0=$(now)
        $outside_cmd | tail -n 8
        parts+=(--wall "outside=$(since "$t0")" --command "outside=$outside_cmd")
    fi
    stop_bridge

    step "$t: into docs/results/runs/$t"
    python3 scripts/results_doc.py --collect "$t" "$dir" "${parts[@]}"
    # With later methods or further seeds, the comparison figure holds them
    # all: drawn from the committed summaries merged as the tables are
    # (refused unless they share the episodes).
    runs=docs/results/runs/$t
    if [[ -f $runs/run_extra_summary.json ]] || compgen -G "$runs/run*_from*_summary.json" >/dev/null; then
        python3 scripts/results_doc.py --merged "$t" > "$dir/merged_summary.json"
        target/release/hetbo plot --summary "$dir/merged_summary.json" --out "$dir/merged"
        cp "$dir/merged/comparison.png" "docs/results/${t}_comparison.png"
    fi
done

step "docs/results.md and docs/results/summary.json"
python3 scripts/results_doc.py
