#!/usr/bin/env python3
"""hetbo's simulated skid-steer robot: MuJoCo physics behind ROS 2 topics on Zenoh.

The robot (models/skid_steer.xml) subscribes to `cmd_vel`
(geometry_msgs/msg/Twist) and publishes `odom` (nav_msgs/msg/Odometry),
both CDR-encoded exactly as ROS 2 does, under either key convention:

  --keys bridge   zenoh-bridge-ros2dds: <namespace>/cmd_vel, <namespace>/odom
  --keys rmw      rmw_zenoh: <domain>/<namespace>/cmd_vel/<type>/<hash>, each
                  sample with rmw_zenoh's attachment (seq, stamp, GID)

Clocks:
  --clock wall --rate R   physics runs R times faster than real time (R = 1:
                          real time); odometry every 1/--odom-hz robot seconds
  --clock lockstep        each cmd_vel advances the robot by --period robot
                          seconds, then one odometry is published

Safety: a watchdog stops the robot (zero wheel speeds) when no cmd_vel arrived
for --cmd-timeout robot seconds (wall seconds divided by --rate), so a
controller that dies never leaves the robot driving. In lockstep mode, once the
watchdog fires the robot keeps simulating at --rate with zero command until
commands come back.

Localisation: --odom-delay N publishes the pose of N odometry periods ago (a
localiser's lag; in lockstep one period is one command), --odom-noise SXY
SYAW adds Gaussian noise of those standard deviations (m, rad) to the
published position and heading. The noise of an episode is a function of
--odom-seed and of the seed the reset query carries (hetbo sends the
episode's seed, decimal ASCII), so two controllers run on the same episode
seed see the same localisation error; a reset without a seed continues the
stream. Both default to 0: exact, immediate odometry. The
paper's robot was localised by a particle filter, whose lag and error are
what made MPPI unstable there.

Episode start: a queryable on <namespace>/hetbo/reset (--reset-key) puts the
robot back at its start pose and answers with the first Odometry (CDR).

Access control: --zenoh-config FILE loads a Zenoh JSON5 config (e.g. with
transport/auth/usrpwd or TLS); --usrpwd-dict FILE requires user/password
authentication of every peer (lines `user:password`).

Events are printed to stdout as JSON lines (ready, cmd, watchdog, reset,
odom_stopped, error) and flushed, for operators and tests.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import struct
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any, Sequence

Vec3 = Sequence[float]

# ---------------------------------------------------------------------------
# ROS 2 CDR (plain CDR, little-endian, 4-byte encapsulation header). Same
# rules as rust/robot/src/ros2.rs; both are checked against the rosbags fixtures
# in tests/ros2/.

CDR_LE = b"\x00\x01\x00\x00"
TWIST_DDS_TYPE = "geometry_msgs::msg::dds_::Twist_"
ODOMETRY_DDS_TYPE = "nav_msgs::msg::dds_::Odometry_"
TWIST_TYPE_HASH = "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a"
ODOMETRY_TYPE_HASH = "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0"


class CdrError(ValueError):
    """A payload that is not the expected CDR message."""


def _pad(buf_len_body: int, n: int) -> int:
    return (n - buf_len_body % n) % n


def _cdr_string(body: bytearray, s: str) -> bytearray:
    raw = s.encode("utf-8") + b"\x00"
    body += b"\x00" * _pad(len(body), 4)
    body += struct.pack("<I", len(raw)) + raw
    return body


def encode_twist(lin: Vec3, ang: Vec3) -> bytes:
    """geometry_msgs/msg/Twist from (x, y, z) linear and angular tuples."""
    return CDR_LE + struct.pack("<6d", *lin, *ang)


def decode_twist(payload: bytes) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(linear, angular) tuples from a Twist payload; CdrError if malformed."""
    if len(payload) < 4 or payload[0] != 0 or payload[1] not in (0, 1):
        raise CdrError(f"Twist: encapsulation header {payload[:4].hex()} is not plain CDR")
    body = payload[4:]
    if len(body) < 48 or len(body) > 55 or any(body[48:]):
        raise CdrError(f"Twist: body of {len(body)} bytes, expected 48")
    vals = struct.unpack("<6d" if payload[1] == 1 else ">6d", body[:48])
    return vals[:3], vals[3:]


