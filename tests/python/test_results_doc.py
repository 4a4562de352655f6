"""docs/results.md and docs/results/summary.json are what the committed run
summaries give, and summary.json carries their numbers unchanged."""

from __future__ import annotations

import json
import math
import statistics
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
            # Further seeds run later (`--first-seed`): their per-seed values
            # follow the first seeds'; the statistics over seeds are of all.
            parts = sorted(d.glob("run_from*_summary.json"), key=lambda f: int(f.name[8:-13]))
            for f in parts:
                more = json.loads(f.read_text())
                for m, q in zip(run["methods"], more["methods"], strict=True):
                    assert m["method"] == q["method"], (task, f.name)
                    m["fit_failures"] += q["fit_failures"]
                    m["sources"] = {k: m["sources"].get(k, 0) + q["sources"].get(k, 0)
                                    for k in set(m["sources"]) | set(q["sources"])}
                    m["seeds"] = m["seeds"] + q["seeds"]
                    for c, cq in zip(m["reevaluated"], q["reevaluated"], strict=True):
                        per = c["per_seed"] + cq["per_seed"]
                        c.update(per_seed=per, seeds=len(per), mean=statistics.fmean(per),
                                 se=statistics.stdev(per) / len(per) ** 0.5)
                run["episodes"] += more["episodes"]
                run["replayed"] = run.get("replayed", 0) + more.get("replayed", 0)
            extra = d / "run_extra_summary.json"
            if extra.is_file():
                more = json.loads(extra.read_text())
                run = {**run, "methods": run["methods"] + more["methods"],
                       "episodes": run["episodes"] + more["episodes"],
                       "replayed": run.get("replayed", 0) + more.get("replayed", 0)}
            mine = entry["q2"]["methods"]
            # Every method of the run and of a later run on its episodes is in the table.
            assert {m["method"] for m in run["methods"]} <= set(mine), task
            for m in run["methods"]:
                got = mine[m["method"]]
                assert got["fit_failures"] == m["fit_failures"], (task, m["method"])
                assert got["sources"] == m["sources"], (task, m["method"])
                for want, c in zip(m["reevaluated"], got["checkpoints"], strict=True):
                    for k in ("checkpoint", "episodes_spent", "seeds"):
                        assert c[k] == want[k], (task, m["method"], k)
                    for k in ("mean", "se"):
                        assert math.isclose(c[k], want[k], rel_tol=1e-12), (task, m["method"], k)
            assert entry["seeds"] == max(len(m["seeds"]) for m in run["methods"])
            # The grid's episodes are stated only beside a method that had them.
            grid = sorted(m for m in mine if m.startswith("bo_hetero_grid"))
            assert entry["q2"]["grid_methods"] == grid, task
            assert (entry["q2"]["grid_episodes_not_counted"] is not None) == (bool(grid) and "q1" in entry), task
            # Replays are counted as the run counted them, and said where there were any.
            assert entry["q2"]["replayed"] == run.get("replayed", 0), task
            text = (ROOT / "docs" / "results.md").read_text()
            assert (f"{entry['q2']['replayed']} of its {run['episodes']} episodes were replays" in text) == (
                entry["q2"]["replayed"] > 0), task
            # Every BO-hetero variant is tested against the others and has its
            # own verdict, the warped ones included.
            refs = [m["method"] for m in run["methods"] if m["method"] == "bo_hetero" or m["method"].startswith("bo_hetero_")]
            for name, got in mine.items():
                assert sorted(got["p_vs_at"]) == sorted(refs), (task, name)
                if "bo_hetero" in refs:
                    assert got["p_vs_at"]["bo_hetero"] == got["p_vs_bo_hetero_at"], (task, name)
            for r in refs:
                assert f"{r}: " in entry["q2"]["verdict"], (task, r)
            # BO-hetero proposed from its model after the initial design:
            # a comparison of a method that never ran says nothing.
            for name in mine:
                if name.startswith("bo_hetero"):
                    assert mine[name]["fit_failures"] == 0, (task, name)
                    assert mine[name]["sources"].get("model", 0) > 0, (task, name)


def test_collect_keeps_the_parts_it_did_not_run(tmp_path, monkeypatch):
    sys.path.insert(0, str(ROOT / "scripts"))
    import results_doc

    runs = tmp_path / "runs"
    (runs / "reacher").mkdir(parents=True)
    old = {
        "commit": "c898a89",
        "commands": {"grid": "hetbo grid reacher.lua", "run": "hetbo run old"},
        "wall_s": {"grid": 461.3, "run": 9.0},
    }
    (runs / "reacher" / "meta.json").write_text(json.dumps(old))
    monkeypatch.setattr(results_doc, "RUNS", runs)
    src = tmp_path / "src"
    src.mkdir()
    results_doc.collect("reacher", src, ["run=12.5"], ["run=hetbo run new"])
    meta = json.loads((runs / "reacher" / "meta.json").read_text())
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                          capture_output=True, text=True).stdout.strip()
    # The grid that was not run again keeps its command, time and commit.
    assert meta["commands"] == {"grid": "hetbo grid reacher.lua", "run": "hetbo run new"}
    assert meta["wall_s"] == {"grid": 461.3, "run": 12.5}
    assert meta["commits"]["grid"] == "c898a89"
    assert meta["commits"]["run"] == head
    assert results_doc.commits_of(old) == {"grid": "c898a89", "run": "c898a89"}


