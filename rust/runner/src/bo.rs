//! BO tuners (BO-hetero and BO-homo, paper §IV–V) from an experiment's
//! `bo{…}` method, including a noise model learnt beforehand from prior
//! data (`noise = prior("grid.csv", …)`).

use hetbo_gp::{FeatureKernel, FeatureMap, InputBox, KernelFeatures};
use hetbo_opt::{
    Acquisition, BoConfig, BoTuner, FitConfig, KernelChoice, NoiseConfig, Space, Tuner,
};
use hetbo_script::spec::{
    self, BoSpec, Centres, ExperimentSpec, Fit, KernelKind, Method, NoiseSpec,
};
use std::path::Path;

fn noise_config(n: &NoiseSpec, where_: &str) -> Result<NoiseConfig, String> {
    Ok(match n {
        NoiseSpec::Homo => NoiseConfig::Homo,
        NoiseSpec::Poly { degree, total } => NoiseConfig::Poly {
            degree: *degree,
            total: *total,
        },
        NoiseSpec::KernelFeatures {
            kernel,
            centres,
            lengthscale,
            alpha,
        } => match centres {
            Centres::Count(n) => NoiseConfig::Kernel {
                per_dim: *n,
                lengthscale: lengthscale.first().copied().unwrap_or(0.5),
                alpha: if *kernel == KernelKind::Rq {
                    Some(*alpha)
                } else {
                    None
                },
                learn_centres: false,
            },
            // The tuner is given the map itself (see `feature_map`).
            Centres::Points(p) => NoiseConfig::Custom { dim: p.len() },
        },
        NoiseSpec::Function { dim, .. } => NoiseConfig::Custom { dim: *dim },
        NoiseSpec::Prior { .. } => return Err(format!("{where_}: prior(…) cannot be nested")),
    })
}

/// Kernel features at explicit centres, φ_i(x) = k(x, c_i) with
/// r² = Σ_d ((x_d − c_{i,d}) / ℓ_d)² in the search space's own units (paper
/// §V-E): hetbo-gp's fixed-centre [`KernelFeatures`] on a box of width 2ℓ_d
/// per dimension, where its unit lengthscale is ℓ_d in natural units.
pub fn centre_features(
    kernel: KernelKind,
    centres: &[Vec<f64>],
    lengthscale: &[f64],
    alpha: f64,
    dims: usize,
    where_: &str,
) -> Result<KernelFeatures, String> {
    let ls: Vec<f64> = match lengthscale.len() {
        1 => vec![lengthscale[0]; dims],
        n if n == dims => lengthscale.to_vec(),
        n => {
            return Err(format!(
                "{where_}: kernel_features lengthscale has {n} entries; give one, or one per search-space dimension ({dims})"
            ))
        }
    };
    if let Some(l) = ls.iter().find(|l| !(l.is_finite() && **l > 0.0)) {
        return Err(format!(
            "{where_}: kernel_features lengthscale {l} must be a finite number > 0"
        ));
    }
    for (i, c) in centres.iter().enumerate() {
        if c.len() != dims {
            return Err(format!(
                "{where_}: kernel_features centre {} has {} coordinates, the search space {dims}",
                i + 1,
                c.len()
            ));
        }
    }
    let k = match kernel {
        KernelKind::Rq => FeatureKernel::Rq {
            lengthscale: 1.0,
            alpha,
        },
        KernelKind::Se => FeatureKernel::Se { lengthscale: 1.0 },
        KernelKind::Matern52 | KernelKind::SeArd => {
            return Err(format!(
                "{where_}: kernel_features take \"rq\" or \"se\" (the feature kernel has the given lengthscales)"
            ))
        }
    };
    let scaling = InputBox::new(vec![0.0; dims], ls.iter().map(|l| 2.0 * l).collect())
        .map_err(|e| format!("{where_}: kernel_features: {e}"))?;
    KernelFeatures::new(k, centres, false, scaling)
        .map_err(|e| format!("{where_}: kernel_features: {e}"))
}

