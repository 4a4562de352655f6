#!/usr/bin/env python3
"""docs/results.md and docs/results/summary.json, made from the committed run
summaries under docs/results/runs/TASK/ (scripts/reproduce.sh puts them there).

    scripts/results_doc.py             write both files
    scripts/results_doc.py --check     exit 1 if either differs from what the
                                       summaries give (the test suite runs this)
    scripts/results_doc.py --collect TASK DIR --wall grid=S … --command grid=CMD …
                                       copy DIR/grid, DIR/run, DIR/run_extra, DIR/outside.json
                                       and their figures into docs/
    scripts/results_doc.py --merged TASK
                                       print the task's run summary with its later
                                       methods and further seeds merged in, for
                                       `hetbo plot --summary FILE --out DIR`

Per task directory:
    grid_summary.json   summary.json of `hetbo grid` (Q1: heteroscedasticity)
    grid_points.csv     the grid's cells: mean, std per cell
    run_summary.json    summary.json of `hetbo run TASK-paper.lua --reevaluate N`
    run_extra_summary.json
                        summary.json of `hetbo run TASK-paper-extra.lua`, methods
                        added later on the same episodes (optional; merged into
                        the table after checking that it is the same protocol
                        and that its start point's returns are run_summary's)
    run_fromK_summary.json, run_extra_fromK_summary.json
                        `hetbo run … --first-seed K`: more seeds of the same
                        comparison, run later (scripts/reproduce.sh
                        FIRST_SEED=K); their seeds are added to run_summary's
                        (run_extra_summary's) after checking that the protocol
                        and the methods are the same and no seed is in both
    outside.json        Optuna TPE on the same episodes (optional)
    meta.json           wall times, the commands that made the files and, per
                        command, the commit of hetbo it ran (`commits`; an
                        older `commit` holds for every command)
    reading.md          the hand-written reading of the numbers (optional)

Statistics: re-evaluated return of each seed's recommendation, mean ±
standard error over seeds, at every checkpoint; two-sided exact Wilcoxon
signed-rank p-values (scripts/stats.py), Holm-adjusted at the full budget over
each task's family, of the paired per-seed differences (same seed index =
same episodes) against every BO-hetero variant (bo_hetero, bo_hetero_grid,
bo_hetero_warp, …); the episodes
each method needs before its mean re-evaluated return has come 95 % of the
way from the common start point's return to the best re-evaluated return any
method reached. Standard library only.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
import results_table as rt  # noqa: E402
import stats  # noqa: E402

RUNS = ROOT / "docs" / "results" / "runs"
DOC = ROOT / "docs" / "results.md"
SUMMARY = ROOT / "docs" / "results" / "summary.json"
OTHER = ROOT / "docs" / "results" / "other.md"
# Per-seed scores of the risk benchmark (scripts/bench/risk_report.py --save).
RISK = ROOT / "docs" / "results" / "risk"

# Task module names in the paper's order, with Table II's grid optimum.
TASKS = {
    "pendulum": {"title": "Pendulum", "table2": (0.694, 1.579)},
    "cartpole": {"title": "Cart-pole", "table2": (0.757, 0.158)},
    "acrobot": {"title": "Acrobot", "table2": (0.063, 8.421)},
    "half_cheetah": {"title": "Half-cheetah", "table2": (0.026, 0.263)},
    "reacher": {"title": "Reacher", "table2": (0.005, 0.131)},
    "robot_circle": {"title": "Robot (skid-steer circle, robot_sim)", "table2": None},
}
FIGURES = {
    # run-dir file → docs/results/TASK_<name>.png
    ("grid", "grid_spread.png"): "grid_spread",
    ("grid", "noise_vs_measured.png"): "noise_vs_measured",
    ("grid", "reward_lambda.png"): "reward_lambda",
    ("grid", "reward_sigma.png"): "reward_sigma",
    # A task with later methods or further seeds: reproduce.sh then draws
    # this figure again from the merged summaries (`hetbo plot --summary`).
    ("run", "best_so_far.png"): "comparison",
}
REF = "bo_hetero"
REF_GRID = "bo_hetero_grid"


def grid_methods(methods):
    """The methods that fitted their noise model on the grid's episodes:
    bo_hetero_grid and the variants named after it (bo_hetero_grid_warp)."""
    return sorted(m for m in methods if m == REF_GRID or m.startswith(REF_GRID + "_"))


def hetero_refs(names) -> list[str]:
    """Every BO-hetero variant of a run (bo_hetero, bo_hetero_grid,
    bo_hetero_warp, …), in the run's order: each is tested against the
    other methods."""
    return [n for n in names if n == REF or n.startswith(REF + "_")]


WITHIN = 0.05
# Commits whose `--reevaluate` drew new episodes at every checkpoint (since
# then a seed's re-evaluation episodes are the same at all of them).
PER_CHECKPOINT_REEVAL = {"c898a89"}


def load(p: Path):
    return json.loads(p.read_text())


def grid_cells(path: Path) -> list[dict]:
    with path.open() as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def methods_of(run: dict, outside: dict | None) -> list[dict]:
    ms = [dict(m) for m in run["methods"]]
    if outside is not None:
        spent = {c["checkpoint"]: c["episodes_spent"] for m in run["methods"] for c in m["reevaluated"]}
        rows = rt.outside_methods(outside)
        for r in rows:
            for c in r["reevaluated"]:
                c["episodes_spent"] = spent.get(c["checkpoint"], 0)
        ms += rows
    return ms


def paired(a: dict, b: dict, checkpoint: int) -> list[float] | None:
    """Per-seed differences a − b of the re-evaluated returns at a checkpoint."""
    ca = next((c for c in a["reevaluated"] if c["checkpoint"] == checkpoint), None)
    cb = next((c for c in b["reevaluated"] if c["checkpoint"] == checkpoint), None)
    if ca is None or cb is None or len(ca["per_seed"]) != len(cb["per_seed"]) or a is b:
        return None
    return [x - y for x, y in zip(ca["per_seed"], cb["per_seed"])]


def paired_p(a: dict, b: dict, checkpoint: int) -> float | None:
    d = paired(a, b, checkpoint)
    return None if d is None else rt.wilcoxon_p(d)


def paired_median(a: dict, b: dict, checkpoint: int) -> float | None:
    d = paired(a, b, checkpoint)
    return None if d is None else statistics.median(d)


# What must agree for a later run's methods to pair seed by seed with the
# main run's: the same protocol, hence the same episode seeds.
SAME_PROTOCOL = ("experiment", "dims", "iterations", "episodes_per_point", "steps_per_episode", "batch", "reevaluate")


def merge_extra(run: dict, extra: dict, where: str) -> dict:
    """`run` with the methods of `extra`, a later run of added methods on the
    same episodes. Refused, naming the field, unless the protocol, the seeds
    and the common start point's returns (its first best-so-far value, a
    function of the episodes alone) agree, and no method is in both."""
    for k in SAME_PROTOCOL:
        if run.get(k) != extra.get(k):
            raise SystemExit(f"results_doc.py: {where}: {k} is {extra.get(k)!r}, the main run's is {run.get(k)!r}")
    names = {m["method"] for m in run["methods"]}
    seeds = [s["seed"] for s in run["methods"][0]["seeds"]]
    start = run["methods"][0]["curve_mean"][0]
    for m in extra["methods"]:
        if m["method"] in names:
            raise SystemExit(f"results_doc.py: {where}: method {m['method']} is in the main run too")
        if [s["seed"] for s in m["seeds"]] != seeds:
            raise SystemExit(f"results_doc.py: {where}: {m['method']} has seeds {[s['seed'] for s in m['seeds']]}, "
                             f"the main run {seeds}")
        if abs(m["curve_mean"][0] - start) > 1e-9 * max(1.0, abs(start)):
            raise SystemExit(f"results_doc.py: {where}: {m['method']}'s start point returns {m['curve_mean'][0]!r} "
                             f"on average, the main run's {start!r}: not the same episodes")
    out = dict(run)
    out["methods"] = run["methods"] + extra["methods"]
    out["episodes"] = run.get("episodes", 0) + extra.get("episodes", 0)
    out["replayed"] = run.get("replayed", 0) + extra.get("replayed", 0)
    return out


def _pooled(parts: list[tuple[int, float, float]]) -> tuple[float, float]:
    """Mean and sample standard deviation of the union of groups given as
    (n, mean, sample std), as hetbo's summaries give them."""
    n = sum(k for k, _, _ in parts)
    mean = sum(k * m for k, m, _ in parts) / n
    ss = sum((k - 1) * sd * sd + k * (m - mean) ** 2 for k, m, sd in parts)
    return mean, (ss / (n - 1)) ** 0.5 if n > 1 else 0.0


