"""The simulator side: the :class:`Simulator` a bridge implements and the
:class:`Server` that serves it on the four queryables of docs/protocol.md."""

from __future__ import annotations

import json
import math
import os
import secrets
import signal
import struct
import sys
import threading
import time
import traceback
from typing import Any, Callable

import numpy as np

from .config import DEFAULT_KEYS, LinkConfig
from .wire import (_PREFIX, Frame, ProtocolError, StepReplyPacker, _all_finite, check_arrays, check_fields,
                   decode, encode, encode_error, parse_options, parse_seed)

class Simulator:
    """What a bridge implements. All arrays are float64 numpy arrays.

    ``describe()`` returns the describe fields (without op/arrays). ``reset``
    returns ``(obs, state, t)``; ``step`` returns ``(obs, state, t, reward,
    terminated, truncated)``; ``rollout`` returns obs of shape (M, T, obs_dim).
    Raise :class:`ProtocolError` for a request the simulator refuses.
    """

    def describe(self) -> dict[str, Any]:
        raise NotImplementedError

    def reset(self, seed: int | None):
        raise NotImplementedError

    def step(self, action: np.ndarray):
        raise NotImplementedError

    def step_packed(self, action: tuple[float, ...]):
        """``step`` for the lockstep hot path: the action as Python floats,
        the result as ``(t, reward, terminated, truncated, payload)`` with
        ``payload`` the obs then the state as little-endian float64 bytes.

        A simulator that can produce the bytes without numpy's per-call
        overhead overrides this; the default packs what ``step`` returns."""
        obs, state, t, reward, term, trunc = self.step(np.array(action))
        payload = (np.ascontiguousarray(obs, dtype="<f8").tobytes()
                   + np.ascontiguousarray(state, dtype="<f8").tobytes())
        return t, reward, term, trunc, payload

    def native_step(self, server: "Server", timing: list[float] | None):
        """A native callable to declare as the step queryable's callback
        instead of the Python one, or None. It must answer every request as
        ``server.handle("step", ...)`` would (it may hand requests to it)."""
        return None

    def rollout(self, state: np.ndarray, controls: np.ndarray) -> np.ndarray:
        raise ProtocolError("unsupported", "rollout: this simulator does not serve rollouts")

    def options(self, op: str, options: dict[str, Any]) -> None:
        """The experiment's ``zenoh{ options = {…} }``, with every describe
        and reset request (``op``) that carries them, before the reset.
        A simulator takes the options it knows and raises ``bad_request``
        for any other; this default takes none."""
        if options:
            raise ProtocolError("bad_request", f"{op}: this simulator takes no options (got "
                                f"{', '.join(sorted(options))}); remove them from the experiment's zenoh{{…}}")

    def close(self) -> None:
        pass


def timing_line(channel: str, seconds: list[float]) -> str:
    """The ``HETBO_BRIDGE_TIMING`` log line of one channel's callback times."""
    ts = sorted(seconds)
    q = lambda p: ts[round(p * (len(ts) - 1))] * 1e6  # noqa: E731
    return (f"timing {channel}: n={len(ts)} median {q(0.5):.1f} us p90 {q(0.9):.1f} us p99 {q(0.99):.1f} us"
            " (callback entry to reply sent)")


