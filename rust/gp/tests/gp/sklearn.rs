//! Posterior mean, latent variance, log marginal likelihood and its kernel
//! gradient against scikit-learn's GaussianProcessRegressor (fixed kernels,
//! optimizer=None), on fixtures from tests/gp/gen_sklearn_fixtures.py.

use hetbo_gp::{
    log_marginal_likelihood, BoxError, Data, FeatureMap, Features, Gp, GpConfig, Hyper, Kernel,
    NoiseModel,
};
use serde_json::Value;

const TOL: f64 = 1e-8;

/// σ(x) = 0.05 + 0.3 x0², written as z·exp(βᵀφ) + ζ with φ = ln σ, z = β = 1, ζ = 0.
struct LogSigma;
impl FeatureMap for LogSigma {
    fn dim(&self) -> usize {
        1
    }
    fn eval(&self, x: &[f64], out: &mut [f64]) -> Result<(), BoxError> {
        out[0] = (0.05 + 0.3 * x[0] * x[0]).ln();
        Ok(())
    }
}

fn vecs(v: &Value) -> Vec<Vec<f64>> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|r| {
            r.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        })
        .collect()
}
fn vec1(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn rel_close(what: &str, got: f64, want: f64, floor: f64) {
    let err = (got - want).abs() / want.abs().max(floor);
    assert!(
        err <= TOL,
        "{what}: got {got:.17e}, sklearn {want:.17e}, rel err {err:e}"
    );
}

fn check(name: &str) {
    let path = format!(
        "{}/../../tests/gp/fixtures/sklearn_{name}.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let txt = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let f: Value = serde_json::from_str(&txt).unwrap();
    let x = vecs(&f["x"]);
    let y = vec1(&f["y"]);
    let k = &f["kernel"];
    let var = k["variance"].as_f64().unwrap();
    let kernel = match k["type"].as_str().unwrap() {
        "se_iso" => Kernel::SeIso {
            variance: var,
            lengthscale: k["lengthscale"].as_f64().unwrap(),
        },
        "se_ard" => Kernel::SeArd {
            variance: var,
            lengthscales: vec1(&k["lengthscales"]),
        },
        "rq" => Kernel::RationalQuadratic {
            variance: var,
            lengthscale: k["lengthscale"].as_f64().unwrap(),
            alpha: k["alpha"].as_f64().unwrap(),
        },
        t => panic!("unknown kernel {t}"),
    };
    let het = f["noise"]["type"].as_str().unwrap() == "het";
    let mut data = Data::new(x.clone(), y).unwrap();
    let noise = if het {
        data = data.with_features(&LogSigma).unwrap();
        NoiseModel::Parametric {
            z: 1.0,
            beta: vec![1.0],
            zeta: 0.0,
            features: Features::Custom { dim: 1 },
        }
    } else {
        NoiseModel::Homoscedastic {
            sigma: f["noise"]["sigma"].as_f64().unwrap(),
        }
    };
    let hyper = Hyper {
        kernel,
        noise,
        input_warp: None,
    };
    // The noise model reproduces sklearn's per-sample alpha.
    let alpha = vec1(&f["alpha"]);
    for (i, xi) in x.iter().enumerate() {
        let s = hyper.noise.std_with(xi, &LogSigma).unwrap();
        rel_close("alpha", s * s, alpha[i], 0.0);
    }
    let mut cfg = GpConfig::fixed(hyper.clone());
    cfg.standardize = false;
    let gp = Gp::fit(&data, &cfg).unwrap();
    assert_eq!(gp.jitter(), 0.0);
    rel_close("lml", gp.lml(), f["lml"].as_f64().unwrap(), 0.0);
    let xt = vecs(&f["x_test"]);
    let mean = vec1(&f["mean"]);
    let varr = vec1(&f["var"]);
    for (i, p) in xt.iter().enumerate() {
        let (m, v) = gp.predict_latent(p).unwrap();
        rel_close(&format!("{name} mean[{i}]"), m, mean[i], 0.0);
        rel_close(&format!("{name} var[{i}]"), v, varr[i], 0.0);
    }
    let batch = gp.predict_latent_batch(&xt).unwrap();
    for (i, (m, v)) in batch.iter().enumerate() {
        rel_close("batch mean", *m, mean[i], 0.0);
        rel_close("batch var", *v, varr[i], 0.0);
    }
    // LML gradient w.r.t. the kernel's log parameters (sklearn's theta).
    let (lml, g) = log_marginal_likelihood(&data, &hyper, false).unwrap();
    rel_close("lml (function)", lml, f["lml"].as_f64().unwrap(), 0.0);
    let gk = vec1(&f["lml_grad_kernel"]);
    let scale = gk.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    for (q, want) in gk.iter().enumerate() {
        let err = (g[q] - want).abs() / scale.max(1e-300);
        assert!(
            err <= 1e-7,
            "{name} dLML/dtheta[{q}]: got {}, sklearn {want}, err {err:e}",
            g[q]
        );
    }
}

#[test]
fn rbf_iso_1d_homo() {
    check("rbf_iso_1d_homo");
}
#[test]
fn rbf_iso_2d_het() {
    check("rbf_iso_2d_het");
}
#[test]
fn rbf_ard_2d_het() {
    check("rbf_ard_2d_het");
}
#[test]
fn rbf_ard_2d_homo() {
    check("rbf_ard_2d_homo");
}
#[test]
fn rq_2d_homo() {
    check("rq_2d_homo");
}
#[test]
fn rq_1d_het() {
    check("rq_1d_het");
}
