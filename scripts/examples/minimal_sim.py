#!/usr/bin/env python3
"""A hetbo lockstep simulator in one file, written from docs/protocol.md
("Writing a simulator") alone: no hetbo code, only eclipse-zenoh and the
standard library. It serves a pendulum (the physics of hetbo's built-in
`pendulum`, so MPPI can roll out the built-in model from its state):

    python scripts/examples/minimal_sim.py --connect tcp/127.0.0.1:7447
    hetbo run my_experiment.lua   # plant = zenoh{ name = "minimal_pendulum" }

It answers describe, reset and step, refuses rollouts (`unsupported`) and
options, and answers every malformed request with an error frame.
"""

import argparse
import json
import math
import random
import secrets
import struct
import sys
import threading

import zenoh

MAGIC, VERSION = b"HB", 1


def frame(op, fields=None, arrays=()):
    """One frame: magic, version, header length, JSON header, packed f64s."""
    header = {"op": op, "arrays": [[name, [len(values)]] for name, values in arrays]}
    header.update(fields or {})
    head = json.dumps(header).encode()
    body = b"".join(struct.pack(f"<{len(v)}d", *v) for _, v in arrays)
    return MAGIC + struct.pack("<HI", VERSION, len(head)) + head + body


def error(code, message):
    return frame("error", {"code": code, "message": message})


class BadRequest(Exception):
    def __init__(self, code, message):
        super().__init__(message)
        self.code, self.message = code, message


def parse(data):
    """(header, {array name: list of floats}) of a request frame."""
    if len(data) < 8 or data[:2] != MAGIC:
        raise BadRequest("bad_frame", "not a hetbo frame (magic HB)")
    version, hlen = struct.unpack_from("<HI", data, 2)
    if version != VERSION:
        raise BadRequest("version", f"protocol version {version}, this simulator speaks {VERSION}")
    try:
        header = json.loads(data[8:8 + hlen])
    except ValueError as e:
        raise BadRequest("bad_frame", f"header is not JSON: {e}") from None
    if not isinstance(header, dict) or "op" not in header or "arrays" not in header:
        raise BadRequest("bad_frame", "header must be an object with op and arrays")
    arrays, off = {}, 8 + hlen
    for name, shape in header["arrays"]:
        n = math.prod(shape)
        if off + 8 * n > len(data):
            raise BadRequest("bad_frame", f"payload is shorter than array {name} {shape}")
        arrays[name] = list(struct.unpack_from(f"<{n}d", data, off))
        off += 8 * n
    if off != len(data):
        raise BadRequest("bad_frame", "payload is longer than the arrays declare")
    return header, arrays


class Pendulum:
    """theta'' = 3 g / (2 l) sin(theta) + 3 / (m l^2) u, semi-implicit Euler,
    |theta_dot| <= 8, |u| <= 2, dt 0.05 (Gymnasium's Pendulum-v1)."""

    DT = 0.05

    def __init__(self):
        self.state = None
        self.t = 0.0

    def reset(self, seed):
        rng = random.Random(seed)
        th, w = math.pi, 0.0
        if seed is not None:
            th += rng.uniform(-math.pi, math.pi)
            w += rng.uniform(-1.0, 1.0)
        self.state, self.t = [th, w], 0.0
        return self.state

    def step(self, u):
        u = max(-2.0, min(2.0, u))
        th, w = self.state
        w = max(-8.0, min(8.0, w + (15.0 * math.sin(th) + 3.0 * u) * self.DT))
        self.state = [th + w * self.DT, w]
        self.t += self.DT
        return self.state


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--connect", default="tcp/127.0.0.1:7447", help="the runtime's endpoint")
    p.add_argument("--name", default="minimal_pendulum")
    args = p.parse_args()
    name, instance = args.name, secrets.token_hex(4)
    sim, lock = Pendulum(), threading.Lock()
    describe = {
        "name": name, "instance": instance, "kind": "minimal_py",
        "state_dim": 2, "obs_dim": 2, "action_dim": 1, "dt": Pendulum.DT,
        "action_lo": [-2.0], "action_hi": [2.0],
        "state_names": ["theta", "theta_dot"], "obs_names": ["theta", "theta_dot"],
        "action_names": ["torque"], "rollout": False, "reward": False,
    }

    def handle(op, data):
        header, arrays = parse(data)
        if header["op"] != op:
            raise BadRequest("bad_request", f"a {header['op']} request on the {op} key")
        allowed = {"describe": {"options"}, "reset": {"seed", "options"}, "step": set(), "rollout": set()}[op]
        unknown = set(header) - {"op", "arrays"} - allowed
        if unknown:
            raise BadRequest("bad_request", f"{op}: unknown field(s) {sorted(unknown)}")
        if header.get("options"):
            raise BadRequest("bad_request", f"{op}: this simulator takes no options")
        if op == "describe":
            return frame("describe", describe)
        if op == "reset":
            seed = header.get("seed", "missing")
            if seed == "missing" or not (seed is None or (isinstance(seed, int) and seed >= 0)):
                raise BadRequest("bad_request", "reset: seed must be an unsigned integer or null")
            s = sim.reset(seed)
            return frame("reset", {"t": sim.t}, [("obs", s), ("state", s)])
        if op == "step":
            a = arrays.get("action")
            if a is None or len(a) != 1 or not math.isfinite(a[0]):
                raise BadRequest("bad_request", "step: expected one finite action value [torque]")
            if sim.state is None:
                raise BadRequest("not_reset", "step: send a reset first")
            s = sim.step(a[0])
            return frame("step", {"t": sim.t, "reward": None, "terminated": False, "truncated": False},
                         [("obs", s), ("state", s)])
        raise BadRequest("unsupported", "rollout: this simulator does not serve rollouts")

    def queryable(op):
        def callback(query):
            try:
                with lock:
                    reply = handle(op, query.payload.to_bytes() if query.payload is not None else b"")
            except BadRequest as e:
                reply = error(e.code, e.message)
            except Exception as e:  # a simulator answers every request
                reply = error("internal", f"{op}: {type(e).__name__}: {e}")
            query.reply(query.key_expr, reply)
        return callback

    # The Zenoh settings docs/protocol.md asks for: peer mode, no multicast
    # scouting, connect to the runtime. Zenoh's default reconnect delays
    # are kept: hetbo's discovery waits for them.
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    conf.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
    session = zenoh.open(conf)
    keep = [session.declare_queryable(f"hetbo/sim/{name}/{instance}/{op}", queryable(op))
            for op in ("describe", "reset", "step", "rollout")]
    keep.append(session.liveliness().declare_token(f"hetbo/alive/{name}/{instance}"))
    print(json.dumps({"ready": True, "name": name, "instance": instance}), flush=True)
    try:
        threading.Event().wait()
    except KeyboardInterrupt:
        pass
    finally:
        session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
