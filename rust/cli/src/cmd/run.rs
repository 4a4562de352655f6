//! `hetbo run`: tune an experiment's MPPI controller (the paper's Algorithm 2).

use anyhow::Result;
use hetbo_runner::app::{self, RunOptions, RunReport};
use hetbo_runner::output::num;
use hetbo_runner::progress::Mode;
use std::path::PathBuf;

/// Flags of `hetbo run`.
#[derive(clap::Args)]
pub struct Args {
    /// Experiment script (scripts/experiments/*.lua).
    pub experiment: PathBuf,
    /// Methods to compare: hetero, homo, cmaes, random, grid or the
    /// experiment's method names (repeat or comma-separate). Default: the experiment's.
    #[arg(long = "method", value_delimiter = ',')]
    pub methods: Vec<String>,
    /// Independent repetitions (trials) of every method, each with its own
    /// seed (default: the experiment's `trials`).
    #[arg(long = "trials", visible_alias = "seeds", value_name = "N")]
    pub seeds: Option<usize>,
    /// The experiment's base seed, from which every seed of the run is
    /// derived (default: the experiment's `seed`).
    #[arg(long, value_name = "SEED")]
    pub seed: Option<u64>,
    /// Index of the first trial: `--first-seed 4 --trials 4` runs trials 4–7,
    /// each exactly as a run of 8 seeds would, so that a long comparison
    /// can be run in parts (scripts/results_doc.py adds them up).
    #[arg(long, default_value_t = 0, value_name = "K")]
    pub first_seed: usize,
    /// Iterations per seed (default: the experiment's `iterations`).
    #[arg(long)]
    pub iterations: Option<usize>,
    /// Episodes per evaluated point, n_r (default: the experiment's `episodes`).
    #[arg(long)]
    pub episodes: Option<usize>,
    /// Run directory (default results/EXPERIMENT-TIME).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Parallel workers: built-in plants, or external simulators found by
    /// liveliness (default: 1 for a built-in plant, as MPPI's rollouts
    /// already use every core; every announced simulator for a zenoh plant).
    #[arg(long)]
    pub workers: Option<usize>,
    /// Points proposed per iteration (kriging believer for BO).
    #[arg(long, default_value_t = 1)]
    pub batch: usize,
    /// Progress as JSON lines on stdout, and the result as JSON. A reader
    /// that goes away (`| head -1`) stops the run after its last finished
    /// episode (exit status 141); `hetbo resume` continues it.
    #[arg(long)]
    pub json: bool,
    /// Plain progress lines even on a terminal.
    #[arg(long)]
    pub plain: bool,
    /// pubsub.toml to use (default: ./pubsub.toml if present, else the
    /// built-in one); `--config` is the same flag.
    #[arg(long, visible_alias = "config", value_name = "PATH")]
    pub pubsub: Option<PathBuf>,
    /// Endpoints the runtime listens on for external simulators (replaces pubsub.toml's).
    #[arg(long)]
    pub listen: Vec<String>,
    /// Re-evaluate each seed's recommendation on N fresh episodes after
    /// iterations 5, 10, 20 and the last (seeds disjoint from the run's,
    /// the same for every method); the summary scores these.
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub reevaluate: usize,
    /// Run every episode. By default, when every plant is reproducible (the
    /// same x and episode seed give the same episode, any process noise
    /// included), an episode with the same x and seed as one already run is
    /// replayed from it (journalled with `replay_of`).
    #[arg(long)]
    pub no_replay: bool,
}

impl Args {
    /// The runner's options.
    pub fn options(&self) -> RunOptions {
        RunOptions {
            experiment: self.experiment.clone(),
            methods: self.methods.clone(),
            seeds: self.seeds,
            seed: self.seed,
            first_seed: self.first_seed,
            iterations: self.iterations,
            episodes: self.episodes,
            out: self.out.clone(),
            workers: self.workers,
            batch: self.batch,
            progress: Some(mode(self.json, self.plain)),
            pubsub: self.pubsub.clone(),
            listen: self.listen.clone(),
            grid_points: None,
            reevaluate: self.reevaluate,
            no_replay: self.no_replay,
            accept_tuner_change: false,
        }
    }
}

/// Progress mode from the flags.
pub fn mode(json: bool, plain: bool) -> Mode {
    if json {
        Mode::Json
    } else if plain {
        Mode::Plain
    } else {
        Mode::Auto
    }
}

/// Prints the outcome of a run, resume or plot.
pub fn print_report(r: &RunReport, json: bool) {
    write_report(r, json);
    if hetbo_runner::progress::closed_output() == Some(hetbo_runner::progress::Stream::Stdout) {
        note!(
            "stdout was closed (broken pipe) before the report was printed in full; the run is complete and its results are in {} (`hetbo plot {}` prints the report again)",
            r.dir.display(),
            r.dir.display()
        );
    }
}