/// The feature map a method's noise model needs handed to the tuner:
/// kernel features at explicit centres, or the script's Lua φ(x) (`lua`,
/// evaluated on the coordinating thread, where the tuner lives).
fn feature_map(
    n: &NoiseSpec,
    dims: usize,
    lua: Option<Box<dyn FeatureMap>>,
    where_: &str,
) -> Result<Option<Box<dyn FeatureMap>>, String> {
    match n {
        NoiseSpec::KernelFeatures {
            kernel,
            centres: Centres::Points(p),
            lengthscale,
            alpha,
        } => Ok(Some(Box::new(centre_features(
            *kernel,
            p,
            lengthscale,
            *alpha,
            dims,
            where_,
        )?))),
        NoiseSpec::Function { origin, .. } => match lua {
            Some(m) => Ok(Some(m)),
            None => Err(format!(
                "{where_}: the Lua noise feature map defined at {origin} is not available to the tuner"
            )),
        },
        _ => Ok(None),
    }
}

/// The script's `priors = {…}` as hetbo-gp parameter priors: log-normal
/// for positive parameters, normal for β (paper §V-E), each in the GP's
/// standardised units (y / std y, x on the unit cube). Parameters without
/// an entry keep the default prior.
fn map_priors(
    priors: &std::collections::BTreeMap<String, spec::PriorDist>,
    where_: &str,
) -> Result<Vec<(String, f64, f64)>, String> {
    let mut out = Vec::new();
    for (key, dist) in priors {
        let (name, positive) = match key.as_str() {
            "signal" => ("variance", true),
            "lengthscale" => ("lengthscale", true),
            "noise" => ("sigma_n", true),
            "z" => ("z", true),
            "zeta" => ("zeta", true),
            "beta" => ("beta", false),
            other => {
                return Err(format!(
                    "{where_}: priors.{other} is not a hyper-parameter name"
                ))
            }
        };
        let (mean, sd) = match (dist, positive) {
            (spec::PriorDist::LogNormal { mu, sigma }, true) => (*mu, *sigma),
            (spec::PriorDist::Normal { mu, sigma }, false) => (*mu, *sigma),
            (_, true) => {
                return Err(format!(
                    "{where_}: priors.{key} is a positive parameter: give lognormal(mu, sigma)"
                ))
            }
            (_, false) => {
                return Err(format!(
                    "{where_}: priors.beta can be negative: give normal(mu, sigma)"
                ))
            }
        };
        out.push((name.to_string(), mean, sd));
    }
    Ok(out)
}

/// The `hetbo-opt` BO configuration of a script's `bo{…}`.
pub fn bo_config(
    b: &BoSpec,
    where_: &str,
    seed: u64,
    start: Option<Vec<f64>>,
) -> Result<BoConfig, String> {
    let mut c = BoConfig {
        seed,
        start,
        n_init: b.init,
        refit: b.refit,
        ..BoConfig::default()
    };
    c.acquisition = match b.acquisition {
        spec::Acquisition::Ucb { kappa } => Acquisition::Ucb { kappa },
        spec::Acquisition::Ei { xi } => Acquisition::LogEi { xi },
        spec::Acquisition::Aei => Acquisition::AugmentedEi,
    };
    c.kernel = match b.kernel {
        KernelKind::Se => KernelChoice::Se,
        KernelKind::SeArd => KernelChoice::SeArd,
        KernelKind::Rq => KernelChoice::Rq,
        KernelKind::Matern52 => {
            return Err(format!(
                "{where_}: the Matérn 5/2 kernel is not available in BO; use \"se\", \"se_ard\" or \"rq\""
            ))
        }
    };
    c.fit = match b.fit {
        Fit::Ml => FitConfig::Ml,
        Fit::TwoStage => FitConfig::TwoStage { mean_degree: 2 },
        Fit::Map => FitConfig::Map {
            log_sd: 1.5,
            beta_sd: 2.0,
            by_name: map_priors(&b.priors, where_)?,
            shrinkage: true,
        },
    };
    c.noise_learning = match b.noise_learning {
        spec::NoiseLearning::Replicates => hetbo_opt::NoiseLearningConfig::Replicates,
        spec::NoiseLearning::Means => hetbo_opt::NoiseLearningConfig::Means,
    };
    c.noise = match &b.noise {
        NoiseSpec::Prior { features, .. } => match features.as_ref() {
            NoiseSpec::KernelFeatures {
                centres: Centres::Points(_),
                ..
            }
            | NoiseSpec::Function { .. } => {
                return Err(format!(
                    "{where_}: prior(…) with explicit kernel_features centres or a Lua feature map is not supported; give poly(d) or kernel_features{{ centres = n }}"
                ))
            }
            f => noise_config(f, where_)?,
        },
        other => noise_config(other, where_)?,
    };
    Ok(c)
}

