#!/usr/bin/env python3
"""Tuning for the bad days: the risk benchmark's report (docs/results.md).

    scripts/bench/risk_report.py TASK=RUN_DIR[,RUN_DIR…][,OUTSIDE.json] … [--q 0.1] [--fail R] [--save DIR]
    scripts/bench/risk_report.py TASK=PER_SEED.json[,OUTSIDE.json…] …

`--save DIR` writes each task's per-seed scores to DIR/TASK.json (what the
tables are computed from; docs/results/risk/ holds the committed ones), and
a TASK=PER_SEED.json argument reads them back instead of the runs, adding
the methods of any outside files after it (a peer run later).

Each RUN_DIR is a `hetbo run … --reevaluate N` of the task's risk
experiments (scripts/experiments/risk/TASK*.lua: the quantile objective, the
same with safety, the mean-objective default); OUTSIDE.json is
scripts/bench/outside_baselines.py's file for the quantile experiment (TPE
on the empirical 10th percentile). Everything is read from the journals and
that file, so every method is scored the same way:

* the re-evaluated 10th percentile of each seed's final recommendation
  (linear between order statistics, over its N fresh episodes), and the
  re-evaluated mean beside it;
* failures: tuning episodes (re-evaluations not counted) whose return is
  below the failure bound.

The comparisons fixed before the runs: BO-hetero on the quantile against
every other method, on the per-seed re-evaluated 10th percentile, two-sided
exact Wilcoxon signed-rank test, Holm over that task's family; and
BO-hetero with safety against every other method on failures (the same
test on per-seed failure counts). Prints Markdown. Standard library only.
"""

from __future__ import annotations

import json
import statistics
import sys
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import stats  # noqa: E402

PRIMARY = "bo_hetero"
SAFE = "bo_hetero_safe"


def bound_of(run: Path) -> float | None:
    """The failure bound a run's header records (`safety.min_return`)."""
    with (run / "journal.jsonl").open() as f:
        spec = json.loads(f.readline()).get("spec", {})
    sf = (spec.get("risk") or {}).get("safety")
    return None if sf is None else float(sf["min_return"])


def journal_methods(run: Path, q: float, fail: float) -> dict[str, dict]:
    """Per method: seed → (re-evaluated q, re-evaluated mean, failures)."""
    reeval: dict = defaultdict(list)
    failures: dict = defaultdict(int)
    last: dict = {}
    header = None
    with (run / "journal.jsonl").open() as f:
        for line in f:
            if not line.strip():
                continue
            e = json.loads(line)
            if e.get("kind") == "header":
                header = e["spec"]
                continue
            if e.get("kind") != "episode":
                continue
            key = (e["method"], e["seed"])
            if e.get("reeval") is None:
                failures[key] += e["return"] < fail
            else:
                c = e["reeval"]
                if c >= last.get(key, -1):
                    if c > last.get(key, -1):
                        reeval[key] = []
                    last[key] = c
                    reeval[key].append(e["return"])
    if header is None:
        raise SystemExit(f"{run}/journal.jsonl has no header")
    out: dict[str, dict] = defaultdict(dict)
    for (m, s), rets in reeval.items():
        if len(rets) != header["reevaluate"]:
            continue
        out[m][s] = {
            "q": stats.quantile(rets, q),
            "mean": statistics.fmean(rets),
            "failures": failures.get((m, s), 0),
        }
    return out


def outside_methods(path: Path, q: float, fail: float) -> dict[str, dict]:
    d = json.loads(path.read_text())
    out: dict[str, dict] = {}
    for m, v in d["methods"].items():
        per = {}
        for sd in v["seeds"]:
            cps = sd["checkpoints"]
            rets = cps[max(cps, key=int)]["reeval_returns"]
            n_fail = sum(r < fail for t in sd["trials"] for r in t["returns"])
            per[sd["seed_index"]] = {"q": stats.quantile(rets, q), "mean": statistics.fmean(rets),
                                     "failures": n_fail}
        out[m] = per
    return out


def fmt(v: float) -> str:
    return f"{v:.4g}" if abs(v) < 1e4 else f"{v:.6g}"


def paired(a: dict, b: dict, field: str) -> tuple[list[float], int, int]:
    seeds = sorted(set(a) & set(b))
    d = [a[s][field] - b[s][field] for s in seeds]
    return d, sum(x > 0 for x in d), sum(x < 0 for x in d)


