"""The Python codec of docs/protocol.md: round trips, hand-built frames, and
the request validation of the server (driven with the real MuJoCo pendulum)."""

import json
import struct

import numpy as np
import pytest

import hbproto
from hbproto import ProtocolError, decode, encode


def hand_frame(header: dict, payload: bytes = b"", version: int = 1, magic: bytes = b"HB") -> bytes:
    """A frame assembled byte by byte from the layout table of docs/protocol.md."""
    h = json.dumps(header).encode()
    return magic + struct.pack("<H", version) + struct.pack("<I", len(h)) + h + payload


def test_round_trip_keeps_arrays_shapes_and_fields():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(3, 4, 2))
    b = np.array([1.5, -2.0])
    e = np.zeros((0, 5))
    buf = encode("rollout", {"x": 1, "y": None}, [("obs", a), ("state", b), ("empty", e)])
    f = decode(buf)
    assert f.op == "rollout" and f.fields == {"x": 1, "y": None}
    assert f.order == ["obs", "state", "empty"]
    np.testing.assert_array_equal(f.arrays["obs"], a)
    np.testing.assert_array_equal(f.arrays["state"], b)
    assert f.arrays["empty"].shape == (0, 5)


def test_encoder_matches_the_documented_byte_layout():
    buf = encode("step", None, [("action", np.array([0.5]))])
    h = json.loads(buf[8:8 + struct.unpack_from("<I", buf, 4)[0]])
    assert buf[:2] == b"HB" and struct.unpack_from("<H", buf, 2)[0] == 1
    assert h == {"op": "step", "arrays": [["action", [1]]]}
    assert buf[-8:] == struct.pack("<d", 0.5)


def test_decoder_reads_a_hand_built_frame():
    payload = struct.pack("<3d", 1.0, 2.0, 3.0)
    f = decode(hand_frame({"op": "reset", "arrays": [["obs", [1]], ["state", [2]]], "t": 0.0}, payload))
    assert f.fields == {"t": 0.0}
    assert f.arrays["obs"].tolist() == [1.0] and f.arrays["state"].tolist() == [2.0, 3.0]


@pytest.mark.parametrize("frame,code,words", [
    (b"HB\x01", "bad_frame", "shorter"),
    (hand_frame({"op": "describe", "arrays": []}, magic=b"XX"), "bad_frame", "magic"),
    (hand_frame({"op": "describe", "arrays": []}, version=2), "version", "version 2"),
    (b"HB\x01\x00" + struct.pack("<I", 100) + b"{}", "bad_frame", "runs past"),
    (hand_frame([1, 2]), "bad_frame", "expected an object"),
    (b"HB\x01\x00" + struct.pack("<I", 3) + b"{x}", "bad_frame", "JSON"),
    (b"HB\x01\x00" + struct.pack("<I", 32) + b'{"op":"step","arrays":[],"t":NaN}', "bad_frame", "non-finite"),
    (hand_frame({"arrays": []}), "bad_frame", "'op'"),
    (hand_frame({"op": "step"}), "bad_frame", "'arrays'"),
    (hand_frame({"op": "step", "arrays": [["a", [-1]]]}), "bad_frame", "non-negative"),
    (hand_frame({"op": "step", "arrays": [["a", [1]], ["a", [1]]]}, b"\0" * 16), "bad_frame", "twice"),
    (hand_frame({"op": "step", "arrays": [["a", [2]]]}, b"\0" * 8), "bad_frame", "payload is 8 bytes"),
    (hand_frame({"op": "step", "arrays": [["a", [1]]]}, b"\0" * 9), "bad_frame", "payload is 9 bytes"),
])
def test_decoder_rejects_malformed_frames(frame, code, words):
    with pytest.raises(ProtocolError) as e:
        decode(frame)
    assert e.value.code == code
    assert words in e.value.message


@pytest.fixture(scope="module")
def pendulum_server():
    """The request dispatcher around the real MuJoCo pendulum, without Zenoh."""
    import mujoco_bridge

    args = mujoco_bridge.build_parser().parse_args(["--mjcf", str(hbproto.repo_root() / "models/pendulum.xml"),
                                                    "--threads", "0"])
    sim = mujoco_bridge.MujocoSim(args)
    return hbproto.Server(sim, session=None, cfg=hbproto.LinkConfig(), name="pendulum", instance="unit")


def reply(server, channel, buf):
    f = decode(server.handle(channel, buf))
    return f.op, f.fields, f.arrays


def test_step_before_reset_is_not_reset(pendulum_server):
    pendulum_server.is_reset = False
    op, fields, _ = reply(pendulum_server, "step", encode("step", None, [("action", np.array([0.0]))]))
    assert op == "error" and fields["code"] == "not_reset"


