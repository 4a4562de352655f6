"""Time per doStep of hetbo's MPPI controller FMU through fmpy, against
`hetbo episode`'s in-process step time at the same (M, T).

    .venv/bin/python scripts/bench_fmu_controller.py [--steps 200] [--fmi 3]

Needs target/release/hetbo and target/release/libhetbo_fmu.so
(scripts/build_fmu.sh). The FMU time is the master's wall time around
set(observation) + doStep + get(action) of the controller; the episode time
is hetbo-control's Controller::step alone, timed inside `hetbo episode`.
Both run the pendulum from hanging down with the same seed, and the script
checks that their actions are the same bits.
"""

import argparse
import json
import platform
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts" / "fmu"))
import master  # noqa: E402

HETBO = ROOT / "target" / "release" / "hetbo"
LIB = ROOT / "target" / "release" / "libhetbo_fmu.so"
PLANT = ROOT / "models" / "fmu" / "pendulum_fmi3.fmu"


def run(*args):
    subprocess.run([str(a) for a in args], check=True, capture_output=True, cwd=ROOT, timeout=3600)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--fmi", type=int, default=3)
    p.add_argument("--repeats", type=int, default=3)
    a = p.parse_args()
    tmp = Path(tempfile.mkdtemp())
    print(f"machine: {platform.processor() or platform.machine()}, {platform.system()} {platform.release()}")
    print(f"{'M':>6} {'T':>5} {'FMU doStep median':>18} {'episode step median':>20} {'ratio':>6}  (µs; {a.steps} steps, best of {a.repeats})")
    for m, t in [(10, 10), (1024, 100)]:
        fmu = tmp / f"mppi_{m}_{t}.fmu"
        flags = ["--lambda", "0.5", "--sigma", "2.0", "--horizon", t, "--rollouts", m]
        run(HETBO, "export-fmu", ROOT / "scripts/experiments/pendulum.lua", *flags, "--seed", 7,
            "--fmi", a.fmi, "--library", LIB, "--out", fmu)
        fmu_med, ep_med = [], []
        for _ in range(a.repeats):
            c = master.Block(fmu, "c")
            pl = master.Block(PLANT, "p")
            c.init()
            pl.init()
            tr = master.closed_loop(c, pl, a.steps, 0.05)
            c.close()
            pl.close()
            out = tmp / "ep.json"
            run(HETBO, "episode", "pendulum", *flags, "--seed", 7, "--steps", a.steps, "--actions", out)
            ep = json.loads(out.read_text())
            assert ep["actions"] == tr["actions"], "the FMU's actions differ from hetbo episode's"
            fmu_med.append(statistics.median(tr["step_time_s"]))
            ep_med.append(statistics.median(ep["step_time_s"]))
        f, e = min(fmu_med) * 1e6, min(ep_med) * 1e6
        print(f"{m:>6} {t:>5} {f:>18.1f} {e:>20.1f} {f / e:>6.2f}")


if __name__ == "__main__":
    main()
