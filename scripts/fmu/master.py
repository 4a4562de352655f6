"""An FMI master in Python (fmpy) that closes the loop between hetbo's MPPI
controller FMU (`hetbo export-fmu`) and a plant FMU: hetbo's own pendulum
(models/fmu/pendulum[_fmi3].fmu) or a foreign one (foreign_pendulum.py,
built with pythonfmu).

Each communication step of h = the controller's control step, in order:

    controller.set(observation <- plant outputs)
    controller.doStep(t, h)          # one MPPI step on that observation
    plant.set(action <- controller outputs)
    plant.doStep(t, h)               # the plant moves under that action

which is what `hetbo episode` does (a = mppi.step(s); s = model.step(s, a)),
so with the same seed the actions are the same bits.

jacobi_loop runs the other common order (every block steps, then values are
exchanged: the plant one step behind), and build_container / container_loop
run that order in fmpy's compiled container FMU. compiled_loop runs
closed_loop's order in a compiled master (rust/fmu/examples/native_master.rs).

    .venv/bin/python scripts/fmu/master.py CONTROLLER.fmu PLANT.fmu [--steps 200] [--out trace.json]
    .venv/bin/python scripts/fmu/master.py CONTROLLER.fmu --build-foreign DIR   # pythonfmu plant

Used by tests/python/test_fmu_controller.py.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import struct
import subprocess
import sys
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave


class Block:
    """One FMU instance, FMI 2.0 or 3.0, addressed by variable names."""

    def __init__(self, path: str | Path, name: str, logger=None):
        self.path = str(path)
        self.md = read_model_description(self.path)
        self.dir = extract(self.path)
        self.v3 = self.md.fmiVersion.startswith("3")
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.causality = {v.name: v.causality for v in self.md.modelVariables}
        # The controller's horizon, rollouts and seed are integers (FMI 3.0
        # UInt64, FMI 2.0 Integer); everything else is a real.
        self.type = {v.name: v.type for v in self.md.modelVariables}
        cs = self.md.coSimulation
        kw = dict(guid=self.md.guid, unzipDirectory=self.dir, modelIdentifier=cs.modelIdentifier, instanceName=name)
        if self.v3:
            self.fmu = FMU3Slave(**kw)
            self.fmu.instantiate(logMessage=logger)
        else:
            self.fmu = FMU2Slave(**kw)
            callbacks = None
            if logger is not None:
                from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2CallbackAllocateMemoryTYPE
                from fmpy.fmi2 import fmi2CallbackFreeMemoryTYPE, calloc, free

                callbacks = fmi2CallbackFunctions()
                callbacks.logger = fmi2CallbackLoggerTYPE(logger)
                callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
                callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
                self._callbacks = callbacks
            self.fmu.instantiate(callbacks=callbacks)

    def names(self, causality: str) -> list[str]:
        return [v.name for v in self.md.modelVariables if v.causality == causality]

    def init(self, start: dict[str, float] | None = None, t0: float = 0.0):
        if not self.v3:
            self.fmu.setupExperiment(startTime=t0)
        for k, v in (start or {}).items():
            self.set([k], [v])
        if self.v3:
            self.fmu.enterInitializationMode(startTime=t0)
        else:
            self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def _groups(self, names):
        """The names by type, in order, with their positions."""
        groups = {}
        for i, n in enumerate(names):
            groups.setdefault(self.type[n], []).append((i, n))
        return groups

    _GET = {"Float64": "getFloat64", "Real": "getReal", "UInt64": "getUInt64", "Integer": "getInteger"}
    _SET = {"Float64": "setFloat64", "Real": "setReal", "UInt64": "setUInt64", "Integer": "setInteger"}

    def get(self, names: list[str]) -> list:
        out = [None] * len(names)
        for ty, items in self._groups(names).items():
            vals = getattr(self.fmu, self._GET[ty])([self.vr[n] for _, n in items])
            for (i, _), v in zip(items, vals):
                out[i] = v
        return out

    def set(self, names: list[str], values: list):
        """Sets each name through the functions of its type (a real for an
        integer variable is passed as is, so the FMU's refusal shows)."""
        values = list(values)
        for ty, items in self._groups(names).items():
            vals = [values[i] for i, _ in items]
            getattr(self.fmu, self._SET[ty])([self.vr[n] for _, n in items], vals)

    def step(self, t: float, h: float):
        self.fmu.doStep(t, h)

    def save(self) -> bytes:
        """The FMU state, serialized."""
        if self.v3:
            s = self.fmu.getFMUState()
            b = self.fmu.serializeFMUState(s)
            self.fmu.freeFMUState(s)
        else:
            s = self.fmu.getFMUstate()
            b = self.fmu.serializeFMUstate(s)
            self.fmu.freeFMUstate(s)
        return b

    def load(self, blob: bytes):
        """Restores a state made by save (possibly by another instance)."""
        if self.v3:
            s = self.fmu.deserializeFMUState(blob)
            self.fmu.setFMUState(s)
            self.fmu.freeFMUState(s)
        else:
            s = self.fmu.deSerializeFMUstate(blob)
            self.fmu.setFMUstate(s)
            self.fmu.freeFMUstate(s)

    def close(self):
        try:
            self.fmu.terminate()
        finally:
            self.fmu.freeInstance()
            shutil.rmtree(self.dir, ignore_errors=True)


def wrap(theta: float) -> float:
    """An angle in (-pi, pi]."""
    return math.atan2(math.sin(theta), math.cos(theta))


def closed_loop(controller: Block, plant: Block, steps: int, h: float, t0: float = 0.0, on_step=None) -> dict:
    """Runs `steps` communication steps; returns actions, plant states and
    the wall time of each controller doStep (including its set/get)."""
    obs_names = controller.names("input")
    act_names = controller.names("output")
    actions, states, step_s = [], [], []
    t = t0
    for k in range(steps):
        obs = plant.get(obs_names)
        t1 = time.perf_counter()
        controller.set(obs_names, obs)
        controller.step(t, h)
        a = controller.get(act_names)
        step_s.append(time.perf_counter() - t1)
        plant.set(act_names, a)
        plant.step(t, h)
        t += h
        actions.append(list(a))
        states.append(list(plant.get(obs_names)))
        if on_step is not None:
            on_step(k, t)
    return {"actions": actions, "states": states, "step_time_s": step_s}


def wiring(controller: str | Path, plant: str | Path):
    """The controller's and the plant's model descriptions and the names that
    connect them: the controller's inputs (the observation) and outputs (the
    action), each of which the plant must have under the same name."""
    cmd, pmd = (read_model_description(str(p)) for p in (controller, plant))
    obs = [v.name for v in cmd.modelVariables if v.causality == "input"]
    act = [v.name for v in cmd.modelVariables if v.causality == "output"]
    have = {v.name for v in pmd.modelVariables}
    missing = [n for n in obs + act if n not in have]
    if missing:
        raise ValueError(f"{plant}: no variables {missing}, which {controller} connects to")
    return cmd, pmd, obs, act


def jacobi_loop(controller: Block, plant: Block, steps: int, h: float, t0: float = 0.0) -> dict:
    """closed_loop in the order of a Jacobi master (fmpy's container FMU, and
    most SSP runners): every block steps on the values exchanged at the last
    communication point, then the values are exchanged. The plant so gets
    each action one step after the controller computed it (an actuation
    delay of one step), and the first step applies the controller's initial
    output. Returns actions and plant states after each step."""
    obs_names = controller.names("input")
    act_names = controller.names("output")

    def exchange():
        s, a = plant.get(obs_names), controller.get(act_names)
        controller.set(obs_names, s)
        plant.set(act_names, a)
        return s, a

    exchange()
    actions, states, t = [], [], t0
    for _ in range(steps):
        controller.step(t, h)
        plant.step(t, h)
        t += h
        s, a = exchange()
        actions.append(list(a))
        states.append(list(s))
    return {"actions": actions, "states": states}


def build_container(controller: str | Path, plant: str | Path, h: float, out: str | Path) -> Path:
    """Packs the controller and the plant FMU, wired observation -> controller
    and action -> plant, into one FMI 3.0 container FMU with fmpy's
    container_fmu (a compiled co-simulation master that fmpy ships: it
    steps its components every `h` and exchanges their values in native
    code, in jacobi_loop's order). The container's outputs are `act.<name>`
    (the controller's) and `obs.<name>` (the plant's)."""
    from fmpy.container_fmu.cli import create_container_fmu
    from fmpy.container_fmu.config import Component, Configuration, Connection
    from fmpy.model_description import CoSimulation, DefaultExperiment, ModelDescription, ModelVariable

    cmd, pmd, obs, act = wiring(controller, plant)
    ctl = Component(name="controller", filename=Path(controller), modelDescription=cmd)
    pl = Component(name="plant", filename=Path(plant), modelDescription=pmd)
    cv, pv = ({v.name: v for v in md.modelVariables} for md in (cmd, pmd))
    # One connection each way: the container gets and sets each as one call.
    connections = [Connection(pl, [pv[n] for n in obs], ctl, [cv[n] for n in obs]),
                   Connection(ctl, [cv[n] for n in act], pl, [pv[n] for n in act])]
    mappings = {}
    for prefix, comp, vs, names in (("act", ctl, cv, act), ("obs", pl, pv, obs)):
        for n in names:
            out_var = ModelVariable(type="Float64", variability="continuous", causality="output",
                                    initial="calculated", name=f"{prefix}.{n}")
            mappings[out_var] = [(comp, vs[n])]
    time_var = ModelVariable(type="Float64", variability="continuous", causality="independent", name="time")
    md = ModelDescription(
        fmiVersion="3.0",
        modelName="hetbo_closed_loop",
        instantiationToken="",
        defaultExperiment=DefaultExperiment(stepSize=str(h)),
        coSimulation=CoSimulation(fixedInternalStepSize=h),
        modelVariables=[time_var, *mappings],  # the mappings' order is the container's
    )
    config = Configuration(parallelDoStep=False, modelDescription=md, components=[ctl, pl],
                           connections=connections, variableMappings=mappings)
    out = Path(out)
    work = out.with_suffix(".build")
    work.mkdir(parents=True, exist_ok=True)
    try:
        create_container_fmu(config, work, out)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return out


def container_loop(container: str | Path, steps: int, h: float, chunk: int = 1) -> dict:
    """Runs a container FMU from build_container with fmpy: `steps` steps of
    `h`, one container doStep per `chunk` steps. Returns the outputs after
    each chunk and the wall time of each chunk's doStep divided by `chunk`
    (the whole closed loop per step: controller, plant and the exchange)."""
    b = Block(container, "loop")
    try:
        b.init()
        names = b.names("output")
        act = [n for n in names if n.startswith("act.")]
        obs = [n for n in names if n.startswith("obs.")]
        actions, states, per_step, t = [], [], [], 0.0
        for k in range(0, steps, chunk):
            n = min(chunk, steps - k)
            t1 = time.perf_counter()
            b.step(t, n * h)
            per_step.append((time.perf_counter() - t1) / n)
            t = (k + n) * h
            actions.append(b.get(act))
            states.append(b.get(obs))
    finally:
        b.close()
    return {"actions": actions, "states": states, "step_time_s": per_step}


def native_master() -> Path:
    """The compiled master (rust/fmu/examples/native_master.rs), which
    scripts/build_fmu.sh builds."""
    target = Path(os.environ.get("CARGO_TARGET_DIR") or Path(__file__).resolve().parents[2] / "target")
    return target / "release" / "examples" / "native_master"


def compiled_loop(controller: str | Path, plant: str | Path, steps: int, h: float, thrash_bytes: int = 0) -> dict:
    """closed_loop run by a compiled master instead of fmpy: the FMI 3.0
    binaries loaded with dlopen and called directly, the controller's
    set + doStep + get timed as in closed_loop. Between steps the master
    touches `thrash_bytes` of its own memory (an interpreter's footprint in
    the caches). Returns actions, states, and the controller's and the
    plant's call times."""
    binary = native_master()
    if not binary.exists():
        raise FileNotFoundError(f"{binary} is not built: run scripts/build_fmu.sh")
    cmd, pmd, obs, act = wiring(controller, plant)
    for path, md in ((controller, cmd), (plant, pmd)):
        if not md.fmiVersion.startswith("3"):
            raise ValueError(f"{path}: the compiled master runs FMI 3.0 FMUs, this is FMI {md.fmiVersion}")
    args, dirs = [], []
    try:
        for path, md in ((controller, cmd), (plant, pmd)):
            vr = {v.name: v.valueReference for v in md.modelVariables}
            d = extract(str(path))
            dirs.append(d)
            args.append((d, md.coSimulation.modelIdentifier, md.guid, vr))
        (cd, cid, ctok, cvr), (pd, pid, ptok, pvr) = args
        csv = lambda vrs, ns: ",".join(str(vrs[n]) for n in ns)  # noqa: E731
        cmd = [str(binary), str(steps), repr(h), str(thrash_bytes),
               cd, cid, ctok, csv(cvr, obs), csv(cvr, act),
               pd, pid, ptok, csv(pvr, act), csv(pvr, obs)]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        if r.returncode != 0:
            raise RuntimeError(f"native_master failed ({r.returncode}):\n{r.stderr}")
    finally:
        for d in dirs:
            shutil.rmtree(d, ignore_errors=True)
    floats = lambda s: [struct.unpack(">d", bytes.fromhex(x))[0] for x in s.split(",")]  # noqa: E731
    rows = [line.split() for line in r.stdout.splitlines()]
    return {
        "actions": [floats(x[0]) for x in rows],
        "states": [floats(x[1]) for x in rows],
        "step_time_s": [int(x[2]) * 1e-9 for x in rows],
        "plant_time_s": [int(x[3]) * 1e-9 for x in rows],
    }


def build_foreign(out_dir: str | Path) -> Path:
    """Builds foreign_pendulum.py into an FMU with pythonfmu."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    src = Path(__file__).with_name("foreign_pendulum.py")
    subprocess.run(
        [sys.executable, "-m", "pythonfmu", "build", "-f", str(src), "-d", str(out_dir)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    return out_dir / "ForeignPendulum.fmu"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("controller", help="controller FMU from hetbo export-fmu")
    p.add_argument("plant", nargs="?", help="plant FMU (default: the pythonfmu pendulum, see --build-foreign)")
    p.add_argument("--build-foreign", metavar="DIR", help="build the pythonfmu pendulum into DIR and use it")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--out", help="write actions, states and doStep times as JSON here")
    a = p.parse_args(argv)
    plant_path = a.plant or build_foreign(a.build_foreign or "build/foreign")
    ctrl = Block(a.controller, "controller")
    plant = Block(plant_path, "plant")
    h = ctrl.md.defaultExperiment.stepSize
    ctrl.init()
    plant.init()
    tr = closed_loop(ctrl, plant, a.steps, float(h))
    ctrl.close()
    plant.close()
    last = [abs(wrap(s[0])) for s in tr["states"][-int(round(2.0 / float(h))):]]
    per = sorted(tr["step_time_s"])
    print(f"steps {a.steps}, h = {h} s, max |theta| over the last 2 s: {max(last):.4f} rad")
    print(f"controller doStep: median {per[len(per) // 2] * 1e6:.1f} us, mean {sum(per) / len(per) * 1e6:.1f} us")
    if a.out:
        Path(a.out).write_text(json.dumps(tr))


if __name__ == "__main__":
    main()
