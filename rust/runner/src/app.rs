//! The subcommands' logic: `run`, `resume`, `grid` and `plot`, so the
//! binary only parses flags and prints.

use crate::engine::{self, execute, Execution};
use crate::error::{Result, RunnerError};
use crate::journal::{self, EpisodeRecord, Journal, RunKind, RunSpec, Start};
use crate::progress::{Mode, Progress};
use crate::seeds::fnv1a;
use crate::task::{HostLoader, TaskHost};
use crate::tuners::{self, SpecTuners};
use crate::worker::{MppiWorkers, Plants};
use hetbo_link::LinkConfig;
use hetbo_mppi::Cost;
use hetbo_opt::{BoConfig, NoiseConfig, TunerConfig};
use hetbo_report::results::{self, Summary};
use hetbo_script::spec::{ExperimentSpec, Method, ModelSpec};
use hetbo_script::ScriptError;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

pub(crate) struct ScriptHost(pub(crate) hetbo_script::Experiment);

impl TaskHost for ScriptHost {
    fn spec(&self) -> &ExperimentSpec {
        &self.0.spec
    }
    fn cost(&self) -> &dyn Cost {
        self.0.task()
    }
    fn reward(
        &self,
        obs: &[f64],
        action: &[f64],
        t: usize,
    ) -> std::result::Result<f64, ScriptError> {
        self.0.task().reward(obs, action, t)
    }
    fn done(&self, obs: &[f64]) -> std::result::Result<bool, ScriptError> {
        self.0.task().done(obs)
    }
    fn set_point(&self, x: &[f64]) -> std::result::Result<(), ScriptError> {
        let sp = &self.0.spec;
        if sp.task.params.is_empty() {
            return Ok(());
        }
        let p = hetbo_script::spec::task_params_at(&sp.task, &sp.search_space, x);
        self.0.task().set_params(&p)
    }
}

/// Loads an experiment script (on the calling thread).
pub fn load(path: &Path) -> std::result::Result<hetbo_script::Experiment, ScriptError> {
    hetbo_script::load_experiment(path)
}

/// Options of `hetbo run` and `hetbo grid`.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// The experiment script.
    pub experiment: PathBuf,
    /// Methods (aliases hetero, homo, cmaes, random, grid, or the
    /// experiment's method names); empty = the experiment's own.
    pub methods: Vec<String>,
    /// Seeds per method; `None` = the experiment's `trials`.
    pub seeds: Option<usize>,
    /// The base seed; `None` = the experiment's `seed`.
    pub seed: Option<u64>,
    /// Index of the first seed (`--first-seed`; 0 by default).
    pub first_seed: usize,
    /// Iterations override.
    pub iterations: Option<usize>,
    /// Episodes per point override (n_r; `hetbo grid --repeats`).
    pub episodes: Option<usize>,
    /// Run directory; `None` = `results/<name>-<time>`.
    pub out: Option<PathBuf>,
    /// Workers; `None` = 1 built-in plant, or every external simulator announced.
    pub workers: Option<usize>,
    /// Points per iteration.
    pub batch: usize,
    /// Progress display.
    pub progress: Option<Mode>,
    /// `pubsub.toml` to use instead of the default.
    pub pubsub: Option<PathBuf>,
    /// Runtime listen endpoints override (external simulators).
    pub listen: Vec<String>,
    /// Grid points per dimension (`hetbo grid`).
    pub grid_points: Option<usize>,
    /// Fresh episodes per re-evaluation of each recommendation at the
    /// checkpoints (`--reevaluate N`; 0: none).
    pub reevaluate: usize,
    /// Run every episode, even one identical (same x, same seed) to an
    /// episode already run on deterministic plants (`--no-replay`).
    pub no_replay: bool,
    /// `hetbo resume --accept-tuner-change`: go on with this hetbo's tuner
    /// configuration where the journal cannot say the run's
    /// ([`crate::tuner_record::reconcile`]).
    pub accept_tuner_change: bool,
}

/// What a finished run reports.
#[derive(Debug, Clone)]
pub struct RunReport {
    /// The run directory.
    pub dir: PathBuf,
    /// The summary written.
    pub summary: Summary,
    /// Figures written.
    pub plots: Vec<PathBuf>,
    /// Notes on figures that could not be drawn.
    pub notes: Vec<String>,
    /// Episodes run in this session.
    pub ran: usize,
    /// Worker losses.
    pub lost: usize,
    /// Episodes replayed in this session instead of run.
    pub replayed: usize,
    /// Dimension names.
    pub dims: Vec<String>,
    /// Wall time of this session (s).
    pub wall_s: f64,
}

