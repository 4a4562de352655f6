"""models/*.xml against the built-in Rust models (through their FMUs, which
run hetbo-mppi's own step code): two independent implementations of the same
physics.

Tolerances, and why:
* pendulum — MuJoCo's Euler integrator is semi-implicit Euler, the scheme of
  the built-in model, with the same dt, so trajectories agree to rounding
  (1e-9 over 100 steps) while |θ̇| stays below the built-in clip of 8 rad/s
  (checked: the premise is part of the test).
* acrobot — both take one classical RK4 step of 0.2 s with the torque held,
  so they agree to rounding (1e-9 on wrapped angles) while the speeds stay
  below the built-in clips 4π, 9π.
* cartpole — identical continuous dynamics, different first-order schemes:
  the built-in model (Gymnasium) is explicit Euler, MuJoCo semi-implicit.
  From the same state one step gives the same velocities and positions that
  differ by exactly τ²·(acceleration) — checked to 1e-12. Over 10 steps
  (0.2 s) with random forces the states stay within 0.05.
"""

import math

import mujoco
import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from conftest import ROOT


class Fmu:
    def __init__(self, path, x0):
        md = read_model_description(str(path))
        self.f = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                           modelIdentifier=md.coSimulation.modelIdentifier, instanceName="ref")
        vs = md.modelVariables
        self.inp = [v.valueReference for v in vs if v.causality == "input"]
        self.out = [v.valueReference for v in vs if v.causality == "output"]
        init = [v.valueReference for v in vs if v.causality == "parameter"]
        self.h = float(md.defaultExperiment.stepSize)
        self.f.instantiate()
        self.f.setupExperiment(startTime=0.0)
        self.f.enterInitializationMode()
        self.f.setReal(init, list(map(float, x0)))
        self.f.exitInitializationMode()
        self.t = 0.0

    def step(self, u):
        self.f.setReal(self.inp, [float(u)])
        self.f.doStep(self.t, self.h)
        self.t += self.h
        return np.array(self.f.getReal(self.out))

    def close(self):
        self.f.terminate()
        self.f.freeInstance()


def mujoco_run(xml, qpos, qvel, us, order):
    m = mujoco.MjModel.from_xml_path(str(ROOT / "models" / xml))
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    d.qvel[:] = qvel
    out = []
    for u in us:
        d.ctrl[0] = u
        mujoco.mj_step(m, d)
        out.append(np.concatenate([d.qpos, d.qvel])[order])
    return np.array(out)


def fmu_run(fmus, name, x0, us):
    f = Fmu(fmus / f"{name}.fmu", x0)
    try:
        return np.array([f.step(u) for u in us])
    finally:
        f.close()


def wrap(x):
    return (x + math.pi) % (2 * math.pi) - math.pi


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pendulum_agrees_to_rounding(fmus, seed):
    rng = np.random.default_rng(seed)
    x0 = [math.pi - rng.uniform(0, 1), rng.uniform(-1, 1)]
    us = rng.uniform(-2.5, 2.5, 100)  # beyond the bounds too: both clamp to ±2
    ref = fmu_run(fmus, "pendulum", x0, us)
    assert np.abs(ref[:, 1]).max() < 8.0, "premise: the speed clip is never reached"
    got = mujoco_run("pendulum.xml", [x0[0]], [x0[1]], us, [0, 1])
    np.testing.assert_allclose(got, ref, atol=1e-9, rtol=0)


@pytest.mark.parametrize("seed", [0, 1])
def test_acrobot_agrees_to_rounding(fmus, seed):
    rng = np.random.default_rng(seed)
    x0 = rng.uniform(-0.1, 0.1, 4)
    us = rng.uniform(-1, 1, 60)
    ref = fmu_run(fmus, "acrobot", x0, us)
    assert np.abs(ref[:, 2]).max() < 4 * math.pi and np.abs(ref[:, 3]).max() < 9 * math.pi
    got = mujoco_run("acrobot.xml", x0[:2], x0[2:], us, [0, 1, 2, 3])
    np.testing.assert_allclose(wrap(got[:, :2] - ref[:, :2]), 0, atol=1e-9)
    np.testing.assert_allclose(got[:, 2:], ref[:, 2:], atol=1e-9, rtol=0)


def test_cartpole_one_step_differs_by_exactly_the_scheme(fmus):
    rng = np.random.default_rng(3)
    tau = 0.02
    for _ in range(20):
        x0 = rng.uniform([-1, -1, -0.3, -1], [1, 1, 0.3, 1])
        u = rng.uniform(-10, 10)
        ref = fmu_run(fmus, "cartpole", x0, [u])[0]  # [x, ẋ, θ, θ̇], explicit Euler
        got = mujoco_run("cartpole.xml", [x0[0], x0[2]], [x0[1], x0[3]], [u], [0, 2, 1, 3])[0]
        np.testing.assert_allclose(got[[1, 3]], ref[[1, 3]], atol=1e-12)  # same velocities
        acc = (ref[[1, 3]] - x0[[1, 3]]) / tau
        np.testing.assert_allclose(got[[0, 2]] - ref[[0, 2]], tau**2 * acc, atol=1e-12)


def test_cartpole_short_horizon_within_tolerance(fmus):
    rng = np.random.default_rng(4)
    for _ in range(5):
        x0 = rng.uniform(-0.05, 0.05, 4)
        us = rng.uniform(-10, 10, 10)
        ref = fmu_run(fmus, "cartpole", x0, us)
        got = mujoco_run("cartpole.xml", [x0[0], x0[2]], [x0[1], x0[3]], us, [0, 2, 1, 3])
        assert np.abs(got - ref).max() < 0.05
