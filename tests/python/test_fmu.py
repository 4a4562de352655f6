"""The project's FMUs (rust/fmu) under fmpy, and the FMU bridge."""

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu

import fmu_bridge
import hbproto
from conftest import FMUS


@pytest.mark.parametrize("name", FMUS)
def test_fmpy_validation_passes(fmus, name):
    assert validate_fmu(str(fmus / f"{name}.fmu")) == []


def test_simulate_fmu_runs_the_rust_pendulum(fmus):
    # Reference by hand: θ̈ = 15 sin θ + 3u, semi-implicit Euler, dt 0.05.
    r = simulate_fmu(str(fmus / "pendulum.fmu"), stop_time=0.5, output_interval=0.05,
                     start_values={"theta_init": 3.0, "torque": 1.0})
    th, w = 3.0, 0.0
    for _ in range(10):
        w = w + (15.0 * np.sin(th) + 3.0 * 1.0) * 0.05
        th = th + w * 0.05
    assert r["theta"][-1] == pytest.approx(th, abs=1e-12)
    assert r["theta_dot"][-1] == pytest.approx(w, abs=1e-12)


def make(fmus, name, *extra):
    args = fmu_bridge.build_parser().parse_args(["--fmu", str(fmus / f"{name}.fmu"), *extra])
    return fmu_bridge.FmuSim(fmu_bridge.build_conf(args))


def test_state_encoding_round_trips():
    blob = bytes(range(256)) + b"\x01\x02\x03"
    s = fmu_bridge.encode_state(1.25, blob)
    assert np.all(np.isfinite(s)) and s[0] == 1.25 and s[1] == len(blob)
    assert fmu_bridge.decode_state(s, len(s)) == (1.25, blob)
    bad = s.copy()
    bad[5] = 0.5
    with pytest.raises(hbproto.ProtocolError, match="u32 words"):
        fmu_bridge.decode_state(bad, len(s))
    bad = s.copy()
    bad[1] = 4 * len(s)
    with pytest.raises(hbproto.ProtocolError, match="byte length"):
        fmu_bridge.decode_state(bad, len(s))


@pytest.mark.parametrize("name", ["pendulum", "cartpole", "acrobot"])
def test_fmu_rollout_equals_sequential_stepping(fmus, name):
    sim = make(fmus, name)
    sim.reset(None)
    rng = np.random.default_rng(0)
    for _ in range(5):
        sim.step(rng.uniform(sim.lo, sim.hi))
    start = sim._plant_state()
    u = rng.uniform(sim.lo, sim.hi, size=(4, 15, len(sim.lo)))
    ro = sim.rollout(start, u)
    # Sequential reference on the plant itself, restarting from each saved state.
    ref = []
    for m in range(4):
        seq = []
        _, blob = fmu_bridge.decode_state(start, sim.state_dim)
        st = sim.plant.deserialize(blob)
        sim.plant.set_state(st)
        sim.plant.free_state(st)
        sim.t = start[0]
        for a in u[m]:
            seq.append(sim.step(a)[0])
        ref.append(seq)
    np.testing.assert_array_equal(ro, np.array(ref))


def test_reset_modes_and_seeded_init(fmus):
    a = make(fmus, "pendulum", "--init", "theta_init=3.0:0.5", "--reset-mode", "reinstantiate")
    b = make(fmus, "pendulum", "--init", "theta_init=3.0:0.5")
    oa, _, _ = a.reset(42)
    ob, _, _ = b.reset(42)
    np.testing.assert_array_equal(oa, ob)
    assert 2.5 <= oa[0] <= 3.5 and oa[0] != 3.0
    assert a.reset(None)[0][0] == 3.0
    for sim in (a, b):
        sim.step(np.array([1.0]))
        sim.close()


def test_bad_mapping_is_a_clear_error(fmus):
    with pytest.raises(SystemExit, match="no variable 'tork'"):
        make(fmus, "pendulum", "--inputs", "tork")
    with pytest.raises(SystemExit, match="no communication step size|multiple"):
        make(fmus, "pendulum", "--step-size", "0")


def test_nostate_fmu_is_a_plant_and_refuses_rollouts_over_zenoh(fmus, bridge):
    b = bridge("fmu_bridge.py", "--fmu", str(fmus / "pendulum_nostate.fmu"))
    c = b.client
    d = c.describe()
    assert d["kind"] == "fmu" and d["rollout"] is False and d["state_dim"] == 2
    r = c.reset(None)
    np.testing.assert_array_equal(r.arrays["obs"], [np.pi, 0.0])
    f = c.step([1.0])
    assert f.fields["t"] == pytest.approx(0.05)
    with pytest.raises(hbproto.RemoteError) as e:
        c.rollout(f.arrays["state"], np.zeros((2, 3, 1)))
    assert e.value.code == "unsupported" and "canGetAndSetFMUstate=false" in e.value.message
    with pytest.raises(hbproto.RemoteError) as e:
        c.step([np.nan])
    assert e.value.code == "bad_request"
    assert c.step([0.0]).fields["t"] == pytest.approx(0.10)  # still serving


def test_fmu_bridge_over_zenoh_rolls_out(fmus, bridge):
    b = bridge("fmu_bridge.py", "--fmu", str(fmus / "pendulum.fmu"))
    c = b.client
    d = c.describe()
    assert d["rollout"] is True and d["obs_names"] == ["theta", "theta_dot"]
    st = c.reset(None).arrays["state"]
    u = np.random.default_rng(1).uniform(-2, 2, (3, 10, 1))
    ro = c.rollout(st, u)
    seq = np.array([c.step(a).arrays["obs"] for a in u[0]])
    np.testing.assert_array_equal(ro[0], seq)
