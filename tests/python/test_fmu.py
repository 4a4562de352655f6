"""The project's FMUs (rust/fmu, FMI 2.0 and 3.0) under fmpy, and the FMU bridge."""

import subprocess

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

import fmu_bridge
import hbproto
from conftest import FMUS, ROOT

# The FMI 3.0 archives scripts/build_fmu.sh packs from the same library.
FMUS3 = ["pendulum_fmi3", "cartpole_fmi3", "acrobot_fmi3", "unicycle_fmi3", "pendulum_nostate_fmi3"]


@pytest.fixture(scope="session")
def fmus_all(fmus):
    """The FMI 2.0 and 3.0 FMUs; built by scripts/build_fmu.sh when any is missing."""
    if not all((fmus / f"{n}.fmu").exists() for n in FMUS + FMUS3):
        subprocess.run(["bash", str(ROOT / "scripts" / "build_fmu.sh")], check=True, cwd=ROOT, timeout=1800)
    return fmus


@pytest.mark.parametrize("name", FMUS)
def test_fmpy_validation_passes(fmus, name):
    assert validate_fmu(str(fmus / f"{name}.fmu")) == []


@pytest.mark.parametrize("name", FMUS3)
def test_fmpy_validation_passes_fmi3(fmus_all, name):
    path = str(fmus_all / f"{name}.fmu")
    assert validate_fmu(path) == []
    md = read_model_description(path)
    assert md.fmiVersion == "3.0"
    assert md.coSimulation.canGetAndSetFMUstate is (not name.startswith("pendulum_nostate"))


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


def test_simulate_fmu_runs_the_rust_pendulum_fmi3(fmus_all):
    # fmpy's own FMI 3.0 co-simulation driver; the same hand reference as above.
    r = simulate_fmu(str(fmus_all / "pendulum_fmi3.fmu"), stop_time=0.5, output_interval=0.05,
                     start_values={"theta_init": 3.0, "torque": 1.0})
    th, w = 3.0, 0.0
    for _ in range(10):
        w = w + (15.0 * np.sin(th) + 3.0 * 1.0) * 0.05
        th = th + w * 0.05
    assert r["time"][-1] == pytest.approx(0.5, abs=1e-12)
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


@pytest.mark.parametrize("name", ["pendulum", "cartpole", "acrobot", "pendulum_fmi3", "cartpole_fmi3"])
def test_fmu_rollout_equals_sequential_stepping(fmus_all, name):
    sim = make(fmus_all, name, "--state", "serialized")
    assert sim.fmi3 == name.endswith("_fmi3")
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


def torques(n):
    """One deterministic torque sequence within ±2 N·m and beyond (clamped by the bridge)."""
    k = np.arange(n)
    return 2.2 * np.sin(0.37 * k) * np.cos(0.11 * k)


def test_fmi3_pendulum_matches_fmi2_through_the_bridge(fmus_all):
    # The FMI 3.0 path of the bridge (FMU3Slave, Float64, fmi3DoStep) against its
    # FMI 2.0 path on the FMU of the same model: the library runs the same
    # hetbo-mppi code behind both APIs, so 1e-12 is a rounding-free bound.
    s3 = make(fmus_all, "pendulum_fmi3", "--state", "serialized")
    s2 = make(fmus_all, "pendulum", "--state", "serialized")
    assert (s3.md.fmiVersion, s2.md.fmiVersion) == ("3.0", "2.0")
    assert s3.describe() | {"state_names": None} == s2.describe() | {"state_names": None}
    o3, x3, t3 = s3.reset(None)
    o2, x2, t2 = s2.reset(None)
    np.testing.assert_array_equal(o3, [np.pi, 0.0])
    np.testing.assert_array_equal(o3, o2)
    worst = 0.0
    for k, u in enumerate(torques(100)):
        r3 = s3.step(np.array([u]))
        r2 = s2.step(np.array([u]))
        worst = max(worst, float(np.max(np.abs(r3[0] - r2[0]))))
        assert worst <= 1e-12, f"step {k}: FMI 3.0 {r3[0]} vs FMI 2.0 {r2[0]}"
        assert r3[2] == pytest.approx(r2[2], abs=1e-12) and r3[4] is False
    # Same serialized FMU state bytes: the state encoding is version-neutral too.
    np.testing.assert_array_equal(s3._plant_state(), s2._plant_state())
    # And the same rollouts from it.
    u = np.random.default_rng(3).uniform(-2.5, 2.5, size=(3, 20, 1))
    np.testing.assert_allclose(s3.rollout(s3._plant_state(), u), s2.rollout(s2._plant_state(), u),
                               rtol=0, atol=1e-12)
    for sim in (s3, s2):
        sim.close()


