#!/usr/bin/env python3
"""Python halves of the bridge benchmarks (tests/benches/bridges.rs drives them).

    bench_bridges.py echo --listen tcp/127.0.0.1:7500 --key bench/echo
        A bare Zenoh queryable that answers every query with one fixed
        pendulum-sized step reply frame: the floor a Python bridge cannot beat
        (Zenoh + the Python callback), to compare the bridge's step with.

    bench_bridges.py rollout-direct --m 256 --t 150 --threads 2 --reps 5
        mujoco.rollout called directly on HalfCheetah-v5 (frame skip 5, the
        same persistent pool and buffers as the bridge), printing one JSON line
        with the median seconds per batch and physics steps per second.
"""

from __future__ import annotations

import argparse
import json
import signal
import statistics
import sys
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent / "sim"))
import hbproto  # noqa: E402


def echo(args) -> int:
    cfg = hbproto.LinkConfig(connect=[e for e in args.connect if e], listen=[e for e in args.listen if e])
    session = hbproto.open_session(cfg)
    # The reply a pendulum step produces (obs 2, state 3), prebuilt once.
    reply = hbproto.encode("step", {"t": 0.05, "reward": None, "terminated": False, "truncated": False},
                           [("obs", np.zeros(2)), ("state", np.zeros(3))])

    def handler(query):
        query.reply(query.key_expr, reply)

    q = session.declare_queryable(args.key, handler)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    print(json.dumps({"ready": True, "key": args.key}), flush=True)
    while not stop.wait(0.5):
        pass
    q.undeclare()
    session.close()
    return 0


def rollout_direct(args) -> int:
    import mujoco_bridge

    sim = mujoco_bridge.MujocoSim(mujoco_bridge.build_parser().parse_args(
        ["--gym", "HalfCheetah-v5", "--threads", str(args.threads)]))
    sim.reset(0)
    state = sim.full_state()
    rng = np.random.default_rng(0)
    controls = rng.uniform(-1, 1, (args.m, args.t, 6))
    k = sim.frame_skip
    init = np.ascontiguousarray(np.broadcast_to(state, (args.m, sim.nstate)))
    out = np.empty((args.m, args.t * k, sim.nstate))
    times = []
    for _ in range(args.reps + 1):
        t0 = time.perf_counter()
        # What a Python MPPI would do itself: expand the frame skip, roll out.
        ctrl = np.ascontiguousarray(np.repeat(controls, k, axis=1))
        sim.roller.rollout(sim.rmodel, sim.rdatas, init, ctrl, nstep=args.t * k, state=out)
        times.append(time.perf_counter() - t0)
    times = times[1:]  # the first call warms the pool and the buffers
    med = statistics.median(times)
    print(json.dumps({"median_s": med, "min_s": min(times), "physics_steps_per_s": args.m * args.t * k / med,
                      "m": args.m, "t": args.t, "frame_skip": k, "threads": args.threads}), flush=True)
    sim.close()
    return 0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    e = sub.add_parser("echo")
    e.add_argument("--listen", action="append", default=[])
    e.add_argument("--connect", action="append", default=[])
    e.add_argument("--key", default="hetbo/bench/echo")
    r = sub.add_parser("rollout-direct")
    r.add_argument("--m", type=int, default=256)
    r.add_argument("--t", type=int, default=150)
    r.add_argument("--threads", type=int, default=2)
    r.add_argument("--reps", type=int, default=5)
    args = p.parse_args()
    return echo(args) if args.cmd == "echo" else rollout_direct(args)


if __name__ == "__main__":
    sys.exit(main())
