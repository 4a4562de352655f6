#!/usr/bin/env bash
# Parallel simulators: wall time of the same tuning run with 1 and with N
# external `hetbo sim pendulum` processes on loopback, and whether the
# results are identical.
#
#   scripts/bench_workers.sh [--step-delay-ms MS] [--sims N] [--seeds N]
#                            [--iterations N] [--steps N] [--episodes N]
#                            [--method M] [--nice] [--no-build]
#
# --step-delay-ms MS  every simulator step sleeps MS ms (`hetbo sim
#                     --step-delay-ms`): a simulator or robot whose steps take
#                     real time. 0 (default): the built-in model's own speed,
#                     so the run is CPU-bound and its speed-up is bounded by
#                     the machine's cores.
# --nice              run everything under `nice -n 19` (shared machines).
#
# Builds `hetbo` in release mode (cargo build --release -p hetbo, into
# $CARGO_TARGET_DIR or ./target) unless --no-build. Every wait has a timeout;
# the simulators it started are killed on exit, whatever the exit.
set -euo pipefail

DELAY=0 SIMS=3 SEEDS=3 ITER=6 STEPS=100 EPISODES=3 METHOD=hetero NICE="" BUILD=1
RUN_TIMEOUT=${RUN_TIMEOUT:-900}
while [[ $# -gt 0 ]]; do
  case "$1" in
    --step-delay-ms) DELAY=$2; shift 2 ;;
    --sims) SIMS=$2; shift 2 ;;
    --seeds) SEEDS=$2; shift 2 ;;
    --iterations) ITER=$2; shift 2 ;;
    --steps) STEPS=$2; shift 2 ;;
    --episodes) EPISODES=$2; shift 2 ;;
    --method) METHOD=$2; shift 2 ;;
    --nice) NICE="nice -n 19"; shift ;;
    --no-build) BUILD=0; shift ;;
    -h|--help) sed -n '2,19p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "bench_workers.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done
for v in "$SIMS" "$SEEDS" "$ITER" "$STEPS" "$EPISODES"; do
  [[ "$v" =~ ^[1-9][0-9]*$ ]] || { echo "bench_workers.sh: $v is not a positive integer" >&2; exit 2; }
done

ROOT=$(cd "$(dirname "$0")/.." && pwd)
cd "$ROOT"
TARGET=${CARGO_TARGET_DIR:-$ROOT/target}
if [[ $BUILD == 1 ]]; then
  $NICE cargo build --release -p hetbo >&2
fi
HETBO=$TARGET/release/hetbo
[[ -x $HETBO ]] || { echo "bench_workers.sh: $HETBO not found (build it or drop --no-build)" >&2; exit 1; }

