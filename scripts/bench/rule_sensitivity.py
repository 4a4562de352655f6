#!/usr/bin/env python3
"""How much an outside method's score owes to its recommendation rule.

    scripts/bench/rule_sensitivity.py TASK RUN_DIR OUTSIDE.json [--hetbo BIN]

For each method of OUTSIDE.json (scripts/bench/outside_baselines.py), the
best-observed trial of each seed at the full budget is re-evaluated through
`hetbo evaluate` on the same fresh episodes as the recommendation that was
scored (seed index, checkpoint), and set beside the rule the method ran
with. Both are compared with the default `bo{}` of RUN_DIR (`bo_hetero`, or
`hetero`) by the exact two-sided Wilcoxon signed-rank test of the paired
per-seed differences. A sensitivity check stated beside the benchmark's
primary comparison, not a part of its Holm family. Prints Markdown.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
import stats  # noqa: E402
from benchmark_report import hetbo_methods  # noqa: E402
from results_table import fmt  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("task")
    ap.add_argument("run", type=Path)
    ap.add_argument("outside", type=Path)
    ap.add_argument("--hetbo", type=Path, default=ROOT / "target" / "release" / "hetbo")
    a = ap.parse_args(argv)
    d = json.loads(a.outside.read_text())
    _, mine = hetbo_methods(a.run)
    default = next(n for n in ("bo_hetero", "hetero") if n in mine)
    ref = mine[default]["per_seed"]
    last = str(d["settings"]["checkpoints"][-1])
    cmd = [str(a.hetbo), "evaluate", str(ROOT / d["experiment"])]
    ev = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1, cwd=ROOT)
    print(f"**{a.task}**: re-evaluated at the full budget on {d['settings']['reeval']} fresh episodes\n")
    print("| method | rule | mean ± se | median | p vs the default |")
    print("|---|---|---|---|---|")
    for m, v in d["methods"].items():
        ran, best = {}, {}
        for sd in v["seeds"]:
            s, tr = int(sd["seed_index"]), sd["trials"]
            j = max(range(len(tr)), key=lambda i: tr[i]["y"])
            req = {"x": tr[j]["x"], "seed_index": s, "reeval": int(last), "episodes": d["settings"]["reeval"]}
            assert ev.stdin is not None and ev.stdout is not None
            ev.stdin.write(json.dumps(req) + "\n")
            ev.stdin.flush()
            r = json.loads(ev.stdout.readline())
            if "error" in r:
                raise SystemExit(f"hetbo evaluate: {r['error']}")
            best[s] = statistics.fmean(r["returns"])
            ran[s] = float(sd["checkpoints"][last]["reeval_mean"])
        for rule, vals in (("as run", ran), ("best observed", best)):
            common = sorted(set(vals) & set(ref))
            xs = [vals[k] for k in common]
            p = stats.wilcoxon_exact_p([ref[k] - vals[k] for k in common])
            se = statistics.stdev(xs) / len(xs) ** 0.5
            print(f"| `{m}` | {rule} | {fmt(statistics.fmean(xs))} ± {fmt(se)} | {fmt(statistics.median(xs))} | {p:.2g} |")
    assert ev.stdin is not None
    ev.stdin.close()
    ev.wait(timeout=60)
    return 0


if __name__ == "__main__":
    sys.exit(main())
