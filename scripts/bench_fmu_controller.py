"""Time per doStep of hetbo's MPPI controller FMU through fmpy, against
`hetbo episode`'s in-process step time at the same (M, T).

    .venv/bin/python scripts/bench_fmu_controller.py [--steps 200] [--repeats 3]

FMI 3.0 (the ctypes loop calls the fmi3 symbols; FMI 2.0 runs the same
controller through the same library).

Needs target/release/hetbo, target/release/libhetbo_fmu.so and
target/release/examples/native_master (scripts/build_fmu.sh). The FMU time is the master's wall time around
set(observation) + doStep + get(action) of the controller; the episode time
is hetbo-control's Controller::step alone, timed inside `hetbo episode`.
Columns: through fmpy's API (Block.set/step/get); through the library's
symbols with ctypes and arrays made once; through a compiled master
(rust/fmu/examples/native_master.rs: dlopen, direct calls), first as it is,
then touching 2 MiB of its own memory between steps (outside the timed
calls: what an interpreter does to the caches between two steps); hetbo
episode; the ratios to it; and the ctypes time less the same three calls on
the pendulum plant FMU (whose model step is ~10 ns), i.e. less the cost of
calling into any FMU from Python.
All run the pendulum from hanging down with the same seed, and the script
checks that their actions are the same bits.

Last, fmpy's own compiled master: the controller and the plant packed into
one container FMU (fmpy.container_fmu), which fmpy steps 50 control steps
per doStep (**container**). Its time per step is the whole loop: the
controller's doStep, the plant's and the exchange between them, in native
code. The container is a Jacobi master (the plant one step behind, see
master.jacobi_loop), so its actions are checked against jacobi_loop under
fmpy's API, bit for bit, not against the episode's; the MPPI step costs
the same on either trajectory. The row (M, T) = (1, 1), an MPPI step of
well under a microsecond, shows what each master costs by itself: there,
container − compiled is the container's exchange and the plant's step.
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


def ctypes_call_ns(n=200_000):
    """What CPython's ctypes charges per call, whatever the callee: libc's
    getpid (no arguments) and memcmp of two arrays (three arguments)."""
    libc = ctypes.CDLL(None)
    getpid, memcmp = libc.getpid, libc.memcmp
    getpid.argtypes, getpid.restype = [], ctypes.c_int
    memcmp.argtypes, memcmp.restype = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t], ctypes.c_int
    x, y = (ctypes.c_double * 2)(), (ctypes.c_double * 2)()
    t0 = time.perf_counter()
    for _ in range(n):
        getpid()
    t1 = time.perf_counter()
    for _ in range(n):
        memcmp(x, y, 16)
    t2 = time.perf_counter()
    out = [(t1 - t0) / n * 1e9, (t2 - t1) / n * 1e9]
    return out


def run(*args):
    subprocess.run([str(a) for a in args], check=True, capture_output=True, cwd=ROOT, timeout=3600)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--repeats", type=int, default=3)
    a = p.parse_args()
    tmp = Path(tempfile.mkdtemp())
    print(f"machine: {platform.processor() or platform.machine()}, {platform.system()} {platform.release()}")
    g, m3 = ctypes_call_ns()
    print(f"one ctypes call: {g:.0f} ns with no arguments, {m3:.0f} ns with three (two arrays)")
    print(f"median µs per controller step, {a.steps} steps, best of {a.repeats}")
    print(f"{'M':>6} {'T':>5} {'fmpy API':>9} {'ctypes':>8} {'floor':>6} {'compiled':>9} {'+2MiB':>7} {'episode':>8}"
          f" {'container':>9} {'fmpy/ep':>8} {'ctypes/ep':>9} {'-floor/ep':>9} {'compiled/ep':>11} {'+2MiB/ep':>8}"
          f" {'container/ep':>12}")
    for m, t in [(1, 1), (10, 10), (1024, 100)]:
        fmu = tmp / f"mppi_{m}_{t}.fmu"
        flags = ["--lambda", "0.5", "--sigma", "2.0", "--horizon", t, "--rollouts", m]
        run(HETBO, "export-fmu", ROOT / "scripts/experiments/pendulum.lua", *flags, "--seed", 7,
            "--fmi", 3, "--library", LIB, "--out", fmu)
        med = {"fmpy": [], "ctypes": [], "episode": [], "floor": [], "compiled": [], "thrash": [], "container": []}
        container = master.build_container(fmu, PLANT, 0.05, tmp / f"loop_{m}_{t}.fmu")
        c, pl = master.Block(fmu, "c"), master.Block(PLANT, "p")
        c.init()
        pl.init()
        jacobi = master.jacobi_loop(c, pl, a.steps, 0.05)["actions"]
        c.close()
        pl.close()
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
            for kind, thrash in (("compiled", 0), ("thrash", 2 << 20)):
                tr = master.compiled_loop(fmu, PLANT, a.steps, 0.05, thrash_bytes=thrash)
                assert tr["actions"] == ref_actions, "the compiled master's actions differ from fmpy's"
                med[kind].append(statistics.median(tr["step_time_s"]))
            tr = master.container_loop(container, a.steps, 0.05, chunk=50)
            assert tr["actions"] == jacobi[49::50], "fmpy's container gives other actions than jacobi_loop"
            med["container"].append(statistics.median(tr["step_time_s"]))
            out = tmp / "ep.json"
            run(HETBO, "episode", "pendulum", *flags, "--seed", 7, "--steps", a.steps, "--actions", out)
            ep = json.loads(out.read_text())
            assert ep["actions"] == ref_actions, "the FMU's actions differ from hetbo episode's"
            med["episode"].append(statistics.median(ep["step_time_s"]))
        f, c_, e, fl, n, th, co = (min(med[k]) * 1e6 for k in
                                   ("fmpy", "ctypes", "episode", "floor", "compiled", "thrash", "container"))
        print(f"{m:>6} {t:>5} {f:>9.1f} {c_:>8.1f} {fl:>6.1f} {n:>9.1f} {th:>7.1f} {e:>8.1f} {co:>9.1f}"
              f" {f / e:>8.2f} {c_ / e:>9.2f} {(c_ - fl) / e:>9.2f} {n / e:>11.2f} {th / e:>8.2f} {co / e:>12.2f}")


if __name__ == "__main__":
    main()