WORK=$(mktemp -d -t hetbo-bench-workers.XXXXXX)
# Inside scripts/experiments so that require("tasks.pendulum") resolves.
EXP=$ROOT/scripts/experiments/_bench_workers_$$.lua
PIDS=()
cleanup() {
  for p in "${PIDS[@]}"; do kill -KILL "$p" 2>/dev/null || true; done
  for p in "${PIDS[@]}"; do wait "$p" 2>/dev/null || true; done
  rm -f "$EXP"
  rm -rf "$WORK"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

SRC=scripts/experiments/pendulum.lua
PLANT='plant = builtin("pendulum", { init = "random" })'
grep -qF "$PLANT" "$SRC" || { echo "bench_workers.sh: $SRC no longer has: $PLANT" >&2; exit 1; }
sed -e "s|$PLANT|plant = zenoh{ name = \"pendulum\", timeout = 10 }|" \
    -e "s|^return experiment{|return experiment{\n  name = \"bench_workers\",|" \
    "$SRC" > "$EXP"

# Simulators retry their connection quickly; discovery may wait long
# (`--workers N` stops waiting once N simulators are announced).
sed -e 's/^connect_retry_max_ms = .*/connect_retry_max_ms = 200/' \
    -e 's/^discovery_ms = .*/discovery_ms = 20000/' pubsub.toml > "$WORK/pubsub.toml"

free_port() {
  python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'
}

# run_with N: starts N simulators, runs the experiment on them, sets WALL
# (seconds). Not in a subshell, so that the EXIT trap sees every PID.
run_with() {
  local n=$1 port i t0 t1 first=${#PIDS[@]}
  port=$(free_port)
  for ((i = 0; i < n; i++)); do
    $NICE "$HETBO" sim pendulum --name "b$i" --seed 1 --step-delay-ms "$DELAY" \
      --config "$WORK/pubsub.toml" --connect "tcp/127.0.0.1:$port" \
      > "$WORK/sim$n-$i.log" 2>&1 &
    PIDS+=($!)
  done
  for ((i = 0; i < n; i++)); do
    local waited=0
    until grep -q '^serving ' "$WORK/sim$n-$i.log" 2>/dev/null; do
      sleep 0.1; waited=$((waited + 1))
      if [[ $waited -gt 200 ]]; then
        echo "bench_workers.sh: simulator b$i not ready within 20 s:" >&2
        cat "$WORK/sim$n-$i.log" >&2; exit 1
      fi
    done
  done
  t0=$(date +%s.%N)
  if ! timeout -s KILL "$RUN_TIMEOUT" $NICE "$HETBO" run "$EXP" --method "$METHOD" \
      --seeds "$SEEDS" --iterations "$ITER" --episodes "$EPISODES" --workers "$n" \
      --pubsub "$WORK/pubsub.toml" --listen "tcp/127.0.0.1:$port" --plain \
      --out "$WORK/run$n" > "$WORK/run$n.out" 2> "$WORK/run$n.err"; then
    echo "bench_workers.sh: hetbo run with $n simulator(s) failed or exceeded ${RUN_TIMEOUT} s:" >&2
    tail -n 20 "$WORK/run$n.err" >&2; exit 1
  fi
  t1=$(date +%s.%N)
  for ((i = first; i < ${#PIDS[@]}; i++)); do kill -KILL "${PIDS[$i]}" 2>/dev/null || true; wait "${PIDS[$i]}" 2>/dev/null || true; done
  WALL=$(python3 -c "print(f'{$t1 - $t0:.2f}')")
}

sed -i "s/^  steps = [0-9]*,/  steps = $STEPS,/" "$EXP"
grep -q "^  steps = $STEPS," "$EXP" || { echo "bench_workers.sh: could not set steps in $EXP" >&2; exit 1; }
EPS=$((SEEDS * ITER * EPISODES))
echo "pendulum, method $METHOD: $SEEDS seed(s) x $ITER iteration(s) x $EPISODES episode(s) x $STEPS steps = $EPS episodes; step delay $DELAY ms; $(nproc) cores${NICE:+; under nice -n 19}"
run_with 1; W1=$WALL
echo "1 simulator:   $W1 s"
run_with "$SIMS"; WN=$WALL
echo "$SIMS simulators:  $WN s"
python3 -c "print(f'speed-up: {$W1 / $WN:.2f}x')"

# Same seeds, same results: the summaries, the observations and every
# episode's return must be identical whatever simulator ran it.
same=1
for f in summary.json observations.csv; do
  if diff -q "$WORK/run1/$f" "$WORK/run$SIMS/$f" > /dev/null; then
    echo "$f: identical"
  else
    echo "$f: DIFFERS"; diff "$WORK/run1/$f" "$WORK/run$SIMS/$f" | head -n 20; same=0
  fi
done
python3 - "$WORK/run1/journal.jsonl" "$WORK/run$SIMS/journal.jsonl" <<'EOF' || same=0
import json, sys
def eps(p):
    out = {}
    for line in open(p):
        e = json.loads(line)
        if e.get("kind") == "episode":
            out[(e["method"], e["seed"], e["iter"], e["point"], e["rep"])] = (e["x"], e["episode_seed"], e["return"], e["steps"])
    return out
a, b = eps(sys.argv[1]), eps(sys.argv[2])
diff = [k for k in a if a.get(k) != b.get(k)] + [k for k in b if k not in a]
print(f"episodes: {len(a)} and {len(b)}, {len(diff)} differ")
sys.exit(1 if diff or len(a) != len(b) else 0)
EOF
[[ $same == 1 ]] || { echo "bench_workers.sh: results differ between 1 and $SIMS simulators" >&2; exit 1; }
