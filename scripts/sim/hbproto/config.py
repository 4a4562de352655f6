"""The link's configuration as the bridges read it: pubsub.toml, the flags
every bridge shares, the PM QoS latency request and the Zenoh session."""

from __future__ import annotations

import argparse
import json
import os
import re
import struct
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

#: Default key expressions of docs/protocol.md §Key expressions.
DEFAULT_KEYS = {
    "describe": "hetbo/sim/{name}/{instance}/describe",
    "reset": "hetbo/sim/{name}/{instance}/reset",
    "step": "hetbo/sim/{name}/{instance}/step",
    "rollout": "hetbo/sim/{name}/{instance}/rollout",
    "liveliness": "hetbo/alive/{name}/{instance}",
}


def repo_root() -> Path:
    """The checkout this package lives in (scripts/sim/hbproto/ → ../../..)."""
    return Path(__file__).resolve().parents[3]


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


_NAME_RE = re.compile(r"^[A-Za-z0-9_\-]+$")


def check_name(name: str) -> str:
    """A name usable as one key-expression chunk."""
    if not _NAME_RE.match(name):
        raise SystemExit(f"--name {name!r}: use letters, digits, '_' and '-' only (it becomes a key chunk)")
    return name