def summary(methods, **kw):
    base = {"experiment": "reacher", "dims": ["lambda", "sigma"], "iterations": 30, "episodes_per_point": 3,
            "steps_per_episode": 50, "batch": 1, "reevaluate": 20, "episodes": 100, "replayed": 10}
    base.update(kw)
    base["methods"] = [{"method": m, "seeds": [{"seed": 0}, {"seed": 1}], "curve_mean": [start, -5.0]}
                       for m, start in methods]
    return base


def test_a_later_run_is_merged_only_on_the_same_episodes():
    sys.path.insert(0, str(ROOT / "scripts"))
    import pytest
    import results_doc

    run = summary([("bo_hetero", -67.5), ("bo_homo", -67.5)])
    got = results_doc.merge_extra(run, summary([("bo_hetero_warp", -67.5)], episodes=40, replayed=4), "x")
    assert [m["method"] for m in got["methods"]] == ["bo_hetero", "bo_homo", "bo_hetero_warp"]
    assert (got["episodes"], got["replayed"]) == (140, 14)
    # Another protocol, other seeds, other start returns or a method run
    # twice are refused, naming what differs.
    with pytest.raises(SystemExit, match="steps_per_episode is 200"):
        results_doc.merge_extra(run, summary([("w", -67.5)], steps_per_episode=200), "x")
    other = summary([("w", -67.5)])
    other["methods"][0]["seeds"] = [{"seed": 0}, {"seed": 2}]
    with pytest.raises(SystemExit, match="has seeds"):
        results_doc.merge_extra(run, other, "x")
    with pytest.raises(SystemExit, match="not the same episodes"):
        results_doc.merge_extra(run, summary([("w", -66.0)]), "x")
    with pytest.raises(SystemExit, match="bo_homo is in the main run too"):
        results_doc.merge_extra(run, summary([("bo_homo", -67.5)]), "x")


def _hetbo_binary() -> Path:
    import os

    if os.environ.get("HETBO_BIN"):
        return Path(os.environ["HETBO_BIN"])
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    built = [b for b in (target / "release" / "hetbo", target / "debug" / "hetbo") if b.exists()]
    return max(built, key=lambda b: b.stat().st_mtime) if built else target / "debug" / "hetbo"


def _small_pendulum(tmp_path) -> Path:
    """pendulum-paper.lua with 6 iterations of 2 episodes of 100 steps,
    beside the original so that its grid prior's relative path holds; the
    caller removes it."""
    text = (ROOT / "scripts" / "experiments" / "pendulum-paper.lua").read_text()
    for a, b in (("iterations = 20", "iterations = 6"), ("episodes = 3", "episodes = 2"), ("steps = 200", "steps = 100")):
        assert a in text
        text = text.replace(a, b, 1)
    exp = ROOT / "scripts" / "experiments" / f"small_{tmp_path.name}.lua"
    exp.write_text(text)
    return exp