def encode_odometry(sec: int, nanosec: int, frame_id: str, child_frame_id: str, pos: Vec3, quat: Sequence[float],
                    pose_cov: Sequence[float], lin: Vec3, ang: Vec3, twist_cov: Sequence[float]) -> bytes:
    """nav_msgs/msg/Odometry, field for field."""
    body = bytearray(struct.pack("<iI", sec, nanosec))
    body = _cdr_string(body, frame_id)
    body = _cdr_string(body, child_frame_id)
    body += b"\x00" * _pad(len(body), 8)
    body += struct.pack("<3d", *pos) + struct.pack("<4d", *quat)
    body += struct.pack("<36d", *pose_cov)
    body += struct.pack("<3d", *lin) + struct.pack("<3d", *ang)
    body += struct.pack("<36d", *twist_cov)
    return CDR_LE + bytes(body)


def encode_attachment(seq: int, stamp_ns: int, gid: bytes) -> bytes:
    """rmw_zenoh attachment: int64 seq, int64 stamp, LEB128 16, 16 GID bytes."""
    if len(gid) != 16:
        raise ValueError("GID must be 16 bytes")
    return struct.pack("<qq", seq, stamp_ns) + b"\x10" + bytes(gid)


def decode_attachment(b: bytes) -> tuple[int, int, bytes]:
    if len(b) != 33 or b[16] != 16:
        raise CdrError(f"rmw_zenoh attachment of {len(b)} bytes is not seq, stamp, 16-byte GID")
    seq, stamp = struct.unpack("<qq", b[:16])
    return seq, stamp, bytes(b[17:])


def topic_key(style: str, namespace: str, topic: str, dds_type: str, type_hash: str, domain: int = 0,
              prefix: str = "") -> str:
    fq = "/".join(p for p in (namespace.strip("/"), topic.strip("/")) if p)
    if style == "bridge":
        return "/".join(p for p in (prefix.strip("/"), fq) if p)
    if style == "rmw":
        return f"{domain}/{fq}/{dds_type}/{type_hash}"
    raise ValueError(f"unknown key style {style!r} (bridge or rmw)")


# ---------------------------------------------------------------------------
# The robot

WHEEL_RADIUS = 0.098  # m, models/skid_steer.xml
TRACK = 0.37  # m, nominal distance between left and right wheels


def emit(event: str, **fields: Any) -> None:
    fields["event"] = event
    fields["wall"] = time.time()
    sys.stdout.write(json.dumps(fields) + "\n")
    sys.stdout.flush()


@dataclass
class RobotState:
    """What the command, reset and main threads share, under the one lock."""

    #: The last (v, ω) command taken.
    cmd: tuple[float, float] = (0.0, 0.0)
    #: time.monotonic() of the last cmd_vel; None: none since start or reset.
    last_cmd_wall: float | None = None
    #: The wheels are stopped (at start, after a reset, after the watchdog).
    stopped: bool = True
    #: Sequence number of the last odometry (rmw_zenoh attachments).
    seq: int = 0
    #: Commands not yet stepped (lockstep clock).
    pending: int = 0
    #: --stop-odom-after has taken effect.
    odom_stopped: bool = False
    #: A reset moved robot time back: the main loop restarts its clock.
    reanchor: bool = False


class Robot:
    """MuJoCo skid-steer robot driven by (v, ω) commands."""

    def __init__(self, model_path: str, start: Sequence[float]):
        import mujoco
        import numpy as np

        self.mujoco, self.np = mujoco, np
        self.model = mujoco.MjModel.from_xml_path(model_path)
        self.data = mujoco.MjData(self.model)
        self.start = start
        self.sensor: dict[str, slice] = {}
        for name in ("pos", "quat", "body_vel", "body_gyro"):
            sid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SENSOR, name)
            if sid < 0:
                raise SystemExit(f"robot_sim: {model_path} has no sensor {name!r}")
            adr, dim = self.model.sensor_adr[sid], self.model.sensor_dim[sid]
            self.sensor[name] = slice(adr, adr + dim)
        self.reset()

    def reset(self) -> None:
        m, d = self.model, self.data
        self.mujoco.mj_resetData(m, d)
        x, y, yaw = self.start
        d.qpos[0:3] = [x, y, 0.14]
        d.qpos[3:7] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]  # MuJoCo: w x y z
        self.set_cmd(0.0, 0.0)
        self.mujoco.mj_forward(m, d)

    @property
    def time(self) -> float:
        return float(self.data.time)

    def set_cmd(self, v: float, w: float) -> None:
        # Naive skid-steer mixing with the nominal track: the slip the model
        # lacks is what makes the unicycle prediction inexact.
        left = (v - 0.5 * w * TRACK) / WHEEL_RADIUS
        right = (v + 0.5 * w * TRACK) / WHEEL_RADIUS
        self.data.ctrl[:] = [left, left, right, right]

    def advance(self, seconds: float) -> None:
        n = max(1, int(round(seconds / self.model.opt.timestep)))
        for _ in range(n):
            self.mujoco.mj_step(self.model, self.data)

    def odometry(self) -> tuple[list[float], tuple[float, float, float, float], list[float], list[float]]:
        sd = self.data.sensordata
        pos = [float(v) for v in sd[self.sensor["pos"]]]
        w, x, y, z = (float(v) for v in sd[self.sensor["quat"]])
        lin = [float(v) for v in sd[self.sensor["body_vel"]]]
        ang = [float(v) for v in sd[self.sensor["body_gyro"]]]
        return pos, (x, y, z, w), lin, ang


