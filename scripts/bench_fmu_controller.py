"""Time per doStep of hetbo's MPPI controller FMU through fmpy, against
`hetbo episode`'s in-process step time at the same (M, T).

    .venv/bin/python scripts/bench_fmu_controller.py [--steps 200] [--repeats 3]

FMI 3.0 (the ctypes loop calls the fmi3 symbols; FMI 2.0 runs the same
controller through the same library).

Needs target/release/hetbo and target/release/libhetbo_fmu.so
(scripts/build_fmu.sh). The FMU time is the master's wall time around
set(observation) + doStep + get(action) of the controller; the episode time
is hetbo-control's Controller::step alone, timed inside `hetbo episode`.
Columns: through fmpy's API (Block.set/step/get); through the library's
symbols with ctypes and arrays made once; hetbo episode; their ratios; and
the ctypes time less the same three calls on the pendulum plant FMU (whose
model step is ~10 ns), i.e. less the cost of calling into any FMU.
Both run the pendulum from hanging down with the same seed, and the script
checks that their actions are the same bits.
"""

import argparse
import ctypes
import json
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts" / "fmu"))
import master  # noqa: E402

HETBO = ROOT / "target" / "release" / "hetbo"
LIB = ROOT / "target" / "release" / "libhetbo_fmu.so"
PLANT = ROOT / "models" / "fmu" / "pendulum_fmi3.fmu"


def lean_loop(c, pl, steps, h):
    """The same loop as master.closed_loop on the libraries' own symbols
    through ctypes, with the argument arrays made once: what a master in C
    pays, so the remaining difference to hetbo episode is the FMU's own."""
    f64, u32, b8 = ctypes.c_double, ctypes.c_uint32, ctypes.c_bool
    obs_names, act_names = c.names("input"), c.names("output")
    cvr_obs = (u32 * 2)(*[c.vr[n] for n in obs_names])
    cvr_act = (u32 * 1)(*[c.vr[n] for n in act_names])
    pvr_obs = (u32 * 2)(*[pl.vr[n] for n in obs_names])
    pvr_act = (u32 * 1)(*[pl.vr[n] for n in act_names])
    obs, act = (f64 * 2)(), (f64 * 1)()
    ev, te, er, last = b8(), b8(), b8(), f64()
    refs = [ctypes.byref(x) for x in (ev, te, er, last)]
    cd, pd = c.fmu.dll, pl.fmu.dll
    for d in (cd, pd):
        d.fmi3DoStep.argtypes = [ctypes.c_void_p, f64, f64, b8] + [ctypes.c_void_p] * 4
        d.fmi3SetFloat64.argtypes = d.fmi3GetFloat64.argtypes = [
            ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p, ctypes.c_size_t]
    ci, pi = c.fmu.component, pl.fmu.component
    times, floor, actions, t = [], [], [], 0.0
    for _ in range(steps):
        pd.fmi3GetFloat64(pi, pvr_obs, 2, obs, 2)
        t1 = time.perf_counter()
        cd.fmi3SetFloat64(ci, cvr_obs, 2, obs, 2)
        cd.fmi3DoStep(ci, t, h, True, *refs)
        cd.fmi3GetFloat64(ci, cvr_act, 1, act, 1)
        times.append(time.perf_counter() - t1)
        t2 = time.perf_counter()
        pd.fmi3SetFloat64(pi, pvr_act, 1, act, 1)
        pd.fmi3DoStep(pi, t, h, True, *refs)
        pd.fmi3GetFloat64(pi, pvr_obs, 2, obs, 2)
        floor.append(time.perf_counter() - t2)
        t += h
        actions.append([act[0]])
    return {"actions": actions, "step_time_s": times, "floor_s": floor}


def run(*args):
    subprocess.run([str(a) for a in args], check=True, capture_output=True, cwd=ROOT, timeout=3600)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--repeats", type=int, default=3)
    a = p.parse_args()
    tmp = Path(tempfile.mkdtemp())
    print(f"machine: {platform.processor() or platform.machine()}, {platform.system()} {platform.release()}")
    print(f"{'M':>6} {'T':>5} {'fmpy API':>10} {'ctypes':>10} {'episode':>10} {'fmpy/ep':>8} {'ctypes/ep':>10} {'-floor/ep':>12}"
          f"   median µs per controller step, {a.steps} steps, best of {a.repeats}")
    for m, t in [(10, 10), (1024, 100)]:
        fmu = tmp / f"mppi_{m}_{t}.fmu"
        flags = ["--lambda", "0.5", "--sigma", "2.0", "--horizon", t, "--rollouts", m]
        run(HETBO, "export-fmu", ROOT / "scripts/experiments/pendulum.lua", *flags, "--seed", 7,
            "--fmi", 3, "--library", LIB, "--out", fmu)
        med = {"fmpy": [], "ctypes": [], "episode": [], "floor": []}
        for _ in range(a.repeats):
            for kind in ("fmpy", "ctypes"):
                c = master.Block(fmu, "c")
                pl = master.Block(PLANT, "p")
                c.init()
                pl.init()
                if kind == "fmpy":
                    tr = master.closed_loop(c, pl, a.steps, 0.05)
                else:
                    tr = lean_loop(c, pl, a.steps, 0.05)
                c.close()
                pl.close()
                med[kind].append(statistics.median(tr["step_time_s"]))
                if kind == "fmpy":
                    ref_actions = tr["actions"]
                else:
                    assert tr["actions"] == ref_actions
                    med["floor"].append(statistics.median(tr["floor_s"]))
            out = tmp / "ep.json"
            run(HETBO, "episode", "pendulum", *flags, "--seed", 7, "--steps", a.steps, "--actions", out)
            ep = json.loads(out.read_text())
            assert ep["actions"] == ref_actions, "the FMU's actions differ from hetbo episode's"
            med["episode"].append(statistics.median(ep["step_time_s"]))
        f, c_, e, fl = (min(med[k]) * 1e6 for k in ("fmpy", "ctypes", "episode", "floor"))
        print(f"{m:>6} {t:>5} {f:>10.1f} {c_:>10.1f} {e:>10.1f} {f / e:>8.2f} {c_ / e:>10.2f} {(c_ - fl) / e:>12.2f}")


if __name__ == "__main__":
    main()
