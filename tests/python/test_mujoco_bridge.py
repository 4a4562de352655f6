"""The MuJoCo bridge: rollouts from the full physics state equal sequential
stepping, Gymnasium v5 observation layouts, resets, bounds; and the same over
Zenoh with a real bridge process."""

import mujoco
import numpy as np
import pytest

import hbproto
import mujoco_bridge
from conftest import ROOT


def make(*argv):
    return mujoco_bridge.MujocoSim(mujoco_bridge.build_parser().parse_args(list(argv)))


@pytest.fixture(scope="module")
def cheetah():
    return make("--gym", "HalfCheetah-v5", "--threads", "2")


@pytest.fixture(scope="module")
def reacher():
    return make("--gym", "Reacher-v5", "--threads", "2")


def sequential(sim, state, controls):
    """Reference: a fresh MjData set to `state` by mj_setState, stepped by mj_step."""
    m = sim.rmodel
    d = mujoco.MjData(m)
    out = []
    for seq in controls:
        mujoco.mj_resetData(m, d)
        mujoco.mj_setState(m, d, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        rows = []
        for u in seq:
            d.ctrl[:] = np.clip(u, sim.lo, sim.hi)
            mujoco.mj_step(m, d, nstep=sim.frame_skip)
            st = np.empty(sim.nstate)
            mujoco.mj_getState(m, d, st, mujoco.mjtState.mjSTATE_FULLPHYSICS)
            rows.append(sim.plant_obs(st))
        out.append(rows)
    return np.array(out)


@pytest.mark.parametrize("source", [("--mjcf", "models/pendulum.xml"), ("--mjcf", "models/cartpole.xml"),
                                    ("--mjcf", "models/acrobot.xml"), ("--gym", "HalfCheetah-v5"),
                                    ("--gym", "Reacher-v5")])
def test_rollout_equals_sequential_stepping_from_the_full_state(source):
    sim = make(source[0], str(ROOT / source[1]) if source[0] == "--mjcf" else source[1], "--threads", "2")
    sim.reset(11)
    rng = np.random.default_rng(5)
    for _ in range(7):  # move away from the initial state: time, velocities, warm start
        sim.step(rng.uniform(sim.lo, sim.hi))
    state = sim.full_state()
    controls = rng.uniform(sim.lo * 1.5, sim.hi * 1.5, size=(6, 12, sim.model.nu))
    got = sim.rollout(state, controls)
    want = sequential(sim, state, controls)
    assert got.shape == (6, 12, sim.layout.dim)
    np.testing.assert_array_equal(got, want)
    # The rollout did not move the plant.
    np.testing.assert_array_equal(sim.full_state(), state)


def test_rollout_matches_the_plant_stepping(cheetah):
    cheetah.reset(3)
    state = cheetah.full_state()
    u = np.random.default_rng(1).uniform(-1, 1, size=(1, 20, 6))
    ro = cheetah.rollout(state, u)
    plant = np.array([cheetah.step(a)[0] for a in u[0]])
    # Plant and rollout start from the same full state; only the solver's
    # warm start differs (the rollout starts cold), which moves contact
    # forces by less than the solver tolerance.
    np.testing.assert_allclose(ro[0], plant, atol=1e-6)


def test_full_state_is_more_than_qpos_qvel(cheetah):
    # FULLPHYSICS = time, qpos, qvel, act, history, plugin, plastic.
    m = cheetah.model
    assert cheetah.nstate == mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    assert cheetah.nstate == 1 + m.nq + m.nv + m.na + (cheetah.nstate - 1 - m.nq - m.nv - m.na)
    obs, state, t = cheetah.reset(4)
    cheetah.step(np.zeros(6))
    assert cheetah.full_state()[0] == pytest.approx(cheetah.dt)  # time travels in the state


def test_half_cheetah_obs_is_gymnasium_v5(cheetah):
    cheetah.reset(7)
    for a in np.random.default_rng(2).uniform(-1, 1, (10, 6)):
        obs = cheetah.step(a)[0]
        np.testing.assert_array_equal(obs, cheetah.env._get_obs())
    assert cheetah.layout.dim == 17 and cheetah.frame_skip == 5 and cheetah.dt == pytest.approx(0.05)


def test_reacher_obs_is_gymnasium_v5_layout(reacher):
    reacher.reset(9)
    np.testing.assert_array_equal(reacher.plant_obs(reacher.full_state()), reacher.env._get_obs())
    for a in np.random.default_rng(3).uniform(-1, 1, (10, 2)):
        obs = reacher.step(a)[0]
        env = reacher.env._get_obs()
        np.testing.assert_array_equal(obs[:8], env[:8])
        # fingertip - target: ours is the kinematics of the state itself;
        # Gymnasium reads xpos left over from the last RK4 stage.
        np.testing.assert_allclose(obs[8:], env[8:], atol=5e-3)
        d = mujoco.MjData(reacher.model)
        mujoco.mj_setState(reacher.model, d, reacher.full_state(), mujoco.mjtState.mjSTATE_FULLPHYSICS)
        mujoco.mj_forward(reacher.model, d)
        exact = d.body("fingertip").xpos - d.body("target").xpos
        np.testing.assert_allclose(obs[8:], exact[:2], atol=1e-12)


def test_gym_reward_is_reported(cheetah):
    cheetah.reset(1)
    x0 = cheetah.data.qpos[0]
    a = np.full(6, 0.5)
    _, _, _, r, term, trunc = cheetah.step(a)
    fwd = (cheetah.data.qpos[0] - x0) / cheetah.dt
    assert r == pytest.approx(fwd - 0.1 * np.sum(a**2))
    assert not term and not trunc


def test_resets_are_seeded_and_nominal_without_seed():
    sim = make("--mjcf", str(ROOT / "models/pendulum.xml"))
    o1, s1, t = sim.reset(5)
    o2, s2, _ = sim.reset(5)
    o3, _, _ = sim.reset(6)
    np.testing.assert_array_equal(o1, o2)
    assert not np.array_equal(o1, o3)
    o, s, t = sim.reset(None)
    np.testing.assert_array_equal(o, [np.pi, 0.0])
    assert t == 0.0
    # reset noise stays inside the documented spread U(±π) × U(±1)
    obs = np.array([sim.reset(k)[0] for k in range(200)])
    assert np.all(np.abs(obs - [np.pi, 0]) <= [np.pi, 1.0])
    assert obs[:, 1].std() > 0.3


def test_actions_are_clamped_to_ctrlrange():
    sim = make("--mjcf", str(ROOT / "models/pendulum.xml"))
    sim.reset(None)
    a = sim.step(np.array([50.0]))[0]
    sim.reset(None)
    b = sim.step(np.array([2.0]))[0]
    np.testing.assert_array_equal(a, b)


def test_obs_layout_errors_are_clear():
    with pytest.raises(SystemExit, match="no sensor 'nope'"):
        make("--mjcf", str(ROOT / "models/pendulum.xml"), "--obs", "qpos sensor.nope")
    with pytest.raises(SystemExit, match="expected qpos/qvel/act"):
        make("--mjcf", str(ROOT / "models/pendulum.xml"), "--obs", "qacc")
    with pytest.raises(SystemExit, match="out of range"):
        make("--mjcf", str(ROOT / "models/pendulum.xml"), "--obs", "qpos[3]")
    sim = make("--mjcf", str(ROOT / "models/cartpole.xml"), "--obs", "cos(qpos[1:]) sin(qpos[1]) qvel")
    assert sim.layout.names == ["cos(theta)", "sin(theta)", "x_dot", "theta_dot"]


def test_missing_ctrlrange_is_refused(tmp_path):
    xml = tmp_path / "free.xml"
    xml.write_text('<mujoco><worldbody><body><joint name="j" type="hinge"/><geom size="0.1"/></body>'
                   '</worldbody><actuator><motor name="m" joint="j"/></actuator></mujoco>')
    with pytest.raises(SystemExit, match="no ctrlrange"):
        make("--mjcf", str(xml))


def test_over_zenoh_rollout_bad_requests_and_liveliness(bridge):
    b = bridge("mujoco_bridge.py", "--gym", "HalfCheetah-v5", "--threads", "2")
    c = b.client
    d = c.describe()
    assert d["kind"] == "mujoco" and d["state_dim"] == 19 and d["obs_dim"] == 17 and d["rollout"]
    assert b.info["instance"] in hbproto.find_instances(b.session, "half_cheetah")
    with pytest.raises(hbproto.RemoteError) as e:
        c.step(np.zeros(6))
    assert e.value.code == "not_reset"
    r = c.reset(2)
    state = r.arrays["state"]
    u = np.random.default_rng(0).uniform(-1, 1, (3, 8, 6))
    ro = c.rollout(state, u)
    local = make("--gym", "HalfCheetah-v5", "--threads", "0")
    np.testing.assert_array_equal(ro, local.rollout(state, u))
    for bad, code in [
        (lambda: c.step(np.zeros(5)), "bad_request"),
        (lambda: c.step([np.nan] * 6), "bad_request"),
        (lambda: c.request("step", {"extra": 1}, [("action", np.zeros(6))]), "bad_request"),
        (lambda: c.rollout(state[:-1], u), "bad_request"),
        (lambda: c.rollout(state, u[..., :5]), "bad_request"),
    ]:
        with pytest.raises(hbproto.RemoteError) as e:
            bad()
        assert e.value.code == code
    raw = hbproto.decode(c.request_raw("step", b"HB\x02\x00\x02\x00\x00\x00{}"))
    assert raw.op == "error" and raw.fields["code"] == "version"
    f = c.step(np.zeros(6))
    assert f.arrays["obs"].shape == (17,) and f.fields["reward"] is not None
    # describe.deterministic, and the promise behind it (hetbo replays
    # episodes on it): the same seed and actions give the same replies bit
    # for bit, again and on another instance.
    assert d["deterministic"] is True
    acts = np.random.default_rng(1).uniform(-1, 1, (15, 6))
    runs = []
    for _ in range(2):
        r = c.reset(7)
        runs.append([r.arrays["state"]] + [c.step(a).arrays["state"] for a in acts])
    np.testing.assert_array_equal(runs[0], runs[1])
    other = [local.reset(7)[1]] + [local.step(a)[1] for a in acts]
    np.testing.assert_array_equal(runs[0], other)


@pytest.mark.parametrize("fast", [True, False])
def test_a_diverged_simulation_is_an_error_until_reset(fast):
    # MuJoCo resets a diverged simulation by itself; the plant must not
    # report that as a step. Both step paths (packed and general) refuse.
    sim = make("--mjcf", str(ROOT / "models/pendulum.xml"), "--threads", "0")
    s = hbproto.Server(sim, session=None, cfg=hbproto.LinkConfig(), name="unit", instance="unit")
    s.handle("reset", hbproto.encode("reset", {"seed": 1}))
    req = hbproto.encode("step", None, [("action", np.array([0.5]))])
    assert hbproto.decode(s.handle("step", req)).op == "step"
    if not fast:
        s._step_req = None
    sim.data.qvel[0] = 1e12  # what an unstable model or timestep produces
    for _ in range(2):  # and stays refused
        if not fast:
            s._step_req = None
        f = hbproto.decode(s.handle("step", req))
        assert f.op == "error" and f.fields["code"] == "internal", f.fields
        assert "diverged" in f.fields["message"] and "qvel" in f.fields["message"]
        assert "send a reset request" in f.fields["message"]
    s.handle("reset", hbproto.encode("reset", {"seed": 1}))
    f = hbproto.decode(s.handle("step", req))
    assert f.op == "step" and f.fields["t"] == pytest.approx(0.05)


def test_a_diverged_rollout_sample_is_an_error():
    sim = make("--mjcf", str(ROOT / "models/pendulum.xml"), "--threads", "2")
    _, state, _ = sim.reset(1)
    assert sim.rollout(state, np.zeros((4, 5, 1))).shape == (4, 5, 2)
    bad = state.copy()
    bad[2] = 1e11  # qvel
    with pytest.raises(hbproto.ProtocolError) as e:
        sim.rollout(bad, np.zeros((4, 5, 1)))
    assert e.value.code == "internal" and "diverged" in e.value.message and "qvel" in e.value.message
    assert sim.rollout(state, np.zeros((4, 5, 1))).shape == (4, 5, 2)  # the next batch is clean


def test_gym_termination_is_reported_as_gymnasium_reports_it():
    # Hopper-v5 ends its episode when the hopper falls; the step reply says
    # so at the same step as Gymnasium's own env, with the same reward.
    import gymnasium as gym

    sim = make("--gym", "Hopper-v5", "--obs", "qpos qvel", "--threads", "0")
    s = hbproto.Server(sim, session=None, cfg=hbproto.LinkConfig(), name="unit", instance="unit")
    s.handle("reset", hbproto.encode("reset", {"seed": 3}))
    env = gym.make("Hopper-v5").unwrapped
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    for i in range(300):
        u = rng.uniform(-1, 1, 3)
        f = hbproto.decode(s.handle("step", hbproto.encode("step", None, [("action", u)])))
        _, reward, terminated, _, _ = env.step(u)
        assert f.op == "step" and f.fields["reward"] == reward, i
        assert f.fields["terminated"] == terminated, i
        if terminated:
            break
    assert terminated and i > 0
