"""docs/benchmark.md's tables are what its scripts give on the committed runs."""

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOC = (ROOT / "docs" / "benchmark.md").read_text()
RUNS = ROOT / "docs" / "results"


def section(name: str) -> str:
    m = re.search(rf"<!-- {re.escape(name)} output:[^>]*-->\n(.*?)\n<!-- end {re.escape(name)} output -->", DOC, re.S)
    assert m, f"docs/benchmark.md has no {name} section"
    return m.group(1).strip()


def run(*args: str) -> str:
    return subprocess.run([sys.executable, *args], cwd=ROOT, check=True, capture_output=True, text=True).stdout.strip()


def test_the_default_is_the_one_the_rule_chose():
    got = run("scripts/bench/select_default.py", *(str(RUNS / "select" / t) for t in ("pendulum", "cartpole", "acrobot")))
    assert got == section("select_default.py")
    assert got.endswith("rule 2 chooses **ucb_warp**.")


def test_the_benchmark_tables_are_the_committed_runs():
    b = RUNS / "bench"
    # Every outside method's file of the task: Optuna's TPE, the GP peers,
    # HEBO (in parts of seeds), as docs/benchmark.md's command lists them.
    args = [f"{t}={b / t}," + ",".join(str(f) for f in sorted(b.glob(f"outside*{t}*.json"))) for t in ("pendulum", "cartpole", "acrobot")]
    assert run("scripts/bench/benchmark_report.py", *args) == section("benchmark_report.py")


def test_the_new_defaults_tables_are_the_committed_runs():
    b = RUNS / "bench"
    args = [f"{t}={RUNS / 'bench_iw' / t},{b / t}::cmaes+random," + ",".join(str(f) for f in sorted(b.glob(f"outside*{t}*.json")))
            for t in ("pendulum", "cartpole", "acrobot", "reacher")]
    assert run("scripts/bench/benchmark_report.py", *args) == section("benchmark_report.py (new default)")


def test_the_weights_table_is_the_committed_runs():
    w = RUNS / "weights"
    arg = (f"cartpole_weights={w / 'cartpole_weights'},{w / 'outside_cartpole_weights.json'},"
           f"{w / 'outside_gp_cartpole_weights.json'},{w / 'cartpole-fixed'}")
    assert run("scripts/bench/benchmark_report.py", arg) == section("benchmark_report.py (stage 3)")


def test_the_risk_tables_are_the_committed_per_seed_scores():
    doc = (ROOT / "docs" / "risk.md").read_text()
    m = re.search(r"<!-- risk_report.py output:[^>]*-->\n(.*?)\n<!-- end risk_report.py output -->", doc, re.S)
    assert m, "docs/risk.md has no risk_report.py section"
    got = run("scripts/bench/risk_report.py", *(f"{t}={RUNS / 'risk' / f'{t}.json'}" for t in ("cartpole", "pendulum_hanging")))
    assert got == m.group(1).strip()
