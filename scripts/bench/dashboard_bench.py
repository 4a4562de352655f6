#!/usr/bin/env python3
"""Two figures of `hetbo dashboard`, measured, never asserted:

  page   RUN_DIR     how long headless Chromium takes from navigation to the
                     drawn page (status, tables, best-so-far and points
                     charts) of a run; make a large one with
                     `cargo run -p hetbo-dashboard --example synthetic_journal -- DIR`.
  windows            one long pendulum run followed by the dashboard, its page
                     shown and hidden in alternate windows (ABBA pairs);
                     prints the paired difference of the episode rate with
                     its standard error, and the browser's and server's CPU.
  table  RUN_DIR     one redraw of the line table (200 new lines, to the
                     next frame), as the page lays it out and as an HTML
                     table, alternated in one page.
  overhead           a pendulum tuning run alone and with the dashboard
                     following it (page open in headless Chromium),
                     alternated; prints each wall time, the throughput ratio,
                     the CPU seconds the dashboard server used and the share
                     of the time the page says its jobs kept it busy.

  HETBO_BIN=target/release/hetbo .venv/bin/python scripts/bench/dashboard_bench.py page /tmp/big
  HETBO_BIN=target/release/hetbo .venv/bin/python scripts/bench/dashboard_bench.py overhead --pairs 3 [--no-browser | --open-after 2]
  HETBO_BIN=target/release/hetbo .venv/bin/python scripts/bench/dashboard_bench.py table RUN_DIR [--reps 20]
  HETBO_BIN=target/release/hetbo .venv/bin/python scripts/bench/dashboard_bench.py windows [--pairs 20 --window 10]

Needs the venv's selenium and Debian's chromium and chromium-driver.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
BIN = os.environ.get("HETBO_BIN", str(ROOT / "target" / "release" / "hetbo"))


def start_dashboard(*dirs):
    p = subprocess.Popen([BIN, "dashboard", *map(str, dirs), "--port", "0"], cwd=ROOT,
                         stdout=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        line = p.stdout.readline()
        if not line:
            break
        if line.startswith("hetbo dashboard: http://"):
            return p, line.split()[2]
    p.kill()
    sys.exit("hetbo dashboard did not print its address")


def browser():
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    o = webdriver.ChromeOptions()
    o.binary_location = shutil.which("chromium")
    for a in ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1400,1000"]:
        o.add_argument(a)
    d = webdriver.Chrome(service=Service(executable_path=shutil.which("chromedriver")), options=o)
    d.set_page_load_timeout(60)
    return d


def cpu_seconds(pid: int) -> float:
    f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")


def tree_cpu_seconds(root: int) -> float:
    """CPU seconds of `root` and every process below it (the browser's
    processes under chromedriver), those still alive."""
    kids: dict[int, list[int]] = {}
    for st in Path("/proc").glob("[0-9]*/stat"):
        try:
            f = st.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        kids.setdefault(int(f[1]), []).append(int(st.parent.name))
    total, todo = 0.0, [root]
    while todo:
        pid = todo.pop()
        try:
            total += cpu_seconds(pid)
        except OSError:
            pass
        todo.extend(kids.get(pid, []))
    return total


def ready_ms(d, timeout=60.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        v = d.execute_script(
            "const p = document.querySelector('#chart-points');"
            "return document.body.dataset.readyMs && p && +p.dataset.points > 0 ? +document.body.dataset.readyMs : null")
        if v:
            return v
        time.sleep(0.02)
    raise SystemExit("the page did not become ready")


def page(args):
    run = Path(args.run)
    p, url = start_dashboard(run)
    d = browser()
    try:
        name = json.loads(urllib.request.urlopen(url + "api/runs", timeout=60).read())[0]["name"]
        for path in [f"api/runs/{name}", f"api/runs/{name}/points"]:
            for k in ["cold", "warm"]:
                t = time.perf_counter()
                body = urllib.request.urlopen(url + path, timeout=60).read()
                print(f"GET /{path} ({k}): {1000 * (time.perf_counter() - t):.0f} ms, {len(body) / 1e6:.2f} MB")
        eps = json.loads(urllib.request.urlopen(url + f"api/runs/{name}", timeout=60).read())["episodes"]
        times = []
        for _ in range(args.loads):
            d.get("about:blank")
            d.get(url)
            times.append(ready_ms(d))
        print(f"page of {eps} episodes ready after {', '.join(f'{t:.0f}' for t in times)} ms (navigation start to charts drawn)")
    finally:
        d.quit()
        p.terminate()


# The line table as it was laid out before it became fixed-width grids (an
# HTML table, columns sized from every row), to compare the two in one page.
AS_TABLE = ("#lines{display:table!important}#lines thead{display:table-header-group!important}"
            "#lines tbody{display:table-row-group!important}"
            "#lines tr{display:table-row!important;content-visibility:visible!important}"
            "#lines th,#lines td{white-space:normal!important}")

# 200 new lines into the table (the page's own addLines), then the time to
# the next frame drawn after them: script, style, layout and paint.
REDRAW = """
const [base, done] = [arguments[0], arguments[arguments.length - 1]];
const lines = [];
for (let k = 1; k <= 200; k++) lines.push({n: base + k, method: k % 2 ? "hetero" : "cmaes", seed: k % 20,
  iter: k % 30, point: 0, rep: k % 3, x: [0.001 * k, 0.5 + 0.01 * k], return: -8.5 - 0.01 * k,
  source: "model", reeval: null, replay: false, wall_s: 0.012});
