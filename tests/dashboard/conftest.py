"""Fixtures of the dashboard's browser tests: a real tuning run made by the
hetbo binary, `hetbo dashboard` as a process on a free loopback port, and
headless Chromium driven by Selenium (Debian's chromium and
chromium-driver packages)."""

from __future__ import annotations

import os
import queue
import shutil
import subprocess
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")


def hetbo_bin() -> Path:
    p = Path(os.environ.get("HETBO_BIN", ROOT / "target" / "debug" / "hetbo"))
    if not p.is_file():
        pytest.fail(f"no hetbo binary at {p}: build it (cargo build -p hetbo) or set HETBO_BIN")
    return p


@pytest.fixture(scope="session")
def finished_run(tmp_path_factory) -> Path:
    """A real pendulum run of two methods, finished."""
    out = tmp_path_factory.mktemp("runs") / "pendulum"
    cmd = [str(hetbo_bin()), "run", "scripts/experiments/pendulum.lua", "--method", "hetero",
           "--method", "homo", "--seeds", "1", "--iterations", "8", "--out", str(out), "--plain"]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, f"{' '.join(cmd)}:\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}"
    assert (out / "journal.jsonl").is_file()
    return out


@pytest.fixture(scope="session")
def long_run(tmp_path_factory) -> Path:
    """A real pendulum run of 240 episodes (one method, two seeds, 40
    iterations): more lines than one event carries and than the page's
    line table keeps."""
    out = tmp_path_factory.mktemp("runs") / "long"
    cmd = [str(hetbo_bin()), "run", "scripts/experiments/pendulum.lua", "--method", "hetero",
           "--seeds", "2", "--iterations", "40", "--out", str(out), "--plain"]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, f"{' '.join(cmd)}:\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}"
    return out


@pytest.fixture(scope="session")
def risk_run(tmp_path_factory) -> Path:
    """A real cart-pole run under `objective = quantile(0.1)` with a safety
    bound, small: experiments/risk/cartpole-safe.lua with tiny budgets and a
    bound of -5 that some tuning episodes fall below."""
    base = tmp_path_factory.mktemp("risk")
    scripts = base / "scripts"
    scripts.mkdir()
    # `require` resolves under the nearest scripts/ directory.
    (scripts / "tasks").symlink_to(ROOT / "scripts" / "tasks")
    src = (ROOT / "scripts" / "experiments" / "risk" / "cartpole-safe.lua").read_text()
    for a, b in [("iterations = 20", "iterations = 5"), ("episodes = 5", "episodes = 3"),
                 ("steps = 200", "steps = 60"), ("rollouts = 100", "rollouts = 30"),
                 ("min_return = -100, probability = 0.1", "min_return = -5, probability = 0.3")]:
        assert a in src, f"cartpole-safe.lua changed: no `{a}`"
        src = src.replace(a, b)
    exp = scripts / "cartpole-safe-tiny.lua"
    exp.write_text(src)
    out = base / "safe"
    cmd = [str(hetbo_bin()), "run", str(exp), "--seeds", "2", "--reevaluate", "3",
           "--out", str(out), "--plain"]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, f"{' '.join(cmd)}:\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}"
    return out


@pytest.fixture(scope="session")
def browser():
    if not CHROMIUM or not CHROMEDRIVER:
        pytest.skip("the browser tests need Debian's chromium and chromium-driver "
                    "(apt-get install -y chromium chromium-driver); not found on PATH")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              "--window-size=1400,1000", "--no-first-run", "--disable-extensions"]:
        opts.add_argument(a)
    d = webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER), options=opts)
    d.set_page_load_timeout(20)
    d.set_script_timeout(20)
    yield d
    d.quit()


@contextmanager
def dashboard(*dirs: Path, timeout: float = 30.0):
    """`hetbo dashboard DIRS --port 0`; yields its URL."""
    cmd = [str(hetbo_bin()), "dashboard", *map(str, dirs), "--port", "0"]
    p = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # A thread reads stdout: lines already in the pipe's buffer wake no select().
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(l) for l in p.stdout], daemon=True).start()
    try:
        url, seen = None, []
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and url is None:
            try:
                line = lines.get(timeout=0.5)
            except queue.Empty:
                if p.poll() is not None:
                    break
                continue
            seen.append(line)
            if line.startswith("hetbo dashboard: http://"):
                url = line.split()[2]
        if url is None:
            p.kill()
            err = p.stderr.read() if p.stderr else ""
            raise RuntimeError(f"{' '.join(cmd)} did not print its address: {''.join(seen)} {err[-2000:]}")
        assert url.startswith("http://127.0.0.1:"), url
        yield url
    finally:
        p.terminate()
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=10)