/// Resolves method names against the experiment. Other names are hetbo-opt's
/// named configurations ([`hetbo_opt::NAMED`]), taken from the experiment
/// where it has one of the kind: `hetero` (the experiment's
/// heteroscedastic BO, else its homoscedastic BO's settings with the named
/// noise model), `homo` (the same the other way round), `paper` (as it
/// is), `cmaes`, `random` and `grid` (the experiment's, else the named one).
pub fn resolve_methods(spec: &ExperimentSpec, names: &[String]) -> Result<Vec<Method>> {
    if names.is_empty() {
        return Ok(spec.methods.clone());
    }
    let bad = |m: String| RunnerError::Config(m);
    let origin = spec.origin.clone();
    let bo_of = |hetero: bool| {
        spec.methods
            .iter()
            .filter_map(|m| m.tuner.bo())
            .find(|b| b.noise.is_homo() != hetero)
    };
    // The other's BO settings with this noise model.
    let bo_from = |hetero: bool, noise: NoiseConfig| {
        let alias = if hetero { "hetero" } else { "homo" };
        bo_of(!hetero)
            .map(|b| TunerConfig::Bo(BoConfig { noise, ..b.clone() }))
            .ok_or_else(|| {
                bad(format!(
                    "--method {alias}: the experiment {} has no bo{{…}} method",
                    spec.origin
                ))
            })
    };
    // The experiment's method of this kind, else this one.
    let own_or = |default: TunerConfig| {
        spec.methods
            .iter()
            .find(|m| m.tuner.same_kind(&default))
            .map_or(default, |m| m.tuner.clone())
    };
    let mut out = Vec::new();
    for n in names {
        if out.iter().any(|m: &Method| m.name == *n) {
            return Err(bad(format!("--method {n} given twice")));
        }
        if let Some(m) = spec.methods.iter().find(|m| m.name == *n) {
            out.push(m.clone());
            continue;
        }
        let tuner = match (n.as_str(), TunerConfig::named(n)) {
            (flavour @ ("hetero" | "homo"), Some(TunerConfig::Bo(named))) => {
                let hetero = flavour == "hetero";
                match bo_of(hetero) {
                    Some(b) => TunerConfig::Bo(b.clone()),
                    None => bo_from(hetero, named.noise)?,
                }
            }
            (_, Some(named @ TunerConfig::Bo(_))) => named,
            (_, Some(named)) => own_or(named),
            (other, None) => {
                let known: Vec<&str> = spec.methods.iter().map(|m| m.name.as_str()).collect();
                let named: Vec<&str> = hetbo_opt::NAMED.iter().map(|(n, _)| *n).collect();
                return Err(bad(format!(
                    "unknown method `{other}`: use {} or one of the experiment's methods ({})",
                    named.join(", "),
                    known.join(", ")
                )));
            }
        };
        out.push(Method {
            name: n.clone(),
            tuner,
            origin: origin.clone(),
        });
    }
    Ok(out)
}

fn civil(secs: u64) -> String {
    // Days since 1970-01-01 to a civil date (Howard Hinnant's algorithm).
    let days = (secs / 86400) as i64;
    let rem = secs % 86400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = if m <= 2 { y + 1 } else { y };
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

pub(crate) fn link_config(o: &RunOptions) -> Result<LinkConfig> {
    let cfg = LinkConfig::load(o.pubsub.as_deref())?;
    if o.listen.is_empty() {
        return Ok(cfg);
    }
    Ok(cfg.with_overrides(
        hetbo_link::Role::Runtime,
        &hetbo_link::Overrides {
            listen: o.listen.clone(),
            ..Default::default()
        },
    )?)
}

/// MPPI's rollout model as a run records it: a built-in model's name,
/// `plant`, or `zenoh:<name>`.
pub fn model_label(m: &ModelSpec) -> String {
    match m {
        ModelSpec::Builtin(n) => n.clone(),
        ModelSpec::Plant => "plant".into(),
        ModelSpec::Remote { name, .. } => format!("zenoh:{name}"),
    }
}

/// Whose run a run directory is: the experiment's name, its task, MPPI's
/// rollout model and the search space's dimensions. Checked wherever a run
/// is reused (`hetbo export-fmu --run`, `hetbo plot --with`, `hetbo
/// resume`), so that a cart-pole run never hands its λ to a pendulum.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Identity {
    /// Experiment name.
    pub experiment: String,
    /// Task name; empty when the run did not record it.
    pub task: String,
    /// Rollout model ([`model_label`]); empty when not recorded.
    pub model: String,
    /// Search-space dimension names, in order.
    pub dims: Vec<String>,
}

impl Identity {
    /// A run's, from its journal header.
    pub fn of_run(s: &RunSpec) -> Self {
        Self {
            experiment: s.name.clone(),
            task: s.task.clone(),
            model: s.model.clone(),
            dims: s.dims.iter().map(|d| d.name.clone()).collect(),
        }
    }

