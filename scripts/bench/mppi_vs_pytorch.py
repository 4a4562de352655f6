#!/usr/bin/env python3
"""MPPI step time: hetbo's Rust MPPI against pytorch_mppi on the CPU, in one run.

Both control Gymnasium's Pendulum-v1 (the same equations as hetbo's built-in
model) with the paper's Table I cost, with M rollouts over a horizon T, on
the same machine in the same minute. hetbo's figure comes from its
`step_loop` example (built here with cargo), pytorch_mppi's from timing
`MPPI.command` in this process with torch on `--threads` CPU threads.

    scripts/bench/setup_torch_venv.sh
    .venv-torch/bin/python scripts/bench/mppi_vs_pytorch.py [--threads 2] [--steps 200]

Prints one line per (M, T) and implementation, then the ratio.
"""
from __future__ import annotations

import argparse
import math
import pathlib
import re
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[2]


def hetbo_step_us(m: int, t: int, steps: int, threads: int) -> float:
    """Microseconds per MPPI step of hetbo's pendulum, best of three runs."""
    cmd = ["cargo", "run", "--quiet", "--release", "-p", "hetbo-mppi", "--example", "step_loop",
           "--", "pendulum", str(m), str(t), str(steps), str(threads)]
    best = math.inf
    for _ in range(3):
        out = subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True).stdout
        got = re.search(r"([0-9.]+) µs per step", out)
        if not got:
            sys.exit(f"mppi_vs_pytorch: unexpected output of {' '.join(cmd)}: {out!r}")
        best = min(best, float(got.group(1)))
    return best


def torch_step_us(m: int, t: int, steps: int, threads: int) -> float:
    """Microseconds per `MPPI.command` of pytorch_mppi on the pendulum, best of three."""
    import torch
    from pytorch_mppi import MPPI

    torch.set_num_threads(threads)
    dtype, dev = torch.double, torch.device("cpu")
    g, mass, length, dt, max_speed, max_torque = 10.0, 1.0, 1.0, 0.05, 8.0, 2.0

    def dynamics(state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        th, thdot = state[:, 0:1], state[:, 1:2]
        u = torch.clamp(action, -max_torque, max_torque)
        acc = 3.0 * g / (2.0 * length) * torch.sin(th) + 3.0 / (mass * length**2) * u
        w = torch.clamp(thdot + acc * dt, -max_speed, max_speed)
        return torch.cat((th + w * dt, w), dim=1)

    def running_cost(state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        c = torch.cos(state[:, 0]) - 1.0
        return 50.0 * c * c + state[:, 1] ** 2

    best = math.inf
    for _ in range(3):
        ctrl = MPPI(dynamics, running_cost, 2, torch.tensor([[1.0]], dtype=dtype, device=dev),
                    num_samples=m, horizon=t, device=dev, lambda_=1.0,
                    u_min=torch.tensor([-max_torque], dtype=dtype, device=dev),
                    u_max=torch.tensor([max_torque], dtype=dtype, device=dev))
        x = torch.tensor([0.5, 0.4], dtype=dtype, device=dev)
        for _ in range(5):
            ctrl.command(x)
        start = time.perf_counter()
        for _ in range(steps):
            ctrl.command(x)
        best = min(best, (time.perf_counter() - start) / steps * 1e6)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2, help="CPU threads for both (default 2)")
    ap.add_argument("--steps", type=int, default=200, help="timed steps per run (default 200)")
    args = ap.parse_args()
    try:
        import pytorch_mppi  # noqa: F401
        import torch
    except ImportError as e:
        sys.exit(f"mppi_vs_pytorch: {e}; run scripts/bench/setup_torch_venv.sh and use .venv-torch/bin/python")
    print(f"torch {torch.__version__}, {args.threads} threads, pendulum, best of 3 × {args.steps} steps")
    for m, t in [(10, 10), (1024, 100)]:
        steps = args.steps if m * t < 10_000 else max(20, args.steps // 4)
        h = hetbo_step_us(m, t, steps * (20 if m * t < 10_000 else 1), args.threads)
        p = torch_step_us(m, t, steps, args.threads)
        print(f"M={m:5} T={t:4}  hetbo {h:10.1f} µs  pytorch_mppi {p:10.1f} µs  ratio {p / h:6.1f}×")


if __name__ == "__main__":
    main()
