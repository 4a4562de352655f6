#!/usr/bin/env python3
"""FMU simulator bridge: serves an FMI 2.0 or 3.0 co-simulation FMU (loaded by
fmpy) over the hetbo protocol (docs/protocol.md) as a lockstep plant, and as
a rollout model when the FMU can get, set and serialize its state.

Start (from the repository root, after scripts/setup_venv.sh and scripts/build_fmu.sh):

    .venv/bin/python scripts/sim/fmu_bridge.py --fmu models/fmu/pendulum.fmu        # FMI 2.0
    .venv/bin/python scripts/sim/fmu_bridge.py --fmu models/fmu/pendulum_fmi3.fmu   # FMI 3.0
    .venv/bin/python scripts/sim/fmu_bridge.py --fmu plant.fmu --inputs u --outputs y1,y2 \\
        --step-size 0.01 --init x0=0.0:0.1 --connect tcp/127.0.0.1:7447
    .venv/bin/python scripts/sim/fmu_bridge.py --fmu-config plant.toml   # a [fmu] table, see below

Mapping. The action is the FMU's input variables named by ``--inputs`` (in
that order), the observation its variables named by ``--outputs``. Without
flags: every variable with causality input, every one with causality output,
in modelDescription order. Action bounds are the inputs' min/max (or
``--action-lo/--action-hi``); an input without either is an error. The
communication step is ``--step-size`` or the FMU's DefaultExperiment stepSize.

Config file (``--fmu-config FILE``; a ``[fmu]`` table; flags override it;
pubsub.toml is parsed strictly by rust/link, so this lives in its own file):

    [fmu]
    path = "models/fmu/pendulum.fmu"   # relative to the file
    inputs = ["torque"]
    outputs = ["theta", "theta_dot"]
    step_size = 0.05
    reset = "reset"                    # or "reinstantiate"
    reward = "r"                       # optional output carried as the step reward
    action_lo = [-2.0]                 # optional, else the inputs' min
    action_hi = [2.0]
    state = "handle"                   # or "serialized" (see State and rollouts)
    state_capacity = 4096              # serialized: bytes of room for the FMU state
    state_history = 256                # handle: FMU states kept for rollouts
    [fmu.init]                         # start values set before initialization:
    theta_init = [3.141592653589793, 3.141592653589793]   # [nominal, uniform spread]

Reset. ``reset = "reset"`` (default) calls fmi2Reset/fmi3Reset,
``"reinstantiate"`` frees the instance and instantiates a new one; then
setup, start values, initialization. ``seed = null`` sets the nominal start
values; a seed adds ``U(-spread, spread)`` from ``numpy.random.default_rng(seed)``.

FMI versions. Both FMI 2.0 and FMI 3.0 co-simulation FMUs are served; the
archive's ``fmiVersion`` picks the API (fmpy's ``FMU2Slave`` / ``FMU3Slave``):

    ==================  ===================================  ==========================================
    step of the bridge  FMI 2.0                              FMI 3.0
    ==================  ===================================  ==========================================
    variables           ``Real`` scalars                     ``Float64`` scalars (arrays and ``time``,
                                                             the independent variable, cannot be mapped)
    start values        after fmi2EnterInitializationMode    before fmi3EnterInitializationMode
                        (after fmi2SetupExperiment)          (start time passed to it)
    initialization      Enter/ExitInitializationMode         Enter/ExitInitializationMode; the FMU is
                                                             then in Step Mode (eventModeUsed = false,
                                                             no early return, no intermediate update)
    step                fmi2DoStep                           fmi3DoStep; terminateSimulation = true
                                                             ends the episode (``terminated``)
    state               fmi2Get/Set/SerializeFMUstate,       fmi3Get/Set/SerializeFMUState,
                        canGetAndSetFMUstate +               canGetAndSetFMUState +
                        canSerializeFMUstate                 canSerializeFMUState
    reset               fmi2Reset                            fmi3Reset
    ==================  ===================================  ==========================================

The project's FMUs come in both versions from one library (rust/fmu,
scripts/build_fmu.sh): ``models/fmu/<model>.fmu`` (2.0) and
``models/fmu/<model>_fmi3.fmu`` (3.0), with the same variables and value
references; tests/python/test_fmu.py checks that both give the same numbers.

State and rollouts. An FMU's state stays in this process as what FMI makes
it, an opaque handle (fmi2GetFMUstate / fmi3GetFMUState); the protocol's
"full state" names one, and nothing is serialized unless asked:

* ``state = "handle"`` (default, ``--state handle``; needs
  canGetAndSetFMUstate, FMI 3.0: canGetAndSetFMUState): the state is
  ``[t, owner, handle]``, three exactly representable numbers: the FMU time,
  this bridge process's random id and the number of an FMU state it took
  after the reset or step that returned it. The bridge keeps the last
  ``--state-history`` (default 256) of them. A rollout sets the plant
  instance to the named state, per sequence, steps T times and reads the
  outputs, then sets the plant back to where it was: the episode goes on as
  if no rollout happened. A state from another bridge process, or one
  older than the history, is refused with ``bad_request`` saying which.
* ``state = "serialized"`` (``--state serialized``; needs
  canSerializeFMUstate too): the state leaves the process, as the FMU's
  serialized FMU state carried opaquely as f64s: ``[t, nbytes, w0, w1, …]``
  where ``w_i`` are the bytes as little-endian u32 words, zero-padded to the
  state capacity (``--state-capacity`` bytes; default 4096 or 4× the first
  serialized size, whichever is larger), each exactly representable and
  finite. The serialized size may change from step to step (pythonfmu's
  does); ``nbytes`` says how many bytes are the FMU's. A state larger than
  the capacity is an ``internal`` error naming both sizes. A rollout
  deserializes the start state into a second instance, so the plant
  instance is never touched.

An FMU without canGetAndSetFMUstate (FMI 3.0: canGetAndSetFMUState) is
still served as a plant; its state is then the outputs, ``describe.rollout``
is false and a rollout request gets an ``unsupported`` error reply naming
the attributes as the FMU declares them.
"""

