#!/usr/bin/env python3
"""Markdown tables of `hetbo run --reevaluate N` results, as in docs/results.md.

    scripts/results_table.py results/pendulum-20 [results/bench/outside_pendulum.json …]

For each run directory, per method: seeds, the re-evaluated return of each
seed's recommendation (mean ± standard error over seeds) at every checkpoint,
the best observed y beside it (biased upwards by noise), the two-sided
Wilcoxon signed-rank p-value of the paired per-seed differences against the
first BO-hetero method (same seed index = same episodes), where each point
came from, and the fit failures. Reads only `summary.json` (and, for outside
baselines, the JSON files of scripts/bench/outside_baselines.py). Standard
library only.
"""

from __future__ import annotations

import json
import math
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import stats  # noqa: E402


def fmt(v: float) -> str:
    a = abs(v)
    if a >= 1e4:
        return f"{v:,.0f}".replace(",", " ")
    return f"{v:.4g}"


def wilcoxon_p(d: list[float]) -> float:
    """Two-sided Wilcoxon signed-rank test, exact (scripts/stats.py); zero
    differences dropped (Wilcoxon's method)."""
    return stats.wilcoxon_exact_p(d)


def outside_rows(path: Path) -> tuple[str, list[dict]]:
    """Methods of an outside-baseline JSON file in summary.json's shape."""
    data = json.loads(path.read_text())
    return data.get("task", path.stem), outside_methods(data)


def outside_methods(data: dict) -> list[dict]:
    """The methods of outside-baseline results in summary.json's shape."""
    rows = []
    for name, m in data["methods"].items():
        per_ck: dict[int, list[tuple[int, float, float]]] = {}
        for seed in m["seeds"]:
            for c, ck in seed["checkpoints"].items():
                per_ck.setdefault(int(c), []).append(
                    (int(seed["seed_index"]), float(ck["reeval_mean"]), float(ck["best_y"]))
                )
        re = []
        for c, v in sorted(per_ck.items()):
            v.sort()
            vals = [x[1] for x in v]
            re.append(
                {
                    "checkpoint": c,
                    "seeds": len(v),
                    "mean": statistics.fmean(vals),
                    "se": statistics.stdev(vals) / math.sqrt(len(vals)) if len(vals) > 1 else 0.0,
                    "per_seed": vals,
                    "best_observed": statistics.fmean(x[2] for x in v),
                    "by_model": 0,
                }
            )
        rows.append({"method": name, "reevaluated": re, "sources": {}, "fit_failures": 0})
    return rows


def table(title: str, s: dict, extra: list[dict]) -> str:
    methods = s["methods"] + extra
    ref = next((m for m in methods if "hetero" in m["method"]), methods[0])
    cks = [c["checkpoint"] for c in ref["reevaluated"]]
    head = ["method", "seeds"]
    for c in ref["reevaluated"]:
        head.append(f"re-evaluated @ {c['checkpoint']} it. ({c['episodes_spent']} ep.)" if "episodes_spent" in c else f"@ {c['checkpoint']}")
    head += [f"best observed @ {cks[-1]}" if cks else "best observed", f"p vs {ref['method']} @ {cks[-1]}" if cks else "p", "points (source)", "fit failures"]
    lines = [
        f"**{title}** — n_r = {s['episodes_per_point']} episodes of {s['steps_per_episode']} steps per point, "
        f"{s['reevaluate']} fresh episodes per re-evaluation",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    ref_last = {c["checkpoint"]: c for c in ref["reevaluated"]}
    for m in methods:
        byc = {c["checkpoint"]: c for c in m["reevaluated"]}
        row = [m["method"], str(max((c["seeds"] for c in m["reevaluated"]), default=0))]
        for c in cks:
            v = byc.get(c)
            row.append(f"{fmt(v['mean'])} ± {fmt(v['se'])}" if v else "—")
        last = byc.get(cks[-1]) if cks else None
        row.append(fmt(last["best_observed"]) if last else "—")
        if last and m is not ref and cks and len(last["per_seed"]) == len(ref_last[cks[-1]]["per_seed"]):
            d = [a - b for a, b in zip(ref_last[cks[-1]]["per_seed"], last["per_seed"])]
            row.append(f"{wilcoxon_p(d):.3g}")
        else:
            row.append("—")
        row.append(", ".join(f"{n} {k}" for k, n in sorted(m.get("sources", {}).items())) or "—")
        row.append(str(m.get("fit_failures", 0)))
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def main(args: list[str]) -> int:
    if not args:
        print(__doc__, file=sys.stderr)
        return 2
    runs = [Path(a) for a in args if Path(a).is_dir()]
    outside = [Path(a) for a in args if Path(a).is_file()]
    for run in runs:
        s = json.loads((run / "summary.json").read_text())
        extra = []
        for o in outside:
            task, rows = outside_rows(o)
            if task == s["experiment"]:
                extra += rows
        print(table(s["experiment"], s, extra))
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