    /// An experiment's.
    pub fn of_experiment(e: &ExperimentSpec) -> Self {
        Self {
            experiment: e.name.clone(),
            task: e.task.name.clone(),
            model: model_label(&e.model),
            dims: e.search_space.dims.iter().map(|d| d.name.clone()).collect(),
        }
    }

    /// `` `cartpole`'s (task `cartpole`, model `cartpole`, tuning lambda, sigma) ``.
    pub fn describe(&self) -> String {
        let mut parts = Vec::new();
        if !self.task.is_empty() {
            parts.push(format!("task `{}`", self.task));
        }
        if !self.model.is_empty() {
            parts.push(format!("model `{}`", self.model));
        }
        parts.push(format!("tuning {}", self.dims.join(", ")));
        format!("`{}`'s ({})", self.experiment, parts.join(", "))
    }

    /// The fields in which two identities differ (a field one of them did
    /// not record is not compared); empty when they are the same.
    pub fn differences(&self, o: &Self) -> Vec<&'static str> {
        let mut d = Vec::new();
        if self.experiment != o.experiment {
            d.push("experiment");
        }
        if !self.task.is_empty() && !o.task.is_empty() && self.task != o.task {
            d.push("task");
        }
        if !self.model.is_empty() && !o.model.is_empty() && self.model != o.model {
            d.push("model");
        }
        if self.dims != o.dims {
            d.push("search space");
        }
        d
    }
}

/// Refuses to reuse the run in `dir` (identity `run`) for an experiment
/// (identity `exp`, script `path`) that is not the run's, naming both.
pub fn check_run_is_of(dir: &Path, run: &Identity, path: &Path, exp: &Identity) -> Result<()> {
    let d = run.differences(exp);
    if d.is_empty() {
        return Ok(());
    }
    Err(RunnerError::Config(format!(
        "run {} is {}, this experiment ({}) is {}: different experiments ({} differ)",
        dir.display(),
        run.describe(),
        path.display(),
        exp.describe(),
        d.join(", ")
    )))
}

/// What a run directory hands over: whose run it is, its recommended point
/// ([`results::recommendation`]) and a sentence on where the point comes
/// from. Reads the journal, or for a run without one (a copied
/// `summary.json`) the summary's `recommended` (else `best`) point.
pub fn run_recommendation(dir: &Path) -> Result<(Identity, Vec<f64>, String)> {
    let jp = dir.join("journal.jsonl");
    let r = if jp.is_file() {
        let j = journal::read(&jp)?;
        let r = results::recommendation(&j.spec, &j.episodes).ok_or_else(|| {
            RunnerError::Config(format!(
                "{}: the run has no complete evaluated point yet",
                dir.display()
            ))
        })?;
        (Identity::of_run(&j.spec), r)
    } else {
        let sp = dir.join("summary.json");
        let bad = |what: String| RunnerError::Config(format!("{}: {what}", sp.display()));
        let text = std::fs::read_to_string(&sp).map_err(crate::error::io_err(
            "cannot read the run's journal.jsonl or summary.json",
            &sp,
        ))?;
        let v: serde_json::Value =
            serde_json::from_str(&text).map_err(|source| RunnerError::Json {
                what: format!("{}: not JSON", sp.display()),
                source,
            })?;
        let text_of = |k: &str| v.get(k).and_then(|x| x.as_str()).unwrap_or("").to_string();
        let experiment = text_of("experiment");
        if experiment.is_empty() {
            return Err(bad(
                "names no experiment, so whose run it is cannot be checked".into(),
            ));
        }
        let dims: Vec<String> = v
            .get("dims")
            .and_then(|d| d.as_array())
            .map(|a| {
                a.iter()
                    .filter_map(|x| x.as_str().map(String::from))
                    .collect()
            })
            .unwrap_or_default();
        let id = Identity {
            experiment,
            task: text_of("task"),
            model: text_of("model"),
            dims,
        };
        let r = match v.get("recommended").filter(|r| !r.is_null()) {
            Some(r) => recommendation_of_json(r),
            None => v.get("best").and_then(|b| {
                Some(results::Recommendation {
                    method: b.get("method")?.as_str()?.to_string(),
                    seed: b.get("seed")?.as_u64()? as usize,
                    x: floats(b.get("x")?)?,
                    reevaluated: false,
                    iter: 0,
                    how: "best-observed".into(),
                    score: b.get("y")?.as_f64()?,
                    std: b.get("std").and_then(|s| s.as_f64()).unwrap_or(f64::NAN),
                    episodes: 0,
                })
            }),
        }
        .ok_or_else(|| bad("no `recommended` or `best` point".into()))?;
        (id, r)
    };
    let (id, r) = r;
    let about = recommendation_sentence(&r);
    Ok((id, r.x, about))
}

