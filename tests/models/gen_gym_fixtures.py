"""Reference trajectories of the built-in models from Gymnasium's own classic
control environments (an independent implementation of the same physics).

Writes tests/models/gym_fixtures.json, read by rust/mppi/tests/mppi/gym_reference.rs.
Run with a Python that has gymnasium==1.4.0 and numpy:

    python tests/models/gen_gym_fixtures.py
"""

import json
import warnings
import pathlib

import gymnasium as gym
import numpy as np

warnings.filterwarnings("ignore")  # CartPole warns about stepping past termination; the physics are still defined
OUT = pathlib.Path(__file__).with_name("gym_fixtures.json")
rng = np.random.default_rng(20261213)


def pendulum():
    env = gym.make("Pendulum-v1").unwrapped
    env.reset(seed=0)
    cases = []
    for _ in range(5):
        s0 = np.array([rng.uniform(-np.pi, np.pi), rng.uniform(-1, 1)])
        env.state = s0.copy()
        actions = rng.uniform(-2.5, 2.5, size=60)  # beyond the bounds on purpose: clamping
        states = []
        for a in actions:
            env.step(np.array([a], dtype=np.float64))
            states.append([float(x) for x in env.state])
        cases.append({"x0": s0.tolist(), "actions": [[float(a)] for a in actions], "states": states})
    return cases


def cartpole():
    env = gym.make("CartPole-v1").unwrapped
    env.reset(seed=0)
    cases = []
    for _ in range(5):
        s0 = rng.uniform(-0.05, 0.05, size=4)
        env.state = s0.copy()
        discrete = rng.integers(0, 2, size=40)
        states = []
        for a in discrete:
            env.step(int(a))
            states.append([float(x) for x in env.state])
        # Gymnasium's action 1 pushes with +force_mag, 0 with -force_mag.
        forces = [[10.0 if a == 1 else -10.0] for a in discrete]
        cases.append({"x0": s0.tolist(), "actions": forces, "states": states})
    return cases


def acrobot():
    env = gym.make("Acrobot-v1").unwrapped
    env.reset(seed=0)
    cases = []
    for _ in range(5):
        s0 = rng.uniform(-0.1, 0.1, size=4)
        env.state = s0.copy()
        discrete = rng.integers(0, 3, size=40)
        states = []
        for a in discrete:
            env.step(int(a))
            states.append([float(x) for x in env.state])
        torques = [[float(env.AVAIL_TORQUE[a])] for a in discrete]
        cases.append({"x0": s0.tolist(), "actions": torques, "states": states})
    return cases


fixtures = {
    "generator": "tests/models/gen_gym_fixtures.py",
    "gymnasium": gym.__version__,
    "pendulum": pendulum(),
    "cartpole": cartpole(),
    "acrobot": acrobot(),
}
OUT.write_text(json.dumps(fixtures))
print(f"wrote {OUT}")