def test_fmi3_reset_modes_and_seeded_init(fmus_all):
    a = make(fmus_all, "pendulum_fmi3", "--init", "theta_init=3.0:0.5", "--reset-mode", "reinstantiate")
    b = make(fmus_all, "pendulum_fmi3", "--init", "theta_init=3.0:0.5")
    ref = make(fmus_all, "pendulum", "--init", "theta_init=3.0:0.5")
    oa, _, _ = a.reset(42)
    ob, _, _ = b.reset(42)
    np.testing.assert_array_equal(oa, ob)
    np.testing.assert_array_equal(oa, ref.reset(42)[0])
    assert 2.5 <= oa[0] <= 3.5 and oa[0] != 3.0
    for sim in (a, b, ref):
        sim.step(np.array([1.0]))
    assert a.reset(None)[0][0] == 3.0 and b.reset(None)[0][0] == 3.0
    for sim in (a, b, ref):
        sim.close()


def test_fmi3_time_is_not_mappable(fmus_all):
    with pytest.raises(SystemExit, match="independent variable"):
        make(fmus_all, "pendulum_fmi3", "--outputs", "theta,time")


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


@pytest.mark.parametrize("name, attribute", [("pendulum_nostate", "canGetAndSetFMUstate"),
                                             ("pendulum_nostate_fmi3", "canGetAndSetFMUState")])
def test_nostate_fmu_is_a_plant_and_refuses_rollouts_over_zenoh(fmus_all, bridge, name, attribute):
    b = bridge("fmu_bridge.py", "--fmu", str(fmus_all / f"{name}.fmu"))
    assert b.info["fmi_version"] == ("3.0" if name.endswith("_fmi3") else "2.0")
    c = b.client
    d = c.describe()
    assert d["kind"] == "fmu" and d["rollout"] is False and d["state_dim"] == 2
    r = c.reset(None)
    np.testing.assert_array_equal(r.arrays["obs"], [np.pi, 0.0])
    f = c.step([1.0])
    assert f.fields["t"] == pytest.approx(0.05)
    with pytest.raises(hbproto.RemoteError) as e:
        c.rollout(f.arrays["state"], np.zeros((2, 3, 1)))
    assert e.value.code == "unsupported" and f"{attribute}=false" in e.value.message
    with pytest.raises(hbproto.RemoteError) as e:
        c.step([np.nan])
    assert e.value.code == "bad_request"
    assert c.step([0.0]).fields["t"] == pytest.approx(0.10)  # still serving


@pytest.mark.parametrize("name", ["pendulum", "pendulum_fmi3"])
def test_fmu_bridge_over_zenoh_rolls_out(fmus_all, bridge, name):
    b = bridge("fmu_bridge.py", "--fmu", str(fmus_all / f"{name}.fmu"))
    c = b.client
    d = c.describe()
    assert d["rollout"] is True and d["obs_names"] == ["theta", "theta_dot"]
    st = c.reset(None).arrays["state"]
    u = np.random.default_rng(1).uniform(-2, 2, (3, 10, 1))
    ro = c.rollout(st, u)
    seq = np.array([c.step(a).arrays["obs"] for a in u[0]])
    np.testing.assert_array_equal(ro[0], seq)


def test_options_set_fmu_start_values_over_zenoh(fmus, bridge):
    # zenoh{ options = {…} } of an experiment: FMU variables set at reset.
    c = bridge("fmu_bridge.py", "--fmu", str(fmus / "pendulum.fmu")).client
    assert c.describe({"theta_init": 1.0})["obs_names"] == ["theta", "theta_dot"]
    assert c.reset(None, {"theta_init": 1.0}).arrays["obs"][0] == 1.0
    assert c.reset(None).arrays["obs"][0] == np.pi  # per request: none now
    for bad, needle in [({"thetta": 1.0}, "thetta"), ({"theta_init": "x"}, "a number"),
                        ({"theta_init": [1]}, "number, a string or a boolean")]:
        with pytest.raises(hbproto.RemoteError) as e:
            c.reset(None, bad)
        assert e.value.code == "bad_request" and needle in e.value.message
    assert c.step([0.0]).fields["t"] == pytest.approx(0.05)  # still serving


def test_mujoco_bridge_checks_the_env_option(bridge):
    c = bridge("mujoco_bridge.py", "--mjcf", "models/pendulum.xml").client
    with pytest.raises(hbproto.RemoteError) as e:
        c.describe({"env": "HalfCheetah-v5"})
    assert e.value.code == "bad_request" and "--gym HalfCheetah-v5" in e.value.message
    with pytest.raises(hbproto.RemoteError) as e:
        c.reset(1, {"speed": 2})
    assert "env only" in e.value.message