def merge_seeds(run: dict, more: dict, where: str) -> dict:
    """`run` with the seeds of `more`, a run of further seeds of the same
    comparison (`hetbo run --first-seed K`). Refused, naming the field,
    unless the protocol and the methods agree and no seed is in both. Every
    statistic over seeds is recomputed over the union: means and sample
    standard deviations of the best-so-far curves from the groups', the
    re-evaluations from their per-seed values (kept in seed order, so that
    methods still pair seed by seed)."""
    for k in SAME_PROTOCOL:
        if run.get(k) != more.get(k):
            raise SystemExit(f"results_doc.py: {where}: {k} is {more.get(k)!r}, the first seeds' is {run.get(k)!r}")
    names = [m["method"] for m in run["methods"]]
    if [m["method"] for m in more["methods"]] != names:
        raise SystemExit(f"results_doc.py: {where}: methods {[m['method'] for m in more['methods']]}, "
                         f"the first seeds' {names}")
    out = dict(run)
    out["methods"] = []
    for a, b in zip(run["methods"], more["methods"]):
        sa, sb = [s["seed"] for s in a["seeds"]], [s["seed"] for s in b["seeds"]]
        if set(sa) & set(sb):
            raise SystemExit(f"results_doc.py: {where}: {a['method']}'s seeds {sorted(set(sa) & set(sb))} are in both")
        if sb and sa and min(sb) < max(sa):
            raise SystemExit(f"results_doc.py: {where}: {a['method']}'s seeds {sb} come before {sa}; add parts in seed order")
        na, nb = len(sa), len(sb)
        m = dict(a)
        m["seeds"] = a["seeds"] + b["seeds"]
        finals = [s["best_y"] for s in m["seeds"]]
        m["mean_best_y"] = statistics.fmean(finals)
        m["std_best_y"] = statistics.stdev(finals) if len(finals) > 1 else 0.0
        n = min(len(a["curve_mean"]), len(b["curve_mean"]))
        curve = [_pooled([(na, a["curve_mean"][i], a["curve_std"][i]), (nb, b["curve_mean"][i], b["curve_std"][i])])
                 for i in range(n)]
        m["curve_mean"] = [c[0] for c in curve]
        m["curve_std"] = [c[1] for c in curve]
        m["sources"] = {k: a.get("sources", {}).get(k, 0) + b.get("sources", {}).get(k, 0)
                        for k in sorted(set(a.get("sources", {})) | set(b.get("sources", {})))}
        m["fit_failures"] = a.get("fit_failures", 0) + b.get("fit_failures", 0)
        rb = {c["checkpoint"]: c for c in b["reevaluated"]}
        if sorted(rb) != sorted(c["checkpoint"] for c in a["reevaluated"]):
            raise SystemExit(f"results_doc.py: {where}: {a['method']}'s checkpoints differ")
        m["reevaluated"] = []
        for ca in a["reevaluated"]:
            cb = rb[ca["checkpoint"]]
            per = ca["per_seed"] + cb["per_seed"]
            k = len(per)
            sd = statistics.stdev(per) if k > 1 else 0.0
            m["reevaluated"].append({
                **ca,
                "seeds": k,
                "mean": statistics.fmean(per),
                "se": sd / k ** 0.5,
                "per_seed": per,
                "best_observed": (ca["seeds"] * ca["best_observed"] + cb["seeds"] * cb["best_observed"]) / k,
                "by_model": ca["by_model"] + cb["by_model"],
            })
        out["methods"].append(m)
    out["episodes"] = run.get("episodes", 0) + more.get("episodes", 0)
    out["replayed"] = run.get("replayed", 0) + more.get("replayed", 0)
    out["complete"] = bool(run.get("complete", True) and more.get("complete", True))
    bests = [x for x in (run.get("best"), more.get("best")) if x]
    if bests:
        out["best"] = max(bests, key=lambda x: x["y"])
    return out