@pytest.mark.parametrize("channel,frame,code,words", [
    ("step", encode("step", None, [("action", np.zeros(3))]), "bad_request", "shape [3], expected [1]"),
    ("step", encode("step", None, [("action", np.array([np.nan]))]), "bad_request", "non-finite"),
    ("step", encode("step", None, [("action", np.array([np.inf]))]), "bad_request", "non-finite"),
    ("step", encode("step", {"actoin": 1}, [("action", np.zeros(1))]), "bad_request", "unknown header field"),
    ("step", encode("step", None, [("u", np.zeros(1))]), "bad_request", "expected ['action']"),
    ("reset", encode("reset"), "bad_request", "missing header field(s) 'seed'"),
    ("reset", encode("reset", {"seed": -1}), "bad_request", "unsigned 64-bit"),
    ("reset", encode("reset", {"seed": 2**64}), "bad_request", "unsigned 64-bit"),
    ("reset", encode("reset", {"seed": 1.5}), "bad_request", "unsigned 64-bit"),
    ("reset", encode("reset", {"seed": True}), "bad_request", "unsigned 64-bit"),
    ("describe", encode("describe", {"verbose": True}), "bad_request", "unknown header field"),
    ("step", encode("reset", {"seed": 1}), "bad_request", "sent to the step key"),
    ("rollout", encode("rollout", None, [("state", np.zeros(2)), ("controls", np.zeros((2, 3, 1)))]),
     "bad_request", "state has shape [2], expected [3]"),
    ("rollout", encode("rollout", None, [("state", np.zeros(3)), ("controls", np.zeros((2, 3)))]),
     "bad_request", "controls has shape [2, 3]"),
    ("rollout", encode("rollout", None, [("state", np.array([0, np.nan, 0])), ("controls", np.zeros((1, 1, 1)))]),
     "bad_request", "state has a non-finite"),
    ("rollout", encode("rollout", None, [("state", np.zeros(3)), ("controls", np.zeros((0, 10, 1)))]),
     "bad_request", "controls have shape [0, 10, 1]: M (rollouts) and T (horizon) must be ≥ 1"),
    ("rollout", encode("rollout", None, [("state", np.zeros(3)), ("controls", np.zeros((10, 0, 1)))]),
     "bad_request", "controls have shape [10, 0, 1]"),
    ("step", b"junk", "bad_frame", "shorter"),
])
def test_bad_requests_get_error_replies_and_serving_goes_on(pendulum_server, channel, frame, code, words):
    op, _, _ = reply(pendulum_server, "reset", encode("reset", {"seed": None}))
    assert op == "reset"
    op, fields, _ = reply(pendulum_server, channel, frame)
    assert op == "error", fields
    assert fields["code"] == code
    assert words in fields["message"], fields["message"]
    # still serving
    op, _, arrays = reply(pendulum_server, "step", encode("step", None, [("action", np.array([1.0]))]))
    assert op == "step" and arrays["obs"].shape == (2,)


def test_describe_reply_has_exactly_the_documented_fields(pendulum_server):
    op, fields, arrays = reply(pendulum_server, "describe", encode("describe"))
    assert op == "describe" and arrays == {}
    assert set(fields) == {"name", "instance", "kind", "state_dim", "obs_dim", "action_dim", "dt", "action_lo",
                           "action_hi", "state_names", "obs_names", "action_names", "rollout", "reward",
                           "deterministic"}
    assert fields["deterministic"] is True
    assert fields["obs_names"] == ["theta", "theta_dot"] and fields["action_names"] == ["torque"]
    assert fields["action_lo"] == [-2.0] and fields["action_hi"] == [2.0] and fields["dt"] == 0.05


def test_large_seed_is_accepted(pendulum_server):
    op, fields, arrays = reply(pendulum_server, "reset", encode("reset", {"seed": 2**64 - 1}))
    assert op == "reset" and fields == {"t": 0.0}


def test_non_finite_results_become_internal_errors():
    with pytest.raises(ProtocolError) as e:
        hbproto._finite_reply("step", obs=np.array([1.0, np.nan]), reward=None)
    assert e.value.code == "internal" and "non-finite obs" in e.value.message
    with pytest.raises(ProtocolError):
        hbproto._finite_reply("step", obs=np.zeros(2), reward=float("inf"))
    hbproto._finite_reply("step", obs=np.zeros(2), state=np.zeros(3), reward=None)


def _fresh_pendulum_server():
    import mujoco_bridge

    args = mujoco_bridge.build_parser().parse_args(["--mjcf", str(hbproto.repo_root() / "models/pendulum.xml"),
                                                    "--threads", "0"])
    return hbproto.Server(mujoco_bridge.MujocoSim(args), session=None, cfg=hbproto.LinkConfig(),
                          name="pendulum", instance="unit")


