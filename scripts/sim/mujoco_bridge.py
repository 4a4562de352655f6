#!/usr/bin/env python3
"""MuJoCo simulator bridge: serves an MJCF file or a Gymnasium MuJoCo env over
the hetbo protocol (docs/protocol.md) as a lockstep plant and a rollout model.

Start (from the repository root, venv made by scripts/setup_venv.sh):

    .venv/bin/python scripts/sim/mujoco_bridge.py --mjcf models/pendulum.xml --listen tcp/127.0.0.1:7450
    .venv/bin/python scripts/sim/mujoco_bridge.py --gym HalfCheetah-v5 --threads 2 --listen tcp/127.0.0.1:7451

It prints one JSON line ``{"ready": true, "name": ..., "instance": ..., "keys": ...}``
on stdout once the queryables and the liveliness token are declared.

State. The full state in reset/step replies and rollout requests is the
``mjSTATE_FULLPHYSICS`` vector of ``mj_getState`` (time, qpos, qvel, act,
history, plugin state, plastic state), so a rollout restarts the physics
exactly, not from qpos/qvel alone (Gymnasium's ``set_state`` writes only those).

Observation layout. A list of terms, each computed vectorised from the
(…, nstate) state arrays and (…, nsensordata) sensor arrays — the same code
for a plant step and for an M×T rollout batch:

    qpos[a:b]  qvel[a:b]  act[a:b]       slices of the FULLPHYSICS components
    cos(qpos[a:b])  sin(qpos[a:b])       elementwise of a slice
    sensor.NAME[a:b]                     a sensor's values (sensordata)

Per model (the default layout of an MJCF file is its ``<custom><text
name="hetbo_obs">``, else ``qpos qvel``):

    models/pendulum.xml   qpos qvel                     = [θ, θ̇]           (rust Pendulum)
    models/cartpole.xml   qpos[0] qvel[0] qpos[1] qvel[1] = [x, ẋ, θ, θ̇]   (rust CartPole)
    models/acrobot.xml    qpos qvel                     = [θ₁, θ₂, θ̇₁, θ̇₂] (rust Acrobot, angles unwrapped)
    HalfCheetah-v5        qpos[1:] qvel                 = Gymnasium v5, 17 values
    Reacher-v5            cos(qpos[0:2]) sin(qpos[0:2]) qpos[2:] qvel[0:2] sensor.hetbo_fingertip_rel[0:2]
                          = Gymnasium v5's 10 values; the bridge adds a framepos sensor
                          (fingertip in the target's frame) to the rollout model, which
                          does not change the physics. The last two values are the
                          kinematics *of the reported state*; Gymnasium's own _get_obs
                          reads data.xpos after an RK4 step, which holds the last RK
                          stage's kinematics, so it differs by up to ~|v|·dt (≈1e-3).

Sensor terms are always evaluated at the state they belong to: for a plant
step by mj_forward on that state, in a rollout by reading the sensors that the
next physics step computes first (one extra zero-control step at the end).
Position- and velocity-stage sensors are exact; acceleration-stage sensors
would see the next control, so do not put them into an obs layout.

Reward. For Gymnasium envs the plant steps through ``env.step`` and step
replies carry Gymnasium's reward (``describe.reward = true``), handy to
compare with published returns; a task still computes its own reward from
obs, and rollouts never carry rewards. For MJCF files ``reward`` is null.

Reset. ``seed = null`` gives the nominal state (MJCF: keyframe ``home`` if the
file has one, else qpos0; Gymnasium: ``init_qpos``/``init_qvel``). A seed adds
uniform noise ``U(-s, s)`` of the spreads (MJCF ``<numeric name=
"hetbo_reset_spread">``: nq qpos spreads then nv qvel spreads, or
``--reset-noise S`` for all), drawn from ``numpy.random.default_rng(seed)``;
Gymnasium envs use ``env.reset(seed=seed)``, i.e. their own noise.

Actions are clamped to the actuators' ctrlrange (the bounds in describe);
every actuator must have one. The runtime owns the episode length, so nothing
truncates here; MJCF models never terminate, Gymnasium envs report their own
``terminated`` (e.g. Hopper-v5 falling over), which ends the runtime's episode.

Native step. With the module hetbo_pystep installed in the venv
(scripts/build_pystep.sh; rust/pystep), well-formed step requests of an MJCF
model whose obs are state slices are answered in native code on this
bridge's own MjData, with the same replies; everything else, Gymnasium envs
and ``--python-step`` go through Python. A MuJoCo error inside a native step
(``mju_error``, e.g. an exhausted arena) ends the bridge with MuJoCo's message
instead of raising, and the runtime reports the lost bridge.

Divergence. MuJoCo answers NaN, Inf or huge qpos/qvel/qacc/ctrl by resetting
the simulation and counting a warning. The bridge does not pass that off as a
step: the step gets an ``internal`` error reply, and so does every step until
the next reset; a rollout in which any sample diverged gets one too (its
predictions would be of a reset pendulum, not of the controls).
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import re
import struct
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# hbproto is the package beside this script: Python puts a script's own
# directory first on the module path.
import hbproto
from hbproto import ProtocolError

import mujoco
from mujoco import rollout as mj_rollout

FULL = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)  # an int: the enum costs a conversion per call
_TIME = struct.Struct("<d")  # a FULLPHYSICS state starts with the time
#: The warnings with which MuJoCo reports it reset a diverged simulation.
_UNSTABLE = tuple((int(getattr(mujoco.mjtWarning, f"mjWARN_BAD{k.upper()}")), k)
                  for k in ("qpos", "qvel", "qacc", "ctrl"))
_WQPOS, _WQVEL, _WQACC, _WCTRL = (i for i, _ in _UNSTABLE)


def _unstable_in(counters) -> str:
    """Which of qpos/qvel/qacc/ctrl the warning counters (one array per
    MjData) say diverged, as "qvel" or "qpos/qvel"; "" for none."""
    return "/".join(k for i, k in _UNSTABLE if any(c[i] for c in counters))

#: Observation layouts of the Gymnasium envs, matching their v5 ``_get_obs``.
GYM_LAYOUTS = {
    "HalfCheetah": "qpos[1:] qvel",
    "Reacher": "cos(qpos[0:2]) sin(qpos[0:2]) qpos[2:] qvel[0:2] sensor.hetbo_fingertip_rel[0:2]",
}

_TERM = re.compile(
    r"^(?:(?P<fn>cos|sin)\()?(?P<src>qpos|qvel|act|sensor\.[A-Za-z0-9_]+)"
    r"(?:\[(?P<a>-?\d*)(?P<colon>:)?(?P<b>-?\d*)\])?(?P<close>\))?$")


def state_layout(model) -> dict[str, tuple[int, int]]:
    """Offsets of the components inside the FULLPHYSICS vector (bit order)."""
    out = {}
    off = 0
    for bit in mujoco.mjtState.__members__.values():
        b = int(bit)
        if b & (b - 1) or not (b & int(FULL)):
            continue  # composite masks, or not part of FULLPHYSICS
        n = mujoco.mj_stateSize(model, b)
        out[bit.name.removeprefix("mjSTATE_").lower()] = (off, off + n)
        off += n
    assert off == mujoco.mj_stateSize(model, FULL)
    return out


def _joint_names(model, kind: str) -> list[str]:
    """One name per qpos (kind='qpos') or dof (kind='qvel') element."""
    n = model.nq if kind == "qpos" else model.nv
    names = [f"{kind}[{i}]" for i in range(n)]
    for j in range(model.njnt):
        jn = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}"
        jt = model.jnt_type[j]
        size = {0: (7, 6), 1: (4, 3), 2: (1, 1), 3: (1, 1)}[int(jt)][0 if kind == "qpos" else 1]
        adr = model.jnt_qposadr[j] if kind == "qpos" else model.jnt_dofadr[j]
        # Velocities are named <joint>_dot, as the built-in models name them.
        base = jn if kind == "qpos" else f"{jn}_dot"
        for k in range(size):
            names[adr + k] = base if size == 1 else f"{base}[{k}]"
    return names


@dataclass
class Term:
    fn: str | None
    src: str
    sl: slice
    lo: int
    hi: int
    names: list[str]


class ObsLayout:
    """A parsed observation layout; ``__call__`` maps state/sensor arrays to obs."""

    def __init__(self, text: str, model):
        self.text = text
        lay = state_layout(model)
        self.terms: list[Term] = []
        qpos_names = _joint_names(model, "qpos")
        qvel_names = _joint_names(model, "qvel")
        act_names = [f"act[{i}]" for i in range(model.na)]
        self.uses_sensors = False
        tokens = [t for t in re.split(r"[\s,]+", text.strip()) if t]
        if not tokens:
            raise SystemExit("obs layout is empty")
        for tok in tokens:
            m = _TERM.match(tok)
            if not m or bool(m["fn"]) != bool(m["close"]):
                raise SystemExit(f"obs layout term {tok!r}: expected qpos/qvel/act/sensor.NAME, optional "
                                 f"[a:b] slice, optional cos(...)/sin(...)")
            src = m["src"]
            if src.startswith("sensor."):
                sname = src.split(".", 1)[1]
                sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, sname)
                if sid < 0:
                    raise SystemExit(f"obs layout term {tok!r}: the model has no sensor {sname!r}")
                base = (int(model.sensor_adr[sid]), int(model.sensor_adr[sid] + model.sensor_dim[sid]))
                base_names = [f"{sname}[{i}]" for i in range(base[1] - base[0])]
                self.uses_sensors = True
            else:
                base = lay[src]
                base_names = {"qpos": qpos_names, "qvel": qvel_names, "act": act_names}[src]
            n = base[1] - base[0]
            if m["a"] is None:
                sl = slice(0, n)
            elif m["colon"]:
                sl = slice(int(m["a"]) if m["a"] else None, int(m["b"]) if m["b"] else None)
            else:
                if not m["a"]:
                    raise SystemExit(f"obs layout term {tok!r}: empty index")
                i = int(m["a"])
                if not -n <= i < n:
                    raise SystemExit(f"obs layout term {tok!r}: index {i} out of range for {n} values")
                sl = slice(i % n, i % n + 1)
            idx = list(range(n))[sl]
            if not idx:
                raise SystemExit(f"obs layout term {tok!r}: selects nothing from {n} values")
            if idx != list(range(idx[0], idx[-1] + 1)):
                raise SystemExit(f"obs layout term {tok!r}: steps are not supported")
            names = [base_names[i] if not m["fn"] else f"{m['fn']}({base_names[i]})" for i in idx]
            self.terms.append(Term(m["fn"], "sensor" if src.startswith("sensor.") else "state", sl,
                                   base[0] + idx[0], base[0] + idx[-1] + 1, names))
        self.names = [n for t in self.terms for n in t.names]
        self.dim = len(self.names)
        # Most layouts pick state entries without a function: one slice or
        # one gather instead of a concatenation per step.
        plain = all(t.fn is None and t.src == "state" for t in self.terms)
        self._slice = slice(self.terms[0].lo, self.terms[0].hi) if plain and len(self.terms) == 1 else None
        self._gather = (np.concatenate([np.arange(t.lo, t.hi) for t in self.terms])
                        if plain and self._slice is None else None)
        # Plain layouts as [lo, hi) ranges of the state vector.
        self.state_ranges = [(t.lo, t.hi) for t in self.terms] if plain else None

    def __call__(self, state: np.ndarray, sensordata: np.ndarray | None) -> np.ndarray:
        """obs[..., :] from state[..., nstate] (and sensordata[..., nsensordata])."""
        if self._slice is not None:
            return state[..., self._slice]
        if self._gather is not None:
            return state[..., self._gather]
        parts = []
        for t in self.terms:
            src = state if t.src == "state" else sensordata
            x = src[..., t.lo:t.hi]
            if t.fn == "cos":
                x = np.cos(x)
            elif t.fn == "sin":
                x = np.sin(x)
            parts.append(x)
        return np.concatenate(parts, axis=-1)


def _custom_text(model, name: str) -> str | None:
    i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXT, name)
    if i < 0:
        return None
    adr, size = model.text_adr[i], model.text_size[i]
    return bytes(model.text_data[adr:adr + size]).split(b"\0", 1)[0].decode()


def _custom_numeric(model, name: str) -> np.ndarray | None:
    i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, name)
    if i < 0:
        return None
    adr, size = model.numeric_adr[i], model.numeric_size[i]
    return np.array(model.numeric_data[adr:adr + size], dtype=float)


def gym_name(env_id: str) -> str:
    """``HalfCheetah-v5`` → ``half_cheetah``."""
    base = env_id.split("-v", 1)[0]
    return re.sub(r"(?<!^)(?=[A-Z])", "_", base).lower()


class MujocoSim(hbproto.Simulator):
    """One MuJoCo plant plus a rollout model with a persistent thread pool."""

    def __init__(self, args: argparse.Namespace):
        self.env = None
        if args.gym:
            self._init_gym(args)
        else:
            self._init_mjcf(args)
        m = self.model
        self.nstate = mujoco.mj_stateSize(m, FULL)
        self.layout = ObsLayout(self.obs_text, self.rmodel)
        limited = m.actuator_ctrllimited.astype(bool)
        rng = m.actuator_ctrlrange
        has_range = rng[:, 0] < rng[:, 1]
        if m.nu == 0:
            raise SystemExit(f"{self.source}: the model has no actuators, nothing to control")
        missing = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, i) or f"actuator{i}"
                   for i in range(m.nu) if not (limited[i] and has_range[i])]
        if missing:
            raise SystemExit(f"{self.source}: actuator(s) {missing} have no ctrlrange; the protocol needs "
                             f"finite action bounds (add ctrlrange=\"lo hi\" to each actuator)")
        self.lo = rng[:, 0].copy()
        self.hi = rng[:, 1].copy()
        # step_packed writes ctrl through a memoryview of MjData's array (a
        # view, valid while data lives) and clamps with Python floats.
        self._ctrl = memoryview(self.data.ctrl)
        self._lo, self._hi = self.lo.tolist(), self.hi.tolist()
        self._state = np.empty(self.nstate)
        sr = self.layout.state_ranges
        self._obs_bytes = None if sr is None else [(8 * a, 8 * b) for a, b in sr]  # of the packed state
        # MuJoCo's warning counters (a live view; mjtWarning order), for _check_stable.
        self._warnings = memoryview(self.data.warning.number)
        self._diverged: str | None = None
        self.python_step = args.python_step
        self.dt = float(m.opt.timestep * self.frame_skip)
        # Rollout: persistent pool and one MjData per thread, made once.
        self.nthread = int(args.threads)
        self.roller = mj_rollout.Rollout(nthread=self.nthread)
        self.rdatas = [mujoco.MjData(self.rmodel) for _ in range(max(1, self.nthread))]
        self._buf: dict[tuple[int, int], tuple[np.ndarray, np.ndarray | None]] = {}
        self.obs_data = mujoco.MjData(self.rmodel)
        lay = state_layout(m)
        self.state_names = (["time"] + [f"qpos:{n}" for n in _joint_names(m, "qpos")]
                            + [f"qvel:{n}" for n in _joint_names(m, "qvel")])
        self.state_names += [f"{k}[{i}]" for k, (a, b) in lay.items()
                             if k not in ("time", "qpos", "qvel") for i in range(b - a)]
        assert len(self.state_names) == self.nstate
        self.action_names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, i) or f"ctrl[{i}]"
                             for i in range(m.nu)]

    # ------------------------------------------------------------------ setup

    def _init_mjcf(self, args):
        path = Path(args.mjcf)
        if not path.is_file():
            raise SystemExit(f"--mjcf {path}: no such file")
        try:
            self.model = mujoco.MjModel.from_xml_path(str(path))
        except ValueError as e:
            raise SystemExit(f"--mjcf {path}: MuJoCo cannot load it: {e}") from None
        self.rmodel = self.model
        self.data = mujoco.MjData(self.model)
        self.source = str(path)
        self.kind_name = path.stem
        fs = _custom_numeric(self.model, "hetbo_frame_skip")
        self.frame_skip = int(args.frame_skip if args.frame_skip is not None else (fs[0] if fs is not None else 1))
        if self.frame_skip < 1:
            raise SystemExit(f"frame skip must be >= 1, got {self.frame_skip}")
        self.obs_text = args.obs or _custom_text(self.model, "hetbo_obs") or "qpos qvel"
        m = self.model
        if args.reset_noise is not None:
            self.spread = np.full(m.nq + m.nv, float(args.reset_noise))
        else:
            sp = _custom_numeric(m, "hetbo_reset_spread")
            if sp is not None and sp.size != m.nq + m.nv:
                raise SystemExit(f"{path}: hetbo_reset_spread has {sp.size} values, expected nq + nv = {m.nq + m.nv}")
            self.spread = sp if sp is not None else np.zeros(m.nq + m.nv)
        self.home = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home")
        self.reward = False

    def _init_gym(self, args):
        import gymnasium as gym

        kwargs = json.loads(args.gym_kwargs) if args.gym_kwargs else {}
        if not isinstance(kwargs, dict):
            raise SystemExit("--gym-kwargs must be a JSON object")
        if args.frame_skip is not None:
            kwargs["frame_skip"] = int(args.frame_skip)
        if args.reset_noise is not None:
            kwargs["reset_noise_scale"] = float(args.reset_noise)
        try:
            self.env = gym.make(args.gym, **kwargs).unwrapped
        except Exception as e:
            raise SystemExit(f"--gym {args.gym}: cannot make the environment: {type(e).__name__}: {e}") from None
        if not hasattr(self.env, "model") or not hasattr(self.env, "data"):
            raise SystemExit(f"--gym {args.gym}: not a MuJoCo environment")
        self.model = self.env.model
        self.data = self.env.data
        self.frame_skip = int(self.env.frame_skip)
        self.source = args.gym
        self.kind_name = gym_name(args.gym)
        base = args.gym.split("-v", 1)[0]
        if args.obs:
            self.obs_text = args.obs
        elif base in GYM_LAYOUTS:
            self.obs_text = GYM_LAYOUTS[base]
        else:
            raise SystemExit(f"--gym {args.gym}: no built-in observation layout; pass --obs "
                             f"(known: {', '.join(GYM_LAYOUTS)})")
        # The rollout model is the same XML compiled again, plus the sensors the
        # obs layout needs; sensors do not change the dynamics.
        spec = mujoco.MjSpec.from_file(self.env.fullpath)
        if base == "Reacher":
            s = spec.add_sensor()
            s.name = "hetbo_fingertip_rel"
            s.type = mujoco.mjtSensor.mjSENS_FRAMEPOS
            s.objtype = mujoco.mjtObj.mjOBJ_XBODY
            s.objname = "fingertip"
            s.reftype = mujoco.mjtObj.mjOBJ_XBODY
            s.refname = "target"
        with warnings.catch_warnings():
            # Gymnasium's XML uses attributes MuJoCo now deprecates; gym.make
            # already warned about them once.
            warnings.simplefilter("ignore", UserWarning)
            self.rmodel = spec.compile()
        self.rmodel.opt.timestep = self.model.opt.timestep
        self.reward = True

    # --------------------------------------------------------------- protocol

    def options(self, op, options):
        """``env``: the Gymnasium env id the experiment expects this bridge
        to serve (half_cheetah.lua's ``env = "HalfCheetah-v5"``)."""
        unknown = sorted(set(options) - {"env"})
        if unknown:
            raise hbproto.ProtocolError("bad_request", f"{op}: the MuJoCo bridge takes the option env only, "
                                        f"got {', '.join(unknown)}")
        if "env" in options:
            want = options["env"]
            if self.env is None:
                raise hbproto.ProtocolError("bad_request", f"{op}: options.env = {want!r}, but this bridge serves "
                                            f"the MJCF model {self.source}; start it with --gym {want}")
            if want != self.source:
                raise hbproto.ProtocolError("bad_request", f"{op}: options.env = {want!r}, but this bridge serves "
                                            f"{self.source}; start one with --gym {want}")

    def describe(self):
        return {
            "kind": "mujoco", "state_dim": self.nstate, "obs_dim": self.layout.dim,
            "action_dim": int(self.model.nu), "dt": self.dt,
            "action_lo": self.lo.tolist(), "action_hi": self.hi.tolist(),
            "state_names": self.state_names, "obs_names": self.layout.names,
            "action_names": self.action_names, "rollout": True, "reward": self.reward,
            # MuJoCo steps bit for bit alike from the same state and controls,
            # and reset(seed) draws the initial state from the seed alone
            # (Gymnasium's np_random): an episode is a function of its seed
            # and actions, on any instance.
            "deterministic": True,
        }

    def full_state(self) -> np.ndarray:
        out = np.empty(self.nstate)
        mujoco.mj_getState(self.model, self.data, out, FULL)
        return out

    def plant_obs(self, state: np.ndarray) -> np.ndarray:
        """The obs of ``state``; sensors are evaluated at that state (mj_forward)."""
        if not self.layout.uses_sensors:
            return self.layout(state, None)
        mujoco.mj_setState(self.rmodel, self.obs_data, state, FULL)
        mujoco.mj_forward(self.rmodel, self.obs_data)
        return self.layout(state, self.obs_data.sensordata)

    def reset(self, seed):
        m, d = self.model, self.data
        if self.env is not None:
            if seed is None:
                mujoco.mj_resetData(m, d)
                self.env.set_state(self.env.init_qpos, self.env.init_qvel)
            else:
                self.env.reset(seed=seed)
        else:
            if self.home >= 0:
                mujoco.mj_resetDataKeyframe(m, d, self.home)
            else:
                mujoco.mj_resetData(m, d)
            if seed is not None:
                rng = np.random.default_rng(seed)
                noise = rng.uniform(-1.0, 1.0, m.nq + m.nv) * self.spread
                d.qpos[:] += noise[:m.nq]
                d.qvel[:] += noise[m.nq:]
            mujoco.mj_forward(m, d)
        self._clear_warnings()
        state = self.full_state()
        return self.plant_obs(state), state, d.time

    def _check_stable(self) -> None:
        """MuJoCo answers a diverged simulation (NaN, Inf or huge qpos, qvel,
        qacc or ctrl) by resetting its state and counting a warning; a plant
        that silently jumps back to its initial state would mislead the
        controller, so that is an error until the next reset."""
        w = self._warnings
        if self._diverged or w[_WQPOS] or w[_WQVEL] or w[_WQACC] or w[_WCTRL]:
            if not self._diverged:
                self._diverged = f"the simulation diverged (NaN, Inf or huge {_unstable_in([w])})"
            raise hbproto.ProtocolError("internal", f"step: {self._diverged}; MuJoCo reset its state, "
                                        "send a reset request")

    def _clear_warnings(self) -> None:
        for i, _ in _UNSTABLE:
            self._warnings[i] = 0
        self._diverged = None

    def step(self, action):
        a = np.minimum(np.maximum(action, self.lo), self.hi)  # the ufuncs; np.clip's wrapper costs more
        reward, term = None, False
        if self._diverged:
            self._check_stable()
        if self.env is not None:
            # The unwrapped env: no time limit, so no truncation; `terminated`
            # is the env's own end of an episode (a hopper that fell).
            _, reward, term, _, _ = self.env.step(a)
        else:
            self.data.ctrl[:] = a
            mujoco.mj_step(self.model, self.data, nstep=self.frame_skip)
        self._check_stable()
        state = self.full_state()
        return self.plant_obs(state), state, self.data.time, reward, bool(term), False

    def step_packed(self, action):
        # step for the lockstep hot path: Python floats in, bytes out, and
        # MuJoCo's two calls the only C calls beyond the packing.
        if self.env is not None or self._obs_bytes is None:
            return super().step_packed(action)
        if self._diverged:
            self._check_stable()
        ctrl, lo, hi = self._ctrl, self._lo, self._hi
        for i, v in enumerate(action):
            ctrl[i] = lo[i] if v < lo[i] else hi[i] if v > hi[i] else v
        mujoco.mj_step(self.model, self.data, self.frame_skip)
        self._check_stable()
        mujoco.mj_getState(self.model, self.data, self._state, FULL)
        sb = self._state.tobytes()
        ranges = self._obs_bytes
        obs = sb[ranges[0][0]:ranges[0][1]] if len(ranges) == 1 else b"".join([sb[a:b] for a, b in ranges])
        return _TIME.unpack_from(sb)[0], None, False, False, obs + sb

    def _diverged_reply(self) -> bytes:
        """The error reply of a step after which MuJoCo reset the simulation."""
        try:
            self._check_stable()
        except hbproto.ProtocolError as e:
            return hbproto.encode_error(e.code, e.message)
        return hbproto.encode_error("internal", "step: MuJoCo reported a diverged simulation")

    def native_step(self, server, timing):
        # The step in native code (rust/pystep) where the layout allows it:
        # MJCF, an obs of state slices; Gymnasium envs step through env.step.
        why = ("a Gymnasium env steps through env.step" if self.env is not None else
               "the obs layout is not slices of the state" if self._obs_bytes is None else
               "--python-step" if self.python_step else None)
        if why:
            server.log(f"step served in Python: {why}")
            return None
        try:
            import hetbo_pystep
        except ImportError:
            server.log("step served in Python: the hetbo_pystep module is not built (scripts/build_pystep.sh)")
            return None
        lib = ctypes.CDLL(_libmujoco_path())
        fn = lambda f: ctypes.cast(getattr(lib, f), ctypes.c_void_p).value  # noqa: E731
        warn = self.data.warning.number
        layout = {
            "step": fn("mj_step"), "get_state": fn("mj_getState"), "model": self.model._address,
            "data": self.data._address, "ctrl": self.data.ctrl.ctypes.data, "warnings": warn.ctypes.data,
            "warning_stride": warn.strides[0], "unstable": [i for i, _ in _UNSTABLE], "lo": self._lo,
            "hi": self._hi, "spec": FULL, "nstate": self.nstate, "frame_skip": self.frame_skip,
            "obs": self.layout.state_ranges,
        }
        try:
            return hetbo_pystep.MujocoStep(layout, server, self, timing)
        except ValueError as e:  # e.g. more actuators than the native step takes
            server.log(f"step served in Python: {e}")
            return None

    def rollout(self, state, controls):
        M, T, _ = controls.shape
        if M == 0 or T == 0:
            return np.zeros((M, T, self.layout.dim))
        k = self.frame_skip
        ctrl = np.clip(controls, self.lo, self.hi)
        if k > 1:
            ctrl = np.repeat(ctrl, k, axis=1)
        # Sensors are computed at the start of a physics step, so the sensor
        # values of the state after step j are recorded with step j+1: one
        # extra step (zero control) yields them for the last state too.
        extra = 1 if self.layout.uses_sensors else 0
        if extra:
            ctrl = np.concatenate([ctrl, np.zeros((M, 1, ctrl.shape[2]))], axis=1)
        nstep = T * k + extra
        key = (M, T)
        if key not in self._buf:
            if len(self._buf) > 4:
                self._buf.clear()
            sens = np.empty((M, nstep, self.rmodel.nsensordata)) if extra else None
            self._buf[key] = (np.empty((M, nstep, self.nstate)), sens)
        st, sens = self._buf[key]
        init = np.ascontiguousarray(np.broadcast_to(state, (M, self.nstate)))
        for d in self.rdatas:
            d.warning.number[:] = 0
        self.roller.rollout(self.rmodel, self.rdatas, init, np.ascontiguousarray(ctrl),
                            nstep=nstep, state=st, sensordata=sens)
        bad = _unstable_in([d.warning.number for d in self.rdatas])
        if bad:
            # MuJoCo reset the diverged samples mid-rollout: their states are not predictions.
            raise hbproto.ProtocolError("internal", f"rollout: a sample diverged (NaN, Inf or huge {bad}) "
                                        "and MuJoCo reset it mid-rollout, so its predictions are wrong; check the "
                                        "start state, the control noise and the model's timestep")
        states = st[:, k - 1:T * k:k]
        return self.layout(states, None if sens is None else sens[:, k::k])

    def close(self):
        self.roller.close()


def _libmujoco_path() -> str:
    """The libmujoco the bindings load (the wheel ships one next to them)."""
    libs = sorted(Path(mujoco.__file__).parent.glob("libmujoco.so*"))
    if not libs:
        raise RuntimeError(f"no libmujoco.so* next to {mujoco.__file__}")
    return str(libs[-1])


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--mjcf", help="MJCF file to serve, e.g. models/pendulum.xml")
    src.add_argument("--gym", help="Gymnasium MuJoCo env id, e.g. HalfCheetah-v5, Reacher-v5")
    p.add_argument("--frame-skip", type=int, help="physics steps per control step (default: model's/env's)")
    p.add_argument("--obs", help="observation layout (see the module docs); default per model")
    p.add_argument("--reset-noise", type=float, help="uniform reset noise half-width for all qpos/qvel "
                   "(MJCF) or the env's reset_noise_scale (Gymnasium)")
    p.add_argument("--gym-kwargs", help="JSON object of extra gymnasium.make keyword arguments")
    p.add_argument("--python-step", action="store_true",
                   help="serve steps in Python even when the native step module (rust/pystep) is built")
    p.add_argument("--threads", type=int, default=os.cpu_count() or 1,
                   help="rollout thread-pool size (0: roll out on the serving thread)")
    hbproto.add_link_args(p)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.threads < 0:
        raise SystemExit("--threads must be >= 0")
    cfg = hbproto.link_config_from_args(args)
    sim = MujocoSim(args)
    name = hbproto.check_name(args.name or sim.kind_name)
    session = hbproto.open_session(cfg)
    server = hbproto.Server(sim, session, cfg, name, args.instance)
    hbproto.serve_forever(server, {"source": sim.source, "frame_skip": sim.frame_skip, "dt": sim.dt})
    return 0


if __name__ == "__main__":
    sys.exit(main())
