#!/usr/bin/env python3
"""Stage 1 of docs/benchmark.md: which BO configuration `bo{}` should be.

    scripts/bench/select_default.py results/select_pendulum results/select_cartpole results/select_acrobot

Each directory is a `hetbo run scripts/experiments/select/TASK.lua
--first-seed 1000 --seeds 20 --reevaluate 30` run. Applies the rule the
protocol fixed before the runs:

1. a candidate is out if, on any task, any seed's re-evaluated return at the
   full budget is below the start point's mean return on that seed's
   episodes (observations.csv, source = start);
2. among the rest, the best mean rank of the mean re-evaluated return over
   the tasks wins; ties go to the better mean rank of the 5th percentile,
   then to the earlier (simpler) candidate in the experiment's order.

Prints a Markdown table per task and the verdict. Standard library only.
"""

from __future__ import annotations

import csv
import json
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import stats  # noqa: E402
from results_table import fmt  # noqa: E402


def start_returns(run: Path) -> dict[int, float]:
    """Per seed, the start point's mean return (the same for every method)."""
    out: dict[int, float] = {}
    with (run / "observations.csv").open() as f:
        for row in csv.DictReader(f):
            if row["source"] == "start":
                out.setdefault(int(row["seed"]), float(row["y"]))
    return out


def task_rows(run: Path) -> tuple[str, list[dict]]:
    s = json.loads((run / "summary.json").read_text())
    starts = start_returns(run)
    rows = []
    for m in s["methods"]:
        last = max(m["reevaluated"], key=lambda c: c["checkpoint"])
        per = last["per_seed"]
        seeds = [b["seed"] for b in m["seeds"]]
        below = sum(1 for sd, v in zip(seeds, per) if sd in starts and v < starts[sd])
        rows.append(
            {
                "method": m["method"],
                "n": len(per),
                "mean": statistics.fmean(per),
                "se": statistics.stdev(per) / len(per) ** 0.5 if len(per) > 1 else 0.0,
                "median": statistics.median(per),
                "p5": stats.quantile(per, 0.05),
                "worst": min(per),
                "below_start": below,
                "by_model": last.get("by_model", 0),
                "fit_failures": m.get("fit_failures", 0),
            }
        )
    return s["experiment"], rows


def ranks(values: list[float]) -> list[float]:
    """Rank 1 = largest, ties at mid-ranks."""
    order = sorted(range(len(values)), key=lambda i: -values[i])
    r = [0.0] * len(values)
    i = 0
    while i < len(order):
        j = i
        while j + 1 < len(order) and values[order[j + 1]] == values[order[i]]:
            j += 1
        for k in range(i, j + 1):
            r[order[k]] = (i + j) / 2 + 1
        i = j + 1
    return r


def main(args: list[str]) -> int:
    if not args:
        print(__doc__, file=sys.stderr)
        return 2
    tasks = [task_rows(Path(a)) for a in args]
    names = [r["method"] for r in tasks[0][1]]
    mean_rank = {n: 0.0 for n in names}
    p5_rank = {n: 0.0 for n in names}
    out = {n: 0 for n in names}
    for task, rows in tasks:
        if [r["method"] for r in rows] != names:
            print(f"{task}: other candidates than {names}", file=sys.stderr)
            return 1
        print(f"**{task}** (seeds {rows[0]['n']}, re-evaluated at the full budget)\n")
        print("| candidate | mean ± se | median | 5th pct | worst | seeds below start | fit failures |")
        print("|---|---|---|---|---|---|---|")
        for r in rows:
            print(
                f"| {r['method']} | {fmt(r['mean'])} ± {fmt(r['se'])} | {fmt(r['median'])} | {fmt(r['p5'])} "
                f"| {fmt(r['worst'])} | {r['below_start']} | {r['fit_failures']} |"
            )
            out[r["method"]] += r["below_start"]
        print()
        for n, v in zip(names, ranks([r["mean"] for r in rows])):
            mean_rank[n] += v / len(tasks)
        for n, v in zip(names, ranks([r["p5"] for r in rows])):
            p5_rank[n] += v / len(tasks)
    print("| candidate | seeds below start (all tasks) | mean rank of the mean | mean rank of the 5th pct |")
    print("|---|---|---|---|")
    for n in names:
        print(f"| {n} | {out[n]} | {mean_rank[n]:.2f} | {p5_rank[n]:.2f} |")
    alive = [n for n in names if out[n] == 0]
    if not alive:
        print("\nEvery candidate recommended below the start point on some seed: none passes rule 1.")
        return 0
    best = min(alive, key=lambda n: (mean_rank[n], p5_rank[n], names.index(n)))
    print(f"\nRule 1 keeps {', '.join(alive)}; rule 2 chooses **{best}**.")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