fn floats(v: &serde_json::Value) -> Option<Vec<f64>> {
    v.as_array()?.iter().map(|e| e.as_f64()).collect()
}

fn recommendation_of_json(r: &serde_json::Value) -> Option<results::Recommendation> {
    Some(results::Recommendation {
        method: r.get("method")?.as_str()?.to_string(),
        seed: r.get("seed")?.as_u64()? as usize,
        x: floats(r.get("x")?)?,
        reevaluated: r.get("reevaluated")?.as_bool()?,
        iter: r.get("iter")?.as_u64()? as usize,
        how: r.get("how")?.as_str()?.to_string(),
        score: r.get("score")?.as_f64()?,
        std: r.get("std").and_then(|s| s.as_f64()).unwrap_or(f64::NAN),
        episodes: r.get("episodes")?.as_u64()? as usize,
    })
}

/// Where a recommendation comes from, for people.
pub fn recommendation_sentence(r: &results::Recommendation) -> String {
    use crate::output::num;
    if r.reevaluated {
        format!(
            "{} seed {}'s recommendation after {} iterations (by {}), re-evaluated: mean return {} over {} fresh episodes",
            r.method,
            r.seed,
            r.iter,
            r.how.replace('-', " "),
            num(r.score),
            r.episodes
        )
    } else if r.episodes > 0 {
        format!(
            "the best observed point ({} seed {}, y = {} over {} episodes; optimistic: the run has no re-evaluations)",
            r.method,
            r.seed,
            num(r.score),
            r.episodes
        )
    } else {
        format!(
            "the best observed point ({} seed {}, y = {}; optimistic: the run has no re-evaluations)",
            r.method,
            r.seed,
            num(r.score)
        )
    }
}

/// The run's spec from the experiment and the options.
fn run_spec(
    o: &RunOptions,
    exp: &ExperimentSpec,
    bytes: &[u8],
    methods: &[Method],
    kind: RunKind,
    plant: String,
) -> Result<RunSpec> {
    let dims = tuners::dims_of(exp);
    let (iterations, batch, start, seeds) = if kind == RunKind::Grid {
        let space = tuners::opt_space(exp)?;
        let cfg = match o.grid_points {
            Some(n) => methods[0].tuner.with_grid_points(n),
            None => methods[0].tuner.clone(),
        };
        let g = cfg
            .grid()
            .ok_or_else(|| RunnerError::Config("grid method expected".into()))?;
        let g = hetbo_opt::GridSearch::new(space, &g.points, None)?;
        (1, g.len(), None, 1)
    } else {
        (
            o.iterations.unwrap_or(exp.iterations),
            o.batch.max(1),
            exp.start.clone(),
            o.seeds.unwrap_or(exp.trials),
        )
    };
    let noise_degree = methods
        .iter()
        .filter_map(|m| m.tuner.bo())
        .find_map(|b| match b.noise {
            NoiseConfig::Poly { degree, .. } => Some(degree),
            _ => None,
        })
        .unwrap_or(4);
    let episodes = o.episodes.unwrap_or(exp.episodes);
    let need = exp.risk.objective.min_episodes();
    if episodes < need || (o.reevaluate > 0 && o.reevaluate < need) {
        return Err(RunnerError::Config(format!(
            "the objective {} is a statistic of several episodes: --episodes and --reevaluate must be at least {need}",
            exp.risk.objective.label()
        )));
    }
    Ok(RunSpec {
        experiment: o.experiment.display().to_string(),
        experiment_hash: format!("{:016x}", fnv1a(bytes)),
        name: exp.name.clone(),
        task: exp.task.name.clone(),
        task_score: exp.task.has_score,
        model: model_label(&exp.model),
        methods: methods.iter().map(|m| m.name.clone()).collect(),
        seeds,
        first_seed: if kind == RunKind::Grid {
            0
        } else {
            o.first_seed
        },
        iterations,
        episodes: o.episodes.unwrap_or(exp.episodes),
        steps: exp.steps,
        batch,
        seed: o.seed.unwrap_or(exp.seed),
        dims,
        start,
        plant,
        kind,
        noise_degree,
        grid_points: o.grid_points,
        reevaluate: if kind == RunKind::Grid {
            0
        } else {
            o.reevaluate
        },
        checkpoints: if kind == RunKind::Grid || o.reevaluate == 0 {
            Vec::new()
        } else {
            crate::journal::checkpoints_for(iterations)
        },
        risk: exp.risk,
        risk_handling: BTreeMap::new(),
        tuners: crate::tuner_record::record(methods),
    })
}

