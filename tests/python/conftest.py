"""Shared fixtures of the bridge tests: real bridge processes on free
loopback ports, a Zenoh client session, the project's FMUs."""

from __future__ import annotations

import json
import os
import select
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SIM = ROOT / "scripts" / "sim"
sys.path.insert(0, str(SIM))

import hbproto  # noqa: E402

FMU_DIR = ROOT / "models" / "fmu"
FMUS = ["pendulum", "cartpole", "acrobot", "unicycle", "pendulum_nostate"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Bridge:
    """A bridge process listening on its own free port, and a client of it."""

    def __init__(self, script: str, *args: str, timeout: float = 90.0):
        self.port = free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        cmd = [sys.executable, str(SIM / script), *args, "--listen", self.endpoint, "--connect="]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
        deadline = time.monotonic() + timeout
        line = ""
        while time.monotonic() < deadline:
            r, _, _ = select.select([self.proc.stdout], [], [], 0.5)
            if r:
                line = self.proc.stdout.readline()
                break
            if self.proc.poll() is not None:
                break
        if not line:
            self.close()
            err = self.proc.stderr.read() if self.proc.stderr else ""
            raise RuntimeError(f"{script} {' '.join(args)} did not become ready: {err[-2000:]}")
        self.info = json.loads(line)
        self.cfg = hbproto.LinkConfig(connect=[self.endpoint], listen=[])
        self.session = hbproto.open_session(self.cfg)
        self.client = hbproto.Client(self.session, self.cfg, self.info["name"], self.info["instance"], timeout=20.0)

    def close(self):
        if getattr(self, "session", None) is not None:
            self.session.close()
            self.session = None
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)


@pytest.fixture(scope="session")
def fmus() -> Path:
    """The project's FMUs; built by scripts/build_fmu.sh when missing."""
    if not all((FMU_DIR / f"{n}.fmu").exists() for n in FMUS):
        subprocess.run(["bash", str(ROOT / "scripts" / "build_fmu.sh")], check=True, cwd=ROOT, timeout=1800)
    return FMU_DIR


@pytest.fixture
def bridge():
    made = []

    def start(script, *args):
        b = Bridge(script, *args)
        made.append(b)
        return b

    yield start
    for b in made:
        b.close()
