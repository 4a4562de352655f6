//! BO tuners (BO-hetero and BO-homo, paper §IV–V) from an experiment's
//! `bo{…}` method, including a noise model learnt beforehand from prior
//! data (`noise = prior("grid.csv", …)`).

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
        NoiseSpec::Poly { degree } => NoiseConfig::Poly { degree: *degree },
        NoiseSpec::KernelFeatures { kernel, centres, lengthscale, alpha } => {
            let per_dim = match centres {
                Centres::Count(n) => *n,
                Centres::Points(_) => {
                    return Err(format!("{where_}: kernel_features with explicit centres is not supported by the BO tuner; give a count"))
                }
            };
            NoiseConfig::Kernel {
                per_dim,
                lengthscale: lengthscale.first().copied().unwrap_or(0.5),
                alpha: if *kernel == KernelKind::Rq { Some(*alpha) } else { None },
                learn_centres: false,
            }
        }
        NoiseSpec::Function { .. } => return Err(format!("{where_}: a Lua noise feature map is not supported by `hetbo run` yet; use poly(d) or kernel_features{{…}}")),
        NoiseSpec::Prior { .. } => return Err(format!("{where_}: prior(…) cannot be nested")),
    })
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
    };
    c.kernel = match b.kernel {
        KernelKind::Se => KernelChoice::Se,
        KernelKind::Rq => KernelChoice::Rq,
        KernelKind::Matern52 => {
            return Err(format!(
                "{where_}: the Matérn 5/2 kernel is not available in BO; use \"se\" or \"rq\""
            ))
        }
    };
    c.fit = match b.fit {
        Fit::Ml => FitConfig::Ml,
        Fit::TwoStage => FitConfig::TwoStage { mean_degree: 2 },
        Fit::Map => FitConfig::Map {
            log_sd: 1.5,
            beta_sd: 2.0,
        },
    };
    c.noise = match &b.noise {
        NoiseSpec::Prior { features, .. } => noise_config(features, where_)?,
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
    Ok(Box::new(
        BoTuner::new(space, opts).map_err(|e| format!("{where_}: {e}"))?,
    ))
}