struct Prepared {
    exp: hetbo_script::Experiment,
    tuner_spec: ExperimentSpec,
    plants: Plants,
}

fn prepare(o: &RunOptions, methods: &[String]) -> Result<(Prepared, Vec<u8>, Vec<Method>)> {
    let bytes = std::fs::read(&o.experiment).map_err(crate::error::io_err(
        "cannot read experiment",
        &o.experiment,
    ))?;
    let exp = load(&o.experiment)?;
    check_memory(&exp.spec)?;
    let resolved = resolve_methods(&exp.spec, methods)?;
    let mut tuner_spec = exp.spec.clone();
    tuner_spec.methods = resolved.clone();
    let plants = Plants::open(&exp.spec, link_config(o)?, o.workers)?;
    Ok((
        Prepared {
            exp,
            tuner_spec,
            plants,
        },
        bytes,
        resolved,
    ))
}

/// The largest controller the search space can ask for (T and M at their
/// upper bounds) must fit [`hetbo_mppi::MEMORY_CAP`]; refused before the
/// first episode rather than by an allocation abort mid-run.
fn check_memory(spec: &hetbo_script::spec::ExperimentSpec) -> Result<()> {
    use hetbo_script::spec::MppiParam;
    let (mut t, mut m) = (spec.mppi.horizon, spec.mppi.rollouts);
    for d in &spec.search_space.dims {
        match d.param {
            MppiParam::Horizon => t = t.max(d.hi.round() as usize),
            MppiParam::Rollouts => m = m.max(d.hi.round() as usize),
            _ => {}
        }
    }
    let (nu, no) = (spec.task.action_dim, spec.task.obs_dim);
    hetbo_mppi::check_memory(
        t,
        m,
        nu,
        no,
        hetbo_script::Limits::default().memory_bytes as u64,
    )?;
    Ok(())
}

fn finish(
    dir: &Path,
    spec: &RunSpec,
    out: engine::EngineOutput,
    t0: std::time::Instant,
) -> Result<RunReport> {
    let summary = results::write_all(dir, spec, &out.episodes)?;
    let (plots, notes) = hetbo_report::report::render(dir, spec, &out.episodes, spec.noise_degree)?;
    Ok(RunReport {
        dir: dir.to_path_buf(),
        summary,
        plots,
        notes,
        ran: out.ran,
        lost: out.lost,
        replayed: out.replayed,
        dims: spec.dims.iter().map(|d| d.name.clone()).collect(),
        wall_s: t0.elapsed().as_secs_f64(),
    })
}

fn drive(
    o: &RunOptions,
    spec: &RunSpec,
    prep: &Prepared,
    known: Vec<EpisodeRecord>,
    dir: &Path,
    how: Start,
    tuner_notes: Vec<String>,
) -> Result<engine::EngineOutput> {
    let path = o.experiment.clone();
    let loader: &HostLoader =
        &move || load(&path).map(|e| Box::new(ScriptHost(e)) as Box<dyn TaskHost>);
    let factory = MppiWorkers {
        plants: &prep.plants,
        loader,
        sim_seed: spec.seed,
    };
    let tuners = SpecTuners {
        spec: &prep.tuner_spec,
        grid_points: spec.grid_points,
        experiment: Some(&prep.exp),
    };
    let jpath = dir.join("journal.jsonl");
    let resuming = how == Start::Resume;
    let mut open = || -> Result<Journal> {
        if resuming {
            let d = journal::read(&jpath)?;
            Journal::open_append(&jpath, d.valid_len)
        } else {
            std::fs::create_dir_all(dir)
                .map_err(crate::error::io_err("cannot create run directory", dir))?;
            Journal::create(&jpath, spec)
        }
    };
    crate::output::set_resume_hint(dir);
    let mut progress = Progress::new(o.progress.unwrap_or(Mode::Auto));
    let task = prep.exp.task();
    let traced = matches!(task.cost_path(), hetbo_script::CostPath::Traced { .. });
    progress.cost_path(&task.describe_cost_path(), traced);
    for l in risk_lines(spec) {
        progress.line(&l);
    }
    let ex = Execution {
        spec,
        tuners: &tuners,
        workers: &factory,
        n_workers: prep.plants.workers,
        how,
        replay: !o.no_replay,
        cost_path: Some(journal::CostPathNote {
            traced,
            text: task.describe_cost_path(),
        }),
        tuner_notes,
    };
    let r = execute(&ex, known, &mut open, &mut progress);
    // A cost switched to the per-state path was said as it happened
    // (Event::CostSwitched) and is noted again beside the results.
    progress.finish();
    let _ = &prep.exp;
    r
}

