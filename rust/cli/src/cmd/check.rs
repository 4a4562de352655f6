//! `hetbo check`: validate experiment and task scripts without starting anything.

use anyhow::Result;
use hetbo_runner::output::{num, nums};
use std::path::PathBuf;

/// Flags of `hetbo check`.
#[derive(clap::Args)]
pub struct Args {
    /// Scripts to check (experiments under scripts/experiments, or task modules).
    #[arg(required = true)]
    pub scripts: Vec<PathBuf>,
    /// Print only errors.
    #[arg(long, short)]
    pub quiet: bool,
}

/// The state the check evaluates the task at: the built-in plant's nominal
/// initial state, else small distinct values (as `check_script` does).
fn sample_state(spec: &hetbo_script::spec::ExperimentSpec) -> Vec<f64> {
    use hetbo_mppi::Model;
    if let hetbo_script::spec::PlantSpec::Builtin { model, .. } = &spec.plant {
        if let Ok(m) = hetbo_mppi::Builtin::from_name(model) {
            return m.initial_state();
        }
    }
    (0..spec.task.obs_dim)
        .map(|i| 0.1 * (i as f64 + 1.0))
        .collect()
}

/// What the check evaluated, for people: the cost, terminal cost and done
/// of the task at `s` (with a zero action), each named.
fn evaluated(task: &hetbo_script::Task, s: &[f64]) -> Result<String> {
    let sp = task.spec();
    let a = vec![0.0; sp.action_dim];
    let cost = task.cost(s, &a, 0)?;
    let terminal = if sp.has_terminal {
        num(task.terminal_cost(s)?)
    } else {
        "0 (no `terminal`)".into()
    };
    let done = if sp.has_done {
        task.done(s)?.to_string()
    } else {
        "false (no `done`)".into()
    };
    Ok(format!(
        "at s = {}, a = 0: cost {}, terminal cost φ(s) = {terminal}, done(s) = {done}",
        nums(s),
        num(cost)
    ))
}

/// The search space for people: `lambda ∈ [1e-10, 1.2] (log)`.
fn space(spec: &hetbo_script::spec::ExperimentSpec) -> String {
    let dims: Vec<String> = spec
        .search_space
        .dims
        .iter()
        .map(|d| format!("{} ∈ {}", d.name, nums(&[d.lo, d.hi])))
        .collect();
    format!("search space: {}", dims.join(", "))
}

/// Runs the subcommand: loads each script (syntax, types, unknown keys),
/// evaluates its cost, terminal cost and done on a sample state and, for an
/// experiment, builds each method's tuner as a run would. Fails if any
/// script fails.
pub fn run(a: Args) -> Result<()> {
    let mut failed = 0;
    for path in &a.scripts {
        let checked = hetbo_script::check_script(path)
            .map_err(anyhow::Error::from)
            .and_then(|mut report| {
                let (line, space_line) = if report.kind == "experiment" {
                    let exp = hetbo_runner::app::load(path)?;
                    hetbo_runner::tuners::check_tuners(&exp)?;
                    // A registered plant kind's options, which the script cannot check.
                    if let hetbo_script::spec::PlantSpec::Kind {
                        kind,
                        options,
                        origin,
                    } = &exp.spec.plant
                    {
                        hetbo_runner::plants::check_kind(kind, options, origin)?;
                    }
                    let s = sample_state(&exp.spec);
                    (evaluated(exp.task(), &s)?, Some(space(&exp.spec)))
                } else {
                    let host = hetbo_script::Host::new(hetbo_script::scripts_root(path))?;
                    let task = host.load_task(path)?;
                    let s: Vec<f64> = (0..task.spec().obs_dim)
                        .map(|i| 0.1 * (i as f64 + 1.0))
                        .collect();
                    (evaluated(&task, &s)?, None)
                };
                // The library's lines, with the evaluated values and the
                // bounds said for people.
                for l in report.summary.iter_mut() {
                    if l.starts_with("cost at s = ") {
                        l.clone_from(&line);
                    } else if l.starts_with("search space: ") {
                        if let Some(sl) = &space_line {
                            l.clone_from(sl);
                        }
                    } else if let Some(i) = l.find(", cost at s = ") {
                        l.truncate(i);
                    }
                }
                if report.kind == "task" {
                    report.summary.insert(1, line);
                }
                Ok(report)
            });
        match checked {
            Ok(report) => {
                if !a.quiet {
                    out!(
                        "ok   {} ({} `{}`)",
                        path.display(),
                        report.kind,
                        report.name
                    );
                    for line in &report.summary {
                        out!("     {line}");
                    }
                }
            }
            Err(e) => {
                failed += 1;
                note!("FAIL {}: {e}", path.display());
            }
        }
    }
    if failed > 0 {
        anyhow::bail!("{failed} of {} script(s) failed the check", a.scripts.len());
    }
    Ok(())
}
