//! `hetbo export-fmu`: an experiment's MPPI controller as an FMI 3.0 (or
//! 2.0) co-simulation FMU — observation in, action out, λ, σ_ε and (with a
//! Lua cost) the task's parameters as tunable parameters, T, M and the seed
//! as fixed ones. The archive holds the
//! library rust/fmu builds (the same `hetbo-control` controller `hetbo
//! episode` steps), `resources/controller.json`, and for a Lua cost the
//! experiment and every module it requires under `resources/scripts/`.

use super::episode::{cost_choice, relative_to_root};
use anyhow::{bail, Context, Result};
use hetbo_control::{Controller, ControllerSpec, CostSource};
use hetbo_fmu::{controller_description, pack::zip_stored, Fmi, CONTROLLER_IDENTIFIER};
use hetbo_mppi::Model;
use std::path::{Path, PathBuf};

/// Flags of `hetbo export-fmu`.
#[derive(clap::Args)]
pub struct Args {
    /// The experiment script.
    pub experiment: PathBuf,
    /// A run directory of this experiment (`results/<run>`): its
    /// recommendation gives λ and σ_ε (and T, M if the run tuned them).
    #[arg(long)]
    pub run: Option<PathBuf>,
    /// Temperature λ (overrides the run's and the experiment's).
    #[arg(long)]
    pub lambda: Option<f64>,
    /// σ_ε, one for all action dimensions or one per dimension, comma-separated.
    #[arg(long, value_delimiter = ',')]
    pub sigma: Option<Vec<f64>>,
    /// Horizon T (overrides).
    #[arg(long)]
    pub horizon: Option<usize>,
    /// Rollouts M (overrides).
    #[arg(long)]
    pub rollouts: Option<usize>,
    /// Start value of the seed parameter [default: the experiment's seed].
    #[arg(long)]
    pub seed: Option<u64>,
    /// `auto` (the model's Rust cost if it equals the task's up to a
    /// constant, else the Lua script), `builtin` or `script`.
    #[arg(long, default_value = "auto")]
    pub cost: String,
    /// FMI version: 3 or 2.
    #[arg(long, default_value_t = 3)]
    pub fmi: u8,
    /// A task parameter, `NAME=VALUE` (overrides the run's; repeat for
    /// several): with a Lua cost, the start value of the FMU's tunable
    /// `task.NAME` [default: the run's, else the task's defaults]
    #[arg(long = "param", value_name = "NAME=VALUE", value_parser = crate::cmd::episode::parse_param)]
    pub params: Vec<(String, f64)>,
    /// The FMU archive to write.
    #[arg(long)]
    pub out: PathBuf,
    /// The FMU library (`libhetbo_fmu.so`, built by scripts/build_fmu.sh)
    /// [default: $HETBO_FMU_LIBRARY, else next to this executable or in
    /// target/release].
    #[arg(long)]
    pub library: Option<PathBuf>,
}

fn find_library(given: Option<&Path>) -> Result<PathBuf> {
    if let Some(p) = given {
        return Ok(p.to_path_buf());
    }
    if let Some(p) = std::env::var_os("HETBO_FMU_LIBRARY") {
        return Ok(PathBuf::from(p));
    }
    let exe = std::env::current_exe().context("cannot locate the hetbo executable")?;
    let dir = exe.parent().map(Path::to_path_buf).unwrap_or_default();
    let candidates = [
        dir.join("libhetbo_fmu.so"),
        dir.join("../release/libhetbo_fmu.so"),
    ];
    for c in &candidates {
        if c.is_file() {
            return Ok(c.clone());
        }
    }
    bail!(
        "no libhetbo_fmu.so at {} — build it with scripts/build_fmu.sh (or cargo build --release -p hetbo-fmu), or pass --library",
        candidates
            .iter()
            .map(|c| c.display().to_string())
            .collect::<Vec<_>>()
            .join(" or ")
    )
}

