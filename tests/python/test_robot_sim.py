"""robot_sim's localisation model: odometry published late and noisy, as a
particle filter would give it. The delay line and the noise on their own,
then a real robot_sim process on its lockstep clock over Zenoh."""

from __future__ import annotations

import json
import math
import select
import subprocess
import sys
import time

import numpy as np
import pytest

import robot_sim
from conftest import ROOT, SIM, free_port


def reading(x, yaw=0.0):
    return [x, 0.0, 0.14], (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)), [0.1, 0.0, 0.0], [0.0, 0.0, 0.0]


def yaw_of(quat):
    x, y, z, w = quat
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def test_delay_line_publishes_the_reading_of_n_periods_ago():
    ch = robot_sim.OdometryChannel(3, 0.0, 0.0, seed=1)
    assert ch.reset(reading(0.0))[0][0] == 0.0
    got = [ch.push(reading(float(k)))[0][0] for k in range(1, 9)]
    # Three periods of the start pose, then the robot's path three late.
    assert got == [0.0, 0.0, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    # A reset forgets the old episode's readings.
    ch.reset(reading(-1.0))
    assert [ch.push(reading(7.0))[0][0] for _ in range(4)] == [-1.0, -1.0, -1.0, 7.0]


def test_no_delay_and_no_noise_is_the_reading_itself():
    ch = robot_sim.OdometryChannel(0, 0.0, 0.0, seed=1)
    r = reading(2.5, 0.3)
    assert ch.reset(r) == r
    assert ch.push(r) == r


def test_noise_has_the_standard_deviations_asked_and_keeps_the_quaternion_unit():
    ch = robot_sim.OdometryChannel(0, 0.05, 0.02, seed=7)
    n = 20_000
    ex, ey, eyaw = np.empty(n), np.empty(n), np.empty(n)
    for k in range(n):
        pos, quat, lin, ang = ch.push(reading(1.0, 0.7))
        ex[k], ey[k] = pos[0] - 1.0, pos[1]
        eyaw[k] = yaw_of(quat) - 0.7
        assert abs(sum(q * q for q in quat) - 1.0) < 1e-12
        assert pos[2] == 0.14 and lin == [0.1, 0.0, 0.0]
    # Standard error of a standard deviation from n samples: σ / √(2n) ≈ 0.5 %.
    for e, sd in ((ex, 0.05), (ey, 0.05), (eyaw, 0.02)):
        assert abs(e.std() / sd - 1) < 0.03, (e.std(), sd)
        assert abs(e.mean()) < 4 * sd / math.sqrt(n)
    # The same seed gives the same stream.
    a = robot_sim.OdometryChannel(0, 0.05, 0.02, seed=7).push(reading(1.0))
    b = robot_sim.OdometryChannel(0, 0.05, 0.02, seed=7).push(reading(1.0))
    assert a == b


def test_an_episode_seed_makes_the_noise_a_function_of_the_episode():
    ch = robot_sim.OdometryChannel(0, 0.05, 0.02, seed=3)
    first = [ch.reset(reading(0.0), 11)] + [ch.push(reading(0.0)) for _ in range(5)]
    other = [ch.reset(reading(0.0), 12)] + [ch.push(reading(0.0)) for _ in range(5)]
    again = [ch.reset(reading(0.0), 11)] + [ch.push(reading(0.0)) for _ in range(5)]
    assert first == again
    assert first != other
    # Another --odom-seed, the same episode: other noise.
    ch2 = robot_sim.OdometryChannel(0, 0.05, 0.02, seed=4)
    assert ch2.reset(reading(0.0), 11) != first[0]
    # No episode seed: the stream goes on rather than restarting.
    assert ch.reset(reading(0.0)) != first[0]


@pytest.mark.parametrize("bad", [(-1, 0.0, 0.0), (0, -0.1, 0.0), (0, 0.0, float("nan"))])
def test_bad_settings_are_refused(bad):
    with pytest.raises(ValueError, match="must be >= 0"):
        robot_sim.OdometryChannel(*bad, seed=0)


def test_bad_settings_are_refused_at_the_command_line():
    r = subprocess.run([sys.executable, str(SIM / "robot_sim.py"), "--odom-delay", "-2"],
                       capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert r.returncode != 0
    assert "--odom-delay (-2)" in r.stderr


class Robot:
    """A lockstep robot_sim process and a Zenoh session that drives it."""

    def __init__(self, *args: str):
        import zenoh

        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        cmd = [sys.executable, str(SIM / "robot_sim.py"), "--clock", "lockstep", "--period", "0.05",
               "--cmd-timeout", "30", "--max-wall", "120", "--listen", self.endpoint, *args]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
        self.info = self._ready()
        conf = zenoh.Config()
        conf.insert_json5("mode", '"peer"')
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("connect/endpoints", json.dumps([self.endpoint]))
        self.session = zenoh.open(conf)
        self.odoms: list[bytes] = []
        self.sub = self.session.declare_subscriber(self.info["odom_key"], lambda s: self.odoms.append(s.payload.to_bytes()))
        self.pub = self.session.declare_publisher(self.info["cmd_key"])

    def _ready(self):
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            r, _, _ = select.select([self.proc.stdout], [], [], 0.5)
            if r:
                ev = json.loads(self.proc.stdout.readline())
                if ev["event"] == "ready":
                    return ev
            if self.proc.poll() is not None:
                break
        self.proc.kill()
        raise RuntimeError(f"robot_sim did not start: {self.proc.stderr.read()[-2000:]}")

    def reset(self, seed: str | None = None):
        replies = list(self.session.get(self.info["reset_key"], payload=seed, timeout=10.0))
        assert replies, "reset query not answered"
        if replies[0].ok is None:
            return replies[0].err.payload.to_string()
        self.odoms.clear()
        return x_of(replies[0].ok.payload.to_bytes())

    def drive(self, n: int) -> list[float]:
        """n forward commands, each answered by one odometry; their x."""
        xs = []
        for k in range(n):
            self.pub.put(robot_sim.encode_twist((0.5, 0.0, 0.0), (0.0, 0.0, 0.0)))
            deadline = time.monotonic() + 10
            while len(self.odoms) <= k and time.monotonic() < deadline:
                time.sleep(0.002)
            assert len(self.odoms) > k, f"no odometry after command {k}"
            xs.append(x_of(self.odoms[k]))
        return xs

    def close(self):
        self.session.close()
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()


def x_of(odom: bytes) -> float:
    # Odometry CDR: header (stamp 8 bytes, two strings), then the pose at an
    # 8-byte boundary of the body.
    body = odom[4:]
    off = 8
    for _ in range(2):
        off += (4 - off % 4) % 4
        (n,) = np.frombuffer(body[off:off + 4], "<u4")
        off += 4 + int(n)
    off += (8 - off % 8) % 8
    return float(np.frombuffer(body[off:off + 8], "<f8")[0])


def test_a_delayed_robot_tells_the_undelayed_path_late():
    plain, late = Robot(), Robot("--odom-delay", "4")
    try:
        for r in (plain, late):
            assert r.info["odom_delay"] == (4 if r is late else 0)
        x0 = plain.reset()
        assert late.reset() == x0
        want = plain.drive(12)
        got = late.drive(12)
        assert want[-1] > x0 + 0.05, "the robot did not move"
        # Same physics, told four commands late: the start pose four times,
        # then the undelayed path shifted by four.
        assert got[:4] == [x0] * 4
        assert got[4:] == want[:8]
        # A new episode starts from the start pose again, delay line emptied.
        assert late.reset() == x0
        assert late.drive(5) == [x0] * 4 + [want[0]]
    finally:
        plain.close()
        late.close()


def test_the_reset_seed_makes_a_noisy_episode_repeatable_and_a_bad_seed_is_refused():
    r = Robot("--odom-noise", "0.05", "0.05", "--odom-seed", "9")
    try:
        a0 = r.reset("1234")
        a = r.drive(6)
        b0 = r.reset("1235")
        b = r.drive(6)
        c0 = r.reset("1234")
        c = r.drive(6)
        # The same physics and the same episode seed: the same noisy odometry.
        assert (c0, c) == (a0, a)
        assert (b0, b) != (a0, a)
        err = r.reset("-3")
        assert "is not a seed" in err, err
        err = r.reset("twelve")
        assert "is not a seed" in err, err
    finally:
        r.close()