def seed_parts(d: Path, stem: str) -> list[Path]:
    """`STEM_fromK_summary.json` of a task directory, by K."""
    found = []
    for f in d.glob(f"{stem}_from*_summary.json"):
        k = f.name[len(stem) + len("_from"):-len("_summary.json")]
        if k.isdigit():
            found.append((int(k), f))
    return [f for _, f in sorted(found)]


def with_parts(d: Path, stem: str, task: str) -> dict:
    run = load(d / f"{stem}_summary.json")
    for f in seed_parts(d, stem):
        run = merge_seeds(run, load(f), f"{task}/{f.name}")
    return run


def commits_of(meta: dict) -> dict[str, str]:
    """The commit each command ran at: `commits`, or the one `commit` of an
    older meta.json for all of them."""
    c = dict(meta.get("commits", {}))
    for k in meta.get("commands", {}):
        if k not in c and meta.get("commit"):
            c[k] = meta["commit"]
    return c


def merged_run(task: str) -> dict:
    """The task's run summary with its further seeds and its later
    methods (and theirs) merged in, as its tables are made from."""
    d = RUNS / task
    run = with_parts(d, "run", task)
    if (d / "run_extra_summary.json").is_file():
        run = merge_extra(run, with_parts(d, "run_extra", task), f"{task}/run_extra_summary.json")
    return run


GRID_DATA = ROOT / "scripts" / "experiments" / "data"
Q1_ALPHA = 0.01