class CountingSim(hbproto.Simulator):
    """A pure-Python plant with a reward and an episode end: it has no
    step_packed of its own, so the fast path packs what step returns."""

    def __init__(self, bad=None):
        self.x = np.zeros(3)
        self.t = 0.0
        self.bad = bad  # None, "nan" or "size": what step gets wrong

    def describe(self):
        return {"kind": "test", "state_dim": 3, "obs_dim": 2, "action_dim": 2, "dt": 0.1,
                "action_lo": [-1.0, -1.0], "action_hi": [1.0, 1.0], "rollout": False, "reward": True}

    def reset(self, seed):
        self.x[:] = 0.0
        self.t = 0.0
        return self.x[:2].copy(), self.x.copy(), self.t

    def step(self, action):
        self.t += 0.1
        self.x += [action[0], action[1], action[0] * action[1]]
        obs = self.x[:2].copy()
        if self.bad == "nan":
            obs[1] = np.nan
        if self.bad == "size":
            obs = self.x.copy()
        return obs, self.x.copy(), self.t, -float(self.x @ self.x), bool(self.x[0] > 3.0), False


def _fresh_server(source):
    import mujoco_bridge

    if source == "counting":
        sim = CountingSim()
    else:
        argv = list(source) + ["--threads", "0"]
        if argv[0] == "--mjcf":
            argv[1] = str(hbproto.repo_root() / argv[1])
        sim = mujoco_bridge.MujocoSim(mujoco_bridge.build_parser().parse_args(argv))
    return hbproto.Server(sim, session=None, cfg=hbproto.LinkConfig(), name="unit", instance="unit")


@pytest.mark.parametrize("source", [("--mjcf", "models/pendulum.xml"), ("--mjcf", "models/cartpole.xml"),
                                    ("--gym", "Reacher-v5"), "counting"])
def test_step_fast_path_replies_byte_for_byte_as_the_general_path(source):
    # MuJoCo MJCF with one and with several obs slices (the packed path), a
    # Gymnasium env with rewards and a plain Python plant that terminates
    # (the default packing); actions beyond the bounds are clamped alike.
    fast, slow = _fresh_server(source), _fresh_server(source)
    for s in (fast, slow):
        reply(s, "reset", encode("reset", {"seed": 3}))
    nu = fast.desc["action_dim"]
    hi = np.asarray(fast.desc["action_hi"])
    rng = np.random.default_rng(1)
    ends = 0
    for i in range(50):
        req = encode("step", None, [("action", rng.uniform(-1.5, 1.5, nu) * hi)])
        slow._step_req = None  # every request through decode + checks
        got, want = fast.handle("step", req), slow.handle("step", req)
        assert got == want, i
        assert decode(got).op == "step"
        ends += decode(got).fields["terminated"]
        if i == 0:
            # The general path's reply is exactly what encode() writes.
            f = decode(want)
            assert want == encode("step", f.fields, [("obs", f.arrays["obs"]), ("state", f.arrays["state"])])
    assert fast._step_req is not None and slow._step_req is not None
    if source == "counting":
        assert ends > 0  # the terminated flag went through the fast path too


@pytest.mark.parametrize("bad,words", [("nan", "non-finite obs"), ("size", "returned 6 obs and state numbers, "
                                                                             "its description says 5")])
def test_step_fast_path_refuses_what_the_simulator_gets_wrong(bad, words):
    s = hbproto.Server(CountingSim(), session=None, cfg=hbproto.LinkConfig(), name="unit", instance="unit")
    reply(s, "reset", encode("reset", {"seed": 0}))
    req = encode("step", None, [("action", np.array([0.1, 0.2]))])
    assert reply(s, "step", req)[0] == "step"
    assert s._step_req is not None
    s.sim.bad = bad
    op, fields, _ = reply(s, "step", req)
    assert op == "error" and fields["code"] == "internal", fields
    assert words in fields["message"], fields["message"]


def test_step_fast_path_still_refuses_bad_numbers_and_an_unreset_simulator():
    s = _fresh_pendulum_server()
    reply(s, "reset", encode("reset", {"seed": 0}))
    reply(s, "step", encode("step", None, [("action", np.array([0.5]))]))
    assert s._step_req is not None  # the fast path is armed
    op, fields, _ = reply(s, "step", encode("step", None, [("action", np.array([np.nan]))]))
    assert op == "error" and fields["code"] == "bad_request" and "index [0]" in fields["message"]
    s.is_reset = False
    op, fields, _ = reply(s, "step", encode("step", None, [("action", np.array([0.5]))]))
    assert op == "error" and fields["code"] == "not_reset"
    # Same length, other header: not taken for a step.
    reply(s, "reset", encode("reset", {"seed": 0}))
    other = encode("step", None, [("actio_", np.array([0.5]))])
    assert len(other) == s._step_req[1]
    op, fields, _ = reply(s, "step", other)
    assert op == "error" and "expected ['action']" in fields["message"]