from __future__ import annotations

import argparse
import collections
import ctypes
import secrets
import sys
import tomllib
from pathlib import Path

import numpy as np

# hbproto is the package beside this script: Python puts a script's own
# directory first on the module path.
import hbproto
from hbproto import ProtocolError

import fmpy
from fmpy import read_model_description, extract


class FmuCallError(Exception):
    pass


class FmuInstance:
    """One FMI 2/3 co-simulation instance behind a version-neutral interface."""

    def __init__(self, md, unzipdir: str, name: str, log: collections.deque):
        self.md = md
        self.version = md.fmiVersion
        self.log = log
        cs = md.coSimulation
        if self.version.startswith("2"):
            from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
            from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE
            from fmpy import calloc, free

            self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                                 modelIdentifier=cs.modelIdentifier, instanceName=name)
            cb = fmi2CallbackFunctions()
            cb.logger = fmi2CallbackLoggerTYPE(self._log2)
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            self._callbacks = cb  # keep alive while the instance lives
            self.fmu.instantiate(callbacks=cb)
        elif self.version.startswith("3"):
            from fmpy.fmi3 import FMU3Slave

            self.fmu = FMU3Slave(guid=md.guid, unzipDirectory=unzipdir,
                                 modelIdentifier=cs.modelIdentifier, instanceName=name)
            self.fmu.instantiate(logMessage=self._log3)
        else:
            raise SystemExit(f"FMI version {self.version} is not supported (2.0 or 3.0)")

    def _log2(self, _env, _name, status, _category, message):
        self.log.append(f"[{status}] {message.decode('utf-8', 'replace') if message else ''}")

    def _log3(self, _env, status, _category, message):
        self.log.append(f"[{status}] {message.decode('utf-8', 'replace') if message else ''}")

    def call(self, what: str, f, *args):
        """Runs an fmpy call, turning its failure into an error with the FMU's log."""
        n = len(self.log)
        try:
            return f(*args)
        except Exception as e:
            msgs = list(self.log)[n:] or list(self.log)[-1:]
            detail = "; ".join(msgs) if msgs else "no log message"
            raise FmuCallError(f"{what}: {e} (FMU log: {detail})") from None

    def initialize(self, start: float, start_values: dict[int, float]):
        f = self.fmu
        if self.version.startswith("2"):
            self.call("setupExperiment", f.setupExperiment, None, start)
            self.call("enterInitializationMode", f.enterInitializationMode)
            if start_values:
                self.call("setReal(start values)", f.setReal, list(start_values), list(start_values.values()))
            self.call("exitInitializationMode", f.exitInitializationMode)
        else:
            if start_values:
                self.call("setFloat64(start values)", f.setFloat64, list(start_values), list(start_values.values()))
            self.call("enterInitializationMode", f.enterInitializationMode, None, start)
            self.call("exitInitializationMode", f.exitInitializationMode)

    def get(self, vrs: list[int]) -> list[float]:
        return self.fmu.getReal(vrs) if self.version.startswith("2") else self.fmu.getFloat64(vrs)

    def set(self, vrs: list[int], values) -> None:
        if self.version.startswith("2"):
            self.fmu.setReal(vrs, values)
        else:
            self.fmu.setFloat64(vrs, values)

    def do_step(self, t: float, h: float) -> bool:
        """One communication step; returns whether the FMU asks to terminate."""
        r = self.fmu.doStep(t, h)
        if self.version.startswith("3"):
            return bool(r[1])
        return False

    def get_state(self):
        return self.fmu.getFMUstate() if self.version.startswith("2") else self.fmu.getFMUState()

    def set_state(self, s):
        if self.version.startswith("2"):
            self.fmu.setFMUstate(s)
        else:
            self.fmu.setFMUState(s)

    def free_state(self, s):
        if self.version.startswith("2"):
            self.fmu.freeFMUstate(s)
        else:
            self.fmu.freeFMUState(s)

    def serialize(self, s) -> bytes:
        return self.fmu.serializeFMUstate(s) if self.version.startswith("2") else self.fmu.serializeFMUState(s)

    def deserialize(self, b: bytes):
        return self.fmu.deSerializeFMUstate(b) if self.version.startswith("2") else self.fmu.deserializeFMUState(b)

    def reset(self):
        self.call("reset", self.fmu.reset)

    def free(self):
        try:
            self.fmu.terminate()
        except Exception:
            pass  # terminate is not allowed in every state; freeing still is
        self.fmu.freeInstance()


