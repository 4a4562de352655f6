"""A lockstep client of one simulator instance (tests, benchmarks) and
liveliness discovery; the runtime's own client is rust/link."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from .config import DEFAULT_KEYS, LinkConfig
from .wire import Frame, ProtocolError, RemoteError, decode, encode

class Client:
    """Lockstep client of one simulator instance."""

    def __init__(self, session, cfg: LinkConfig, name: str, instance: str, timeout: float = 10.0):
        self.session = session
        self.timeout = timeout
        self.keys = {ch: cfg.key(ch, name, instance) for ch in DEFAULT_KEYS}

    def request_raw(self, channel: str, payload: bytes, timeout: float | None = None) -> bytes:
        replies = self.session.get(self.keys[channel], payload=payload,
                                   timeout=self.timeout if timeout is None else timeout)
        for reply in replies:
            if reply.ok is not None:
                return reply.ok.payload.to_bytes()
            raise RemoteError(channel, "zenoh", reply.err.payload.to_string())
        raise TimeoutError(f"{channel}: no reply from {self.keys[channel]} within {self.timeout} s")

    def request(self, channel: str, fields=None, arrays=None) -> Frame:
        f = decode(self.request_raw(channel, encode(channel, fields, arrays)))
        if f.op == "error":
            raise RemoteError(channel, f.fields.get("code", "?"), f.fields.get("message", ""))
        if f.op != channel:
            raise ProtocolError("bad_frame", f"{channel}: reply has op {f.op!r}")
        return f

    def describe(self, options: dict[str, Any] | None = None) -> dict[str, Any]:
        return self.request("describe", {"options": options} if options else None).fields

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> Frame:
        return self.request("reset", {"seed": seed, **({"options": options} if options else {})})

    def step(self, action) -> Frame:
        return self.request("step", None, [("action", np.asarray(action, dtype=float).reshape(-1))])

    def rollout(self, state, controls) -> np.ndarray:
        f = self.request("rollout", None, [("state", np.asarray(state, dtype=float)),
                                           ("controls", np.asarray(controls, dtype=float))])
        return f.arrays["obs"]


def find_instances(session, name: str, timeout: float = 2.0) -> list[str]:
    """Instance ids of live simulators called ``name`` (liveliness query)."""
    out = []
    for reply in session.liveliness().get(f"hetbo/alive/{name}/*", timeout=timeout):
        if reply.ok is not None:
            out.append(str(reply.ok.key_expr).rsplit("/", 1)[-1])
    return out


def now() -> float:
    return time.perf_counter()
