//! `hetbo fit`: fit the heteroscedastic GP to tabular data (for instance a
//! grid search's episode returns) and write predictions — how a user fits a
//! noise model to preliminary data, as the paper does (§IV-B).

use anyhow::{bail, Context, Result};
use hetbo_gp::data::Csv;
use hetbo_gp::features::farthest_points;
use hetbo_gp::{
    hyper_to_params, param_names, Data, FeatureKernel, Features, FitMethod, Gp, GpConfig, InputBox,
    KernelFeatures, KernelKind, NoiseModel, NoiseSpec, PolyBasis, PolyFeatures,
};
use hetbo_runner::output::{num, nums};
use std::path::PathBuf;

/// The points in first-seen order, each once (bit-equal coordinates).
fn distinct(xs: Vec<Vec<f64>>) -> Vec<Vec<f64>> {
    let mut seen = std::collections::HashSet::new();
    xs.into_iter()
        .filter(|p| seen.insert(p.iter().map(|v| v.to_bits()).collect::<Vec<u64>>()))
        .collect()
}

/// The kernel for people: its kind and hyper-parameters, lengthscales by
/// input name.
fn kernel_text(k: &hetbo_gp::Kernel, names: &[String]) -> String {
    use hetbo_gp::Kernel;
    match k {
        Kernel::SeIso {
            variance,
            lengthscale,
        } => format!(
            "squared exponential, signal variance σ_f² = {}, lengthscale ℓ = {}",
            num(*variance),
            num(*lengthscale)
        ),
        Kernel::SeArd {
            variance,
            lengthscales,
        } => {
            let ls: Vec<String> = names
                .iter()
                .zip(lengthscales)
                .map(|(n, l)| format!("{n} {}", num(*l)))
                .collect();
            format!(
                "squared exponential (ARD), signal variance σ_f² = {}, lengthscales ℓ: {}",
                num(*variance),
                ls.join(", ")
            )
        }
        Kernel::RationalQuadratic {
            variance,
            lengthscale,
            alpha,
        } => format!(
            "rational quadratic, signal variance σ_f² = {}, lengthscale ℓ = {}, shape α = {}",
            num(*variance),
            num(*lengthscale),
            num(*alpha)
        ),
    }
}