class OdometryChannel:
    """What the controller is told of the robot: each reading `delay`
    readings late, its position and heading with Gaussian noise of standard
    deviation `sigma_xy` (m) and `sigma_yaw` (rad). The twist is delayed too
    but not perturbed."""

    def __init__(self, delay: int, sigma_xy: float, sigma_yaw: float, seed: int):
        import numpy as np

        if delay < 0 or not (sigma_xy >= 0 and sigma_yaw >= 0):
            raise ValueError(f"odometry delay {delay} and noise ({sigma_xy}, {sigma_yaw}) must be >= 0")
        self.np = np
        self.delay, self.sigma_xy, self.sigma_yaw, self.seed = delay, sigma_xy, sigma_yaw, seed
        self.rng = np.random.default_rng(seed)
        self.line: list = []

    def reset(self, reading, episode: int | None = None):
        """A new episode: the delay line holds only the start reading; with
        an episode seed, the noise restarts from (seed, episode)."""
        if episode is not None:
            self.rng = self.np.random.default_rng([self.seed, episode])
        self.line = [reading] * self.delay
        return self.perturb(reading)

    def push(self, reading):
        """The reading to publish now that the robot reads `reading`."""
        self.line.append(reading)
        return self.perturb(self.line.pop(0))

    def perturb(self, reading):
        if self.sigma_xy == 0.0 and self.sigma_yaw == 0.0:
            return reading
        pos, (x, y, z, w), lin, ang = reading
        ex, ey = self.rng.normal(0.0, self.sigma_xy, 2) if self.sigma_xy > 0 else (0.0, 0.0)
        e = float(self.rng.normal(0.0, self.sigma_yaw)) if self.sigma_yaw > 0 else 0.0
        # Heading error: the reading's rotation followed by a turn of e about z.
        c, s = math.cos(e / 2), math.sin(e / 2)
        quat = (c * x - s * y, c * y + s * x, c * z + s * w, c * w - s * z)
        return [pos[0] + float(ex), pos[1] + float(ey), *pos[2:]], quat, lin, ang


def zenoh_config(args: argparse.Namespace) -> Any:
    import zenoh

    if args.zenoh_config:
        conf = zenoh.Config.from_file(args.zenoh_config)
    else:
        conf = zenoh.Config()
        conf.insert_json5("mode", '"peer"')
        conf.insert_json5("scouting/multicast/enabled", "false")
    if args.listen:
        conf.insert_json5("listen/endpoints", json.dumps(args.listen))
    if args.connect:
        conf.insert_json5("connect/endpoints", json.dumps(args.connect))
    if args.usrpwd_dict:
        conf.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(os.path.abspath(args.usrpwd_dict)))
        # The robot presents credentials too (zenoh authenticates both ways);
        # the first dictionary entry is its own.
        with open(args.usrpwd_dict) as fh:
            first = next((ln.strip() for ln in fh if ":" in ln), None)
        if first is None:
            raise SystemExit(f"robot_sim: {args.usrpwd_dict} has no `user:password` line")
        user, password = first.split(":", 1)
        conf.insert_json5("transport/auth/usrpwd/user", json.dumps(user))
        conf.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
    return conf


