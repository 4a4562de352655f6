"""hbproto's codec against the golden frames of tests/fixtures/wire
(docs/protocol.md §Golden frames): every frame decodes to what frames.json
describes, or is rejected with its code, and the Python encoders write
exactly the frames they are listed for. rust/wire/tests/golden.rs checks
hetbo-wire against the same files."""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path

import numpy as np
import pytest

import hbproto
from hbproto.wire import check_arrays, decode, encode

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "wire"
DOC = json.loads((FIXTURES / "frames.json").read_text(encoding="utf-8"))
FRAMES = DOC["frames"]
_SPECIAL = {"NaN": math.nan, "inf": math.inf, "-inf": -math.inf}


def _bits(vals) -> list[int]:
    """The f64 bit patterns of described values, so -0.0 and NaN compare."""
    return [struct.unpack("<Q", struct.pack("<d", _SPECIAL[v] if isinstance(v, str) else float(v)))[0] for v in vals]


def _same(a, b) -> bool:
    """Equal JSON values, ints and floats alike (1 == 1.0), types otherwise strict."""
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return a == b
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(map(_same, a, b))
    return a == b


def test_the_fixtures_are_those_generate_writes():
    import subprocess
    import sys
    r = subprocess.run([sys.executable, str(FIXTURES / "generate.py"), "--check"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("f", [f for f in FRAMES if "reject" not in f], ids=lambda f: f["file"])
def test_golden_frame_decodes_and_re_encodes(f):
    data = (FIXTURES / f["file"]).read_bytes()
    frame = decode(data)
    assert frame.op == f["op"]
    assert _same(frame.fields, f["fields"]), (frame.fields, f["fields"])
    assert frame.order == [n for n, _, _ in f["arrays"]]
    for name, shape, vals in f["arrays"]:
        a = frame.arrays[name]
        assert list(a.shape) == shape, name
        assert a.dtype == np.dtype("<f8")
        assert _bits(a.ravel().tolist()) == _bits(vals), name
    arrays = [(n, frame.arrays[n]) for n in frame.order]
    if "python" in f["encoded_by"]:
        assert encode(frame.op, frame.fields or None, arrays) == data
    else:
        # Another encoder's bytes: Python writes the same values its own way.
        assert decode(encode(frame.op, frame.fields or None, arrays)).fields.keys() == frame.fields.keys()
    if "python_packed" in f["encoded_by"]:
        (_, obs), (_, state) = arrays
        packer = hbproto.StepReplyPacker(obs.size, state.size)
        fl = frame.fields
        payload = obs.tobytes() + state.tobytes()
        assert packer.frame(float(fl["t"]), fl["reward"], fl["terminated"], fl["truncated"], payload) == data


@pytest.mark.parametrize("f", [f for f in FRAMES if "reject" in f and "python" in f["checked_by"]],
                         ids=lambda f: f["file"])
def test_golden_frame_is_rejected_with_its_code(f):
    data = (FIXTURES / f["file"]).read_bytes()
    with pytest.raises(hbproto.ProtocolError) as e:
        frame = decode(data)
        # What the simulator side checks of any request: finite numbers.
        check_arrays(frame, [(n, (None,) * len(frame.arrays[n].shape)) for n in frame.order])
    assert e.value.code == f["reject"], e.value