/// Flags of `hetbo fit`.
#[derive(clap::Args)]
pub struct Args {
    /// CSV file with a header row.
    pub data: PathBuf,
    /// Input columns, comma-separated names.
    #[arg(long, value_delimiter = ',', required = true)]
    pub x: Vec<String>,
    /// Output column name.
    #[arg(long)]
    pub y: String,
    /// Noise model: homo, poly:DEG (Legendre degree 1..DEG of each input
    /// alone), poly-total:DEG (all products of total degree ≤ DEG) or rq:M
    /// (M rational-quadratic kernel features, learnt centres). Rows at the
    /// same x are that point's replicates; σ_ν is one row's std.
    #[arg(long, default_value = "homo")]
    pub noise: String,
    /// Learning: ml (marginal likelihood), two_stage (the paper's
    /// regression of residuals) or map (log-normal/Gaussian priors).
    #[arg(long, default_value = "ml")]
    pub fit: String,
    /// Kernel: se (isotropic), ard or rq.
    #[arg(long, default_value = "ard")]
    pub kernel: String,
    /// Random restarts of the optimiser.
    #[arg(long, default_value_t = 4)]
    pub restarts: usize,
    /// Seed of the restarts.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// CSV of points to predict at (same x column names); default: the data's own x.
    #[arg(long)]
    pub predict: Option<PathBuf>,
    /// Where to write predictions (x…, mean, latent_std, noise_std); default stdout.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Runs the subcommand.
pub fn run(a: Args) -> Result<()> {
    let table = Csv::read(&a.data)?;
    let xs = table.numbers(&a.x)?;
    let ys: Vec<f64> = table
        .numbers(std::slice::from_ref(&a.y))?
        .into_iter()
        .map(|r| r[0])
        .collect();
    let bx = InputBox::from_points(&xs)?;
    let noise = if a.noise == "homo" {
        NoiseSpec::Homoscedastic
    } else if let Some((basis, deg)) = a
        .noise
        .strip_prefix("poly-total:")
        .map(|d| (PolyBasis::TotalDegree, d))
        .or_else(|| {
            a.noise
                .strip_prefix("poly:")
                .map(|d| (PolyBasis::Additive, d))
        })
    {
        let deg: usize = deg
            .parse()
            .with_context(|| format!("--noise {}: degree must be an integer", a.noise))?;
        NoiseSpec::Parametric(Features::Polynomial(PolyFeatures::with_basis(
            deg,
            basis,
            bx.clone(),
        )?))
    } else if let Some(m) = a.noise.strip_prefix("rq:") {
        let m: usize = m
            .parse()
            .with_context(|| format!("--noise {}: M must be an integer", a.noise))?;
        if m == 0 || m > xs.len() {
            bail!(
                "--noise {}: M must be in 1..={} (the number of rows)",
                a.noise,
                xs.len()
            );
        }
        let c = farthest_points(&xs, m, &bx);
        let kf = KernelFeatures::new(
            FeatureKernel::Rq {
                lengthscale: 0.5,
                alpha: 1.0,
            },
            &c,
            true,
            bx.clone(),
        )?;
        NoiseSpec::Parametric(Features::Kernel(kf))
    } else {
        bail!(
            "--noise {:?}: expected homo, poly:DEG, poly-total:DEG or rq:M",
            a.noise
        );
    };
    let kernel = match a.kernel.as_str() {
        "se" => KernelKind::SeIso,
        "ard" => KernelKind::SeArd,
        "rq" => KernelKind::RationalQuadratic,
        k => bail!("--kernel {k:?}: expected se, ard or rq"),
    };
    let mut cfg = GpConfig::new(kernel, noise);
    cfg.method = match a.fit.as_str() {
        "ml" => FitMethod::MaxLikelihood,
        "two_stage" => FitMethod::TwoStage { mean_degree: 4 },
        "map" => {
            // BO's default priors; its lengthscale prior is in unit-cube
            // units, and this GP sees the data's own units: scale it by
            // the box's mean width.
            let d = bx.dim();
            let width = (0..d).map(|k| bx.hi()[k] - bx.lo()[k]).sum::<f64>() / d as f64;
            let mut p = hetbo_opt::default_map_priors(d);
            for q in p.by_name.iter_mut().filter(|q| q.name == "lengthscale") {
                q.mean += width.ln();
            }
            FitMethod::Map(p)
        }
        f => bail!("--fit {f:?}: expected ml, two_stage or map"),
    };
    cfg.restarts = a.restarts;
    cfg.seed = a.seed;
    cfg.max_fit_points = 0;
    // Rows at the same point are its replicates: σ_ν is one row's
    // (one episode's) standard deviation, learnt from their spread too.
    let n_rows = ys.len();
    let data = Data::grouped(xs.clone(), ys)?;
    let gp = Gp::fit(&data, &cfg).context("fitting the GP")?;

    // The report is for people, on stderr; stdout carries only the CSV,
    // so `hetbo fit … > pred.csv` is the predictions.
    let h = gp.hyper();
    note!(
        "fitted {n_rows} rows at {} distinct points ({} inputs), method {}",
        data.len(),
        data.dim(),
        a.fit
    );
    note!("kernel: {}", kernel_text(&h.kernel, &a.x));
    match &h.noise {
        NoiseModel::Homoscedastic { sigma } => {
            note!("noise: homoscedastic, σ_n = {}", num(*sigma))
        }
        NoiseModel::Parametric {
            z,
            beta,
            zeta,
            features,
        } => {
            note!(
                "noise: σ_ν(x) = z·exp(βᵀφ(x)) + ζ, z = {}, ζ = {}",
                num(*z),
                num(*zeta)
            );
            note!("  β = {}", nums(beta.as_slice()));
            if let Features::Kernel(k) = features {
                let c: Vec<String> = k.centres().iter().map(|c| nums(c)).collect();
                note!("  centres = {}", c.join(", "));
            }
        }
    }
    for (name, v) in param_names(h).iter().zip(hyper_to_params(h)) {
        note!("  {name} = {}", num(v));
    }
    note!("log marginal likelihood = {}", num(gp.lml()));
    if gp.jitter() > 0.0 {
        note!(
            "note: relative diagonal jitter {} was needed",
            num(gp.jitter())
        );
    }

    let (pts, path_for_err) = match &a.predict {
        Some(p) => (Csv::read(p)?.numbers(&a.x)?, p.clone()),
        // The data's own points, each once (replicates share one row).
        None => (distinct(xs), a.data.clone()),
    };
    let mut out = String::new();
    out.push_str(&a.x.join(","));
    out.push_str(",mean,latent_std,noise_std\n");
    for (i, p) in pts.iter().enumerate() {
        let pr = gp.predict(p).with_context(|| {
            format!("predicting at row {} of {}", i + 1, path_for_err.display())
        })?;
        let cells: Vec<String> = p.iter().map(|v| v.to_string()).collect();
        out.push_str(&format!(
            "{},{},{},{}\n",
            cells.join(","),
            pr.mean,
            pr.latent_var.sqrt(),
            pr.noise_var.sqrt()
        ));
    }
    match &a.out {
        Some(path) => {
            // readers never see a half-written file
            hetbo_report::files::write_atomic(path, out.as_bytes())?;
            note!("wrote {} predictions to {}", pts.len(), path.display());
        }
        None => out!("{}", out.trim_end_matches('\n')),
    }
    Ok(())
}