/// How each method of the run takes the experiment's objective and safety
/// bound (empty without them), journalled and said before the run.
fn risk_handling(
    spec: &RunSpec,
    prep: &Prepared,
) -> Result<BTreeMap<String, hetbo_opt::RiskHandling>> {
    if spec.risk.is_neutral() {
        return Ok(BTreeMap::new());
    }
    let tuners = SpecTuners {
        spec: &prep.tuner_spec,
        grid_points: spec.grid_points,
        experiment: Some(&prep.exp),
    };
    spec.methods
        .iter()
        .map(|m| Ok((m.clone(), tuners.risk_handling(m)?)))
        .collect()
}

/// One line per method: what it does with the objective and safety bound.
pub fn risk_lines(spec: &RunSpec) -> Vec<String> {
    use hetbo_opt::Handling;
    let mut out = Vec::new();
    if spec.risk.is_neutral() {
        return out;
    }
    let obj = spec.risk.objective.label();
    let mut head = format!("objective: {obj}");
    match &spec.risk.safety {
        Some(s) if s.enforced() => {
            head += &format!(
                "; safety: an episode below {} fails, proposals predicted to fail with probability > {} are refused",
                s.min_return, s.probability
            )
        }
        Some(s) => head += &format!("; an episode below {} counts as a failure", s.min_return),
        None => {}
    }
    out.push(head);
    for (m, h) in &spec.risk_handling {
        let o = match h.objective {
            Handling::Modelled => format!("models {obj} through its noise model σ_ν(x)"),
            Handling::Empirical => format!("is told each point's empirical {obj}"),
            Handling::NotAsked | Handling::NotApplied => "aims at the mean".to_string(),
        };
        let s = match h.safety {
            Handling::Modelled => ", keeps out of predicted failures",
            Handling::NotApplied => {
                ", cannot predict failures (safety not applied; failures counted)"
            }
            _ => "",
        };
        out.push(format!("  {m}: {o}{s}"));
    }
    out
}

/// `hetbo run` ([`RunKind::Run`]) and `hetbo grid` ([`RunKind::Grid`]).
pub fn run(o: &RunOptions, kind: RunKind) -> Result<RunReport> {
    let t0 = std::time::Instant::now();
    let methods = if kind == RunKind::Grid {
        vec!["grid".to_string()]
    } else {
        o.methods.clone()
    };
    let (prep, bytes, resolved) = prepare(o, &methods)?;
    let mut spec = run_spec(
        o,
        &prep.exp.spec,
        &bytes,
        &resolved,
        kind,
        prep.plants.label(),
    )?;
    spec.risk_handling = risk_handling(&spec, &prep)?;
    let dir = match &o.out {
        Some(d) => d.clone(),
        None => {
            let now = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0);
            PathBuf::from("results").join(format!(
                "{}{}-{}",
                spec.name,
                if kind == RunKind::Grid { "-grid" } else { "" },
                civil(now)
            ))
        }
    };
    if dir.join("journal.jsonl").exists() {
        return Err(RunnerError::Config(format!(
            "{} already holds a run; continue it with `hetbo resume {}` or choose another --out",
            dir.display(),
            dir.display()
        )));
    }
    let out = drive(o, &spec, &prep, Vec::new(), &dir, Start::Run, Vec::new())
        .map_err(|e| stopped(&dir, e))?;
    finish(&dir, &spec, out, t0).map(|r| cost_note(r, &prep))
}

/// A run that stopped with its journal written says how to continue it.
fn stopped(dir: &Path, e: RunnerError) -> RunnerError {
    match e {
        RunnerError::OutputClosed { .. } | RunnerError::Stopped { .. } => e,
        _ if dir.join("journal.jsonl").is_file() => RunnerError::Stopped {
            dir: dir.display().to_string(),
            source: Box::new(e),
        },
        _ => e,
    }
}

/// A cost left to the per-state path is said again beside the results.
fn cost_note(mut r: RunReport, prep: &Prepared) -> RunReport {
    let task = prep.exp.task();
    if let hetbo_script::CostPath::PerState { .. } = task.cost_path() {
        r.notes.push(task.describe_cost_path());
    }
    r.notes.extend(hetbo_script::cost_switches());
    r
}

