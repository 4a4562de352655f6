"""Paired tests of hetbo's comparisons, exact at the sizes the benchmarks use.

Standard library only, so the results scripts run anywhere; checked against
SciPy and statsmodels by tests/python/test_stats.py on fixtures that
tests/stats/gen_scipy_stats_fixtures.py writes.

* `wilcoxon_exact_p(d)`: the two-sided Wilcoxon signed-rank test of paired
  differences d, zeros dropped (Wilcoxon's method, SciPy's default
  `zero_method="wilcox"`), ties given their mid-ranks. The null distribution
  of W⁺ is the exact one of every sign assignment of those ranks (2ⁿ, counted
  by dynamic programming over doubled ranks, so ties stay exact), not the
  normal approximation: with 5 trials the smallest two-sided p is 2/32 =
  0.0625, and no test here can claim less. Two-sided p = min(1, 2·min(P(W⁺ ≤
  w), P(W⁺ ≥ w))), as SciPy's exact and permutation methods.
* `holm(ps)`: Holm's step-down adjustment of a family of p-values (each
  adjusted p compared with α controls the family-wise error at α).
* `sign_flip_p(d)`: the paired permutation test of the mean difference, for
  a reader who prefers the mean to ranks (exact for n ≤ 20, else by a fixed
  number of seeded sign flips; reported beside, never instead).
"""

from __future__ import annotations

import math
import random


def _midranks(a: list[float]) -> list[float]:
    """Ranks 1..n of |a|, ties given their mean rank."""
    n = len(a)
    order = sorted(range(n), key=lambda i: abs(a[i]))
    ranks = [0.0] * n
    i = 0
    while i < n:
        j = i
        while j + 1 < n and abs(a[order[j + 1]]) == abs(a[order[i]]):
            j += 1
        r = (i + j) / 2 + 1
        for k in range(i, j + 1):
            ranks[order[k]] = r
        i = j + 1
    return ranks


def wilcoxon_exact_p(d: list[float]) -> float:
    """Exact two-sided Wilcoxon signed-rank p-value of the differences `d`
    (zeros dropped; 1.0 when nothing is left)."""
    d = [float(x) for x in d if x != 0.0]
    if any(not math.isfinite(x) for x in d):
        raise ValueError("wilcoxon_exact_p: the differences must be finite numbers")
    n = len(d)
    if n == 0:
        return 1.0
    # Doubled mid-ranks are integers (a tie's mean rank is a half-integer at worst).
    r2 = [int(round(2 * r)) for r in _midranks(d)]
    w = sum(r for r, x in zip(r2, d) if x > 0)
    total = sum(r2)
    # counts[s] = number of sign assignments whose positive doubled ranks sum to s.
    counts = [0] * (total + 1)
    counts[0] = 1
    top = 0
    for r in r2:
        for s in range(top, -1, -1):
            if counts[s]:
                counts[s + r] += counts[s]
        top += r
    allc = 2**n
    below = sum(counts[: w + 1])  # P(W⁺ ≤ w)·2ⁿ
    above = sum(counts[w:])  # P(W⁺ ≥ w)·2ⁿ
    return min(1.0, 2 * min(below, above) / allc)


def holm(ps: list[float | None]) -> list[float | None]:
    """Holm-adjusted p-values, in the order given; None (a test not run)
    stays None and does not count in the family."""
    idx = [i for i, p in enumerate(ps) if p is not None]
    m = len(idx)
    out: list[float | None] = [None] * len(ps)
    running = 0.0
    for k, i in enumerate(sorted(idx, key=lambda i: ps[i])):
        running = max(running, min(1.0, (m - k) * ps[i]))
        out[i] = running
    return out


def sign_flip_p(d: list[float], draws: int = 200_000, seed: int = 0) -> float:
    """Two-sided paired permutation p-value of the mean of `d`: the share of
    sign flips whose |Σ| is at least the observed one (exact enumeration for
    n ≤ 20; else `draws` seeded flips, counting the observed one)."""
    d = [float(x) for x in d]
    n = len(d)
    if n == 0:
        return 1.0
    obs = abs(sum(d)) * (1 - 1e-12)
    if n <= 20:
        hits = 0
        for mask in range(2**n):
            s = sum(-x if mask >> i & 1 else x for i, x in enumerate(d))
            hits += abs(s) >= obs
        return hits / 2**n
    rng = random.Random(seed)
    hits = 1
    for _ in range(draws):
        s = sum(x if rng.random() < 0.5 else -x for x in d)
        hits += abs(s) >= obs
    return hits / (draws + 1)


def quantile(v: list[float], q: float) -> float:
    """The q-quantile of `v` with linear interpolation (NumPy's default)."""
    s = sorted(v)
    if not s:
        raise ValueError("quantile of no values")
    h = (len(s) - 1) * q
    lo = math.floor(h)
    hi = min(lo + 1, len(s) - 1)
    return s[lo] + (h - lo) * (s[hi] - s[lo])


def _beta_cf(a: float, b: float, x: float) -> float:
    """Continued fraction of the incomplete beta function (modified Lentz)."""
    tiny = 1e-300
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 10_000):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < 1e-15:
            return h
    raise ArithmeticError(f"incomplete beta ({a}, {b}, {x}) did not converge")


def beta_reg(a: float, b: float, x: float) -> float:
    """The regularised incomplete beta function I_x(a, b)."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    ln_front = math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x)
    if x < (a + 1.0) / (a + b + 2.0):
        return math.exp(ln_front) * _beta_cf(a, b, x) / a
    return 1.0 - math.exp(ln_front) * _beta_cf(b, a, 1.0 - x) / b


def f_sf(f: float, d1: float, d2: float) -> float:
    """P(F > f) for the F distribution with (d1, d2) degrees of freedom."""
    if not f > 0.0:
        return 1.0
    return beta_reg(d2 / 2.0, d1 / 2.0, d2 / (d2 + d1 * f))


def brown_forsythe(groups: list[list[float]]) -> tuple[float, float, float, float]:
    """Brown–Forsythe test of equal variances (Levene's test centred on each
    group's median, SciPy's `levene(center="median")`): (F, df1, df2, p)."""
    groups = [list(map(float, g)) for g in groups if len(g) > 0]
    k = len(groups)
    n = sum(len(g) for g in groups)
    if k < 2 or n <= k:
        raise ValueError(f"brown_forsythe: needs ≥ 2 groups and more values than groups, got {k} groups of {n}")
    z = []
    for g in groups:
        s = sorted(g)
        m = len(s)
        med = s[m // 2] if m % 2 else 0.5 * (s[m // 2 - 1] + s[m // 2])
        z.append([abs(v - med) for v in g])
    zbar = [sum(g) / len(g) for g in z]
    grand = sum(sum(g) for g in z) / n
    between = sum(len(g) * (zb - grand) ** 2 for g, zb in zip(z, zbar))
    within = sum((v - zb) ** 2 for g, zb in zip(z, zbar) for v in g)
    d1, d2 = k - 1.0, float(n - k)
    if within == 0.0:
        return (math.inf, d1, d2, 0.0) if between > 0 else (math.nan, d1, d2, 1.0)
    f = (between / d1) / (within / d2)
    return f, d1, d2, f_sf(f, d1, d2)
