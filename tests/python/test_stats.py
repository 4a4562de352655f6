"""scripts/stats.py against SciPy and statsmodels (fixtures from
tests/stats/gen_scipy_stats_fixtures.py)."""

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "scripts"))
import stats  # noqa: E402

FIX = json.loads((ROOT / "tests" / "stats" / "fixtures" / "scipy_stats.json").read_text())


@pytest.mark.parametrize("case", FIX["wilcoxon"], ids=lambda c: f"{c['how']}-n{len(c['d'])}")
def test_exact_wilcoxon_is_scipys(case):
    assert stats.wilcoxon_exact_p(case["d"]) == pytest.approx(case["p"], rel=1e-9, abs=1e-15)


@pytest.mark.parametrize("case", FIX["holm"], ids=lambda c: f"m{len(c['p'])}")
def test_holm_is_statsmodels(case):
    assert stats.holm(case["p"]) == pytest.approx(case["adjusted"], rel=1e-12)


def test_five_trials_cannot_reach_five_percent():
    # Every difference positive: the most extreme of 2^5 sign patterns, each side.
    assert stats.wilcoxon_exact_p([1, 2, 3, 4, 5]) == pytest.approx(2 / 32)
    assert stats.wilcoxon_exact_p([0, 0]) == 1.0


def test_holm_skips_tests_not_run():
    assert stats.holm([0.01, None, 0.04]) == [0.02, None, 0.04]


def test_sign_flip_is_exact_on_small_samples():
    # All 8 patterns of ±1, ±2, ±3: |Σ| ≥ 6 only for all-plus and all-minus.
    assert stats.sign_flip_p([1, 2, 3]) == pytest.approx(2 / 8)


def test_bad_differences_are_named():
    with pytest.raises(ValueError, match="finite"):
        stats.wilcoxon_exact_p([1.0, float("nan")])


@pytest.mark.parametrize("case", FIX["brown_forsythe"], ids=lambda c: f"k{len(c['groups'])}")
def test_brown_forsythe_is_scipys_median_levene(case):
    f, d1, d2, p = stats.brown_forsythe(case["groups"])
    assert f == pytest.approx(case["f"], rel=1e-10)
    assert p == pytest.approx(case["p"], rel=1e-8, abs=1e-300)