/// `hetbo resume <run-dir>`: continues a killed run from its journal.
pub fn resume(dir: &Path, o: &RunOptions) -> Result<RunReport> {
    let t0 = std::time::Instant::now();
    let jpath = dir.join("journal.jsonl");
    let data = journal::read(&jpath)?;
    if data.torn {
        crate::progress::say(
            crate::progress::Stream::Stderr,
            &format!(
                "warning: journal `{}` ends in a torn line ({} bytes after the last newline: a write the interrupted run did not finish); resuming drops it, and anything it recorded is done again",
                jpath.display(),
                data.torn_bytes
            ),
        );
    }
    let spec = data.spec.clone();
    let mut o = o.clone();
    o.experiment = PathBuf::from(&spec.experiment);
    o.grid_points = spec.grid_points;
    let bytes = std::fs::read(&o.experiment).map_err(crate::error::io_err(
        "cannot read the run's experiment",
        &o.experiment,
    ))?;
    let hash = format!("{:016x}", fnv1a(&bytes));
    if hash != spec.experiment_hash {
        // Another experiment under the run's path is named as such.
        if let Ok(exp) = load(&o.experiment) {
            let (run, now) = (Identity::of_run(&spec), Identity::of_experiment(&exp.spec));
            let d = run.differences(&now);
            if !d.is_empty() {
                return Err(RunnerError::Replay(format!(
                    "run {} is {}, but {} is now {}: different experiments ({} differ); resuming would mix them",
                    dir.display(),
                    run.describe(),
                    spec.experiment,
                    now.describe(),
                    d.join(", ")
                )));
            }
        }
        return Err(RunnerError::Replay(format!(
            "{} changed since the run started (hash {hash}, journal {}); resuming would mix two experiments",
            spec.experiment, spec.experiment_hash
        )));
    }
    let (mut prep, _, _) = prepare(&o, &spec.methods)?;
    check_run_is_of(
        dir,
        &Identity::of_run(&spec),
        &o.experiment,
        &Identity::of_experiment(&prep.exp.spec),
    )?;
    let tuner_notes = crate::tuner_record::reconcile(
        dir,
        &spec,
        &mut prep.tuner_spec.methods,
        o.accept_tuner_change,
    )?;
    for n in &tuner_notes {
        crate::progress::say(crate::progress::Stream::Stderr, n);
    }
    let out = drive(
        &o,
        &spec,
        &prep,
        data.episodes,
        dir,
        Start::Resume,
        tuner_notes.clone(),
    )
    .map_err(|e| stopped(dir, e))?;
    finish(dir, &spec, out, t0).map(|mut r| {
        r.notes.extend(tuner_notes);
        cost_note(r, &prep)
    })
}

/// `hetbo plot <run-dir>`: redraws the results and figures from the journal.
pub fn plot(dir: &Path) -> Result<RunReport> {
    let t0 = std::time::Instant::now();
    let data = journal::read(&dir.join("journal.jsonl"))?;
    let mut eps = data.episodes;
    eps.sort_by_key(engine::EpisodeKey::of);
    let out = engine::EngineOutput {
        episodes: eps,
        ran: 0,
        lost: data.lost.len(),
        replayed: 0,
    };
    finish(dir, &data.spec, out, t0)
}

/// Why two runs' methods cannot share one comparison figure: the first
/// protocol field in which their journals differ, if any. Methods added
/// later (a `…-extra.lua` run) compare with a run's methods only on its
/// episodes: the same search space, start, seeds, iterations, episodes
/// per point, steps, batch, experiment seed and re-evaluations.
pub fn protocol_difference(a: &RunSpec, b: &RunSpec) -> Option<String> {
    let fields: [(&str, String, String); 12] = [
        ("kind", format!("{:?}", a.kind), format!("{:?}", b.kind)),
        ("dims", format!("{:?}", a.dims), format!("{:?}", b.dims)),
        ("start", format!("{:?}", a.start), format!("{:?}", b.start)),
        ("seeds", a.seeds.to_string(), b.seeds.to_string()),
        (
            "first seed",
            a.first_seed.to_string(),
            b.first_seed.to_string(),
        ),
        (
            "iterations",
            a.iterations.to_string(),
            b.iterations.to_string(),
        ),
        ("episodes", a.episodes.to_string(), b.episodes.to_string()),
        ("steps", a.steps.to_string(), b.steps.to_string()),
        ("batch", a.batch.to_string(), b.batch.to_string()),
        ("seed", a.seed.to_string(), b.seed.to_string()),
        (
            "reevaluate",
            a.reevaluate.to_string(),
            b.reevaluate.to_string(),
        ),
        (
            "checkpoints",
            format!("{:?}", a.checkpoints),
            format!("{:?}", b.checkpoints),
        ),
    ];
    fields
        .into_iter()
        .find(|(_, x, y)| x != y)
        .map(|(f, x, y)| format!("{f}: {x} against {y}"))
}

