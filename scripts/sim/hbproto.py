"""hetbo wire protocol, version 1 (docs/protocol.md), for Python simulators.

This module is the Python half of the contract whose Rust half is
`rust/link`: the frame codec, request validation, the Zenoh session and key
configuration (pubsub.toml), a queryable server that dispatches the four
operations to a simulator object, and a small client used by tests and
benchmarks.

Frame: ``b"HB"``, u16 LE version, u32 LE header length H, H bytes of UTF-8
JSON header, then the arrays named in ``header["arrays"]`` as packed f64 LE.
Bulk arrays are decoded with ``numpy.frombuffer`` and encoded with
``ndarray.tobytes`` — never a per-element loop.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import secrets
import signal
import struct
import sys
import threading
import time
import tomllib
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

MAGIC = b"HB"
VERSION = 1
_PREFIX = struct.Struct("<2sHI")

#: Error codes of docs/protocol.md §error.
ERROR_CODES = ("bad_frame", "version", "bad_request", "unsupported", "not_reset", "internal")

#: Default key expressions of docs/protocol.md §Key expressions.
DEFAULT_KEYS = {
    "describe": "hetbo/sim/{name}/{instance}/describe",
    "reset": "hetbo/sim/{name}/{instance}/reset",
    "step": "hetbo/sim/{name}/{instance}/step",
    "rollout": "hetbo/sim/{name}/{instance}/rollout",
    "liveliness": "hetbo/alive/{name}/{instance}",
}


class ProtocolError(Exception):
    """A request or reply that breaks the protocol; becomes an ``error`` reply."""

    def __init__(self, code: str, message: str):
        assert code in ERROR_CODES, code
        super().__init__(f"{code}: {message}")
        self.code = code
        self.message = message


class RemoteError(Exception):
    """An ``error`` reply received by :class:`Client`."""

    def __init__(self, op: str, code: str, message: str):
        super().__init__(f"{op}: remote error {code}: {message}")
        self.op = op
        self.code = code
        self.message = message


# --------------------------------------------------------------------------
# Frame codec


@dataclass
class Frame:
    """A decoded frame: the JSON header (without ``arrays``) and the arrays."""

    op: str
    fields: dict[str, Any]
    arrays: dict[str, np.ndarray]
    order: list[str] = field(default_factory=list)


def _reject_constant(name: str) -> float:
    raise ValueError(f"non-finite number {name} in header (JSON has no NaN/Infinity)")


# One decoder/encoder each, made once: building them per call costs more
# than the (small) headers take to parse.
_DECODER = json.JSONDecoder(parse_constant=_reject_constant)
_ENCODER = json.JSONEncoder(separators=(",", ":"), allow_nan=False)


# A control loop sends the same few headers over and over (every step
# request of an episode has the same one), so both directions cache what
# does not change: the JSON of an array list, and the parsed form of a
# request header without fields. A step round trip is then bounded by the
# simulator, not by JSON.
_SPECS_JSON: dict[tuple, str] = {}
_HEADER_CACHE: dict[bytes, tuple[str, list[tuple[str, tuple[int, ...], int]], int]] = {}
_CACHE_MAX = 256


def _field_json(v: Any) -> str | None:
    """JSON of a scalar header value exactly as the encoder writes it, or None."""
    t = type(v)
    if t is float:
        # float.__repr__ is what json uses; non-finite is refused by the encoder.
        return repr(v) if math.isfinite(v) else None
    if t is bool:
        return "true" if v else "false"
    if v is None:
        return "null"
    if t is int:
        return str(v)
    return None


def encode(op: str, fields: dict[str, Any] | None = None,
           arrays: list[tuple[str, np.ndarray]] | None = None) -> bytes:
    """Encodes one frame. ``arrays`` are written in order as f64 LE."""
    blobs = []
    specs = []
    for name, a in arrays or ():
        a = np.ascontiguousarray(a, dtype="<f8")
        specs.append((name, a.shape))
        blobs.append(a.tobytes())
    key = tuple(specs)
    specs_json = _SPECS_JSON.get(key)
    if specs_json is None:
        specs_json = _ENCODER.encode([[n, list(sh)] for n, sh in specs])
        if len(_SPECS_JSON) < _CACHE_MAX:
            _SPECS_JSON[key] = specs_json
    parts = [f'{{"op":{_ENCODER.encode(op)},"arrays":{specs_json}']
    if fields:
        for k, v in fields.items():
            if k in ("op", "arrays"):
                raise ValueError(f"header field {k!r} is reserved")
            j = _field_json(v)
            if j is None:
                j = _ENCODER.encode(v)  # lists, strings, dicts; raises on NaN
            parts.append(f",{_ENCODER.encode(k)}:{j}")
    parts.append("}")
    hbytes = "".join(parts).encode("utf-8")
    return b"".join([_PREFIX.pack(MAGIC, VERSION, len(hbytes)), hbytes, *blobs])


def encode_error(code: str, message: str) -> bytes:
    """An ``error`` frame."""
    return encode("error", {"code": code, "message": message})


def _parse_header(raw: bytes) -> tuple[str, dict[str, Any], list[tuple[str, tuple[int, ...], int]], int]:
    try:
        header = _DECODER.decode(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as e:
        raise ProtocolError("bad_frame", f"header is not valid UTF-8 JSON: {e}") from None
    if not isinstance(header, dict):
        raise ProtocolError("bad_frame", f"header is a JSON {type(header).__name__}, expected an object")
    op = header.pop("op", None)
    if not isinstance(op, str):
        raise ProtocolError("bad_frame", "header has no string field 'op'")
    specs = header.pop("arrays", None)
    if not isinstance(specs, list):
        raise ProtocolError("bad_frame", f"{op}: header has no list field 'arrays'")
    shapes = []
    seen = set()
    total = 0
    for i, spec in enumerate(specs):
        if (not isinstance(spec, list) or len(spec) != 2 or not isinstance(spec[0], str)
                or not isinstance(spec[1], list)
                or not all(isinstance(d, int) and not isinstance(d, bool) and d >= 0 for d in spec[1])):
            raise ProtocolError("bad_frame", f"{op}: arrays[{i}] is {json.dumps(spec)}, expected [name, [non-negative ints]]")
        name, shape = spec
        if name in seen:
            raise ProtocolError("bad_frame", f"{op}: array {name!r} is declared twice")
        seen.add(name)
        n = math.prod(shape)
        shapes.append((name, tuple(shape), n))
        total += n
    return op, header, shapes, total


def decode(buf: bytes | bytearray | memoryview) -> Frame:
    """Decodes one frame, checking magic, version, header and payload length.

    Raises :class:`ProtocolError` with code ``bad_frame`` or ``version``.
    """
    mv = memoryview(buf)
    if mv.nbytes < _PREFIX.size:
        raise ProtocolError("bad_frame", f"frame is {mv.nbytes} bytes, shorter than the 8-byte prefix")
    magic, version, hlen = _PREFIX.unpack_from(mv, 0)
    if magic != MAGIC:
        raise ProtocolError("bad_frame", f"frame starts with {bytes(magic)!r}, expected magic b'HB'")
    if version != VERSION:
        raise ProtocolError("version", f"frame has protocol version {version}, this simulator speaks version {VERSION}")
    if _PREFIX.size + hlen > mv.nbytes:
        raise ProtocolError("bad_frame", f"header length {hlen} runs past the end of the {mv.nbytes}-byte frame")
    raw = bytes(mv[8:8 + hlen])
    hit = _HEADER_CACHE.get(raw)
    if hit is not None:
        op, shapes, total = hit
        fields: dict[str, Any] = {}
    else:
        op, fields, shapes, total = _parse_header(raw)
        # Only headers without fields repeat verbatim (a reset's seed changes).
        if not fields and len(_HEADER_CACHE) < _CACHE_MAX:
            _HEADER_CACHE[raw] = (op, shapes, total)
    offset = 8 + hlen
    if mv.nbytes - offset != 8 * total:
        raise ProtocolError(
            "bad_frame",
            f"{op}: payload is {mv.nbytes - offset} bytes but the arrays declare {8 * total} bytes")
    arrays: dict[str, np.ndarray] = {}
    for name, shape, n in shapes:
        arrays[name] = np.frombuffer(mv, dtype="<f8", count=n, offset=offset).reshape(shape)
        offset += 8 * n
    return Frame(op=op, fields=fields, arrays=arrays, order=[name for name, _, _ in shapes])


# --------------------------------------------------------------------------
# Request validation (simulator side)


def check_fields(frame: Frame, allowed: set[str], required: set[str]) -> None:
    """Rejects unknown and missing header fields for ``frame.op``."""
    unknown = sorted(set(frame.fields) - allowed)
    if unknown:
        raise ProtocolError("bad_request", f"{frame.op}: unknown header field(s) {', '.join(map(repr, unknown))}"
                            f" (allowed: {', '.join(sorted(allowed | {'op', 'arrays'}))})")
    missing = sorted(required - set(frame.fields))
    if missing:
        raise ProtocolError("bad_request", f"{frame.op}: missing header field(s) {', '.join(map(repr, missing))}")


def check_arrays(frame: Frame, expected: list[tuple[str, tuple[int | None, ...]]]) -> None:
    """Checks array names, order and shapes; ``None`` in a shape matches any size.

    Also rejects non-finite numbers (action, state and controls arrays must be finite).
    """
    names = [n for n, _ in expected]
    if frame.order != names:
        raise ProtocolError("bad_request", f"{frame.op}: arrays are {frame.order}, expected {names}")
    for name, shape in expected:
        got = frame.arrays[name].shape
        if len(got) != len(shape) or any(s is not None and s != g for s, g in zip(shape, got)):
            want = [("*" if s is None else s) for s in shape]
            raise ProtocolError("bad_request", f"{frame.op}: {name} has shape {list(got)}, expected {want}")
        a = frame.arrays[name]
        if a.size and not _all_finite(a):
            bad = np.argwhere(~np.isfinite(a))[0].tolist()
            raise ProtocolError("bad_request", f"{frame.op}: {name} has a non-finite number at index {bad}"
                                f" ({float(a[tuple(bad)])})")


def _all_finite(a: np.ndarray) -> bool:
    # Small arrays (actions) are checked faster in Python than through numpy's
    # reduction machinery; large ones vectorised.
    if a.size <= 32:
        return all(map(math.isfinite, a.ravel().tolist()))
    return bool(np.isfinite(a).all())


def parse_options(frame: Frame) -> dict[str, Any]:
    """The ``options`` of a describe or reset request (absent: none): an
    object of numbers, strings and booleans."""
    opts = frame.fields.get("options", {})
    if not isinstance(opts, dict):
        raise ProtocolError("bad_request", f"{frame.op}: options is {json.dumps(opts)}, expected an object")
    for k, v in opts.items():
        if not isinstance(v, (int, float, str, bool)):
            raise ProtocolError("bad_request", f"{frame.op}: options.{k} is {json.dumps(v)}: an option is a "
                                "number, a string or a boolean")
    return opts


def parse_seed(frame: Frame) -> int | None:
    """The ``seed`` of a reset request: an unsigned 64-bit integer or null."""
    seed = frame.fields["seed"]
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**64:
        raise ProtocolError("bad_request", f"reset: seed is {json.dumps(seed)}, expected an unsigned 64-bit integer or null")
    return seed


# --------------------------------------------------------------------------
# Configuration: pubsub.toml and command-line flags


def repo_root() -> Path:
    return Path(__file__).resolve().parents[2]


@dataclass
class LinkConfig:
    """Zenoh session settings, key templates and timeouts (pubsub.toml)."""

    mode: str = "peer"
    connect: list[str] = field(default_factory=lambda: ["tcp/127.0.0.1:7447"])
    listen: list[str] = field(default_factory=lambda: ["tcp/127.0.0.1:0"])
    multicast: bool = False
    gossip: bool = True
    retry_init_ms: int = 100
    retry_max_ms: int = 1000
    cpu_dma_latency_us: int | None = None
    keys: dict[str, str] = field(default_factory=lambda: dict(DEFAULT_KEYS))
    timeouts_ms: dict[str, int] = field(default_factory=lambda: {
        "describe_ms": 2000, "reset_ms": 5000, "step_ms": 2000, "rollout_ms": 5000, "discovery_ms": 5000})

    def key(self, channel: str, name: str, instance: str) -> str:
        return self.keys[channel].format(name=name, instance=instance)


def load_config(path: str | os.PathLike | None, role: str = "simulator") -> LinkConfig:
    """Reads pubsub.toml (the link's file, documented inline there).

    ``path=None`` reads <repo>/pubsub.toml when it exists, else uses the same
    defaults. The bridges take the ``[session.<role>]`` endpoints, ``[keys]``
    and ``[timeouts]``; a malformed file is an error naming the field.
    """
    cfg = LinkConfig()
    if path is None:
        default = repo_root() / "pubsub.toml"
        if not default.exists():
            return cfg
        path = default
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SystemExit(f"config: {path} does not exist") from None
    except tomllib.TOMLDecodeError as e:
        raise SystemExit(f"config: {path} is not valid TOML: {e}") from None

    def bad(field_: str, want: str):
        raise SystemExit(f"config: {path}: {field_} must be {want}")

    sess = raw.get("session", {})
    if not isinstance(sess, dict):
        bad("[session]", "a table")
    if "mode" in sess:
        if sess["mode"] not in ("peer", "client"):
            bad("session.mode", '"peer" or "client" (through a Zenoh router, docs/cluster.md)')
        cfg.mode = sess["mode"]
    for key, attr in (("multicast_scouting", "multicast"), ("gossip_scouting", "gossip")):
        if key in sess:
            if not isinstance(sess[key], bool):
                bad(f"session.{key}", "true or false")
            setattr(cfg, attr, sess[key])
    for key, attr in (("connect_retry_init_ms", "retry_init_ms"), ("connect_retry_max_ms", "retry_max_ms")):
        if key in sess:
            if not isinstance(sess[key], int) or sess[key] <= 0:
                bad(f"session.{key}", "a positive integer")
            setattr(cfg, attr, sess[key])
    if "cpu_dma_latency_us" in sess:
        v = sess["cpu_dma_latency_us"]
        if not isinstance(v, int) or isinstance(v, bool) or not 0 <= v <= 2**31 - 1:
            bad("session.cpu_dma_latency_us", "an integer number of µs between 0 and 2147483647")
        cfg.cpu_dma_latency_us = v
    ep = sess.get(role, {})
    if not isinstance(ep, dict):
        bad(f"[session.{role}]", "a table")
    for key in ("connect", "listen"):
        v = ep.get(key)
        if v is not None:
            if not isinstance(v, list) or not all(isinstance(e, str) for e in v):
                bad(f"session.{role}.{key}", "a list of endpoint strings")
            setattr(cfg, key, list(v))
    keys = raw.get("keys", {})
    if not isinstance(keys, dict):
        bad("[keys]", "a table")
    for ch in DEFAULT_KEYS:
        v = keys.get(ch)
        if v is not None:
            if not isinstance(v, str):
                bad(f"keys.{ch}", "a string")
            cfg.keys[ch] = v
    tmo = raw.get("timeouts", {})
    if not isinstance(tmo, dict):
        bad("[timeouts]", "a table")
    for k in cfg.timeouts_ms:
        if k in tmo:
            if not isinstance(tmo[k], int) or not 1 <= tmo[k] <= 3_600_000:
                bad(f"timeouts.{k}", "an integer between 1 and 3600000")
            cfg.timeouts_ms[k] = tmo[k]
    return cfg


def add_link_args(p: argparse.ArgumentParser) -> None:
    """Flags shared by every bridge."""
    p.add_argument("--config", help="pubsub.toml to read (default: <repo>/pubsub.toml if it exists)")
    p.add_argument("--connect", action="append", default=None, metavar="ENDPOINT",
                   help="replace the connect endpoints (default session.simulator.connect, "
                        "tcp/127.0.0.1:7447: the runtime); repeatable")
    p.add_argument("--listen", action="append", default=None, metavar="ENDPOINT",
                   help="replace the listen endpoints (default session.simulator.listen, "
                        "tcp/127.0.0.1:0); repeatable")
    p.add_argument("--name", help="plant/model name used in the key expressions")
    p.add_argument("--instance", help="instance id in the key expressions (default: random 8 hex digits)")


def link_config_from_args(args: argparse.Namespace) -> LinkConfig:
    cfg = load_config(args.config)
    # An empty value (--connect=) clears the list: e.g. a bridge that only listens.
    if args.connect is not None:
        cfg.connect = [e for e in args.connect if e]
    if args.listen is not None:
        cfg.listen = [e for e in args.listen if e]
    if cfg.mode == "client" and cfg.listen:
        raise SystemExit(f'config: session.mode = "client": a client does not listen; '
                         f'session.simulator.listen must be [] (it is {cfg.listen})')
    return cfg


_CPU_LATENCY: list = []  # [fd, µs] of the request this process holds


def hold_cpu_latency(us: int) -> None:
    """Holds a PM QoS CPU wake-up latency request of ``us`` µs until exit
    (``session.cpu_dma_latency_us`` in pubsub.toml; as rust/link's latency
    module). The lowest request of the process wins."""
    if _CPU_LATENCY and _CPU_LATENCY[1] <= us:
        return
    path = "/dev/cpu_dma_latency"
    try:
        fd = os.open(path, os.O_WRONLY)
        os.write(fd, struct.pack("=i", us))
    except OSError as e:
        raise SystemExit(f"config: session.cpu_dma_latency_us = {us}: cannot write {path} ({e}); run as "
                         f"root, grant write access (a udev rule), or remove the setting from pubsub.toml") from None
    if _CPU_LATENCY:
        os.close(_CPU_LATENCY[0])
    _CPU_LATENCY[:] = [fd, us]


def open_session(cfg: LinkConfig):
    """One Zenoh peer session on explicit endpoints, multicast scouting off."""
    import zenoh

    if cfg.cpu_dma_latency_us is not None:
        hold_cpu_latency(cfg.cpu_dma_latency_us)

    zc = zenoh.Config()
    zc.insert_json5("mode", json.dumps(cfg.mode))
    zc.insert_json5("scouting/multicast/enabled", json.dumps(cfg.multicast))
    zc.insert_json5("scouting/gossip/enabled", json.dumps(cfg.gossip))
    zc.insert_json5("connect/endpoints", json.dumps(cfg.connect))
    zc.insert_json5("listen/endpoints", json.dumps(cfg.listen))
    # As rust/link: retry connecting forever in the background, so a bridge
    # started before the runtime meets it once it listens.
    zc.insert_json5("connect/timeout_ms", "-1")
    zc.insert_json5("connect/exit_on_failure", "false")
    zc.insert_json5("connect/retry", json.dumps({"period_init_ms": cfg.retry_init_ms,
                                                 "period_max_ms": cfg.retry_max_ms,
                                                 "period_increase_factor": 2.0}))
    zc.insert_json5("listen/exit_on_failure", "true")
    if cfg.mode == "client":
        # As rust/link: without its router a client waits at most discovery_ms.
        zc.insert_json5("connect/timeout_ms", str(cfg.timeouts_ms["discovery_ms"]))
        zc.insert_json5("connect/exit_on_failure", "true")
    return zenoh.open(zc)


# --------------------------------------------------------------------------
# Server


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
        # The fast path's fixed parts: the action and reply layouts and the
        # reply header with its four values left open; prefixes by length.
        nu, nobs, nst = (int(self.desc[k]) for k in ("action_dim", "obs_dim", "state_dim"))
        self._unpack_action = struct.Struct(f"<{nu}d").unpack_from
        self._unpack_payload = struct.Struct(f"<{nobs + nst}d").unpack
        self._payload_len = 8 * (nobs + nst)
        self._nobs = nobs
        specs = _ENCODER.encode([["obs", [nobs]], ["state", [nst]]])
        head = '{"op":"step","arrays":' + specs + ',"t":%r,'
        self._fast_head = (head + '"reward":%b,"terminated":%b,"truncated":%b}').encode()
        self._fast_head_plain = (head + '"reward":null,"terminated":false,"truncated":false}').encode()
        self._prefixes: dict[int, bytes] = {}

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
        if reward is None and not term and not trunc:
            head = self._fast_head_plain % t
        else:
            head = self._fast_head % (t, b"null" if reward is None else b"%r" % r,
                                      b"true" if term else b"false", b"true" if trunc else b"false")
        pre = self._prefixes.get(len(head))
        if pre is None:
            pre = self._prefixes[len(head)] = _PREFIX.pack(MAGIC, VERSION, len(head))
        return pre + head + payload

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


# --------------------------------------------------------------------------
# Client (tests, benchmarks)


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


_NAME_RE = re.compile(r"^[A-Za-z0-9_\-]+$")


def check_name(name: str) -> str:
    """A name usable as one key-expression chunk."""
    if not _NAME_RE.match(name):
        raise SystemExit(f"--name {name!r}: use letters, digits, '_' and '-' only (it becomes a key chunk)")
    return name


def now() -> float:
    return time.perf_counter()
