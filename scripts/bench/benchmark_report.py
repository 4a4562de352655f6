#!/usr/bin/env python3
"""Stage 2 of docs/benchmark.md: the default `bo{}` against the other tuners.

    scripts/bench/benchmark_report.py TASK=RUN_DIR[,OUTSIDE.json|OTHER_RUN_DIR|RUN_DIR::A+B …] …

RUN_DIR is `hetbo run scripts/experiments/TASK.lua --seeds 50 --reevaluate 30`
(the default `bo_hetero`, `bo_homo`, CMA-ES, random); OUTSIDE.json the file
of scripts/bench/outside_baselines.py for the same task and seeds (Optuna's
samplers through `hetbo evaluate`, on the same episodes); RUN_DIR::A+B
takes methods A and B of an earlier run of the same experiment and seeds
(the peers, when the default alone is re-run). Per task, at the
full budget: each method's re-evaluated return over seeds (mean ± standard
error, median, 5th percentile, worst), the seeds whose recommendation
re-evaluated below the start point's mean return on that seed's episodes,
and the primary comparison the protocol fixed: the default against each
other method, two-sided exact Wilcoxon signed-rank test of the per-seed
differences, Holm-adjusted over that task's family. Prints Markdown.
Standard library only.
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

DEFAULT = "bo_hetero"
ALPHA = 0.05


def start_returns(run: Path) -> dict[int, float]:
    out: dict[int, float] = {}
    with (run / "observations.csv").open() as f:
        for row in csv.DictReader(f):
            if row["source"] == "start":
                out.setdefault(int(row["seed"]), float(row["y"]))
    return out


def hetbo_methods(run: Path) -> tuple[dict, dict[str, dict[int, float]]]:
    s = json.loads((run / "summary.json").read_text())
    out = {}
    for m in s["methods"]:
        last = max(m["reevaluated"], key=lambda c: c["checkpoint"])
        seeds = [b["seed"] for b in m["seeds"]]
        out[m["method"]] = {
            "per_seed": dict(zip(seeds, last["per_seed"])),
            "fit_failures": m.get("fit_failures", 0),
            "sources": m.get("sources", {}),
        }
    return s, out


def outside_methods(path: Path) -> dict[str, dict]:
    d = json.loads(path.read_text())
    out = {}
    for name, m in d["methods"].items():
        last = str(d["settings"]["checkpoints"][-1])
        out[name] = {
            "per_seed": {int(sd["seed_index"]): float(sd["checkpoints"][last]["reeval_mean"]) for sd in m["seeds"]},
            "fit_failures": 0,
            "sources": {},
        }
    return out


def task_table(task: str, run: Path, outside: list[Path]) -> list[str]:
    s, methods = hetbo_methods(run)
    for o in outside:
        # `DIR::a+b`: methods a and b of another run of the same experiment
        # and seeds (the peers of a re-run default), under their own names.
        if "::" in str(o):
            d, names = str(o).split("::", 1)
            theirs = hetbo_methods(Path(d))[1]
            missing = [n for n in names.split("+") if n not in theirs]
            if missing:
                raise SystemExit(f"{d}: no method {', '.join(missing)} (it has {', '.join(theirs)})")
            extra = {n: theirs[n] for n in names.split("+")}
        # Another hetbo run of the same seeds (a baseline experiment): its
        # methods are named after its directory.
        elif o.is_dir():
            extra = {f"{n}@{o.name}": m for n, m in hetbo_methods(o)[1].items()}
        else:
            extra = outside_methods(o)
        for name, m in extra.items():
            if name not in methods:
                methods[name] = m
                continue
            # A method run in parts of seeds (`--first-seed`): the parts join.
            both = set(methods[name]["per_seed"]) & set(m["per_seed"])
            if both:
                raise SystemExit(f"{o}: {name} has seeds {sorted(both)} twice")
            methods[name]["per_seed"].update(m["per_seed"])
    starts = start_returns(run)
    default = next((n for n in (DEFAULT, "hetero") if n in methods), None)
    if default is None:
        raise SystemExit(f"{run}: no `{DEFAULT}` (or `--method hetero`) method")
    ref = methods[default]["per_seed"]
    others = [n for n in methods if n != default]
    ps, meds = [], []
    for n in others:
        common = sorted(set(ref) & set(methods[n]["per_seed"]))
        d = [ref[k] - methods[n]["per_seed"][k] for k in common]
        ps.append(stats.wilcoxon_exact_p(d) if d else None)
        meds.append(statistics.median(d) if d else None)
    adj = dict(zip(others, stats.holm(ps)))
    raw = dict(zip(others, ps))
    med = dict(zip(others, meds))
    L = [
        f"### {task}",
        "",
        f"{len(ref)} seeds of the default, {s['iterations']} iterations × {s['episodes_per_point']} episodes of "
        f"{s['steps_per_episode']} steps, each recommendation re-evaluated on {s['reevaluate']} fresh episodes; "
        f"the default `{default}` against each other method, Holm over {len([p for p in ps if p is not None])} tests.",
        "",
        "| method | seeds | mean ± se | median | 5th pct | worst | seeds below start | median diff (default − this) | p | Holm p | verdict | points (source) | fit failures |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for n, m in methods.items():
        v = [m["per_seed"][k] for k in sorted(m["per_seed"])]
        below = sum(1 for k, x in m["per_seed"].items() if k in starts and x < starts[k])
        se = statistics.stdev(v) / len(v) ** 0.5 if len(v) > 1 else 0.0
        row = [
            f"`{n}`" + (" (default)" if n == default else ""),
            # A method with fewer seeds is paired with the default on those.
            str(len(v)),
            f"{fmt(statistics.fmean(v))} ± {fmt(se)}",
            fmt(statistics.median(v)),
            fmt(stats.quantile(v, 0.05)),
            fmt(min(v)),
            str(below),
        ]
        if n == default:
            row += ["—", "—", "—", "—"]
        else:
            p, a, md = raw[n], adj[n], med[n]
            if a is None:
                verdict = "not paired"
            elif a >= ALPHA:
                verdict = "level"
            else:
                verdict = "default ahead" if md > 0 else "default behind"
            row += [fmt(md), f"{p:.2g}", f"{a:.2g}", verdict]
        # That the model proposed, and how often a fit failed (a fallback point).
        row.append(", ".join(f"{v} {k}" for k, v in sorted(m["sources"].items())) or "—")
        row.append(str(m["fit_failures"]))
        L.append("| " + " | ".join(row) + " |")
    L.append("")
    return L


def main(args: list[str]) -> int:
    if not args:
        print(__doc__, file=sys.stderr)
        return 2
    out = []
    for a in args:
        task, _, rest = a.partition("=")
        parts = rest.split(",")
        out += task_table(task, Path(parts[0]), [Path(p) for p in parts[1:] if p])
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