/// Reads prior data: a CSV whose header names the space's dimensions and a
/// `y` (or `return`) column; one row per episode or per point.
pub fn read_prior_csv(path: &Path, dims: &[String]) -> Result<(Vec<Vec<f64>>, Vec<f64>), String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("prior data `{}`: {e}", path.display()))?;
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header: Vec<&str> = lines
        .next()
        .ok_or_else(|| format!("prior data `{}` is empty", path.display()))?
        .split(',')
        .map(str::trim)
        .collect();
    let col = |name: &str| header.iter().position(|h| *h == name);
    let xcols: Vec<usize> = dims
        .iter()
        .map(|d| {
            col(d).ok_or_else(|| {
                format!(
                    "prior data `{}` has no column `{d}` (header: {})",
                    path.display(),
                    header.join(",")
                )
            })
        })
        .collect::<Result<_, _>>()?;
    let ycol = col("y").or_else(|| col("return")).ok_or_else(|| {
        format!(
            "prior data `{}` has no `y` or `return` column",
            path.display()
        )
    })?;
    let (mut xs, mut ys) = (Vec::new(), Vec::new());
    for (i, l) in lines.enumerate() {
        let f: Vec<&str> = l.split(',').map(str::trim).collect();
        let num = |c: usize| -> Result<f64, String> {
            f.get(c)
                .and_then(|s| s.parse::<f64>().ok())
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    format!(
                        "prior data `{}` line {}: column {} is not a finite number",
                        path.display(),
                        i + 2,
                        header[c]
                    )
                })
        };
        xs.push(
            xcols
                .iter()
                .map(|&c| num(c))
                .collect::<Result<Vec<_>, _>>()?,
        );
        ys.push(num(ycol)?);
    }
    Ok((xs, ys))
}

