#!/usr/bin/env python3
"""Markdown tables of `hetbo run` results, as in docs/results.md.

    scripts/results_table.py results/pendulum-5seeds results/cartpole-5seeds

For each run directory: per method, the best observed mean return over seeds
(mean ± std), the best-so-far curve at a quarter, half and all of the
budget, and how many seeds each method won. Reads only `summary.json`.
"""

from __future__ import annotations

import json
import statistics
import sys
from pathlib import Path


def fmt(v: float) -> str:
    a = abs(v)
    return f"{v:.4g}" if a < 1e4 else f"{v:.6g}"


def table(run: Path) -> str:
    s = json.loads((run / "summary.json").read_text())
    methods = s["methods"]
    n_iter = s["iterations"]
    marks = sorted({max(1, n_iter // 4), max(1, n_iter // 2), n_iter})
    # Seed-wise winner (same seed index across methods).
    best_by_seed: dict[int, tuple[float, str]] = {}
    for m in methods:
        for sd in m["seeds"]:
            k = sd["seed"]
            if k not in best_by_seed or sd["best_y"] > best_by_seed[k][0]:
                best_by_seed[k] = (sd["best_y"], m["method"])
    wins = {m["method"]: 0 for m in methods}
    for _, name in best_by_seed.values():
        wins[name] += 1
    head = ["method", "seeds", "best y (mean ± std)"] + [f"best-so-far @ {i}" for i in marks] + ["seeds won"]
    lines = [
        f"**{s['experiment']}** — {n_iter} iterations × {s['episodes_per_point']} episodes × "
        f"{s['steps_per_episode']} steps per seed; `{run}`",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for m in methods:
        ys = [sd["best_y"] for sd in m["seeds"]]
        sd = statistics.stdev(ys) if len(ys) > 1 else 0.0
        row = [m["method"], str(len(ys)), f"{fmt(statistics.mean(ys))} ± {fmt(sd)}"]
        row += [f"{fmt(m['curve_mean'][i - 1])} ± {fmt(m['curve_std'][i - 1])}" for i in marks]
        row.append(str(wins[m["method"]]))
        lines.append("| " + " | ".join(row) + " |")
    b = s.get("best")
    if b:
        xs = ", ".join(f"{d} = {v:.4g}" for d, v in zip(s["dims"], b["x"]))
        lines += ["", f"Best point: {xs} ({b['method']} seed {b['seed']}), y = {fmt(b['y'])}, "
                      f"episode std {fmt(b['std'])}."]
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__, file=sys.stderr)
        return 2
    out = []
    for a in argv:
        p = Path(a)
        if not (p / "summary.json").is_file():
            print(f"{p}: no summary.json (is it a `hetbo run` directory?)", file=sys.stderr)
            return 1
        out.append(table(p))
    print("\n\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