/// `hetbo plot <run-dir> --with <run-dir> …`: one comparison figure
/// (`best_so_far` panels) of the methods of several runs made on the same
/// episodes, written as `<out>/comparison.{svg,png}`. Refused, naming the
/// field, when the runs' protocols differ, a method is in two of them, or
/// the start point's returns differ (the proof that they saw the same
/// episodes).
pub fn plot_comparison(dirs: &[PathBuf], out: &Path) -> Result<Vec<PathBuf>> {
    let mut first: Option<(RunSpec, PathBuf, f64)> = None;
    let mut methods = Vec::new();
    for dir in dirs {
        let data = journal::read(&dir.join("journal.jsonl"))?;
        if data.spec.kind != RunKind::Run {
            return Err(RunnerError::Config(format!(
                "{}: a comparison figure is of tuning runs; this is a {:?} run",
                dir.display(),
                data.spec.kind
            )));
        }
        let mut eps = data.episodes;
        eps.sort_by_key(engine::EpisodeKey::of);
        let sum = hetbo_report::results::summary(&data.spec, &eps);
        let start_y = sum
            .methods
            .first()
            .and_then(|m| m.curve_mean.first())
            .copied()
            .unwrap_or(f64::NAN);
        match &first {
            None => first = Some((data.spec.clone(), dir.clone(), start_y)),
            Some((spec, d0, y0)) => {
                let (a, b) = (Identity::of_run(spec), Identity::of_run(&data.spec));
                let d = a.differences(&b);
                if !d.is_empty() {
                    return Err(RunnerError::Config(format!(
                        "{} and {} are runs of different experiments ({} differ): {} is {}, {} is {}; a comparison is of methods on the same experiment",
                        d0.display(),
                        dir.display(),
                        d.join(", "),
                        d0.display(),
                        a.describe(),
                        dir.display(),
                        b.describe()
                    )));
                }
                if let Some(why) = protocol_difference(spec, &data.spec) {
                    return Err(RunnerError::Config(format!(
                        "{} and {} are not on the same episodes ({why}); their methods cannot share a comparison",
                        d0.display(),
                        dir.display()
                    )));
                }
                if spec.start.is_some() && start_y.to_bits() != y0.to_bits() {
                    return Err(RunnerError::Config(format!(
                        "{} and {}: the start point's mean return differs ({y0} against {start_y}): the runs did not see the same episodes",
                        d0.display(),
                        dir.display()
                    )));
                }
            }
        }
        for m in sum.methods {
            if methods
                .iter()
                .any(|o: &hetbo_report::results::MethodSummary| o.method == m.method)
            {
                return Err(RunnerError::Config(format!(
                    "method `{}` is in two of the runs ({}); a comparison holds each method once",
                    m.method,
                    dir.display()
                )));
            }
            methods.push(m);
        }
    }
    let Some((spec, _, _)) = first else {
        return Err(RunnerError::Config("no run to plot".into()));
    };
    std::fs::create_dir_all(out).map_err(crate::error::io_err("cannot create", out))?;
    let panels =
        hetbo_report::report::comparison_panels(&spec.name, spec.seeds, spec.reevaluate, &methods);
    Ok(hetbo_report::plots::panels(
        &out.join("comparison"),
        &panels,
    )?)
}

/// The comparison figure ([`plot_comparison`]'s) of a run summary file: a
/// `summary.json`, or one that `scripts/results_doc.py --merged` made of a
/// task's committed summaries (a run, its later methods, its further
/// seeds), whose journals may be long gone. Writes `out/comparison.{svg,png}`.
pub fn plot_summary(file: &Path, out: &Path) -> Result<Vec<PathBuf>> {
    let bad = |what: String| RunnerError::Config(format!("{}: {what}", file.display()));
    let text = std::fs::read_to_string(file).map_err(crate::error::io_err("cannot read", file))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|source| RunnerError::Json {
        what: format!("{}: not JSON", file.display()),
        source,
    })?;
    if v.get("kind").and_then(|k| k.as_str()) != Some("run") {
        return Err(bad(format!(
            "a comparison figure is of a tuning run's summary; `kind` is {}",
            v.get("kind").unwrap_or(&serde_json::Value::Null)
        )));
    }
    let methods: Vec<hetbo_report::results::MethodSummary> =
        serde_json::from_value(v.get("methods").cloned().unwrap_or(serde_json::Value::Null))
            .map_err(|source| RunnerError::Json {
                what: format!("{}: `methods`", file.display()),
                source,
            })?;
    if methods.is_empty() {
        return Err(bad("no method to plot".into()));
    }
    let name = v
        .get("experiment")
        .and_then(|x| x.as_str())
        .unwrap_or("run");
    let reevaluate = v.get("reevaluate").and_then(|x| x.as_u64()).unwrap_or(0) as usize;
    let seeds = methods.iter().map(|m| m.seeds.len()).max().unwrap_or(0);
    std::fs::create_dir_all(out).map_err(crate::error::io_err("cannot create", out))?;
    let panels = hetbo_report::report::comparison_panels(name, seeds, reevaluate, &methods);
    Ok(hetbo_report::plots::panels(
        &out.join("comparison"),
        &panels,
    )?)
}