fn write_report(r: &RunReport, json: bool) {
    if json {
        let v = serde_json::json!({
            "event": "finished",
            "dir": r.dir,
            "summary": r.summary,
            "plots": r.plots,
            "notes": r.notes,
            "episodes_run": r.ran,
            "workers_lost": r.lost,
            "episodes_replayed": r.replayed,
            "wall_s": r.wall_s,
        });
        out!("{v}");
        return;
    }
    let s = &r.summary;
    out!(
        "{} ({} episodes, {} run now in {:.1} s{}{})",
        s.experiment,
        s.episodes,
        r.ran,
        r.wall_s,
        if r.replayed > 0 {
            format!(
                ", {} replayed from identical episodes on reproducible plants",
                r.replayed
            )
        } else {
            String::new()
        },
        if r.lost > 0 {
            format!(", {} worker(s) lost", r.lost)
        } else {
            String::new()
        }
    );
    if !s.task.is_empty() {
        out!(
            "  return: {}",
            return_label(&s.task, s.steps_per_episode, s.task_score)
        );
    }
    if let Some(o) = &s.objective {
        out!("  objective: {o} of one episode's return; every y and score below is of it");
    }
    for m in &s.methods {
        let sources: Vec<String> = m.sources.iter().map(|(k, n)| format!("{n} {k}")).collect();
        // A run of a seed range (`--first-seed`) names its seeds.
        let range = match (m.seeds.first(), m.seeds.last()) {
            (Some(a), Some(b)) if a.seed > 0 => format!(" ({}–{})", a.seed, b.seed),
            _ => String::new(),
        };
        out!(
            "  {:<12} best observed y over {} trial(s){range}: mean {} ± {} (std; optimistic); points: {}",
            m.method,
            m.seeds.len(),
            num(m.mean_best_y),
            num(m.std_best_y),
            sources.join(", ")
        );
        if let (Some(sf), false) = (&s.safety, m.failures.is_empty()) {
            let n: usize = m.failures.iter().sum();
            let per: Vec<String> = m.failures.iter().map(|f| f.to_string()).collect();
            out!(
                "  {:<12} failures: {n} tuning episode(s) below {} (per trial: {})",
                "",
                num(sf.min_return),
                per.join(", ")
            );
        }
        if m.fit_failures > 0 {
            out!(
                "  {:<12} warning: {} ask(s) were fallback design points because the model fit failed (see journal.jsonl)",
                "", m.fit_failures
            );
        }
        if let Some(&n) = m.sources.get("safe") {
            out!(
                "  {:<12} safety: {n} ask(s) stayed near a point seen safe because the model predicted no candidate safe (see journal.jsonl)",
                ""
            );
        }
        for c in &m.reevaluated {
            out!(
                "  {:<12} after {:>3} iterations ({} episodes): re-evaluated {} ± {} (s.e., {} trial(s) × {} episodes; {} by the model's posterior mean)",
                "", c.checkpoint, c.episodes_spent, num(c.mean), num(c.se), c.seeds, s.reevaluate, c.by_model
            );
        }
    }
    for line in headline(s, &r.dims) {
        out!("{line}");
    }
    out!("results: {}", r.dir.display());
    for p in r
        .plots
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
    {
        out!("  plot: {}", p.display());
    }
    for n in &r.notes {
        out!("  note: {n}");
    }
}

/// What a return is, for people: the sum of the task's reward over the
/// steps of an episode, as `hetbo run`, `hetbo evaluate`, `hetbo episode`
/// and the controller FMU's users sum it.
pub fn return_label(task: &str, steps: usize, score: bool) -> String {
    if score {
        return format!("the sum over an episode's {steps} steps (fewer if `done`) of task `{task}`'s score(s, a, t), constants included: the fixed yardstick, whatever the task parameters MPPI's cost is given");
    }
    format!("the sum over an episode's {steps} steps (fewer if `done`) of task `{task}`'s reward r(s, a, t), constants included (−cost for a task that gives a cost)")
}

/// The last lines of a run's report: the point the run hands over (the
/// one `hetbo export-fmu --run` picks), with its score, and the best
/// observed point beside it, marked optimistic.
pub fn headline(s: &hetbo_report::results::Summary, dims: &[String]) -> Vec<String> {
    let point = |x: &[f64]| -> String {
        dims.iter()
            .zip(x)
            .map(|(n, v)| format!("{} = {}", pretty(n), num(*v)))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut lines = Vec::new();
    let reeval = s.recommended.as_ref().filter(|r| r.reevaluated);
    if let Some(b) = &s.best {
        // With a risk objective the point is the best by its statistic,
        // which is said first; y is then the episodes' mean.
        let value = match (b.score, s.objective.as_deref()) {
            (Some(score), Some(obj)) => {
                format!(
                    "{obj} = {} (mean {}, episode std {})",
                    num(score),
                    num(b.y),
                    num(b.std)
                )
            }
            _ => format!("y = {} (episode std {})", num(b.y), num(b.std)),
        };
        lines.push(format!(
            "{}: {} ({} trial {}), {value}; optimistic: the highest of {} noisy {}{}",
            if reeval.is_some() {
                "best observed"
            } else {
                "recommended (best observed)"
            },
            point(&b.x),
            b.method,
            b.seed,
            s.methods
                .iter()
                .map(|m| m.sources.values().sum::<usize>())
                .sum::<usize>(),
            if b.score.is_some() {
                "estimates"
            } else {
                "means"
            },
            if reeval.is_some() {
                ""
            } else {
                " — `--reevaluate N` scores each recommendation on N fresh episodes"
            }
        ));
    }
    if let Some(r) = reeval {
        lines.push(format!(
            "recommended: {} ({} trial {} after {} iterations, by {}): re-evaluated {} {} ({} of {} fresh episodes, episode std {})",
            point(&r.x),
            r.method,
            r.seed,
            r.iter,
            r.how.replace('-', " "),
            if s.objective.is_some() { "objective" } else { "return" },
            num(r.score),
            s.objective.as_deref().unwrap_or("mean"),
            r.episodes,
            num(r.std)
        ));
    }
    lines
}

fn pretty(n: &str) -> &str {
    match n {
        "lambda" => "λ",
        "sigma" => "σ_ε",
        o => o,
    }
}

/// Runs the subcommand.
pub fn run(a: Args) -> Result<()> {
    let r = app::run(&a.options(), hetbo_runner::RunKind::Run)?;
    print_report(&r, a.json);
    Ok(())
}
