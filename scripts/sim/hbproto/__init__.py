"""hetbo wire protocol, version 1 (docs/protocol.md), for Python simulators.

The Python half of the contract whose Rust half is the `hetbo-wire` crate
(rust/wire) and `rust/link`, by job:

* :mod:`hbproto.wire` — the frame codec and request validation;
* :mod:`hbproto.config` — pubsub.toml, the bridges' shared flags, the Zenoh
  session;
* :mod:`hbproto.server` — the :class:`Simulator` a bridge implements and the
  queryable :class:`Server` that dispatches the four operations to it;
* :mod:`hbproto.client` — a small client used by tests and benchmarks.

A bridge in scripts/sim/ run as a script (``python scripts/sim/mujoco_bridge.py``)
imports this package as ``import hbproto``: Python puts a script's own
directory first on the module path. Everything a bridge or test uses is
re-exported here.
"""

from .client import Client, find_instances, now
from .config import (DEFAULT_KEYS, LinkConfig, add_link_args, check_name, hold_cpu_latency, link_config_from_args,
                     load_config, open_session, repo_root)
from .server import Server, Simulator, _finite_reply, serve_forever, timing_line
from .wire import (ERROR_CODES, MAGIC, VERSION, Frame, ProtocolError, RemoteError, StepReplyPacker, check_arrays,
                   check_fields, decode, encode, encode_error, parse_options, parse_seed)

__all__ = [
    "Client", "find_instances", "now",
    "DEFAULT_KEYS", "LinkConfig", "add_link_args", "check_name", "hold_cpu_latency", "link_config_from_args",
    "load_config", "open_session", "repo_root",
    "Server", "Simulator", "_finite_reply", "serve_forever", "timing_line",
    "ERROR_CODES", "MAGIC", "VERSION", "Frame", "ProtocolError", "RemoteError", "StepReplyPacker", "check_arrays",
    "check_fields", "decode", "encode", "encode_error", "parse_options", "parse_seed",
]