/// Runs the subcommand.
pub fn run(a: Args) -> Result<()> {
    let fmi = match a.fmi {
        2 => Fmi::V2,
        3 => Fmi::V3,
        v => bail!("--fmi {v}: expected 2 or 3"),
    };
    let lib = find_library(a.library.as_deref())?;
    let so = std::fs::read(&lib).with_context(|| format!("cannot read {}", lib.display()))?;
    let exp = hetbo_script::load_experiment(&a.experiment)?;
    let (root, rel) = relative_to_root(&a.experiment)?;
    let (x, from) = match &a.run {
        Some(r) => {
            // The point the run hands over (its report's `recommended:`),
            // refused when the run is another experiment's.
            let (id, x, how) = hetbo_runner::app::run_recommendation(r)?;
            let mine = hetbo_runner::app::Identity::of_experiment(&exp.spec);
            hetbo_runner::app::check_run_is_of(r, &id, &a.experiment, &mine)?;
            if x.len() != exp.spec.search_space.dims.len() {
                bail!(
                    "{}: the run's point has {} values, the experiment's search space {} dimensions",
                    r.display(),
                    x.len(),
                    exp.spec.search_space.dims.len()
                );
            }
            (Some(x), Some(how))
        }
        None => (None, None),
    };
    let seed = a.seed.unwrap_or(exp.spec.seed);
    let (mut spec, why) = ControllerSpec::from_experiment(
        &exp,
        &rel,
        x.as_deref(),
        &a.params,
        seed,
        cost_choice(&a.cost)?,
    )?;
    if let Some(l) = a.lambda {
        spec.lambda = l;
    }
    if let Some(s) = &a.sigma {
        spec.sigma = if s.len() == 1 {
            vec![s[0]; spec.sigma.len()]
        } else {
            s.clone()
        };
    }
    spec.horizon = a.horizon.unwrap_or(spec.horizon);
    spec.rollouts = a.rollouts.unwrap_or(spec.rollouts);
    // Built once here: a parameter MPPI refuses or a script that does not
    // load is an export error, not an instantiation error later.
    let ctrl = Controller::new(&spec, Some(&root))?;
    let dt = ctrl.model().dt();
    let json = spec.to_json();
    // The default experiment is one episode of the experiment.
    let stop = exp.spec.steps as f64 * dt;
    let xml = controller_description(&spec, &json, dt, stop, fmi)?;
    let platform = match fmi {
        Fmi::V2 => "linux64".to_string(),
        Fmi::V3 => format!("{}-linux", std::env::consts::ARCH),
    };
    let mut entries = vec![
        ("modelDescription.xml".to_string(), xml.into_bytes()),
        (
            format!("binaries/{platform}/{CONTROLLER_IDENTIFIER}.so"),
            so,
        ),
        ("resources/controller.json".to_string(), json.into_bytes()),
    ];
    let mut carried = Vec::new();
    if let CostSource::Script { .. } = &spec.cost {
        for f in exp.host().files_run() {
            let abs = std::fs::canonicalize(&f).with_context(|| format!("{}", f.display()))?;
            let Ok(r) = abs.strip_prefix(&root) else {
                bail!(
                    "{} is outside the scripts directory {}",
                    abs.display(),
                    root.display()
                );
            };
            let name: Vec<String> = r
                .components()
                .map(|c| c.as_os_str().to_string_lossy().into_owned())
                .collect();
            let name = name.join("/");
            let data =
                std::fs::read(&abs).with_context(|| format!("cannot read {}", abs.display()))?;
            carried.push(name.clone());
            entries.push((format!("resources/scripts/{name}"), data));
        }
    }
    let zip = zip_stored(&entries)?;
    hetbo_report::files::write_atomic(&a.out, &zip)?;
    out!("wrote        {} (FMI {})", a.out.display(), fmi.version());
    if let Some(h) = from {
        out!("parameters   from {h}");
    }
    let sig: Vec<String> = spec.sigma.iter().map(|s| format!("{s}")).collect();
    out!(
        "controller   {}: model {}, lambda {}, sigma {}, T = {}, M = {}, seed {}, one step of {dt} s per doStep",
        spec.name,
        spec.model,
        spec.lambda,
        sig.join(","),
        spec.horizon,
        spec.rollouts,
        spec.seed
    );
    out!("cost         {why}");
    let tunable = hetbo_fmu::controller::task_param_names(&spec);
    if !tunable.is_empty() {
        let at: Vec<String> = tunable
            .iter()
            .zip(&spec.task_params)
            .map(|(n, (_, v))| format!("{n} = {v}"))
            .collect();
        out!("task params  {} (tunable)", at.join(", "));
    } else if !spec.task_params.is_empty() {
        // Said, so that nobody looks for them in the FMU.
        let names: Vec<&str> = spec.task_params.iter().map(|(n, _)| n.as_str()).collect();
        out!(
            "task params  none in the FMU: the Rust cost has none (--cost script makes {} tunable)",
            names.join(", ")
        );
    }
    if !carried.is_empty() {
        out!("resources    scripts/{}", carried.join(", scripts/"));
    }
    out!(
        "inputs       {}; outputs {}",
        spec.obs_names.join(", "),
        spec.action_names.join(", ")
    );
    Ok(())
}