class Server:
    """Serves a :class:`Simulator` on the four queryables + a liveliness token.

    Every request is answered: a valid one with its reply, anything else with
    an ``error`` frame; the server keeps serving after errors. Requests are
    handled one at a time (a lock), so a step never races a reset.
    """

    def __init__(self, sim: Simulator, session, cfg: LinkConfig, name: str, instance: str | None = None,
                 log: Callable[[str], None] | None = None):
        self.sim = sim
        self.session = session
        self.cfg = cfg
        self.name = name
        self.instance = instance or secrets.token_hex(4)
        self.log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
        self.lock = threading.Lock()
        self.is_reset = False
        self.desc = dict(sim.describe())
        self.desc["name"] = name
        self.desc["instance"] = self.instance
        self._queryables = []
        self._token = None
        # Step fast path: the exact header bytes of the last well-formed step
        # request, learnt from the general decoder. A request whose first
        # bytes and length match them has been validated already bar its
        # numbers, so a control loop pays for neither JSON nor the checks.
        self._step_req: tuple[bytes, int] | None = None  # (header bytes, frame length)
        # HETBO_BRIDGE_TIMING=1: time every request in its callback (entry to
        # reply sent) and log the quantiles per channel when serving stops.
        self._timing: dict[str, list[float]] | None = {} if os.environ.get("HETBO_BRIDGE_TIMING") else None
        # The fast path's fixed parts: the action and payload layouts and the
        # reply frames' template (wire.StepReplyPacker).
        nu, nobs, nst = (int(self.desc[k]) for k in ("action_dim", "obs_dim", "state_dim"))
        self._unpack_action = struct.Struct(f"<{nu}d").unpack_from
        self._unpack_payload = struct.Struct(f"<{nobs + nst}d").unpack
        self._payload_len = 8 * (nobs + nst)
        self._nobs = nobs
        self._step_frame = StepReplyPacker(nobs, nst).frame

    def keys(self) -> dict[str, str]:
        return {ch: self.cfg.key(ch, self.name, self.instance) for ch in DEFAULT_KEYS}

    def start(self) -> None:
        keys = self.keys()
        for op in ("describe", "reset", "step", "rollout"):
            handler = None
            if op == "step":
                timing = None if self._timing is None else self._timing.setdefault(op, [])
                handler = self.sim.native_step(self, timing)
            self._queryables.append(self.session.declare_queryable(keys[op], handler or self._make_handler(op)))
        self._token = self.session.liveliness().declare_token(keys["liveliness"])

    def stop(self) -> None:
        for ch, ts in sorted((self._timing or {}).items()):
            if ts:
                self.log(timing_line(ch, ts))
        for q in self._queryables:
            q.undeclare()
        self._queryables.clear()
        if self._token is not None:
            self._token.undeclare()
            self._token = None

    def _make_handler(self, channel: str):
        timing = None if self._timing is None else self._timing.setdefault(channel, [])

        def handler(query):
            t0 = time.perf_counter() if timing is not None else 0.0
            try:
                payload = query.payload
                data = payload.to_bytes() if payload is not None else b""
                reply = self.handle(channel, data)
            except Exception as e:  # never let a request kill the callback thread
                reply = encode_error("internal", f"{channel}: {type(e).__name__}: {e}")
            try:
                query.reply(query.key_expr, reply)
            except Exception as e:
                self.log(f"{channel}: could not send reply: {e}")
            if timing is not None:
                timing.append(time.perf_counter() - t0)
        return handler

    def _internal_error(self, message: str) -> bytes:
        """An ``internal`` error reply (for native handlers)."""
        return encode_error("internal", message)

    def handle(self, channel: str, data: bytes) -> bytes:
        """Decodes, validates and dispatches one request; returns the reply frame."""
        fast = self._step_req
        if channel == "step" and fast is not None and len(data) == fast[1] and data.startswith(fast[0]):
            head = fast[0]
            try:
                return self._fast_step(data, len(head))
            except ProtocolError as e:
                return encode_error(e.code, e.message)
            except Exception as e:
                self.log(f"{channel}: internal error\n{traceback.format_exc()}")
                return encode_error("internal", f"{channel}: {type(e).__name__}: {e}")
        try:
            frame = decode(data)
            if frame.op != channel:
                raise ProtocolError("bad_request", f"request with op {frame.op!r} sent to the {channel} key")
            with self.lock:
                return self._dispatch(frame, data)
        except ProtocolError as e:
            return encode_error(e.code, e.message)
        except Exception as e:
            self.log(f"{channel}: internal error\n{traceback.format_exc()}")
            return encode_error("internal", f"{channel}: {type(e).__name__}: {e}")

    def _fast_step(self, data: bytes, hlen: int) -> bytes:
        # A lockstep server's callback runs on a CPU that has just woken, with
        # cold caches, where each numpy call costs 10-20 us; this path makes
        # none. Finiteness: x * 0.0 is 0.0 for finite x and NaN otherwise
        # (an overflowing sum of finite values falls through to the exact test).
        vals = self._unpack_action(data, hlen)
        if sum(vals) * 0.0 != 0.0 and not all(map(math.isfinite, vals)):
            i = next(i for i, v in enumerate(vals) if not math.isfinite(v))
            raise ProtocolError("bad_request", f"step: action has a non-finite number at index [{i}] ({vals[i]})")
        with self.lock:
            if not self.is_reset:
                raise ProtocolError("not_reset", "step: the simulator has not been reset; send a reset request first")
            return self._packed_reply(*self.sim.step_packed(vals))

    def _packed_reply(self, t, reward, term, trunc, payload: bytes) -> bytes:
        """The step reply frame of what ``Simulator.step_packed`` returned;
        the header from a fixed template."""
        if len(payload) != self._payload_len:
            raise ProtocolError("internal", f"step: the simulator returned {len(payload) // 8} obs and state "
                                f"numbers, its description says {self._payload_len // 8}")
        t = float(t)
        r = 0.0 if reward is None else float(reward)
        if (sum(self._unpack_payload(payload)) + t + r) * 0.0 != 0.0:
            n = self._nobs
            _finite_reply("step", obs=np.frombuffer(payload, "<f8", n), reward=reward,
                          state=np.frombuffer(payload, "<f8", offset=8 * n))
            if not math.isfinite(t):
                raise ProtocolError("internal", f"step: the simulation produced a non-finite time {t}")
        return self._step_frame(t, reward, term, trunc, payload)

    def _dispatch(self, frame: Frame, data: bytes) -> bytes:
        d = self.desc
        if frame.op == "describe":
            check_fields(frame, {"options"}, set())
            check_arrays(frame, [])
            self.sim.options("describe", parse_options(frame))
            return encode("describe", {k: v for k, v in d.items()})
        if frame.op == "reset":
            check_fields(frame, {"seed", "options"}, {"seed"})
            check_arrays(frame, [])
            seed = parse_seed(frame)
            self.sim.options("reset", parse_options(frame))
            obs, state, t = self.sim.reset(seed)
            _finite_reply("reset", obs=obs, state=state)
            self.is_reset = True
            return encode("reset", {"t": float(t)}, [("obs", obs), ("state", state)])
        if frame.op == "step":
            check_fields(frame, set(), set())
            check_arrays(frame, [("action", (d["action_dim"],))])
            if not self.is_reset:
                raise ProtocolError("not_reset", "step: the simulator has not been reset; send a reset request first")
            # The simulator's plain step, packed by the base class: the fast
            # path's step_packed is checked against it (tests/python).
            reply = self._packed_reply(*Simulator.step_packed(self.sim, frame.arrays["action"]))
            if not frame.fields:
                self._step_req = (bytes(data[:8 + _PREFIX.unpack_from(data, 0)[2]]), len(data))
            return reply
        if frame.op == "rollout":
            check_fields(frame, set(), set())
            if not d.get("rollout", False):
                # Explain the reason the simulator gave at describe time when it has one.
                raise ProtocolError("unsupported", self.sim.rollout_unsupported_reason()
                                    if hasattr(self.sim, "rollout_unsupported_reason")
                                    else "rollout: this simulator does not serve rollouts")
            check_arrays(frame, [("state", (d["state_dim"],)), ("controls", (None, None, d["action_dim"]))])
            m, t, nu = frame.arrays["controls"].shape
            if m == 0 or t == 0:
                raise ProtocolError("bad_request", f"rollout: controls have shape [{m}, {t}, {nu}]: "
                                    "M (rollouts) and T (horizon) must be ≥ 1")
            obs = self.sim.rollout(frame.arrays["state"], frame.arrays["controls"])
            _finite_reply("rollout", obs=obs)
            return encode("rollout", None, [("obs", obs)])
        raise ProtocolError("bad_request", f"unknown op {frame.op!r}")


def _finite_reply(op: str, **arrays) -> None:
    """Replies carry finite numbers only (docs/protocol.md): a diverged
    simulation is reported as an ``internal`` error instead."""
    for name, a in arrays.items():
        if a is None:
            continue
        a = np.asarray(a, dtype=float)
        if a.size and not _all_finite(a):
            raise ProtocolError("internal", f"{op}: the simulation produced a non-finite {name} "
                                f"(it diverged); reset it")


def serve_forever(server: Server, ready_extra: dict[str, Any] | None = None) -> None:
    """Starts the server, prints one ``ready`` JSON line on stdout, waits for SIGINT/SIGTERM."""
    stop = threading.Event()

    def on_signal(signum, _frame):
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    server.start()
    info = {"ready": True, "name": server.name, "instance": server.instance, "keys": server.keys(),
            "pid": os.getpid()}
    if ready_extra:
        info.update(ready_extra)
    print(json.dumps(info), flush=True)
    try:
        while not stop.wait(0.5):
            pass
    finally:
        server.stop()
        server.sim.close()
        server.session.close()
