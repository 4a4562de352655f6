#!/usr/bin/env python3
"""Reference fixtures for hetbo-gp from scikit-learn's GaussianProcessRegressor.

Fixed kernels (optimizer=None, normalize_y=False); homoscedastic noise is a
scalar `alpha`, heteroscedastic noise a per-sample `alpha` vector with
sigma(x) = 0.05 + 0.3 * x0**2 (so alpha_i = sigma(x_i)**2). Each fixture
stores training data, test points, posterior mean and latent variance, the
log marginal likelihood and its gradient with respect to the kernel's log
parameters (sklearn's `theta`, reordered to hetbo's Kernel::log_params).

Run: python3 tests/gp/gen_sklearn_fixtures.py   (needs scikit-learn, numpy)
Writes tests/gp/fixtures/sklearn_*.json.
"""
import json
import pathlib

import numpy as np
import sklearn
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, RationalQuadratic

OUT = pathlib.Path(__file__).resolve().parent / "fixtures"


def sigma_het(x):
    return 0.05 + 0.3 * x[:, 0] ** 2


def case(name, kernel, spec, dim, n, noise, seed):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1.0, 1.5, size=(n, dim))
    f = np.sin(2.0 * X[:, 0]) + (0.5 * X[:, 1] ** 2 if dim > 1 else 0.0)
    if noise["type"] == "homo":
        alpha = noise["sigma"] ** 2
        sd = np.full(n, noise["sigma"])
    else:
        sd = sigma_het(X)
        alpha = sd**2
    y = f + sd * rng.standard_normal(n)
    Xt = rng.uniform(-1.2, 1.7, size=(30, dim))
    gpr = GaussianProcessRegressor(kernel=kernel, alpha=alpha, optimizer=None, normalize_y=False)
    gpr.fit(X, y)
    mean, cov = gpr.predict(Xt, return_cov=True)
    lml, grad = gpr.log_marginal_likelihood(gpr.kernel_.theta, eval_gradient=True)
    # sklearn orders theta by hyperparameter name (alpha before length_scale);
    # reorder to hetbo's [variance, lengthscale(s), alpha].
    slots, at = {}, 0
    for h in gpr.kernel_.hyperparameters:
        slots[h.name] = list(range(at, at + h.n_elements))
        at += h.n_elements
    assert at == len(grad)
    order = [i for k in ("k1__constant_value", "k2__length_scale", "k2__alpha") for i in slots.get(k, [])]
    grad = grad[order]
    out = {
        "name": name,
        "sklearn_version": sklearn.__version__,
        "kernel": spec,
        "noise": noise,
        "x": X.tolist(),
        "y": y.tolist(),
        "alpha": np.broadcast_to(alpha, (n,)).tolist(),
        "x_test": Xt.tolist(),
        "mean": mean.tolist(),
        "var": np.diag(cov).tolist(),
        "lml": float(gpr.log_marginal_likelihood_value_),
        "lml_check": float(lml),
        "lml_grad_kernel": grad.tolist(),
        "lml_grad_order": ["ln variance", "ln lengthscale(s)", "ln alpha (RQ)"],
    }
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / f"sklearn_{name}.json").write_text(json.dumps(out, indent=1))


def main():
    case("rbf_iso_1d_homo", ConstantKernel(2.0) * RBF(0.7),
         {"type": "se_iso", "variance": 2.0, "lengthscale": 0.7}, 1, 25,
         {"type": "homo", "sigma": 0.1}, 1)
    case("rbf_iso_2d_het", ConstantKernel(1.3) * RBF(0.9),
         {"type": "se_iso", "variance": 1.3, "lengthscale": 0.9}, 2, 40,
         {"type": "het"}, 2)
    case("rbf_ard_2d_het", ConstantKernel(1.5) * RBF([0.5, 1.3]),
         {"type": "se_ard", "variance": 1.5, "lengthscales": [0.5, 1.3]}, 2, 40,
         {"type": "het"}, 3)
    case("rbf_ard_2d_homo", ConstantKernel(0.7) * RBF([0.8, 0.4]),
         {"type": "se_ard", "variance": 0.7, "lengthscales": [0.8, 0.4]}, 2, 60,
         {"type": "homo", "sigma": 0.2}, 4)
    case("rq_2d_homo", ConstantKernel(0.8) * RationalQuadratic(length_scale=0.6, alpha=1.7),
         {"type": "rq", "variance": 0.8, "lengthscale": 0.6, "alpha": 1.7}, 2, 35,
         {"type": "homo", "sigma": 0.2}, 5)
    case("rq_1d_het", ConstantKernel(1.1) * RationalQuadratic(length_scale=0.4, alpha=0.5),
         {"type": "rq", "variance": 1.1, "lengthscale": 0.4, "alpha": 0.5}, 1, 30,
         {"type": "het"}, 6)


if __name__ == "__main__":
    main()
