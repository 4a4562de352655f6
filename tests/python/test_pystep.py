"""The MuJoCo bridge's native step (rust/pystep) against its Python step:
the same replies (decoded values) for the same requests on real MuJoCo,
including clamping, refusals and a diverged simulation."""

import numpy as np
import pytest

import hbproto
import mujoco_bridge
from conftest import ROOT
from hbproto import decode, encode

try:
    import hetbo_pystep  # noqa: F401
except ImportError:  # scripts/test.sh builds it; a missing module is a failure, not a skip
    pytest.fail("hetbo_pystep is not built: run scripts/build_pystep.sh", pytrace=False)


class Query:
    """What the native handler uses of a zenoh Query."""

    def __init__(self, data: bytes | None):
        self.payload = None if data is None else Payload(data)
        self.key_expr = "hetbo/test/step"
        self.replies: list[bytes] = []

    def reply(self, key, payload):
        assert key == self.key_expr
        self.replies.append(bytes(payload))


class Payload:
    def __init__(self, data: bytes):
        self.data = data

    def to_bytes(self) -> bytes:
        return self.data


def servers(model: str):
    """A (native handler, native server) pair and a Python server, both fresh."""
    def make(*extra):
        args = mujoco_bridge.build_parser().parse_args(
            ["--mjcf", str(ROOT / model), "--threads", "0", *extra])
        return hbproto.Server(mujoco_bridge.MujocoSim(args), session=None, cfg=hbproto.LinkConfig(),
                              name="unit", instance="unit")
    native, python = make(), make("--python-step")
    step = native.sim.native_step(native, None)
    assert step is not None and python.sim.native_step(python, None) is None
    return step, native, python


def ask(step, data):
    q = Query(data)
    step(q)
    assert len(q.replies) == 1
    return q.replies[0]


@pytest.mark.parametrize("model", ["models/pendulum.xml", "models/cartpole.xml", "models/acrobot.xml"])
def test_native_step_replies_as_the_python_step(model):
    step, native, python = servers(model)
    for s in (native, python):
        s.handle("reset", encode("reset", {"seed": 5}))
    hi = np.asarray(native.desc["action_hi"])
    rng = np.random.default_rng(2)
    for i in range(60):
        req = encode("step", None, [("action", rng.uniform(-1.5, 1.5, hi.size) * hi)])  # beyond the bounds too
        got, want = decode(ask(step, req)), decode(python.handle("step", req))
        assert got.op == want.op == "step", (i, got.fields)
        assert got.fields == want.fields, i
        for k in ("obs", "state"):
            np.testing.assert_array_equal(got.arrays[k], want.arrays[k])
    assert native._step_req is not None  # the first step went through Python, the rest natively


def test_native_step_hands_refusals_to_the_server():
    step, s, _ = servers("models/pendulum.xml")
    ok = encode("step", None, [("action", np.array([0.5]))])
    f = decode(ask(step, ok))
    assert f.op == "error" and f.fields["code"] == "not_reset"
    s.handle("reset", encode("reset", {"seed": 1}))
    assert decode(ask(step, ok)).op == "step"
    for bad, code, words in [
        (encode("step", None, [("action", np.array([np.nan]))]), "bad_request", "index [0]"),
        (encode("step", None, [("action", np.zeros(2))]), "bad_request", "expected [1]"),
        (b"junk", "bad_frame", "shorter"),
        (None, "bad_frame", "shorter"),
    ]:
        f = decode(ask(step, bad))
        assert f.op == "error" and f.fields["code"] == code and words in f.fields["message"], f.fields
    assert decode(ask(step, ok)).op == "step"  # still serving


def test_native_step_reports_a_diverged_simulation_until_reset():
    step, s, _ = servers("models/pendulum.xml")
    s.handle("reset", encode("reset", {"seed": 1}))
    ok = encode("step", None, [("action", np.array([0.5]))])
    assert decode(ask(step, ok)).op == "step"
    assert decode(ask(step, ok)).op == "step"  # armed: this one was native
    s.sim.data.qvel[0] = 1e12
    for _ in range(2):
        f = decode(ask(step, ok))
        assert f.op == "error" and f.fields["code"] == "internal", f.fields
        assert "diverged" in f.fields["message"] and "qvel" in f.fields["message"]
    s.handle("reset", encode("reset", {"seed": 1}))
    f = decode(ask(step, ok))
    assert f.op == "step" and f.fields["t"] == pytest.approx(0.05)


def test_native_step_is_not_used_where_it_does_not_apply():
    args = mujoco_bridge.build_parser().parse_args(["--gym", "Reacher-v5", "--threads", "0"])
    sim = mujoco_bridge.MujocoSim(args)  # Gymnasium env: steps through env.step (rewards)
    s = hbproto.Server(sim, session=None, cfg=hbproto.LinkConfig(), name="unit", instance="unit")
    assert sim.native_step(s, None) is None


def test_native_step_serialises_concurrent_callers():
    # Zenoh may run two step callbacks at once (two clients on one instance):
    # both must be answered, one step after the other.
    import threading

    step, s, _ = servers("models/pendulum.xml")
    s.handle("reset", encode("reset", {"seed": 1}))
    ok = encode("step", None, [("action", np.array([0.1]))])
    ask(step, ok)
    ops: list[str] = []

    def client():
        for _ in range(200):
            ops.append(decode(ask(step, ok)).op)

    ts = [threading.Thread(target=client) for _ in range(3)]
    for t in ts:
        t.start()
    for t in ts:
        t.join(timeout=60)
    assert ops == ["step"] * 600
    assert s.sim.data.time == pytest.approx(601 * 0.05)