/// Builds BO-hetero or BO-homo as the method asks.
pub fn make_bo(
    spec: &ExperimentSpec,
    m: &Method,
    space: Space,
    seed: u64,
    start: Option<Vec<f64>>,
    lua_map: Option<Box<dyn FeatureMap>>,
) -> Result<Box<dyn Tuner>, String> {
    let spec::TunerSpec::Bo(b) = &m.tuner else {
        return Err(format!("method `{}` is not BO", m.name));
    };
    let where_ = format!("method `{}` ({})", m.name, m.origin);
    let cfg = bo_config(b, &where_, seed, start)?;
    let mut opts = cfg.options(&space).map_err(|e| format!("{where_}: {e}"))?;
    if let NoiseSpec::Prior { path, .. } = &b.noise {
        let names: Vec<String> = spec
            .search_space
            .dims
            .iter()
            .map(|d| d.name.clone())
            .collect();
        let (xs, ys) = read_prior_csv(path, &names)?;
        let mut g = hetbo_gp::GpConfig::new(opts.kernel, opts.noise.clone());
        g.method = opts.fit.clone();
        g.seed = seed;
        g.max_fit_points = 400;
        let h = hetbo_opt::fit_prior(&space, &xs, &ys, &g).map_err(|e| {
            format!(
                "{where_}: fitting the noise model to `{}`: {e}",
                path.display()
            )
        })?;
        opts.prior = Some(h);
    }
    let tuner = match feature_map(&b.noise, space.dim(), lua_map, &where_)? {
        Some(map) => BoTuner::with_feature_map(space, opts, map),
        None => BoTuner::new(space, opts),
    };
    Ok(Box::new(tuner.map_err(|e| format!("{where_}: {e}"))?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn script_priors_map_by_name_and_kind() {
        use spec::PriorDist::{LogNormal, Normal};
        let mut p = std::collections::BTreeMap::new();
        p.insert(
            "signal".to_string(),
            LogNormal {
                mu: 0.0,
                sigma: 1.0,
            },
        );
        p.insert(
            "zeta".to_string(),
            LogNormal {
                mu: -2.0,
                sigma: 1.0,
            },
        );
        p.insert(
            "beta".to_string(),
            Normal {
                mu: 0.0,
                sigma: 2.0,
            },
        );
        let got = map_priors(&p, "exp.lua: bo").unwrap();
        assert_eq!(
            got,
            vec![
                ("beta".to_string(), 0.0, 2.0),
                ("variance".to_string(), 0.0, 1.0),
                ("zeta".to_string(), -2.0, 1.0),
            ]
        );
        let mut bad = std::collections::BTreeMap::new();
        bad.insert(
            "z".to_string(),
            Normal {
                mu: 0.0,
                sigma: 1.0,
            },
        );
        let e = map_priors(&bad, "exp.lua: bo").unwrap_err();
        assert!(e.contains("priors.z") && e.contains("lognormal"), "{e}");
        let mut bad = std::collections::BTreeMap::new();
        bad.insert(
            "beta".to_string(),
            LogNormal {
                mu: 0.0,
                sigma: 1.0,
            },
        );
        let e = map_priors(&bad, "exp.lua: bo").unwrap_err();
        assert!(
            e.contains("priors.beta") && e.contains("normal(mu, sigma)"),
            "{e}"
        );
    }

    /// RQ features with per-dimension lengthscales, written out directly:
    /// φ_i(x) = (1 + Σ_d ((x_d − c_id)/ℓ_d)² / (2α))^(−α).
    fn rq(x: &[f64], c: &[f64], ls: &[f64], alpha: f64) -> f64 {
        let r2: f64 = x
            .iter()
            .zip(c)
            .zip(ls)
            .map(|((x, c), l)| ((x - c) / l).powi(2))
            .sum();
        (1.0 + r2 / (2.0 * alpha)).powf(-alpha)
    }

    #[test]
    fn explicit_centres_are_rq_features_in_natural_units() {
        let centres = vec![
            vec![0.11, 0.40],
            vec![0.06, 0.35],
            vec![0.16, 0.35],
            vec![0.06, 0.45],
            vec![0.16, 0.45],
        ];
        let (ls, alpha) = ([0.05, 0.1], 1.5);
        let f = centre_features(KernelKind::Rq, &centres, &ls, alpha, 2, "test")
            .expect("valid features");
        assert_eq!(FeatureMap::dim(&f), 5);
        for x in [[0.01, 0.3], [0.11, 0.4], [0.2, 0.47], [0.08, 0.33]] {
            let mut out = [0.0; 5];
            f.eval(&x, &mut out).expect("eval");
            for (c, o) in centres.iter().zip(out) {
                let want = rq(&x, c, &ls, alpha);
                assert!((o - want).abs() < 1e-12, "x {x:?} c {c:?}: {o} vs {want}");
            }
        }
        // At a centre its own feature is 1.
        let mut out = [0.0; 5];
        f.eval(&centres[0], &mut out).expect("eval");
        assert!((out[0] - 1.0).abs() < 1e-15);
    }

    #[test]
    fn explicit_centres_map_to_a_custom_noise_model() {
        let n = NoiseSpec::KernelFeatures {
            kernel: KernelKind::Se,
            centres: Centres::Points(vec![vec![0.1, 0.4], vec![0.2, 0.3]]),
            lengthscale: vec![0.1],
            alpha: 1.0,
        };
        assert_eq!(
            noise_config(&n, "m").expect("maps"),
            NoiseConfig::Custom { dim: 2 }
        );
        let map = feature_map(&n, 2, None, "m").expect("ok").expect("a map");
        let mut out = [0.0; 2];
        map.eval(&[0.1, 0.5], &mut out).expect("eval");
        // SE with ℓ = 0.1 in both dimensions: exp(−r²/2), r² = 1 and 5.
        assert!((out[0] - (-0.5f64).exp()).abs() < 1e-12);
        assert!((out[1] - (-2.5f64).exp()).abs() < 1e-12);
    }

    #[test]
    fn bad_explicit_centres_are_named() {
        let e = centre_features(KernelKind::Rq, &[vec![0.1]], &[0.1], 1.0, 2, "method `m`")
            .expect_err("wrong length");
        assert!(e.contains("centre 1") && e.contains("method `m`"), "{e}");
        let e = centre_features(
            KernelKind::Rq,
            &[vec![0.1, 0.2]],
            &[0.1, 0.2, 0.3],
            1.0,
            2,
            "m",
        )
        .expect_err("lengthscales");
        assert!(e.contains("lengthscale has 3 entries"), "{e}");
        let e = centre_features(KernelKind::Rq, &[vec![0.1, 0.2]], &[-1.0], 1.0, 2, "m")
            .expect_err("negative");
        assert!(e.contains("-1"), "{e}");
        let lua = NoiseSpec::Function {
            dim: 3,
            origin: hetbo_script::spec::Origin::default(),
        };
        assert!(feature_map(&lua, 2, None, "m").is_err());
    }
}
