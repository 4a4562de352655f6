"""The frame codec of docs/protocol.md, version 1: encode, decode, check.

Frame: ``b"HB"``, u16 LE version, u32 LE header length H, H bytes of UTF-8
JSON header, then the arrays named in ``header["arrays"]`` as packed f64 LE.
Bulk arrays are decoded with ``numpy.frombuffer`` and encoded with
``ndarray.tobytes`` — never a per-element loop. :class:`StepReplyPacker`
writes the step replies of a lockstep server from a fixed template.
The Rust half of the codec is the ``hetbo-wire`` crate (rust/wire); both
are checked against the frames of tests/fixtures/wire.
"""

from __future__ import annotations

import json
import math
import struct
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: The two bytes that open every frame.
MAGIC = b"HB"
#: The protocol version this codec speaks.
VERSION = 1
_PREFIX = struct.Struct("<2sHI")

#: Error codes of docs/protocol.md §error.
ERROR_CODES = ("bad_frame", "version", "bad_request", "unsupported", "not_reset", "internal")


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


class StepReplyPacker:
    """Step reply frames of one simulator's shapes from a fixed template.

    A lockstep server answers a step per control step; the header differs
    only in its four values, so it is formatted from a template instead of
    through JSON, and the 8-byte prefix is cached per header length. The
    bytes are those :func:`encode` writes for the same values."""

    def __init__(self, nobs: int, nstate: int):
        self.nobs = nobs
        self.payload_len = 8 * (nobs + nstate)
        specs = _ENCODER.encode([["obs", [nobs]], ["state", [nstate]]])
        head = '{"op":"step","arrays":' + specs + ',"t":%r,'
        self._head = (head + '"reward":%b,"terminated":%b,"truncated":%b}').encode()
        self._head_plain = (head + '"reward":null,"terminated":false,"truncated":false}').encode()
        self._prefixes: dict[int, bytes] = {}

    def frame(self, t: float, reward: float | None, terminated: bool, truncated: bool, payload: bytes) -> bytes:
        """The frame of finite ``t`` and ``reward`` and ``payload``, the obs
        then the state as f64 LE (the caller checks its length and numbers)."""
        if reward is None and not terminated and not truncated:
            head = self._head_plain % t
        else:
            head = self._head % (t, b"null" if reward is None else b"%r" % float(reward),
                                 b"true" if terminated else b"false", b"true" if truncated else b"false")
        pre = self._prefixes.get(len(head))
        if pre is None:
            pre = self._prefixes[len(head)] = _PREFIX.pack(MAGIC, VERSION, len(head))
        return pre + head + payload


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