def _hetbo(*args):
    r = subprocess.run([str(_hetbo_binary()), *map(str, args)], capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    return r.stdout


def test_the_comparison_figure_of_merged_summaries_is_that_of_the_journals(tmp_path):
    """`hetbo plot --summary` of the summaries results_doc merges (a run and
    a later run of added methods) draws the figure `hetbo plot --with` draws
    from the two runs' journals, byte for byte: what the committed figures
    of a task with later methods or further seeds are made with."""
    sys.path.insert(0, str(ROOT / "scripts"))
    import results_doc

    exp = _small_pendulum(tmp_path)
    try:
        for m in ("bo_homo", "random"):
            _hetbo("run", exp, "--method", m, "--seeds", "2", "--reevaluate", "2", "--plain", "--out", tmp_path / m)
    finally:
        exp.unlink()
    _hetbo("plot", tmp_path / "bo_homo", "--with", tmp_path / "random", "--out", tmp_path / "journals")
    merged = results_doc.merge_extra(
        json.loads((tmp_path / "bo_homo" / "summary.json").read_text()),
        json.loads((tmp_path / "random" / "summary.json").read_text()),
        "x",
    )
    (tmp_path / "merged.json").write_text(json.dumps(merged))
    _hetbo("plot", "--summary", tmp_path / "merged.json", "--out", tmp_path / "summaries")
    for f in ("comparison.svg", "comparison.png"):
        assert (tmp_path / "summaries" / f).read_bytes() == (tmp_path / "journals" / f).read_bytes(), f
    # A grid's summary has no comparison: refused by name.
    (tmp_path / "grid.json").write_text(json.dumps({**merged, "kind": "grid"}))
    r = subprocess.run([str(_hetbo_binary()), "plot", "--summary", tmp_path / "grid.json", "--out", tmp_path / "g"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode != 0 and "`kind` is \"grid\"" in r.stderr, r.stderr


def test_runs_of_seed_ranges_add_up_to_the_whole_run(tmp_path):
    """Seeds 0 and 1–2 run apart (`--first-seed`), merged by results_doc,
    give the summary hetbo writes for a run of seeds 0–2: hetbo's own
    statistics over all seeds are the reference for the merge."""
    import math

    import pytest

    sys.path.insert(0, str(ROOT / "scripts"))
    import results_doc

    exp = _small_pendulum(tmp_path)
    try:
        def run(name, *seeds):
            out = tmp_path / name
            r = subprocess.run(
                [str(_hetbo_binary()), "run", str(exp), "--method", "bo_hetero,random", "--reevaluate", "2",
                 "--plain", "--out", str(out), *seeds],
                capture_output=True, text=True, timeout=600, cwd=ROOT,
            )
            assert r.returncode == 0, r.stderr
            return json.loads((out / "summary.json").read_text())

        whole = run("whole", "--seeds", "3")
        first = run("first", "--seeds", "1")
        rest = run("rest", "--first-seed", "1", "--seeds", "2")
    finally:
        exp.unlink()
    got = results_doc.merge_seeds(first, rest, "x")

    def close(a, b):
        return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-9)

    assert (got["episodes"], got["replayed"]) == (whole["episodes"], whole["replayed"])
    for g, w in zip(got["methods"], whole["methods"], strict=True):
        assert g["seeds"] == w["seeds"], g["method"]
        assert close(g["mean_best_y"], w["mean_best_y"]) and close(g["std_best_y"], w["std_best_y"])
        assert all(map(close, g["curve_mean"], w["curve_mean"])), g["method"]
        assert all(map(close, g["curve_std"], w["curve_std"])), g["method"]
        assert (g["sources"], g["fit_failures"]) == (w["sources"], w["fit_failures"])
        for cg, cw in zip(g["reevaluated"], w["reevaluated"], strict=True):
            assert cg["per_seed"] == cw["per_seed"]
            assert (cg["checkpoint"], cg["seeds"], cg["by_model"], cg["episodes_spent"]) == (
                cw["checkpoint"], cw["seeds"], cw["by_model"], cw["episodes_spent"])
            assert close(cg["mean"], cw["mean"]) and close(cg["se"], cw["se"])
            assert close(cg["best_observed"], cw["best_observed"])
    # The same seeds twice, another protocol, other methods: refused by name.
    with pytest.raises(SystemExit, match=r"seeds \[1, 2\] are in both"):
        results_doc.merge_seeds(whole, rest, "x")
    with pytest.raises(SystemExit, match="steps_per_episode is 200"):
        results_doc.merge_seeds(first, {**rest, "steps_per_episode": 200}, "x")
    with pytest.raises(SystemExit, match="methods"):
        results_doc.merge_seeds(first, {**rest, "methods": rest["methods"][:1]}, "x")


def test_the_grid_priors_episodes_are_counted_in_a_second_budget_column():
    """A grid-prior variant's episodes to target, with the grid's episodes
    (stated in the task's Q1) added; every other method's are its own."""
    summary = json.loads((ROOT / "docs" / "results" / "summary.json").read_text())
    page = (ROOT / "docs" / "results.md").read_text()
    seen = 0
    for task, entry in summary.items():
        q2 = entry.get("q2")
        if not q2 or not q2.get("grid_methods"):
            continue
        grid = json.loads((RUNS / task / "grid_summary.json").read_text())["episodes"]
        assert q2["grid_episodes_not_counted"] == grid, task
        section = page.split(f"(`{task}`)", 1)[1].split("\n## ", 1)[0]
        rows = {line.split(" | ")[0].lstrip("| "): line for line in section.splitlines() if line.startswith("| ")}
        for name, m in q2["methods"].items():
            cells = [c.strip() for c in rows[name].strip("|").split("|")]
            e = m["episodes_to_target"]
            want = "not reached" if e is None else str(e + grid if name in q2["grid_methods"] else e)
            # The last four columns: to target, grid counted, sources, fit failures.
            assert cells[-3] == want, (task, name, cells[-4:])
            assert cells[-4] == ("not reached" if e is None else str(e)), (task, name)
        seen += 1
    assert seen >= 5, seen
