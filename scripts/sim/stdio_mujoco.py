#!/usr/bin/env python3
"""An MJCF model as a hetbo plant over standard input and output.

    plant = plant("stdio", { command = ".venv/bin/python scripts/sim/stdio_mujoco.py models/pendulum.xml" })

hetbo starts this process for each worker and writes one JSON request per
line; each answer is one JSON line (docs/protocol.md, "Plants over standard
input and output"):

    {"op":"describe"}            -> {"obs_dim", "action_dim", "state_dim", "state_names", "deterministic"}
    {"op":"reset","seed":N}      -> {"state": [qpos..., qvel...]}
    {"op":"step","action":[...]} -> {"state": [...]}

The state is qpos followed by qvel, as the built-in models order theirs for
models/pendulum.xml ([θ, θ̇]) and models/acrobot.xml. Reset: the keyframe
``home`` if the file has one, else qpos0, plus U(−s, s) of the file's
``<numeric name="hetbo_reset_spread">`` (nq qpos spreads, then nv qvel
spreads) drawn from numpy's default_rng(seed); ``--nominal`` leaves the
noise out, like ``builtin(…, { init = "nominal" })``. Each step clamps the
action to the actuators' ctrlrange and takes ``--frame-skip`` physics steps.
A bad request is answered with {"error": "..."}; nothing but replies goes to
stdout (MuJoCo's own messages go to stderr).
"""

from __future__ import annotations

import argparse
import json
import sys

import mujoco
import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("mjcf", help="the MJCF file")
    ap.add_argument("--frame-skip", type=int, default=1, help="physics steps per control step (1)")
    ap.add_argument("--nominal", action="store_true", help="reset to the nominal state, without the seeded spread")
    a = ap.parse_args(argv)
    model = mujoco.MjModel.from_xml_path(a.mjcf)
    data = mujoco.MjData(model)
    nq, nv, nu = model.nq, model.nv, model.nu
    if nu == 0 or not all(model.actuator_ctrllimited):
        print(f"{a.mjcf}: every actuator needs a ctrlrange", file=sys.stderr)
        return 2
    lo, hi = model.actuator_ctrlrange[:, 0].copy(), model.actuator_ctrlrange[:, 1].copy()
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    q0 = model.key_qpos[key].copy() if key >= 0 else model.qpos0.copy()
    v0 = model.key_qvel[key].copy() if key >= 0 else np.zeros(nv)
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, "hetbo_reset_spread")
    spread = np.zeros(nq + nv)
    if sid >= 0:
        adr, size = model.numeric_adr[sid], model.numeric_size[sid]
        spread[: min(size, nq + nv)] = model.numeric_data[adr: adr + min(size, nq + nv)]
    names = []
    for j in range(model.njnt):
        n = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}"
        names.append(n)
    state_names = (names + [f"{n}_dot" for n in names]) if len(names) == nq == nv else None

    def state():
        return [float(x) for x in np.concatenate([data.qpos, data.qvel])]

    def answer(req):
        op = req.get("op")
        if op == "describe":
            return {"obs_dim": nq + nv, "action_dim": nu, "state_dim": nq + nv,
                    "state_names": state_names, "deterministic": True}
        if op == "reset":
            mujoco.mj_resetData(model, data)
            data.qpos[:], data.qvel[:] = q0, v0
            seed = req.get("seed")
            if not a.nominal and seed is not None:
                u = np.random.default_rng(int(seed)).uniform(-1.0, 1.0, nq + nv) * spread
                data.qpos[:] += u[:nq]
                data.qvel[:] += u[nq:]
            mujoco.mj_forward(model, data)
            return {"state": state()}
        if op == "step":
            act = req.get("action")
            if not isinstance(act, list) or len(act) != nu:
                return {"error": f"step: `action` must be a list of {nu} numbers, got {act!r}"}
            data.ctrl[:] = np.clip(np.asarray(act, dtype=float), lo, hi)
            for _ in range(a.frame_skip):
                mujoco.mj_step(model, data)
            s = state()
            if not np.all(np.isfinite(s)):
                return {"error": f"step: the physics diverged (state {s})"}
            return {"state": s}
        return {"error": f"unknown op {op!r}: describe, reset or step"}

    for line in sys.stdin:
        if not line.strip():
            continue
        try:
            req = json.loads(line)
            rep = answer(req) if isinstance(req, dict) else {"error": "a request is a JSON object"}
        except (ValueError, TypeError) as e:
            rep = {"error": f"bad request {line.strip()!r}: {e}"}
        sys.stdout.write(json.dumps(rep) + "\n")
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