def main(argv: Sequence[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    here = os.path.dirname(os.path.abspath(__file__))
    p.add_argument("--model", default=os.path.join(here, "..", "..", "models", "skid_steer.xml"))
    p.add_argument("--keys", choices=("bridge", "rmw"), default="bridge")
    p.add_argument("--namespace", default="robot")
    p.add_argument("--prefix", default="", help="zenoh-bridge-ros2dds namespace prefix")
    p.add_argument("--domain", type=int, default=0, help="ROS_DOMAIN_ID (rmw keys)")
    p.add_argument("--clock", choices=("wall", "lockstep"), default="wall")
    p.add_argument("--rate", type=float, default=1.0, help="robot seconds per wall second")
    p.add_argument("--period", type=float, default=0.05, help="lockstep: robot seconds per command")
    p.add_argument("--odom-hz", type=float, default=50.0, help="wall clock: odometry rate (robot time)")
    p.add_argument("--cmd-timeout", type=float, default=0.5, help="watchdog, robot seconds")
    p.add_argument("--start", type=float, nargs=3, default=[0.0, 0.0, 0.0], metavar=("X", "Y", "YAW"))
    p.add_argument("--reset-key", default=None, help="default <namespace>/hetbo/reset")
    p.add_argument("--stop-odom-after", type=float, default=None,
                   help="stop publishing odometry after this robot time (tests a dead localiser)")
    p.add_argument("--odom-delay", type=int, default=0, help="publish the pose of this many odometry periods ago")
    p.add_argument("--odom-noise", type=float, nargs=2, default=[0.0, 0.0], metavar=("SXY", "SYAW"),
                   help="standard deviations of the published position (m) and heading (rad)")
    p.add_argument("--odom-seed", type=int, default=0, help="seed of the odometry noise")
    p.add_argument("--max-wall", type=float, default=600.0, help="exit after this many wall seconds")
    p.add_argument("--listen", action="append", default=[])
    p.add_argument("--connect", action="append", default=[])
    p.add_argument("--zenoh-config", default=None)
    p.add_argument("--usrpwd-dict", default=None)
    args = p.parse_args(argv)
    if not (args.rate > 0 and args.period > 0 and args.odom_hz > 0 and args.cmd_timeout > 0):
        raise SystemExit("robot_sim: --rate, --period, --odom-hz and --cmd-timeout must be > 0")
    if args.odom_delay < 0 or not all(v >= 0 and math.isfinite(v) for v in args.odom_noise):
        raise SystemExit(f"robot_sim: --odom-delay ({args.odom_delay}) and --odom-noise "
                         f"({args.odom_noise[0]}, {args.odom_noise[1]}) must be finite and >= 0")

    import zenoh

    robot = Robot(args.model, args.start)
    channel = OdometryChannel(args.odom_delay, args.odom_noise[0], args.odom_noise[1], args.odom_seed)
    channel.reset(robot.odometry())
    cmd_key = topic_key(args.keys, args.namespace, "cmd_vel", TWIST_DDS_TYPE, "*" if args.keys == "rmw" else "",
                        args.domain, args.prefix)
    odom_key = topic_key(args.keys, args.namespace, "odom", ODOMETRY_DDS_TYPE, ODOMETRY_TYPE_HASH,
                         args.domain, args.prefix)
    reset_key = args.reset_key or "/".join(p for p in (args.namespace.strip("/"), "hetbo/reset") if p)

    session = zenoh.open(zenoh_config(args))
    gid = bytes(session.zid().__str__().encode()[:16].ljust(16, b"\x00"))
    lock = threading.Lock()
    state = RobotState()
    wake = threading.Condition(lock)

    def publish_odom() -> None:
        # caller holds the lock
        if args.stop_odom_after is not None and robot.time >= args.stop_odom_after:
            if not state.odom_stopped:
                state.odom_stopped = True
                emit("odom_stopped", t=robot.time)
            return
        pos, quat, lin, ang = channel.push(robot.odometry())
        t = robot.time
        sec = int(math.floor(t))
        nsec = min(int(round((t - sec) * 1e9)), 999_999_999)
        cov = [0.0] * 36
        payload = encode_odometry(sec, nsec, "odom", "base_link", pos, quat, cov, lin, ang, cov)
        state.seq += 1
        if args.keys == "rmw":
            att = encode_attachment(state.seq, time.time_ns(), gid)
            odom_pub.put(payload, attachment=att)
        else:
            odom_pub.put(payload)

    def on_cmd(sample: Any) -> None:
        try:
            payload = sample.payload.to_bytes()
            lin, ang = decode_twist(payload)
            if args.keys == "rmw" and sample.attachment is not None:
                decode_attachment(sample.attachment.to_bytes())
            if not all(math.isfinite(v) for v in (*lin, *ang)):
                raise CdrError("non-finite velocity")
        except CdrError as e:
            emit("error", what=f"cmd_vel on {sample.key_expr}", message=str(e))
            return
        with lock:
            state.cmd = (lin[0], ang[2])
            state.last_cmd_wall = time.monotonic()
            if state.stopped and (lin[0] != 0.0 or ang[2] != 0.0):
                state.stopped = False
            robot.set_cmd(lin[0], ang[2])
            state.pending += 1
            emit("cmd", v=lin[0], w=ang[2], t=robot.time)
            wake.notify_all()

    def on_reset(query: Any) -> None:
        episode = None
        raw = query.payload.to_bytes() if query.payload is not None else b""
        if raw:
            try:
                episode = int(raw.decode("ascii"))
                if episode < 0 or episode >= 2**64:
                    raise ValueError
            except (UnicodeDecodeError, ValueError):
                emit("error", what=f"reset on {query.key_expr}", message=f"payload {raw[:40]!r} is not a seed (a decimal u64)")
                query.reply_err(f"robot_sim: reset payload {raw[:40]!r} is not a seed (a decimal u64)")
                return
        with lock:
            robot.reset()
            state.cmd = (0.0, 0.0)
            state.last_cmd_wall = None
            state.stopped = True
            state.pending = 0
            state.odom_stopped = False
            state.reanchor = True
            pos, quat, lin, ang = channel.reset(robot.odometry(), episode)
            cov = [0.0] * 36
            payload = encode_odometry(0, 0, "odom", "base_link", pos, quat, cov, lin, ang, cov)
            emit("reset", t=robot.time, seed=episode)
        query.reply(query.key_expr, payload)

    odom_pub = session.declare_publisher(odom_key)
    sub = session.declare_subscriber(cmd_key, on_cmd)
    qbl = session.declare_queryable(reset_key, on_reset)
    token = session.liveliness().declare_token(f"hetbo/alive/robot/{args.namespace.strip('/') or 'robot'}")
    emit("ready", cmd_key=cmd_key, odom_key=odom_key, reset_key=reset_key, clock=args.clock, rate=args.rate,
         odom_delay=args.odom_delay, odom_noise=args.odom_noise, zid=str(session.zid()))

    timeout_wall = args.cmd_timeout / args.rate
    wall0 = time.monotonic()
    sim0 = robot.time
    odom_dt = 1.0 / args.odom_hz
    next_odom = robot.time
    free_running = args.clock == "wall"
    try:
        with lock:
            publish_odom()
        started = time.monotonic()
        while time.monotonic() - started < args.max_wall:
            with lock:
                if state.reanchor:
                    state.reanchor = False
                    # A reset moved robot time back to 0: the clock restarts here.
                    wall0, sim0 = time.monotonic(), robot.time
                    next_odom = robot.time
                    if args.clock == "lockstep":
                        free_running = False
                # Watchdog: no command for too long → stop the wheels.
                last = state.last_cmd_wall
                if not state.stopped and last is not None and time.monotonic() - last > timeout_wall:
                    robot.set_cmd(0.0, 0.0)
                    state.cmd = (0.0, 0.0)
                    state.stopped = True
                    emit("watchdog", since_last_cmd=time.monotonic() - last, timeout=timeout_wall, t=robot.time)
                    if args.clock == "lockstep":
                        free_running = True
                        wall0, sim0 = time.monotonic(), robot.time
                        next_odom = robot.time
                if args.clock == "lockstep" and state.pending > 0:
                    if free_running:
                        free_running = False
                    state.pending = 0
                    robot.advance(args.period)
                    publish_odom()
                    continue
                if free_running:
                    target = sim0 + (time.monotonic() - wall0) * args.rate
                    # At most 10 physics steps per lock hold, so commands are
                    # taken (and the watchdog checked) promptly even when the
                    # physics runs behind its clock.
                    for _ in range(10):
                        if robot.time + 1e-12 >= target:
                            break
                        robot.advance(robot.model.opt.timestep)
                        if robot.time >= next_odom:
                            publish_odom()
                            next_odom += odom_dt
                if args.clock == "lockstep" and not free_running:
                    wake.wait(timeout=min(0.01, timeout_wall / 4))
                    continue
            time.sleep(min(0.001, odom_dt / args.rate / 4))
    except KeyboardInterrupt:
        pass
    finally:
        token.undeclare()
        qbl.undeclare()
        sub.undeclare()
        session.close()


if __name__ == "__main__":
    main()
