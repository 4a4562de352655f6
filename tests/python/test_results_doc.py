"""docs/results.md and docs/results/summary.json are what the committed run
summaries give, and summary.json carries their numbers unchanged."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RUNS = ROOT / "docs" / "results" / "runs"
TASKS = {"pendulum", "cartpole", "acrobot", "half_cheetah", "reacher", "robot_circle"}


def test_results_page_is_regenerated_from_the_summaries():
    r = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "results_doc.py"), "--check"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr


def test_summary_json_agrees_with_the_run_summaries():
    summary = json.loads((ROOT / "docs" / "results" / "summary.json").read_text())
    assert summary, "no task in docs/results/summary.json"
    assert set(summary) <= TASKS
    for task, entry in summary.items():
        d = RUNS / task
        if "q1" in entry:
            grid = json.loads((d / "grid_summary.json").read_text())
            h = grid["heteroscedasticity"]
            q1 = entry["q1"]
            assert q1["brown_forsythe"] == h["brown_forsythe"], task
            assert q1["verdict"] == h["verdict"], task
            assert q1["episodes"] == grid["episodes"] == h["episodes"], task
            assert (q1["verdict"] == "heteroscedastic") == (h["brown_forsythe"]["p"] < 0.01)
        if "q2" in entry:
            run = json.loads((d / "run_summary.json").read_text())
            mine = entry["q2"]["methods"]
            for m in run["methods"]:
                got = mine[m["method"]]
                assert got["fit_failures"] == m["fit_failures"], (task, m["method"])
                assert got["sources"] == m["sources"], (task, m["method"])
                for want, c in zip(m["reevaluated"], got["checkpoints"], strict=True):
                    for k in ("checkpoint", "episodes_spent", "seeds", "mean", "se"):
                        assert c[k] == want[k], (task, m["method"], k)
            assert entry["seeds"] == max(len(m["seeds"]) for m in run["methods"])
            # BO-hetero proposed from its model after the initial design:
            # a comparison of a method that never ran says nothing.
            for name in ("bo_hetero", "bo_hetero_grid"):
                if name in mine:
                    assert mine[name]["fit_failures"] == 0, (task, name)
                    assert mine[name]["sources"].get("model", 0) > 0, (task, name)