def where_it_matters(task: str) -> dict | None:
    """Q1 over the cells a tuner would want, from the grid's episodes
    (scripts/experiments/data/TASK_grid.csv): the Brown–Forsythe test over
    the top half of cells by mean return, and over every cell but the
    smallest-σ_ε row (σ_ε ≈ 0, where the controller does not explore)."""
    path = GRID_DATA / f"{task}_grid.csv"
    if not path.is_file():
        return None
    cells: dict[tuple[float, float], list[float]] = {}
    with path.open() as f:
        for row in csv.DictReader(f):
            cells.setdefault((float(row["lambda"]), float(row["sigma"])), []).append(float(row["return"]))
    by_mean = sorted(cells, key=lambda c: statistics.fmean(cells[c]), reverse=True)
    top = by_mean[: len(by_mean) // 2]
    low_sigma = min(c[1] for c in cells)
    no_row = [c for c in cells if c[1] != low_sigma]
    out = {}
    for name, keys in (("top_half", top), ("without_lowest_sigma", no_row)):
        f, d1, d2, pv = stats.brown_forsythe([cells[c] for c in keys])
        out[name] = {
            "cells": len(keys),
            "f": f,
            "df1": d1,
            "df2": d2,
            "p": pv,
            "verdict": "heteroscedastic" if pv < Q1_ALPHA else "not shown heteroscedastic",
        }
    return out


def task_data(task: str) -> dict | None:
    d = RUNS / task
    if not (d / "run_summary.json").is_file() and not (d / "grid_summary.json").is_file():
        return None
    meta = load(d / "meta.json") if (d / "meta.json").is_file() else {"wall_s": {}, "commands": {}}
    out: dict = {
        "task": task,
        "wall_s": meta.get("wall_s", {}),
        "commands": meta.get("commands", {}),
        "commits": commits_of(meta),
    }
    cells = grid_cells(d / "grid_points.csv") if (d / "grid_points.csv").is_file() else []
    if (d / "grid_summary.json").is_file():
        g = load(d / "grid_summary.json")
        h = g.get("heteroscedasticity")
        best = max(cells, key=lambda c: c["mean"]) if cells else None
        out["q1"] = {
            "cells": h["cells"] if h else len(cells),
            "episodes": g["episodes"],
            "episodes_per_cell": g["episodes_per_point"],
            "steps_per_episode": g["steps_per_episode"],
            "std_min": h["std_min"] if h else None,
            "std_max": h["std_max"] if h else None,
            "std_ratio": h["std_ratio"] if h else None,
            "top_half_std_ratio": h["top_half_std_ratio"] if h else None,
            "brown_forsythe": h["brown_forsythe"] if h else None,
            "levene": h["levene"] if h else None,
            "verdict": h["verdict"] if h else "not tested",
            "grid_optimum": {"lambda": best["lambda"], "sigma": best["sigma"], "mean": best["mean"]} if best else None,
            "table2_optimum": dict(zip(("lambda", "sigma"), TASKS[task]["table2"])) if TASKS[task]["table2"] else None,
            "grid_range": (max(c["mean"] for c in cells) - min(c["mean"] for c in cells)) if cells else None,
            "where_it_matters": where_it_matters(task),
        }
    if (d / "run_summary.json").is_file():
        run = merged_run(task)
        outside = load(d / "outside.json") if (d / "outside.json").is_file() else None
        ms = methods_of(run, outside)
        cks = sorted({c["checkpoint"] for m in ms for c in m["reevaluated"]})
        last = cks[-1] if cks else None
        refs = {n: next(m for m in ms if m["method"] == n) for n in hetero_refs([m["method"] for m in ms])}
        ref, refg = refs.get(REF), refs.get(REF_GRID)
        best = max((c["mean"] for m in ms for c in m["reevaluated"]), default=None)
        # Every method's first point is the common start: the best-so-far
        # curve's first value is its mean return over the seeds.
        starts = [m["curve_mean"][0] for m in run["methods"] if m.get("curve_mean")]
        start_y = sum(starts) / len(starts) if starts else None
        target = (
            start_y + (1 - WITHIN) * (best - start_y)
            if best is not None and start_y is not None and best > start_y
            else None
        )
        methods = {}
        for m in ms:
            cps = [
                {k: c[k] for k in ("checkpoint", "episodes_spent", "seeds", "mean", "se", "best_observed")}
                for c in m["reevaluated"]
            ]
            reach = next((c["episodes_spent"] for c in cps if target is not None and c["mean"] >= target), None)
            methods[m["method"]] = {
                "seeds": max((c["seeds"] for c in cps), default=0),
                "checkpoints": cps,
                "p_vs_bo_hetero": paired_p(ref, m, last) if ref else None,
                "p_vs_bo_hetero_grid": paired_p(refg, m, last) if refg else None,
                "median_diff_bo_hetero_minus_this": paired_median(ref, m, last) if ref else None,
                "median_diff_bo_hetero_grid_minus_this": paired_median(refg, m, last) if refg else None,
                "p_vs_bo_hetero_at": {str(c): paired_p(ref, m, c) for c in cks} if ref else {},
                "p_vs_bo_hetero_grid_at": {str(c): paired_p(refg, m, c) for c in cks} if refg else {},
                # The same for every BO-hetero variant, keyed by its name.
                "p_vs_at": {n: {str(c): paired_p(r, m, c) for c in cks} for n, r in refs.items()},
                "median_diff_vs": {n: paired_median(r, m, last) for n, r in refs.items()},
                "episodes_to_target": reach,
                "sources": m.get("sources", {}),
                "fit_failures": m.get("fit_failures", 0),
            }
        # One family per task: every BO-hetero variant against every other
        # method at the full budget, Holm-adjusted together.
        fam = [(r, n) for r in refs for n in methods if n != r]
        adj = stats.holm([methods[n]["p_vs_at"].get(r, {}).get(str(last)) for r, n in fam])
        for (r, n), a in zip(fam, adj):
            methods[n].setdefault("p_holm_vs", {})[r] = a
        out["q2"] = {
            "seeds": max((v["seeds"] for v in methods.values()), default=0),
            "holm_family": len([a for a in adj if a is not None]),
            "iterations": run["iterations"],
            "episodes_per_point": run["episodes_per_point"],
            "steps_per_episode": run["steps_per_episode"],
            "reevaluate": run["reevaluate"],
            "checkpoints": cks,
            "start_y": start_y,
            "best_reevaluated": best,
            "target": target,
            # Only a method that fitted its noise model on the grid had them:
            # bo_hetero_grid and its variants (bo_hetero_grid_warp, …).
            "grid_methods": grid_methods(methods),
            "grid_episodes_not_counted": out.get("q1", {}).get("episodes") if grid_methods(methods) else None,
            # Episodes copied from an identical one (same x and seed on a
            # deterministic plant) rather than run: the wall time paid for
            # the others only; each method is charged for all of them.
            "episodes": run.get("episodes"),
            "replayed": run.get("replayed", 0),
            "methods": methods,
            "verdict": verdict(methods, last, set(grid_methods(methods)), out.get("q1", {}).get("episodes") or 0),
        }
    return out


def verdict(methods: dict, last: int | None, grid: set | None = None, extra: int = 0) -> str:
    """The paper's Q2 claim, BO-hetero ahead of BO-homo and CMA-ES, at the
    last checkpoint, for each BO-hetero variant: the paired test's direction
    with Holm-adjusted p < 0.05 (the task's family) is a win or a loss, p ≥ 0.05 is level, and a direction the
    mean contradicts is reported as such."""
    if last is None:
        return "no re-evaluation"

    def final(name):
        m = methods.get(name)
        c = m and next((c for c in m["checkpoints"] if c["checkpoint"] == last), None)
        return c["mean"] if c else None

    parts = []
    for ref in hetero_refs(methods):
        words = []
        wins = losses = mixed = tested = 0
        for other in ("bo_homo", "cmaes"):
            if other not in methods:
                continue
            o = methods[other]
            a, b = final(ref), final(other)
            p = o.get("p_holm_vs", {}).get(ref)
            med = o["median_diff_vs"].get(ref)
            if a is None or b is None or p is None or med is None:
                continue
            tested += 1
            # The direction is the paired test's (the median per-seed
            # difference); the mean can disagree when one seed fails badly.
            if p >= 0.05:
                words.append(f"level with {other} (Holm p = {p:.2g})")
            elif (med > 0) == (a > b):
                words.append(f"{'ahead of' if med > 0 else 'behind'} {other} (Holm p = {p:.2g})")
                wins += med > 0
                losses += med < 0
            else:
                mixed += 1
                words.append(
                    f"{'ahead of' if med > 0 else 'behind'} {other} seed by seed (median difference "
                    f"{rt.fmt(med)}, Holm p = {p:.2g}) but {'behind' if med > 0 else 'ahead'} in the mean "
                    f"({rt.fmt(a)} against {rt.fmt(b)})"
                )
        if not tested:
            continue
        if losses:
            head = "claim fails"
        elif mixed:
            head = "claim holds seed by seed but not in the mean"
        elif wins == tested:
            head = "claim holds"
        elif wins:
            head = "claim holds in part"
        else:
            head = "no difference resolved"
        parts.append(f"{ref}: {head} — " + ", ".join(words))
    reach = {n: m["episodes_to_target"] for n, m in methods.items()}
    grid = grid or set()

    def reached(n, e):
        if e is None:
            return f"{n} never"
        # The grid prior's episodes are a cost too: its second budget.
        return f"{n} {e} ({e + extra} with the grid)" if n in grid else f"{n} {e}"

    order = ", ".join(reached(n, e) for n, e in sorted(reach.items(), key=lambda kv: (kv[1] is None, kv[1] or 0)))
    return "at the full budget, " + "; ".join(parts) + f". Episodes to target: {order}"


def fmtp(p):
    return "—" if p is None else f"{p:.2g}"


def fnum(v):
    return "—" if v is None else rt.fmt(v)


def wim(q: dict, part: str) -> str:
    """A Q1 test over part of the grid: p, and bold where it is heteroscedastic."""
    w = (q.get("where_it_matters") or {}).get(part)
    if not w:
        return "—"
    p = f"{w['p']:.1e} ({w['cells']} cells)"
    return f"**{p}**" if w["p"] < Q1_ALPHA else p


def render(data: dict[str, dict]) -> str:
    L = []
    L.append("# Results\n")
    L.append(
        "Made by `scripts/results_doc.py` from the run summaries committed under "
        "`docs/results/runs/`; `scripts/reproduce.sh TASK` runs them again "
        "(the commands of every run are printed beside its numbers). Machine: "
        "2 cores, 24 GiB, no GPU, shared with builds while these ran, so the wall "
        "times are upper bounds.\n"
    )
    L.append(
        "Protocol. **Q1** (is the return's noise heteroscedastic?): `hetbo grid` "
        "over Table II's box, n episodes per cell; the per-cell standard deviation, "
        "its ratio max/min over all cells and over the top half of cells by mean, and "
        "the Brown–Forsythe test of equal variance across cells (Levene's mean-centred "
        "form beside it); the verdict is the test at level 0.01. Beside it the same test where "
        "a tuner spends its episodes (scripts/stats.py, from the grid's episodes in "
        "`scripts/experiments/data/TASK_grid.csv`): over the top half of cells by mean return, "
        "and over every cell but the smallest-σ_ε row, where the controller barely explores and "
        "fails; a p in bold is heteroscedastic there at 0.01. **Q2** (does BO-hetero "
        "need fewer episodes?): every method of a seed sees the same episodes (common "
        "random numbers) and starts from the same point; BO-hetero learns its noise "
        "model online from the replicates (`bo_hetero`) or, as in the paper, fits it "
        "once on the grid's episodes and keeps it fixed (`bo_hetero_grid`: those "
        "grid episodes are not in the checkpoint budgets, which are the paper's, but "
        "are added to its episodes to target in a second column, \"grid counted\", and "
        "are stated beside each table); a `_warp` variant (cart-pole, reacher) fits the same model to "
        "Yeo–Johnson-warped returns (`warp = \"yeo_johnson\"`, docs/scripting.md). Methods "
        "added to a task later (`TASK-paper-extra.lua`) run on the same episodes and are "
        "merged into its table only once their start point's returns equal the main run's; "
        "a comparison too long for one sitting is run in parts of seeds (`hetbo run --first-seed K`, "
        "each seed exactly as a run of all seeds runs it), whose seeds are added up once their "
        "protocol and methods are checked to be the same. "
        "Each seed's recommendation is re-evaluated on fresh episodes "
        "(seeds disjoint from the run's, the same for every method) after iterations "
        "5, 10, 20 and the last; tables give the mean ± standard error over seeds, "
        "two-sided exact Wilcoxon signed-rank p-values of the paired differences against each "
        "BO-hetero variant (exact null distribution of the signed ranks, ties at mid-ranks, "
        "scripts/stats.py; with 5 seeds no p below 0.0625 is possible), the same at the full "
        "budget Holm-adjusted over the task's family (every BO-hetero variant against every "
        "other method), a verdict per variant against BO-homo and CMA-ES, and the "
        "episodes a method needs until its mean re-evaluated return has come "
        f"{int(100 * (1 - WITHIN))} % of the way from the common start point's return to the best "
        "re-evaluated mean of any method (\"episodes to target\"). A seed's re-evaluation "
        "episodes are the same at every checkpoint and for every method, so both a column "
        "(methods) and a row (checkpoints) compare recommendations on the same episodes.\n"
    )
    # Q1 overview.
    L.append("## Q1: heteroscedasticity per task\n")
    L.append("| task | cells × episodes | std min … max | ratio all / top half | Brown–Forsythe F (df) | p | Levene p | verdict | top half: p | without σ_ε ≈ 0: p | grid optimum λ, σ_ε | Table II λ, σ_ε |")
    L.append("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for t, v in TASKS.items():
        q = data.get(t, {}).get("q1") if data.get(t) else None
        if not q:
            L.append(f"| {t} | not run | | | | | | | | | | |")
            continue
        bf, lv = q["brown_forsythe"], q["levene"]
        go, t2 = q["grid_optimum"], q["table2_optimum"]
        t2s = "—" if not t2 else f"{t2['lambda']}, {t2['sigma']}"
        L.append(
            f"| {t} | {q['cells']} × {q['episodes_per_cell']} | {fnum(q['std_min'])} … {fnum(q['std_max'])} "
            f"| {fnum(q['std_ratio'])} / {fnum(q['top_half_std_ratio'])} "
            f"| {bf['f']:.4g} ({bf['df1']:.0f}, {bf['df2']:.0f}) | {bf['p']:.1e} | {lv['p']:.1e} | **{q['verdict']}** "
            f"| {wim(q, 'top_half')} | {wim(q, 'without_lowest_sigma')} "
            f"| {go['lambda']:.3g}, {go['sigma']:.3g} | {t2s} |"
        )
    L.append("")
    hetero_in = {}
    for part in ("top_half", "without_lowest_sigma"):
        hetero_in[part] = [
            t for t in TASKS
            if ((((data.get(t) or {}).get("q1") or {}).get("where_it_matters") or {}).get(part) or {}).get("p", 1.0) < Q1_ALPHA
        ]
    names = lambda ts: ", ".join(ts) if ts else "none"  # noqa: E731
    L.append(
        "Where a tuner spends its episodes the picture is narrower: over the top half of cells by mean, "
        f"heteroscedastic at 0.01 on {names(hetero_in['top_half'])}; without the σ_ε ≈ 0 row, on "
        f"{names(hetero_in['without_lowest_sigma'])}. So the spread the whole-box test detects sits mostly "
        "in cells a good tuner leaves after its first points: the σ_ε ≈ 0 row and the cliff beside it.\n"
    )
    for t, v in TASKS.items():
        d = data.get(t)
        L.append(f"## {v['title']} (`{t}`)\n")
        if not d:
            L.append("Not run under this protocol yet: no summaries in `docs/results/runs/" + t + "/`.\n")
            continue
        cmds = {k: c for k, c in d["commands"].items() if c}
        if cmds:
            commits = d["commits"]
            if commits:
                L.append(
                    "Run with hetbo at the commit beside each command (`git checkout COMMIT` gives "
                    "these numbers bit for bit; a later MPPI noise stream or re-evaluation scheme "
                    "gives other episodes of the same distribution):\n"
                )
            L.append("```sh")
            parts = sorted((k for k in cmds if "_from" in k), key=lambda k: (k.split("_from")[0], int(k.split("_from")[1])))
            for k in ["grid", "run", "run_extra", *parts, "outside"]:
                if k in cmds:
                    at = f", at {commits[k]}" if k in commits else ""
                    L.append(f"{cmds[k]}   # {d['wall_s'].get(k, 0):.0f} s{at}")
            L.append("```\n")
        q1 = d.get("q1")
        if q1:
            L.append(
                f"**Q1.** {q1['cells']} cells × {q1['episodes_per_cell']} episodes of {q1['steps_per_episode']} steps: "
                f"per-cell std {fnum(q1['std_min'])} … {fnum(q1['std_max'])} (ratio {fnum(q1['std_ratio'])}; "
                f"{fnum(q1['top_half_std_ratio'])} over the top half), Brown–Forsythe F = {q1['brown_forsythe']['f']:.2f}, "
                f"p = {q1['brown_forsythe']['p']:.1e}: **{q1['verdict']}**. Best cell λ = {q1['grid_optimum']['lambda']:.3g}, "
                f"σ_ε = {q1['grid_optimum']['sigma']:.3g} (mean {fnum(q1['grid_optimum']['mean'])})"
                + (f"; Table II: λ = {q1['table2_optimum']['lambda']}, σ_ε = {q1['table2_optimum']['sigma']}." if q1["table2_optimum"] else ".")
                + "\n"
            )
        q2 = d.get("q2")
        if q2:
            cks = q2["checkpoints"]
            first = next(iter(q2["methods"].values()))
            spent = {c["checkpoint"]: c["episodes_spent"] for c in first["checkpoints"]}
            L.append(
                f"**Q2.** {q2['seeds']} seeds, {q2['iterations']} iterations × {q2['episodes_per_point']} episodes of "
                f"{q2['steps_per_episode']} steps, {q2['reevaluate']} fresh episodes per re-evaluation"
                + (" (run before re-evaluations shared their episodes across checkpoints: each checkpoint "
                   "had its own, so compare methods within a column, not a curve across checkpoints)"
                   if d["commits"].get("run") in PER_CHECKPOINT_REEVAL else "")
                + (f"; {' and '.join(f'`{m}`' for m in q2['grid_methods'])} also had the grid's "
                   f"{q2['grid_episodes_not_counted']} episodes, not counted in the budget columns but in the last episodes-to-target column" if q2.get("grid_episodes_not_counted") else "")
                + (f"; {q2['replayed']} of its {q2['episodes']} episodes were replays of an identical earlier one "
                   "(same x, same seed, a deterministic simulator), run once, so the wall time above paid for "
                   f"{q2['episodes'] - q2['replayed']}; every method is still charged for each" if q2.get("replayed") else "")
                + f". Target: {fnum(q2['target'])}, {int(100 * (1 - WITHIN))} % of the way from the start point's return "
                f"({fnum(q2['start_y'])}) to the best re-evaluated mean ({fnum(q2['best_reevaluated'])}).\n"
            )
            head = ["method", "seeds"] + [f"@ {c} it. ({spent.get(c, '?')} ep.)" for c in cks]
            at = " · ".join(str(c) for c in cks)
            refs = hetero_refs(q2["methods"])
            head += ["best observed (last)"] + [f"p vs {r} @ {at}" for r in refs] + [f"Holm p vs {r} @ {cks[-1]}" for r in refs] + ["episodes to target", "episodes to target, grid counted", "points (source)", "fit failures"]
            L.append("| " + " | ".join(head) + " |")
            L.append("|" + "---|" * len(head))
            for name, m in q2["methods"].items():
                byc = {c["checkpoint"]: c for c in m["checkpoints"]}
                row = [name, str(m["seeds"])]
                row += [f"{rt.fmt(byc[c]['mean'])} ± {rt.fmt(byc[c]['se'])}" if c in byc else "—" for c in cks]
                row.append(fnum(byc[cks[-1]]["best_observed"]) if cks and cks[-1] in byc else "—")
                for r in refs:
                    ps = [m["p_vs_at"].get(r, {}).get(str(c)) for c in cks]
                    row.append(" · ".join(fmtp(p) for p in ps) if any(p is not None for p in ps) else "—")
                for r in refs:
                    row.append(fmtp(m.get("p_holm_vs", {}).get(r)))
                e = m["episodes_to_target"]
                row.append("not reached" if e is None else str(e))
                # The second budget column: the grid prior's episodes charged to it.
                g = q2.get("grid_episodes_not_counted") or 0
                row.append("not reached" if e is None else str(e + g if name in (q2.get("grid_methods") or []) else e))
                row.append(", ".join(f"{n} {k}" for k, n in sorted(m["sources"].items())) or "—")
                row.append(str(m["fit_failures"]))
                L.append("| " + " | ".join(row) + " |")
            L.append("")
            L.append(f"**Verdict:** {q2['verdict']}.\n")
        figs = [(n, f"results/{t}_{n}.png") for n in dict.fromkeys(FIGURES.values()) if (ROOT / "docs" / "results" / f"{t}_{n}.png").is_file()]
        if figs:
            L.append("| " + " | ".join(n.replace("_", " ") for n, _ in figs) + " |")
            L.append("|" + "---|" * len(figs))
            L.append("| " + " | ".join(f"![]({p})" for _, p in figs) + " |\n")
        reading = RUNS / t / "reading.md"
        if reading.is_file():
            L.append(
                "*p-values in the reading: exact Wilcoxon signed-rank, uncorrected unless a Holm value "
                "is given beside them; the verdict above reads only the Holm-adjusted ones.*\n"
            )
            L.append(reading.read_text().strip() + "\n")
    L += risk_section()
    if OTHER.is_file():
        L.append(OTHER.read_text().strip() + "\n")
    return "\n".join(L)


def risk_section() -> list[str]:
    """The risk benchmark's tables, from the per-seed scores it saved; its
    protocol, commands and reading are docs/risk.md's."""
    saved = sorted(RISK.glob("*.json"))
    if not saved:
        return []
    sys.path.insert(0, str(ROOT / "scripts" / "bench"))
    import risk_report  # noqa: E402

    L = ["## Tuning for the bad days: a quantile objective and safety\n",
         "Every method aims at the 10th percentile of one episode's return (`objective = quantile(0.1)`); the `_safe` "
         "methods also keep out of settings predicted to fall below the failure bound. Scores: each seed's final "
         "recommendation re-evaluated on fresh episodes; failures: tuning episodes below the bound. The protocol, "
         "fixed before the runs, the commands and the reading are in [risk.md](risk.md).\n"]
    for f in saved:
        d = json.loads(f.read_text())
        methods = {m: {int(k): v for k, v in per.items()} for m, per in d["per_seed"].items()}
        rows = risk_report.task_report(d["task"], methods)
        L += rows
    return L


def summary_json(data: dict[str, dict]) -> str:
    out = {}
    for t in TASKS:
        d = data.get(t)
        if not d:
            continue
        e = {"wall_s": d["wall_s"], "commits": d["commits"]}
        if "q1" in d:
            e["q1"] = d["q1"]
        if "q2" in d:
            e["seeds"] = d["q2"]["seeds"]
            e["q2"] = d["q2"]
        out[t] = e
    return json.dumps(out, indent=1, sort_keys=True) + "\n"


def collect(task: str, src: Path, walls: list[str], commands: list[str]) -> None:
    if task not in TASKS:
        raise SystemExit(f"results_doc.py: unknown task {task}; one of {', '.join(TASKS)}")
    dst = RUNS / task
    dst.mkdir(parents=True, exist_ok=True)
    copies = {
        src / "grid" / "summary.json": dst / "grid_summary.json",
        src / "grid" / "grid_points.csv": dst / "grid_points.csv",
        src / "run" / "summary.json": dst / "run_summary.json",
        src / "run_extra" / "summary.json": dst / "run_extra_summary.json",
        src / "outside.json": dst / "outside.json",
    }
    # Runs of further seeds (reproduce.sh FIRST_SEED=K): DIR/run_fromK.
    for sub in sorted(src.glob("run_from*")) + sorted(src.glob("run_extra_from*")):
        copies[sub / "summary.json"] = dst / f"{sub.name}_summary.json"
    for a, b in copies.items():
        if a.is_file():
            shutil.copyfile(a, b)
    for (sub, name), stem in FIGURES.items():
        f = src / sub / name
        if f.is_file():
            shutil.copyfile(f, ROOT / "docs" / "results" / f"{task}_{stem}.png")
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    # Parts not run this time (e.g. the grid with GRID=0) keep their command,
    # wall time and commit.
    old = load(dst / "meta.json") if (dst / "meta.json").is_file() else {}
    meta = {"wall_s": dict(old.get("wall_s", {})), "commands": dict(old.get("commands", {})),
            "commits": commits_of(old)}
    for w in walls:
        k, _, v = w.partition("=")
        meta["wall_s"][k] = float(v)
    for c in commands:
        k, _, v = c.partition("=")
        meta["commands"][k] = v
        if head.stdout.strip():
            meta["commits"][k] = head.stdout.strip()
        else:
            meta["commits"].pop(k, None)
    (dst / "meta.json").write_text(json.dumps(meta, indent=1, sort_keys=True) + "\n")


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true")
    ap.add_argument("--collect", nargs=2, metavar=("TASK", "DIR"))
    ap.add_argument("--merged", metavar="TASK")
    ap.add_argument("--wall", action="append", default=[])
    ap.add_argument("--command", action="append", default=[])
    a = ap.parse_args(argv)
    if a.collect:
        collect(a.collect[0], Path(a.collect[1]), a.wall, a.command)
        return 0
    if a.merged:
        if a.merged not in TASKS or not (RUNS / a.merged / "run_summary.json").is_file():
            raise SystemExit(f"results_doc.py: no run summary of task {a.merged!r} under {RUNS.relative_to(ROOT)}")
        print(json.dumps(merged_run(a.merged), indent=1))
        return 0
    data = {t: d for t in TASKS if (d := task_data(t))}
    doc, summ = render(data), summary_json(data)
    if a.check:
        bad = [p for p, want in ((DOC, doc), (SUMMARY, summ)) if not p.is_file() or p.read_text() != want]
        for p in bad:
            print(f"{p.relative_to(ROOT)} is not what the committed summaries give: run scripts/results_doc.py", file=sys.stderr)
        return 1 if bad else 0
    DOC.write_text(doc)
    SUMMARY.write_text(summ)
    print(f"wrote {DOC.relative_to(ROOT)} and {SUMMARY.relative_to(ROOT)} ({', '.join(data) or 'no tasks'})")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
