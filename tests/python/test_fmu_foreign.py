"""The FMU bridge on a foreign FMU: a pendulum built by pythonfmu (not by
hetbo) with --handle-state --serialize-state, whose serialized FMU state
changes size from step to step. Stepped and rolled out through
scripts/sim/fmu_bridge.py over Zenoh, in both state modes."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import hbproto
from conftest import ROOT

SOURCE = ROOT / "tests" / "python" / "fmus" / "py_pendulum.py"
BOUNDS = ("--action-lo=-2", "--action-hi=2")


@pytest.fixture(scope="session")
def py_fmu(tmp_path_factory) -> Path:
    pytest.importorskip("pythonfmu", reason="pythonfmu is in scripts/requirements.txt")
    out = tmp_path_factory.mktemp("pythonfmu")
    # pythonfmu's command line, from this interpreter's environment.
    cli = Path(sys.executable).parent / "pythonfmu"
    subprocess.run([str(cli), "build", "-f", str(SOURCE), "--handle-state", "--serialize-state", "-d", str(out)],
                   check=True, cwd=out, timeout=120, capture_output=True)
    fmu = out / "PyPendulum.fmu"
    assert fmu.is_file()
    return fmu


def hand_pendulum(theta, theta_dot, torques):
    """hetbo's pendulum by hand: θ̈ = 15 sin θ + 3u, semi-implicit Euler, dt 0.05."""
    out = []
    for u in torques:
        theta_dot = theta_dot + (15.0 * np.sin(theta) + 3.0 * u) * 0.05
        theta = theta + theta_dot * 0.05
        out.append([theta, theta_dot])
    return np.array(out)


def test_foreign_fmu_handle_states_step_and_roll_out(py_fmu, bridge):
    b = bridge("fmu_bridge.py", "--fmu", str(py_fmu), *BOUNDS)
    c = b.client
    d = c.describe()
    assert d["rollout"] is True and d["state_dim"] == 3
    assert d["state_names"] == ["t", "fmu_state_owner", "fmu_state_handle"]
    r = c.reset(None)
    np.testing.assert_array_equal(r.arrays["obs"], [np.pi, 0.0])
    rng = np.random.default_rng(4)
    torques = rng.uniform(-2, 2, 40)
    obs, states = [], [r.arrays["state"]]
    for k, u in enumerate(torques):
        f = c.step([u])
        obs.append(f.arrays["obs"])
        states.append(f.arrays["state"])
        if k % 7 == 3:
            # A rollout mid-episode leaves the plant where it was.
            ro = c.rollout(f.arrays["state"], rng.uniform(-2, 2, (3, 5, 1)))
            assert ro.shape == (3, 5, 2) and np.all(np.isfinite(ro))
    np.testing.assert_allclose(np.array(obs), hand_pendulum(np.pi, 0.0, torques), rtol=0, atol=1e-12)
    # A rollout from a past state of this episode is the trajectory from it.
    k = 25
    u = np.stack([torques[k:k + 10], rng.uniform(-2, 2, 10)])[:, :, None]
    ro = c.rollout(states[k], u)
    np.testing.assert_allclose(ro[0], np.array(obs[k:k + 10]), rtol=0, atol=1e-12)
    np.testing.assert_allclose(ro[1], hand_pendulum(*obs[k - 1], u[1, :, 0]), rtol=0, atol=1e-12)
    # A state this bridge did not hand out is refused, naming why; serving goes on.
    forged = states[k].copy()
    forged[1] += 1.0
    with pytest.raises(hbproto.RemoteError) as e:
        c.rollout(forged, u)
    assert e.value.code == "bad_request" and "not handed out by this bridge" in e.value.message
    gone = states[k].copy()
    gone[2] = 10_000.0
    with pytest.raises(hbproto.RemoteError) as e:
        c.rollout(gone, u)
    assert e.value.code == "bad_request" and "not held" in e.value.message
    # A reset frees the episode's states.
    c.reset(None)
    with pytest.raises(hbproto.RemoteError) as e:
        c.rollout(states[k], u)
    assert "not held" in e.value.message
    assert c.step([0.0]).fields["t"] == pytest.approx(0.05)


def test_foreign_fmu_serialized_states_of_changing_size(py_fmu, bridge):
    b = bridge("fmu_bridge.py", "--fmu", str(py_fmu), *BOUNDS, "--state", "serialized")
    c = b.client
    d = c.describe()
    assert d["rollout"] is True and d["state_names"][:2] == ["t", "nbytes"]
    r = c.reset(None)
    sizes, states, obs = {r.arrays["state"][1]}, [r.arrays["state"]], []
    torques = np.random.default_rng(5).uniform(-2, 2, 30)
    for u in torques:
        f = c.step([u])
        st = f.arrays["state"]
        assert len(st) == d["state_dim"]
        sizes.add(st[1])
        states.append(st)
        obs.append(f.arrays["obs"])
    assert len(sizes) > 1, f"pythonfmu's serialized state kept one size: {sizes}"
    np.testing.assert_allclose(np.array(obs), hand_pendulum(np.pi, 0.0, torques), rtol=0, atol=1e-12)
    # Rollouts from states of different serialized sizes.
    for k in (0, 9, 20):
        u = torques[k:k + 8][None, :, None]
        ro = c.rollout(states[k], u)
        np.testing.assert_allclose(ro[0], np.array(obs[k:k + 8]), rtol=0, atol=1e-12)