const t0 = performance.now();
addLines(lines, true);
requestAnimationFrame(() => requestAnimationFrame(() => done(performance.now() - t0)));
"""


def table(args):
    """The cost of one redraw of the line table with 200 new lines, as
    fixed-width grids (the page's CSS) and as an HTML table, alternated in
    one page. Run directory: any run (the page's own updates are idle on a
    finished one)."""
    p, url = start_dashboard(Path(args.run))
    d = browser()
    try:
        d.get(url)
        ready_ms(d)
        d.execute_script("document.querySelector('#lines').scrollIntoView()")
        d.set_script_timeout(30)
        times = {"grid": [], "table": []}
        base = 10_000_000
        for i in range(args.reps):
            for kind in (["grid", "table"] if i % 2 == 0 else ["table", "grid"]):
                d.execute_script(
                    "let s = document.getElementById('as-table');"
                    "if (arguments[0]) { if (!s) { s = document.createElement('style'); s.id = 'as-table';"
                    " document.head.appendChild(s); } s.textContent = arguments[1]; } else if (s) s.remove();",
                    kind == "table", AS_TABLE)
                # One redraw to settle the layout change, then the timed one.
                d.execute_async_script(REDRAW, base)
                base += 200
                times[kind].append(d.execute_async_script(REDRAW, base))
                base += 200
        for kind, t in times.items():
            t.sort()
            print(f"{kind:5}: 200-line redraw median {t[len(t) // 2]:.1f} ms (min {t[0]:.1f}, max {t[-1]:.1f}) over {len(t)}")
    finally:
        d.quit()
        p.terminate()


def one_run(out: Path, args, watch: bool):
    dash = d = None
    if watch:
        dash, url = start_dashboard(out)
        if not args.no_browser:
            d = browser()
            d.get(url if args.open_after is None else "about:blank")
        # The browser settled on the page (a run directory not there yet)
        # before the run starts: what is measured is the following.
        time.sleep(3)
        if d is not None:
            browser_cpu0 = tree_cpu_seconds(d.service.process.pid)
    cmd = [BIN, "run", "scripts/experiments/pendulum.lua", "--method", "hetero", "--seeds", str(args.seeds),
           "--out", str(out), "--plain"]
    t = time.perf_counter()
    run = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    if d is not None and args.open_after is not None:
        # The page opened on a run under way, as a user does: drawn whole,
        # its line table below the fold.
        time.sleep(args.open_after)
        d.get(url)
    if run.wait() != 0:
        sys.exit(f"{' '.join(cmd)} failed")
    wall = time.perf_counter() - t
    cpu = page_busy = browser_cpu = None
    if watch:
        cpu = cpu_seconds(dash.pid)
        if d is not None:
            # The page's own measure of its jobs (dashboard.js, SHARE).
            b = d.execute_script("return [document.body.dataset.busy || null, document.body.dataset.jobs || '']")
            page_busy = (float(b[0]) if b[0] else None, b[1])
            browser_cpu = tree_cpu_seconds(d.service.process.pid) - browser_cpu0
            d.quit()
        dash.terminate()
        dash.wait()
    eps = sum(1 for l in open(out / "journal.jsonl") if '"kind":"episode"' in l)
    return wall, eps, cpu, page_busy, browser_cpu


def overhead(args):
    alone, watched, cpus = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.pairs):
            for watch in ([False, True] if i % 2 == 0 else [True, False]):
                out = Path(tmp) / f"r{i}{int(watch)}"
                wall, eps, cpu, busy, bcpu = one_run(out, args, watch)
                (watched if watch else alone).append(eps / wall)
                if cpu is not None:
                    cpus.append((cpu, wall))
                print(f"{'with dashboard' if watch else 'alone         '}: {eps} episodes in {wall:.2f} s ({eps / wall:.1f}/s)"
                      + (f", dashboard server {cpu:.2f} CPU s" if cpu is not None else "")
                      + (f", browser {100 * bcpu / wall:.1f} % of one core" if bcpu is not None else "")
                      + (f", page busy {100 * busy[0]:.2f} % (job:runs:ms:gap {busy[1]})" if busy and busy[0] is not None else ""))
    a, w = sum(alone) / len(alone), sum(watched) / len(watched)
    print(f"throughput alone {a:.2f}/s, with the dashboard {w:.2f}/s: {100 * (a - w) / a:+.1f} % slower")
    print("dashboard server CPU: " + ", ".join(f"{100 * c / t:.2f} % of one core" for c, t in cpus))


def windows(args):
    """One long tuning run followed by `hetbo dashboard` throughout, the
    page in headless Chromium shown (the run's page) and hidden
    (about:blank) in alternate windows of `--window` seconds. Adjacent
    windows of one run share its state and the machine's, so their
    episode rates pair far more tightly than whole runs do; the cost of
    the page is the mean paired difference, with its standard error."""
    with tempfile.TemporaryDirectory() as tmp:
        exp = ROOT / "scripts" / "experiments" / f"_dashboard_windows_{os.getpid()}.lua"
        src = (ROOT / "scripts" / "experiments" / "pendulum.lua").read_text()
        assert "steps = 200" in src, "pendulum.lua changed"
        exp.write_text(src.replace("steps = 200", f"steps = {args.steps}"))
        out = Path(tmp) / "run"
        try:
            dash, url = start_dashboard(out)
            d = browser()
            d.get("about:blank")
            time.sleep(3)
            cmd = [BIN, "run", str(exp), "--method", "hetero", "--seeds", str(args.seeds), "--out", str(out), "--plain"]
            run = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            jpath = out / "journal.jsonl"
            while not jpath.exists():
                if run.poll() is not None:
                    sys.exit(f"{' '.join(cmd)} failed before its first journal line")
                time.sleep(0.05)
            time.sleep(args.window)  # the run's start, not measured

            def journal():
                """Episodes journalled so far, and whether the run is done."""
                with open(jpath, "rb") as f:
                    b = f.read()
                return b.count(b'"kind":"episode"'), b'"kind":"done"' in b

            rates = {True: [], False: []}
            pairs = []
            b0, s0 = tree_cpu_seconds(d.service.process.pid), cpu_seconds(dash.pid)
            cpu = {True: [0.0, 0.0], False: [0.0, 0.0]}  # browser, server CPU s per state
            for i in range(2 * args.pairs):
                # Pairs alternate which state comes first (ABBA), so a
                # trend in the run's rate cancels.
                shown = (i % 2 == 0) == ((i // 2) % 2 == 0)
                d.get(url if shown else "about:blank")
                n0, t0 = journal()[0], time.perf_counter()
                bc0, sc0 = tree_cpu_seconds(d.service.process.pid), cpu_seconds(dash.pid)
                time.sleep(args.window)
                (n1, done), t1 = journal(), time.perf_counter()
                # A window in which the run ended is left out: its rate
                # counts the run's finishing, not its tuning.
                if run.poll() is not None or done:
                    print("the tuning run ended: the window in progress is left out (raise --seeds for more pairs)")
                    break
                cpu[shown][0] += tree_cpu_seconds(d.service.process.pid) - bc0
                cpu[shown][1] += cpu_seconds(dash.pid) - sc0
                r = (n1 - n0) / (t1 - t0)
                rates[shown].append(r)
                if i % 2 == 1:
                    a, w = (rates[False][-1], rates[True][-1])
                    pairs.append((w - a) / a)
                    print(f"pair {i // 2 + 1} (at {n1} episodes): hidden {a:.1f}/s, shown {w:.1f}/s ({100 * pairs[-1]:+.1f} %)", flush=True)
            run.terminate()
            run.wait()
            eps = journal()[0]
            d.quit()
            dash.terminate()
            dash.wait()
        finally:
            exp.unlink(missing_ok=True)
    n = len(pairs)
    if n < 2:
        sys.exit("fewer than two pairs: raise --seeds")
    m = sum(pairs) / n
    se = (sum((p - m) ** 2 for p in pairs) / (n - 1) / n) ** 0.5
    span = args.window * n
    print(f"{n} pairs of {args.window:.0f} s windows, {eps} episodes in the run: page shown − hidden "
          f"{100 * m:+.2f} % ± {100 * se:.2f} % (s.e.), 95 % interval {100 * (m - 1.96 * se):+.2f} … {100 * (m + 1.96 * se):+.2f} %")
    for shown in (True, False):
        print(f"page {'shown ' if shown else 'hidden'}: browser {100 * cpu[shown][0] / span:.2f} %, "
              f"server {100 * cpu[shown][1] / span:.2f} % of one core")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="what", required=True)
    p = sub.add_parser("page")
    p.add_argument("run")
    p.add_argument("--loads", type=int, default=5)
    o = sub.add_parser("overhead")
    o.add_argument("--pairs", type=int, default=3)
    o.add_argument("--seeds", type=int, default=10)
    o.add_argument("--no-browser", action="store_true", help="the server alone, no page open")
    o.add_argument("--open-after", type=float, default=None, metavar="S",
                   help="open the page S seconds after the run starts (default: before it, on the empty directory)")
    w = sub.add_parser("windows")
    w.add_argument("--pairs", type=int, default=20)
    w.add_argument("--window", type=float, default=10.0, metavar="S")
    w.add_argument("--steps", type=int, default=200, help="steps per episode of the pendulum run")
    w.add_argument("--seeds", type=int, default=3000, help="seeds of the run: enough to outlast the windows")
    t = sub.add_parser("table")
    t.add_argument("run")
    t.add_argument("--reps", type=int, default=20)
    a = ap.parse_args()
    {"page": page, "overhead": overhead, "table": table, "windows": windows}[a.what](a)


if __name__ == "__main__":
    main()
