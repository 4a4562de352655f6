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

    bench_bridges.py step-py --n 2000
        Both step round trips (echo vs the MuJoCo pendulum bridge) measured
        from a Python client, printing median/p99 as JSON.
"""

from __future__ import annotations

import argparse
import json
import os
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

    # HETBO_BRIDGE_TIMING=1: time the callback as the bridges time theirs.
    times: list[float] | None = [] if os.environ.get("HETBO_BRIDGE_TIMING") else None

    def handler(query):
        t0 = time.perf_counter()
        query.reply(query.key_expr, reply)
        if times is not None:
            times.append(time.perf_counter() - t0)

    q = session.declare_queryable(args.key, handler)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    print(json.dumps({"ready": True, "key": args.key}), flush=True)
    while not stop.wait(0.5):
        pass
    if times:
        print(hbproto.timing_line("echo", times), file=sys.stderr, flush=True)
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


def _spawn(cmd):
    import subprocess
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
    return p, json.loads(p.stdout.readline())


def step_py(args) -> int:
    """Both round trips from a Python client (when the Rust bench is not at hand)."""
    import socket
    import subprocess

    def port():
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            return s.getsockname()[1]

    here = Path(__file__).resolve()
    ep1, ep2 = f"tcp/127.0.0.1:{port()}", f"tcp/127.0.0.1:{port()}"
    echo_p, _ = _spawn([sys.executable, str(here), "echo", "--listen", ep1, "--key", "hetbo/bench/echo"])
    br_p, info = _spawn([sys.executable, str(here.parent / "sim" / "mujoco_bridge.py"), "--mjcf",
                         str(here.parents[1] / "models" / "pendulum.xml"), "--threads", "0",
                         "--listen", ep2, "--connect="])
    cfg = hbproto.LinkConfig(connect=[ep1, ep2], listen=[])
    session = hbproto.open_session(cfg)
    time.sleep(1.0)
    client = hbproto.Client(session, cfg, info["name"], info["instance"])
    req = hbproto.encode("step", None, [("action", np.array([0.5]))])
    client.reset(0)

    def bare():
        for r in session.get("hetbo/bench/echo", payload=req, timeout=5):
            return r.ok.payload.to_bytes()

    res = {}
    for name, f in (("bare", bare), ("bridge", lambda: client.step([0.5]))):
        for _ in range(200):
            f()
        ts = []
        for _ in range(args.n):
            t0 = time.perf_counter()
            f()
            ts.append((time.perf_counter() - t0) * 1e3)
        ts.sort()
        res[name] = {"median_ms": ts[len(ts) // 2], "p99_ms": ts[int(0.99 * (len(ts) - 1))]}
    res["ratio_median"] = res["bridge"]["median_ms"] / res["bare"]["median_ms"]
    print(json.dumps(res), flush=True)
    session.close()
    for p in (echo_p, br_p):
        p.terminate()
        p.wait(10)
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
    s = sub.add_parser("step-py")
    s.add_argument("--n", type=int, default=2000)
    args = p.parse_args()
    return {"echo": echo, "rollout-direct": rollout_direct, "step-py": step_py}[args.cmd](args)


if __name__ == "__main__":
    sys.exit(main())