def encode_state(t: float, blob: bytes, capacity: int | None = None) -> np.ndarray:
    """``[t, nbytes, u32 words…]`` (see the module docs), zero-padded to
    ``capacity`` bytes when given."""
    n = len(blob)
    cap = n if capacity is None else capacity
    if n > cap:
        raise ValueError(f"{n} bytes exceed the capacity of {cap}")
    padded = blob + b"\0" * (-n % 4)
    words = np.frombuffer(padded, dtype="<u4").astype(np.float64)
    out = np.zeros(2 + (cap + 3) // 4)
    out[0], out[1] = t, float(n)
    out[2:2 + len(words)] = words
    return out


def decode_state(state: np.ndarray, state_dim: int) -> tuple[float, bytes]:
    """The FMU time and serialized bytes of an ``encode_state`` array of
    ``state_dim`` values; the serialized size may be anything up to the
    capacity, the words past it must be zero."""
    t, n = float(state[0]), state[1]
    nwords = state_dim - 2
    if n != int(n) or not 0 <= n <= 4 * nwords:
        raise ProtocolError("bad_request", f"rollout: state[1] = {n} is not the byte length of a serialized "
                            f"FMU state of at most {4 * nwords} bytes; send a state from a reset or step reply")
    w = state[2:]
    if np.any(w != np.floor(w)) or np.any(w < 0) or np.any(w >= 2.0**32):
        raise ProtocolError("bad_request", "rollout: state[2:] are not u32 words of a serialized FMU state; "
                            "send a state from a reset or step reply")
    used = (int(n) + 3) // 4
    if np.any(w[used:] != 0):
        raise ProtocolError("bad_request", f"rollout: state words past the {int(n)} bytes of the serialized "
                            "FMU state are not zero; send a state from a reset or step reply")
    return t, w.astype("<u4").tobytes()[:int(n)]


class FmuSim(hbproto.Simulator):
    def __init__(self, conf: dict):
        self.path = Path(conf["path"])
        if not self.path.is_file():
            raise SystemExit(f"--fmu {self.path}: no such file")
        try:
            self.md = read_model_description(str(self.path))
        except Exception as e:
            raise SystemExit(f"--fmu {self.path}: cannot read modelDescription.xml: {e}") from None
        if self.md.coSimulation is None:
            raise SystemExit(f"--fmu {self.path}: not a co-simulation FMU (no <CoSimulation> element)")
        version = self.md.fmiVersion or ""
        if not (version.startswith("2.") or version.startswith("3.")):
            raise SystemExit(f"--fmu {self.path}: fmiVersion {version!r} is not supported (2.0 or 3.0)")
        self.fmi3 = version.startswith("3.")
        self.unzipdir = extract(str(self.path))
        self.log: collections.deque = collections.deque(maxlen=50)
        vars_ = {v.name: v for v in self.md.modelVariables}

        def pick(names, causality, what):
            if names is None:
                return [v for v in self.md.modelVariables if v.causality == causality]
            out = []
            for n in names:
                if n not in vars_:
                    raise SystemExit(f"{what}: the FMU has no variable {n!r} (it has: {', '.join(vars_)})")
                out.append(vars_[n])
            return out

        self.inputs = pick(conf.get("inputs"), "input", "inputs")
        self.outputs = pick(conf.get("outputs"), "output", "outputs")
        if not self.inputs:
            raise SystemExit(f"{self.path}: no inputs to map the action to (name them with --inputs)")
        if not self.outputs:
            raise SystemExit(f"{self.path}: no outputs to map the observation to (name them with --outputs)")
        for v in self.inputs + self.outputs:
            if v.type not in ("Real", "Float64"):
                raise SystemExit(f"variable {v.name!r} has type {v.type}; only Real (FMI 2.0) / "
                                 f"Float64 (FMI 3.0) can be mapped")
            if getattr(v, "dimensions", None):
                raise SystemExit(f"variable {v.name!r} is an FMI 3.0 array; only scalar variables can be mapped")
            if v.causality == "independent":
                raise SystemExit(f"variable {v.name!r} is the independent variable (time); it cannot be mapped")
        self.in_vr = [v.valueReference for v in self.inputs]
        self.out_vr = [v.valueReference for v in self.outputs]
        self.reward_vr = None
        if conf.get("reward"):
            r = conf["reward"]
            if r not in vars_:
                raise SystemExit(f"reward: the FMU has no variable {r!r}")
            self.reward_vr = vars_[r].valueReference
        lo = conf.get("action_lo")
        hi = conf.get("action_hi")
        nu = len(self.inputs)
        if lo is None:
            lo = [float(v.min) if v.min is not None else None for v in self.inputs]
        if hi is None:
            hi = [float(v.max) if v.max is not None else None for v in self.inputs]
        if len(lo) != nu or len(hi) != nu:
            raise SystemExit(f"action_lo/action_hi need {nu} values (one per input)")
        missing = [v.name for v, a, b in zip(self.inputs, lo, hi) if a is None or b is None]
        if missing:
            raise SystemExit(f"inputs {missing} have no min/max in modelDescription.xml; give --action-lo/--action-hi")
        self.lo = np.array(lo, dtype=float)
        self.hi = np.array(hi, dtype=float)
        if not (np.all(np.isfinite(self.lo)) and np.all(np.isfinite(self.hi)) and np.all(self.lo <= self.hi)):
            raise SystemExit(f"action bounds must be finite with lo <= hi, got {self.lo} / {self.hi}")
        h = conf.get("step_size")
        if h is None and self.md.defaultExperiment is not None and self.md.defaultExperiment.stepSize:
            h = float(self.md.defaultExperiment.stepSize)
        if h is None or not h > 0:
            raise SystemExit(f"{self.path}: no communication step size (give --step-size)")
        self.h = float(h)
        self.reset_mode = conf.get("reset", "reset")
        if self.reset_mode not in ("reset", "reinstantiate"):
            raise SystemExit(f"reset must be 'reset' or 'reinstantiate', got {self.reset_mode!r}")
        self.init: dict[int, tuple[float, float]] = {}
        self.init_names: list[str] = []
        for n, spec in (conf.get("init") or {}).items():
            if n not in vars_:
                raise SystemExit(f"init: the FMU has no variable {n!r}")
            if (not isinstance(spec, (list, tuple)) or len(spec) != 2
                    or not all(isinstance(x, (int, float)) for x in spec)):
                raise SystemExit(f"init.{n}: expected [nominal, spread], got {spec!r}")
            self.init[vars_[n].valueReference] = (float(spec[0]), float(spec[1]))
            self.init_names.append(n)
        cs = self.md.coSimulation
        get_set, ser = (("canGetAndSetFMUState", "canSerializeFMUState") if self.fmi3
                        else ("canGetAndSetFMUstate", "canSerializeFMUstate"))
        mode = conf.get("state", "handle")
        if mode not in ("handle", "serialized"):
            raise SystemExit(f"state must be 'handle' or 'serialized', got {mode!r}")
        if not cs.canGetAndSetFMUstate:
            if "state" in conf:
                raise SystemExit(f"state = {mode!r}: {self.path.name} declares {get_set}=false, so its state "
                                 f"cannot be taken; leave state out to serve it as a plant without rollouts")
            mode = "outputs"
        elif mode == "serialized" and not cs.canSerializeFMUstate:
            raise SystemExit(f"state = 'serialized': {self.path.name} declares {ser}=false; use state = 'handle'")
        self.state_mode = mode
        self.can_state = mode != "outputs"
        self.history = int(conf.get("state_history", 256))
        if self.history < 1:
            raise SystemExit(f"state_history must be >= 1, got {self.history}")
        # This process's id in handle states: a state another bridge handed
        # out names none of this process's FMU states.
        self.owner = float(secrets.randbits(31))
        self.handles: collections.OrderedDict[int, object] = collections.OrderedDict()
        self.next_handle = 0
        self.capacity = conf.get("state_capacity")
        if self.capacity is not None and not (isinstance(self.capacity, int) and self.capacity > 0):
            raise SystemExit(f"state_capacity must be a positive number of bytes, got {self.capacity!r}")
        self.kind_name = self.path.stem
        self.plant = self._new_instance("plant")
        self.t = 0.0
        self.rollout_inst = None
        self._init_instance(self.plant, None)
        if mode == "serialized":
            first = len(self._serialized_blob())
            if self.capacity is None:
                self.capacity = max(4096, 4 * first)
            if first > self.capacity:
                raise SystemExit(f"state_capacity {self.capacity} bytes: the FMU's serialized state is "
                                 f"already {first} bytes; give a larger --state-capacity")
            self.capacity += -self.capacity % 4
            self.state_dim = 2 + self.capacity // 4
        elif mode == "handle":
            self.state_dim = 3
        else:
            self.state_dim = len(self.outputs)

    # --------------------------------------------------------------- helpers

    def _new_instance(self, name: str) -> FmuInstance:
        try:
            return FmuInstance(self.md, self.unzipdir, name, self.log)
        except FmuCallError as e:
            raise ProtocolError("internal", str(e)) from None
        except Exception as e:
            raise SystemExit(f"{self.path}: cannot instantiate: {e}; FMU log: {list(self.log)[-3:]}") from None

    def _init_instance(self, inst: FmuInstance, seed):
        rng = np.random.default_rng(seed) if seed is not None else None
        values = {}
        for vr, (nominal, spread) in self.init.items():
            values[vr] = nominal + (rng.uniform(-spread, spread) if rng is not None else 0.0)
        values.update(getattr(self, "start_options", {}))
        inst.initialize(0.0, values)

    def _serialized_blob(self) -> bytes:
        s = self.plant.call("getFMUstate", self.plant.get_state)
        try:
            return self.plant.call("serializeFMUstate", self.plant.serialize, s)
        finally:
            self.plant.free_state(s)

    def _free_handles(self) -> None:
        """Frees every FMU state held (before a reset: they belong to the
        episode that ends)."""
        while self.handles:
            _, h = self.handles.popitem(last=False)
            try:
                self.plant.free_state(h)
            except Exception:
                pass  # an instance being freed takes its states with it

    def _plant_state(self) -> np.ndarray:
        if self.state_mode == "outputs":
            return np.asarray(self.plant.get(self.out_vr), dtype=float)
        if self.state_mode == "handle":
            h = self.plant.call("getFMUstate", self.plant.get_state)
            n = self.next_handle
            self.next_handle += 1
            self.handles[n] = h
            while len(self.handles) > self.history:
                _, old = self.handles.popitem(last=False)
                self.plant.free_state(old)
            return np.array([self.t, self.owner, float(n)])
        blob = self._serialized_blob()
        if len(blob) > self.capacity:
            raise ProtocolError("internal", f"the FMU's serialized state is {len(blob)} bytes, more than the "
                                f"state capacity of {self.capacity} bytes (describe.state_dim "
                                f"{self.state_dim}); restart the bridge with a larger --state-capacity")
        return encode_state(self.t, blob, self.capacity)

    def _held(self, state: np.ndarray):
        """The FMU state a ``[t, owner, handle]`` state names."""
        t, owner, n = (float(x) for x in state)
        if owner != self.owner:
            raise ProtocolError("bad_request", f"rollout: state [t, owner, handle] = {[t, owner, n]} was not "
                                f"handed out by this bridge (owner {owner:.0f}, this bridge is "
                                f"{self.owner:.0f}); send a state from this bridge's reset or step replies")
        h = self.handles.get(int(n)) if n == int(n) else None
        if h is None:
            kept = f"{min(self.handles)}..{max(self.handles)}" if self.handles else "none"
            raise ProtocolError("bad_request", f"rollout: FMU state handle {n:g} is not held (this episode's "
                                f"held handles: {kept}; the bridge keeps the last {self.history} states of the "
                                f"current episode, --state-history)")
        return t, h

    def _obs(self, inst: FmuInstance) -> np.ndarray:
        return np.asarray(inst.call("get outputs", inst.get, self.out_vr), dtype=float)

    def rollout_unsupported_reason(self) -> str:
        cs = self.md.coSimulation
        # The attribute name as the FMU's own modelDescription.xml spells it.
        get_set = "canGetAndSetFMUState" if self.fmi3 else "canGetAndSetFMUstate"
        return (f"rollout: {self.path.name} (FMI {self.md.fmiVersion}) cannot be rolled out: it declares "
                f"{get_set}={str(bool(cs.canGetAndSetFMUstate)).lower()}, so its state cannot be taken "
                f"and set; serve it as a plant only and roll out another model")

    # -------------------------------------------------------------- protocol

    def describe(self):
        if self.state_mode == "handle":
            names = ["t", "fmu_state_owner", "fmu_state_handle"]
        elif self.state_mode == "serialized":
            names = ["t", "nbytes"] + [f"fmu_state_word[{i}]" for i in range(self.state_dim - 2)]
        else:
            names = [v.name for v in self.outputs]
        return {
            "kind": "fmu", "state_dim": self.state_dim, "obs_dim": len(self.outputs),
            "action_dim": len(self.inputs), "dt": self.h,
            "action_lo": self.lo.tolist(), "action_hi": self.hi.tolist(),
            "state_names": names, "obs_names": [v.name for v in self.outputs],
            "action_names": [v.name for v in self.inputs],
            "rollout": self.can_state, "reward": self.reward_vr is not None,
        }

    def options(self, op, options):
        """Options name FMU variables set as start values at each reset,
        over the nominal of ``init`` (no spread): numbers only."""
        vars_ = {v.name: v for v in self.md.modelVariables}
        unknown = sorted(k for k in options if k not in vars_)
        if unknown:
            raise ProtocolError("bad_request", f"{op}: options {', '.join(unknown)}: {self.path.name} has no such "
                                f"variable; an option of the FMU bridge names an FMU variable set at reset")
        bad = sorted(k for k, v in options.items() if isinstance(v, bool) or not isinstance(v, (int, float)))
        if bad:
            raise ProtocolError("bad_request", f"{op}: options {', '.join(bad)}: an FMU start value is a number")
        if op == "reset":
            self.start_options = {vars_[k].valueReference: float(v) for k, v in options.items()}

    def reset(self, seed):
        try:
            self._free_handles()
            if self.reset_mode == "reset":
                self.plant.reset()
            else:
                self.plant.free()
                self.plant = self._new_instance("plant")
            self.t = 0.0
            self._init_instance(self.plant, seed)
            return self._obs(self.plant), self._plant_state(), self.t
        except FmuCallError as e:
            raise ProtocolError("internal", f"reset: {e}") from None

    def step(self, action):
        a = np.clip(action, self.lo, self.hi)
        p = self.plant
        try:
            p.call("set inputs", p.set, self.in_vr, a.tolist())
            term = p.call("doStep", p.do_step, self.t, self.h)
        except FmuCallError as e:
            raise ProtocolError("internal", f"step at t = {self.t}: {e}; reset the plant") from None
        self.t += self.h
        obs = self._obs(p)
        reward = float(p.get([self.reward_vr])[0]) if self.reward_vr is not None else None
        return obs, self._plant_state(), self.t, reward, term, False

    def rollout(self, state, controls):
        M, T, _ = controls.shape
        ctrl = np.clip(controls, self.lo, self.hi)
        if self.state_mode == "handle":
            t0, start = self._held(state)
            return self._roll(self.plant, start, t0, ctrl, restore=True)
        t0, blob = decode_state(state, self.state_dim)
        if self.rollout_inst is None:
            self.rollout_inst = self._new_instance("rollout")
            self._init_instance(self.rollout_inst, None)
        r = self.rollout_inst
        try:
            start = r.call("deSerializeFMUstate", r.deserialize, blob)
        except FmuCallError as e:
            raise ProtocolError("bad_request", f"rollout: the FMU rejected the start state: {e}") from None
        try:
            return self._roll(r, start, t0, ctrl, restore=False)
        finally:
            try:
                r.free_state(start)
            except Exception:
                pass

    def _roll(self, r: FmuInstance, start, t0: float, ctrl: np.ndarray, restore: bool) -> np.ndarray:
        """Each control sequence from FMU state ``start`` on instance ``r``;
        with ``restore``, ``r`` is set back to its state before the rollout."""
        M, T, _ = ctrl.shape
        out = np.empty((M, T, len(self.outputs)))
        saved = r.call("getFMUstate", r.get_state) if restore else None
        try:
            fmu = r.fmu
            get = fmu.getReal if r.version.startswith("2") else fmu.getFloat64
            setv = fmu.setReal if r.version.startswith("2") else fmu.setFloat64
            in_vr, out_vr, h = self.in_vr, self.out_vr, self.h
            for m in range(M):
                r.set_state(start)
                t = t0
                rows = ctrl[m].tolist()
                for k in range(T):
                    setv(in_vr, rows[k])
                    fmu.doStep(t, h)
                    t += h
                    out[m, k] = get(out_vr)
        except Exception as e:
            raise ProtocolError("internal", f"rollout: the FMU failed: {e} (FMU log: {list(self.log)[-2:]})") from None
        finally:
            if saved is not None:
                try:
                    r.set_state(saved)
                finally:
                    r.free_state(saved)
        return out

    def close(self):
        self._free_handles()
        for inst in (self.plant, self.rollout_inst):
            if inst is not None:
                try:
                    inst.free()
                except Exception:
                    pass


def _floats(s: str | None, what: str):
    if s is None:
        return None
    try:
        return [float(x) for x in s.split(",")]
    except ValueError:
        raise SystemExit(f"{what}: expected comma-separated numbers, got {s!r}") from None


def build_conf(args) -> dict:
    conf: dict = {}
    if args.fmu_config:
        p = Path(args.fmu_config)
        try:
            raw = tomllib.loads(p.read_text(encoding="utf-8"))
        except (OSError, tomllib.TOMLDecodeError) as e:
            raise SystemExit(f"--fmu-config {p}: {e}") from None
        conf = dict(raw.get("fmu", {}))
        if not conf:
            raise SystemExit(f"--fmu-config {p}: no [fmu] table")
        known = {"path", "inputs", "outputs", "step_size", "reset", "reward", "action_lo", "action_hi", "init", "name",
                 "state", "state_capacity", "state_history"}
        unknown = set(conf) - known
        if unknown:
            raise SystemExit(f"--fmu-config {p}: unknown key(s) in [fmu]: {sorted(unknown)} (known: {sorted(known)})")
        if "path" in conf:
            conf["path"] = str((p.parent / conf["path"]).resolve())
    if args.fmu:
        conf["path"] = args.fmu
    if "path" not in conf:
        raise SystemExit("give --fmu PATH or --fmu-config FILE with [fmu] path")
    if args.inputs:
        conf["inputs"] = args.inputs.split(",")
    if args.outputs:
        conf["outputs"] = args.outputs.split(",")
    if args.step_size is not None:
        conf["step_size"] = args.step_size
    if args.reset_mode:
        conf["reset"] = args.reset_mode
    if args.reward:
        conf["reward"] = args.reward
    if args.action_lo:
        conf["action_lo"] = _floats(args.action_lo, "--action-lo")
    if args.action_hi:
        conf["action_hi"] = _floats(args.action_hi, "--action-hi")
    if args.state:
        conf["state"] = args.state
    if args.state_capacity is not None:
        conf["state_capacity"] = args.state_capacity
    if args.state_history is not None:
        conf["state_history"] = args.state_history
    for spec in args.init or []:
        name, _, rest = spec.partition("=")
        nominal, _, spread = rest.partition(":")
        try:
            conf.setdefault("init", {})[name] = [float(nominal), float(spread or 0.0)]
        except ValueError:
            raise SystemExit(f"--init {spec!r}: expected NAME=NOMINAL[:SPREAD]") from None
    return conf


def build_parser():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--fmu", help="the .fmu file")
    p.add_argument("--fmu-config", help="TOML file with an [fmu] table (see the module docs)")
    p.add_argument("--inputs", help="comma-separated input variable names = the action (default: all inputs)")
    p.add_argument("--outputs", help="comma-separated variable names = the observation (default: all outputs)")
    p.add_argument("--step-size", type=float, help="communication step size (s); default DefaultExperiment stepSize")
    p.add_argument("--reset-mode", choices=["reset", "reinstantiate"], help="how a reset request resets the FMU")
    p.add_argument("--reward", help="output variable reported as the step reward")
    p.add_argument("--action-lo", help="comma-separated lower action bounds (default: inputs' min)")
    p.add_argument("--action-hi", help="comma-separated upper action bounds (default: inputs' max)")
    p.add_argument("--init", action="append", metavar="NAME=NOMINAL[:SPREAD]",
                   help="start value set at reset, with uniform seeded noise of half-width SPREAD (repeatable)")
    p.add_argument("--state", choices=["handle", "serialized"],
                   help="the protocol state: an FMU state held in this process (default) or serialized")
    p.add_argument("--state-capacity", type=int, metavar="BYTES",
                   help="state = serialized: room for the serialized state (default max(4096, 4x the first))")
    p.add_argument("--state-history", type=int, metavar="N",
                   help="state = handle: FMU states kept for rollouts (default 256)")
    hbproto.add_link_args(p)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    cfg = hbproto.link_config_from_args(args)
    conf = build_conf(args)
    sim = FmuSim(conf)
    name = hbproto.check_name(args.name or conf.get("name") or sim.kind_name)
    session = hbproto.open_session(cfg)
    server = hbproto.Server(sim, session, cfg, name, args.instance)
    hbproto.serve_forever(server, {"source": str(sim.path), "fmi_version": sim.md.fmiVersion, "dt": sim.h})
    return 0


if __name__ == "__main__":
    sys.exit(main())