def task_report(task: str, methods: dict[str, dict]) -> list[str]:
    lines = [f"### {task}", ""]
    lines.append("| method | seeds | re-evaluated q₀.₁ (mean ± s.e.) | median | worst | re-evaluated mean (median) | failed tuning episodes (total, median per seed) |")
    lines.append("|---|---:|---:|---:|---:|---:|---:|")
    for m, per in methods.items():
        qs = [v["q"] for v in per.values()]
        ms = [v["mean"] for v in per.values()]
        fs = [v["failures"] for v in per.values()]
        se = statistics.stdev(qs) / len(qs) ** 0.5 if len(qs) > 1 else float("nan")
        lines.append(f"| {m} | {len(qs)} | {fmt(statistics.fmean(qs))} ± {fmt(se)} | {fmt(statistics.median(qs))} | "
                     f"{fmt(min(qs))} | {fmt(statistics.median(ms))} | {sum(fs)}, {statistics.median(fs):g} |")
    lines.append("")
    # A method with fewer seeds than the default's is shown, not tested.
    full = len(methods.get(PRIMARY, {}))
    partial = [m for m, per in methods.items() if len(per) < full]
    if partial:
        lines.append("Not yet run on all seeds, so shown above and left out of the tests: "
                     + ", ".join(f"{m} ({len(methods[m])} of {full})" for m in partial) + ".")
        lines.append("")
    for lead, field, what in ((PRIMARY, "q", "re-evaluated q₀.₁"), (SAFE, "failures", "failed tuning episodes")):
        if lead not in methods:
            continue
        others = [m for m in methods
                  if m != lead and not (lead == PRIMARY and m == SAFE) and m not in partial]
        ps, rows = [], []
        for m in others:
            d, wins, losses = paired(methods[lead], methods[m], field)
            if field == "failures":
                wins, losses = losses, wins
            p = stats.wilcoxon_exact_p(d) if any(x != 0 for x in d) else 1.0
            ps.append(p)
            rows.append((m, len(d), wins, losses, p))
        adj = stats.holm(ps)
        lines.append(f"{lead} against each other method on {what} (exact two-sided Wilcoxon, Holm over {len(rows)}):")
        lines.append("")
        lines.append("| other | seeds | lead better | lead worse | p | Holm p |")
        lines.append("|---|---:|---:|---:|---:|---:|")
        for (m, n, w, l, p), pa in zip(rows, adj):
            lines.append(f"| {m} | {n} | {w} | {l} | {p:.3g} | {pa:.3g} |")
        lines.append("")
    return lines


def main(argv: list[str]) -> int:
    # The failure bound: --fail, else each task's run headers (all equal).
    q, fail_arg, save = 0.1, None, None
    args = []
    it = iter(argv)
    for a in it:
        if a == "--q":
            q = float(next(it))
        elif a == "--fail":
            fail_arg = float(next(it))
        elif a == "--save":
            save = Path(next(it))
        else:
            args.append(a)
    if not args:
        print(__doc__, file=sys.stderr)
        return 2
    out = []
    for spec in args:
        task, _, paths = spec.partition("=")
        methods: dict[str, dict] = {}
        parts = paths.split(",")
        fail = fail_arg
        runs = list(parts)
        first = Path(parts[0])
        if first.suffix == ".json" and "per_seed" in json.loads(first.read_text()):
            # Saved per-seed scores, and maybe outside files to add to them.
            saved = json.loads(first.read_text())
            methods = {m: {int(k): v for k, v in per.items()} for m, per in saved["per_seed"].items()}
            q, fail = saved["q"], saved["fail_below"]
            runs = saved["runs"] + parts[1:]
            parts = parts[1:]
        elif fail is None:
            bounds = {bound_of(Path(p)) for p in parts if not p.endswith(".json")}
            if len(bounds) != 1 or None in bounds:
                raise SystemExit(f"{task}: the runs record failure bounds {bounds}; give one with --fail")
            fail = bounds.pop()
        for p in parts:
            path = Path(p)
            got = outside_methods(path, q, fail) if path.suffix == ".json" else journal_methods(path, q, fail)
            for m, per in got.items():
                if m in methods:
                    raise SystemExit(f"{task}: method {m} appears twice")
                methods[m] = per
        if save is not None:
            save.mkdir(parents=True, exist_ok=True)
            tmp = save / f"{task}.json.tmp"
            tmp.write_text(json.dumps({"task": task, "q": q, "fail_below": fail, "runs": runs,
                                       "per_seed": methods}, indent=1) + "\n")
            tmp.replace(save / f"{task}.json")
        out += task_report(task, methods)
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
