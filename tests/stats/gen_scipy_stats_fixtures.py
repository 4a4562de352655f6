#!/usr/bin/env python3
"""Reference fixtures for scripts/stats.py from SciPy and statsmodels.

* Wilcoxon signed-rank, two-sided, zeros dropped: `scipy.stats.wilcoxon(d,
  method="exact")` on differences without ties (n = 1 … 50), and on
  differences with ties, SciPy's permutation method enumerating every sign
  assignment (`PermutationMethod(n_resamples=inf)`, n ≤ 14).
* Holm: `statsmodels.stats.multitest.multipletests(p, method="holm")`.
* Brown–Forsythe: `scipy.stats.levene(*groups, center="median")`, on
  groups of equal and of unequal spread and size.

Run: /path/to/venv/bin/python tests/stats/gen_scipy_stats_fixtures.py   (needs scipy, statsmodels, numpy)
Writes tests/stats/fixtures/scipy_stats.json.
"""
import json
import pathlib

import numpy as np
import scipy
import statsmodels
from scipy import stats
from statsmodels.stats.multitest import multipletests

OUT = pathlib.Path(__file__).resolve().parent / "fixtures" / "scipy_stats.json"
rng = np.random.default_rng(20261224)

wilcoxon = []
# No ties: continuous differences with a shift, sizes the benchmarks use.
for n in [1, 2, 3, 5, 6, 8, 10, 12, 15, 20, 25, 30, 40, 50]:
    for shift in (0.0, 0.4, 1.0):
        d = rng.normal(shift, 1.0, n)
        p = float(stats.wilcoxon(d, method="exact").pvalue)
        wilcoxon.append({"d": d.tolist(), "p": p, "how": "exact"})
# Ties and zeros: rounded differences, every sign assignment enumerated.
for n in [4, 6, 8, 10, 12, 14]:
    for shift in (0.0, 1.0):
        d = np.round(rng.normal(shift, 1.5, n))
        nz = d[d != 0]
        if len(nz) == 0:
            continue
        res = stats.wilcoxon(d, method=stats.PermutationMethod(n_resamples=np.inf), zero_method="wilcox")
        wilcoxon.append({"d": d.tolist(), "p": float(res.pvalue), "how": "permutation"})

holm = []
for m in [1, 2, 3, 5, 8, 12]:
    p = rng.uniform(0, 0.2, m)
    p[0] = 0.001
    holm.append({"p": p.tolist(), "adjusted": multipletests(p, method="holm")[1].tolist()})

brown_forsythe = []
for k, n, spread in [(2, 5, 1.0), (3, 10, 1.0), (5, 10, 3.0), (12, 10, 1.0), (20, 6, 5.0), (4, 3, 1.0)]:
    groups = [rng.normal(0, 1 + spread * rng.uniform(), n + int(rng.integers(0, 3))).tolist() for _ in range(k)]
    r = stats.levene(*groups, center="median")
    brown_forsythe.append({"groups": groups, "f": float(r.statistic), "p": float(r.pvalue)})

OUT.write_text(json.dumps({
    "scipy": scipy.__version__,
    "statsmodels": statsmodels.__version__,
    "wilcoxon": wilcoxon,
    "holm": holm,
    "brown_forsythe": brown_forsythe,
}, indent=1) + "\n")
print(f"wrote {OUT}: {len(wilcoxon)} Wilcoxon cases, {len(holm)} Holm families")
