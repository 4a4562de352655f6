#!/usr/bin/env python3
"""Reference fixtures for hetbo-opt's output warp from SciPy's Yeo–Johnson.

Each case: returns y, their robust standardisation z = (y − median)/IQR
(NumPy's linear percentiles), SciPy's maximum-likelihood exponent
`scipy.stats.yeojohnson_normmax(z)`, the log-likelihood there
(`scipy.stats.yeojohnson_llf`) and the warped values
`scipy.stats.yeojohnson(z, lmbda)`.

Run: python3 tests/opt/gen_scipy_warp_fixtures.py   (needs scipy, numpy)
Writes tests/opt/fixtures/scipy_yeojohnson.json.
"""
import json
import pathlib

import numpy as np
import scipy
from scipy import stats

OUT = pathlib.Path(__file__).resolve().parent / "fixtures" / "scipy_yeojohnson.json"


def case(name, y):
    y = np.asarray(y, dtype=float)
    med = float(np.percentile(y, 50))
    iqr = float(np.percentile(y, 75) - np.percentile(y, 25))
    z = (y - med) / iqr
    lmbda = float(stats.yeojohnson_normmax(z))
    return {
        "name": name,
        "y": y.tolist(),
        "center": med,
        "scale": iqr,
        "lambda": lmbda,
        "llf": float(stats.yeojohnson_llf(lmbda, z)),
        "warped": stats.yeojohnson(z, lmbda).tolist(),
    }


def main():
    rng = np.random.default_rng(7)
    cases = [
        case("normal", rng.normal(-8.0, 2.0, 40)),
        # Returns with a long lower tail, as a controller that sometimes fails.
        case("lower_tail", -np.exp(rng.normal(1.5, 1.0, 60))),
        case("upper_tail", np.exp(rng.normal(0.0, 0.8, 50))),
        # A plateau near −5 and a cliff near −40 000 (cart-pole's shape).
        case(
            "cliff",
            np.concatenate(
                [rng.normal(-6.0, 1.5, 45), rng.normal(-40000.0, 800.0, 9)]
            ),
        ),
    ]
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(
        json.dumps({"scipy": scipy.__version__, "cases": cases}, indent=1) + "\n"
    )
    print(f"wrote {OUT}: {[c['name'] + ' λ=' + format(c['lambda'], '.4f') for c in cases]}")


if __name__ == "__main__":
    main()
