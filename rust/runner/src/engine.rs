//! Algorithm 2 of the paper over a pool of workers.
//!
//! For every (method, seed) the loop is: ask the tuner for x (or q points
//! with `--batch q`), run n_r episodes of n_e steps with MPPI(x) on the
//! plant, y = mean of the returns g_j, tell (x, y). Every method first
//! evaluates the experiment's start point, as the paper does.
//!
//! Episodes of all (method, seed) pairs share one queue, so N workers stay
//! busy even when n_r < N; each episode's seed depends only on its place in
//! the run ([`crate::seeds::episode_seed`]) and tells happen in a fixed
//! order, so results do not depend on worker scheduling. A resumed run
//! replays the journal: the same asks come out of the rebuilt tuners, and
//! episodes already in the journal are reused instead of rerun.

pub use crate::error::{EpisodeError, EpisodeFailure};
use crate::error::{Result, RunnerError, TunerError};
use crate::journal::{unix_time, CostPathNote, Entry, EpisodeRecord, Journal, RunSpec, Start};
use crate::seeds::{episode_seed, reeval_seed, tuner_seed};
use hetbo_opt::Source;
pub use hetbo_report::journal::{points_at, total_episodes};
use std::collections::{HashMap, VecDeque};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::mpsc;
use std::sync::{Arc, Condvar, Mutex};
use std::time::Instant;

/// A proposed point and where it came from (`start`, `design`, `model`,
/// `fallback`: hetbo-opt's [`hetbo_opt::Source`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Proposal {
    /// The point, in the search space's own units.
    pub x: Vec<f64>,
    /// Where it came from (start, design, model, fallback).
    pub source: Source,
}

/// A tuner's recommendation as the runner re-evaluates it.
#[derive(Debug, Clone, PartialEq)]
pub struct Recommended {
    /// The point.
    pub x: Vec<f64>,
    /// How it was chosen: `posterior-mean` or `best-observed`.
    pub how: String,
}

/// An ask/tell optimiser as the runner sees it (implemented over
/// `hetbo-opt`'s tuners, and by simple test tuners).
pub trait Proposer {
    /// Proposes `q` points.
    fn ask(&mut self, q: usize) -> std::result::Result<Vec<Proposal>, TunerError>;
    /// Reports the episode returns of each point (n_r each; y is their mean).
    fn tell(
        &mut self,
        xs: &[Vec<f64>],
        returns: &[Vec<f64>],
    ) -> std::result::Result<(), TunerError>;
    /// What the tuner had to say about its asks since the last call: each
    /// fit that failed (it made a `fallback` ask), each ask the safety rule
    /// kept near a point seen safe (a `safe` ask).
    fn notices(&mut self) -> Vec<Notice> {
        Vec::new()
    }
    /// The point the tuner would deploy now, `None` before the first tell.
    fn recommend(&self) -> Option<Recommended> {
        None
    }
}

/// What a tuner reports about an ask besides the point.
#[derive(Debug, Clone, PartialEq)]
pub enum Notice {
    /// The model could not be fitted (the error); the ask was a design
    /// point, source `fallback`.
    FitFailed(String),
    /// With safety, the model predicted no candidate safe; the ask stayed
    /// near a point seen safe, source `safe`.
    NoSafePoint {
        /// The asked point's predicted probability of a failed episode
        /// (NaN where no model could be fitted).
        probability: f64,
    },
}

/// Builds the tuner of one (method, seed). Called on the coordinating
/// thread, so it may hold a Lua state.
pub trait TunerFactory {
    /// A fresh, seeded tuner.
    fn make(&self, method: &str, seed: u64) -> std::result::Result<Box<dyn Proposer>, TunerError>;
}

/// Result of one episode.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeOutcome {
    /// Cumulative reward.
    pub ret: f64,
    /// Steps taken.
    pub steps: usize,
}

/// One worker: a controller bound to one plant instance. Lives on its own
/// thread and need not be `Send` (it may own a Lua state).
pub trait EpisodeWorker {
    /// Which plant instance this worker drives (`pendulum/a1b2c3d4`).
    fn plant(&self) -> String;
    /// Whether an episode is a function of (x, seed) alone, bit for bit,
    /// whichever worker runs it: its plant and rollout model say so. Only
    /// then may the engine replay an identical episode instead of running
    /// it again. A robot is not.
    fn deterministic(&self) -> bool {
        false
    }
    /// Runs one episode of MPPI(x) from the plant's reset(seed).
    fn episode(
        &mut self,
        x: &[f64],
        seed: u64,
    ) -> std::result::Result<EpisodeOutcome, EpisodeError>;
}

/// Builds worker `index` on the worker's own thread.
pub trait WorkerFactory: Sync {
    /// A ready worker, or why it cannot start.
    fn make(&self, index: usize) -> std::result::Result<Box<dyn EpisodeWorker>, RunnerError>;
}

/// What happened, for progress displays.
#[derive(Debug)]
pub enum Event<'a> {
    /// Workers are up; `done` of `total` episodes are already in the journal.
    Started {
        /// Episodes of the whole run.
        total: usize,
        /// Episodes reused from the journal.
        done: usize,
        /// Plant instance of each worker.
        plants: &'a [String],
        /// Identical episodes are replayed (every plant is deterministic
        /// and replays were not turned off).
        replaying: bool,
    },
    /// An episode finished (or was reused from the journal).
    Episode {
        /// The record.
        rec: &'a EpisodeRecord,
        /// Reused from the journal rather than run now.
        reused: bool,
    },
    /// A (method, seed) finished an iteration.
    Iteration {
        /// Method.
        method: &'a str,
        /// Seed index.
        seed: usize,
        /// Iteration index.
        iter: usize,
        /// Points told.
        xs: &'a [Vec<f64>],
        /// Their y.
        ys: &'a [f64],
        /// Best y so far of this (method, seed).
        best_y: f64,
    },
    /// A tuner's model could not be fitted; its ask was a fallback point.
    FitFailed {
        /// Method.
        method: &'a str,
        /// Seed index.
        seed: usize,
        /// Iteration of the ask.
        iter: usize,
        /// The fit's error.
        reason: &'a str,
    },
    /// With safety, no candidate was predicted safe; the ask stayed near a
    /// point seen safe.
    NoSafePoint {
        /// Method.
        method: &'a str,
        /// Seed index.
        seed: usize,
        /// Iteration of the ask.
        iter: usize,
        /// The asked point's predicted failure probability (NaN without a model).
        probability: f64,
    },
    /// A recommendation's re-evaluation finished.
    Reevaluated {
        /// Method.
        method: &'a str,
        /// Seed index.
        seed: usize,
        /// Iterations done when it was recommended.
        checkpoint: usize,
        /// The recommendation.
        x: &'a [f64],
        /// Mean of its fresh episodes.
        mean: f64,
        /// How it was chosen (`posterior-mean`, `best-observed`).
        how: &'a str,
    },
    /// A traced cost disagreed with LuaJIT; the rest of the run costs it
    /// per state (also journalled as `cost_switched`).
    CostSwitched {
        /// What the check found.
        reason: &'a str,
    },
    /// A worker died; its episode goes back in the queue.
    WorkerLost {
        /// Worker index.
        worker: usize,
        /// Its plant.
        plant: &'a str,
        /// Why.
        reason: &'a str,
        /// Workers still alive.
        alive: usize,
    },
}

/// Receives [`Event`]s.
pub trait Observer {
    /// Called on the coordinating thread.
    fn event(&mut self, e: &Event<'_>);
}

/// Observer that ignores everything.
pub struct Quiet;
impl Observer for Quiet {
    fn event(&mut self, _: &Event<'_>) {}
}

/// Identifies one episode of a run.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct EpisodeKey {
    /// Method.
    pub method: String,
    /// Seed index.
    pub seed: usize,
    /// Iteration.
    pub iter: usize,
    /// Batch point.
    pub point: usize,
    /// Repetition.
    pub rep: usize,
    /// Re-evaluation at this checkpoint (None: an episode of the run).
    pub reeval: Option<usize>,
}

impl EpisodeKey {
    /// The key of a record.
    pub fn of(r: &EpisodeRecord) -> Self {
        Self {
            method: r.method.clone(),
            seed: r.seed,
            iter: r.iter,
            point: r.point,
            rep: r.rep,
            reeval: r.reeval,
        }
    }
}

impl std::fmt::Display for EpisodeKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.reeval {
            Some(c) => write!(
                f,
                "{} seed {} re-evaluation after iteration {} episode {}",
                self.method, self.seed, c, self.rep
            ),
            None => write!(
                f,
                "{} seed {} iteration {} point {} episode {}",
                self.method, self.seed, self.iter, self.point, self.rep
            ),
        }
    }
}

#[derive(Debug, Clone)]
struct Job {
    run: usize,
    key: EpisodeKey,
    x: Vec<f64>,
    seed: u64,
    source: String,
}

enum Msg {
    /// A worker is up: its plant and whether its episodes are deterministic.
    Ready(usize, std::result::Result<(String, bool), RunnerError>),
    Done(
        usize,
        Job,
        std::result::Result<EpisodeOutcome, EpisodeError>,
        f64,
    ),
}

/// FIFO shared by the workers; closing it stops them.
struct Queue {
    q: Mutex<(VecDeque<Job>, bool)>,
    cv: Condvar,
}

impl Queue {
    fn push(&self, j: Job) {
        if let Ok(mut g) = self.q.lock() {
            g.0.push_back(j);
            self.cv.notify_one();
        }
    }
    fn close(&self) {
        if let Ok(mut g) = self.q.lock() {
            g.1 = true;
            self.cv.notify_all();
        }
    }
    fn pop(&self) -> Option<Job> {
        let mut g = self.q.lock().ok()?;
        loop {
            if g.1 {
                return None;
            }
            if let Some(j) = g.0.pop_front() {
                return Some(j);
            }
            g = self.cv.wait(g).ok()?;
        }
    }
}

struct Batch {
    iter: usize,
    xs: Vec<Vec<f64>>,
    slots: Vec<Vec<Option<EpisodeRecord>>>,
    missing: usize,
}

/// Re-evaluation episodes of one recommendation still out.
struct Reeval {
    x: Vec<f64>,
    how: String,
    returns: Vec<f64>,
    missing: usize,
}

struct RunState {
    method: String,
    seed: usize,
    tuner: Box<dyn Proposer>,
    next_iter: usize,
    batch: Option<Batch>,
    best: f64,
}

/// Everything the engine produced: all episode records in canonical order
/// (method, seed, iteration, point, repetition).
#[derive(Debug, Clone)]
pub struct EngineOutput {
    /// All episodes, reused and new.
    pub episodes: Vec<EpisodeRecord>,
    /// Episodes run in this session (not reused).
    pub ran: usize,
    /// Worker losses in this session.
    pub lost: usize,
    /// Episodes of this session replayed from an identical one (same x,
    /// same seed, deterministic plants) instead of run.
    pub replayed: usize,
}

/// What a run executes: the run, its tuners and its workers, how it
/// starts, and whether identical episodes are replayed.
pub struct Execution<'a> {
    /// The run.
    pub spec: &'a RunSpec,
    /// Builds each (method, seed)'s tuner.
    pub tuners: &'a dyn TunerFactory,
    /// Builds each worker on its thread.
    pub workers: &'a dyn WorkerFactory,
    /// Number of workers.
    pub n_workers: usize,
    /// A new run or a resumed one (journalled with each session).
    pub how: Start,
    /// Replay identical episodes on deterministic plants instead of
    /// running them again.
    pub replay: bool,
    /// How the task cost is evaluated, journalled with the session (None:
    /// a run without a scripted task cost, such as the engine's tests).
    pub cost_path: Option<CostPathNote>,
    /// What a resume found about the tuners' configurations
    /// ([`crate::tuner_record::reconcile`]), journalled with the session.
    pub tuner_notes: Vec<String>,
}

/// Runs (or resumes) a whole tuning run.
///
/// Workers are started first; only when all are ready is `open_journal`
/// called, so a script error or an unreachable plant stops the run before
/// anything is written. `known` are episodes from the journal of an
/// interrupted run.
pub fn execute(
    ex: &Execution<'_>,
    known: Vec<EpisodeRecord>,
    open_journal: &mut dyn FnMut() -> Result<Journal>,
    obs: &mut dyn Observer,
) -> Result<EngineOutput> {
    let spec = ex.spec;
    if ex.n_workers == 0 {
        return Err(RunnerError::Config("--workers must be at least 1".into()));
    }
    if spec.batch == 0
        || spec.episodes == 0
        || spec.iterations == 0
        || spec.seeds == 0
        || spec.methods.is_empty()
    {
        return Err(RunnerError::Config(format!(
            "nothing to run: methods {:?}, seeds {}, iterations {}, episodes {}, batch {} must all be non-empty / ≥ 1",
            spec.methods, spec.seeds, spec.iterations, spec.episodes, spec.batch
        )));
    }
    // Tuners first: a bad tuner configuration is reported before any worker starts.
    let mut runs = Vec::new();
    for m in &spec.methods {
        for s in spec.first_seed..spec.first_seed + spec.seeds {
            let tuner = ex
                .tuners
                .make(m, tuner_seed(spec.seed, s))
                .map_err(|source| RunnerError::Tuner {
                    method: m.clone(),
                    seed: s,
                    source: Box::new(source),
                })?;
            runs.push(RunState {
                method: m.clone(),
                seed: s,
                tuner,
                next_iter: 0,
                batch: None,
                best: f64::NEG_INFINITY,
            });
        }
    }
    let known: HashMap<EpisodeKey, EpisodeRecord> =
        known.into_iter().map(|r| (EpisodeKey::of(&r), r)).collect();
    let queue = Arc::new(Queue {
        q: Mutex::new((VecDeque::new(), false)),
        cv: Condvar::new(),
    });
    let (tx, rx) = mpsc::channel::<Msg>();

    std::thread::scope(|scope| {
        for w in 0..ex.n_workers {
            let (tx, queue, workers) = (tx.clone(), queue.clone(), ex.workers);
            scope.spawn(move || worker_main(w, workers, &queue, &tx));
        }
        drop(tx);
        let pool = Pool {
            queue: &queue,
            rx: &rx,
            workers: ex.n_workers,
        };
        let res =
            Coordinator::start(ex, pool, runs, known, open_journal, obs).and_then(Coordinator::run);
        queue.close();
        res
    })
}

fn worker_main(w: usize, factory: &dyn WorkerFactory, queue: &Queue, tx: &mpsc::Sender<Msg>) {
    let made = catch_unwind(AssertUnwindSafe(|| factory.make(w)))
        .unwrap_or_else(|_| Err(RunnerError::WorkerPanicked));
    let mut worker = match made {
        Ok(wk) => {
            if tx
                .send(Msg::Ready(w, Ok((wk.plant(), wk.deterministic()))))
                .is_err()
            {
                return;
            }
            wk
        }
        Err(e) => {
            let _ = tx.send(Msg::Ready(w, Err(e)));
            return;
        }
    };
    while let Some(job) = queue.pop() {
        let t0 = Instant::now();
        let r = catch_unwind(AssertUnwindSafe(|| worker.episode(&job.x, job.seed))).unwrap_or_else(
            |_| {
                Err(
                    EpisodeFailure::Panicked("the controller panicked (a bug in hetbo)".into())
                        .into(),
                )
            },
        );
        // A lost plant is gone; after a fatal error the run stops, so
        // this worker starts nothing more.
        let failed = r.is_err();
        if tx
            .send(Msg::Done(w, job, r, t0.elapsed().as_secs_f64()))
            .is_err()
            || failed
        {
            return;
        }
    }
}

/// The workers' side of the coordinator: the queue it fills and the
/// channel their results come back on.
struct Pool<'a> {
    queue: &'a Queue,
    rx: &'a mpsc::Receiver<Msg>,
    workers: usize,
}

impl Pool<'_> {
    /// Waits until every worker is up: the plant of each and whether all
    /// are deterministic, or the first worker's error.
    fn ready(&self) -> Result<(Vec<String>, bool)> {
        let mut plants = vec![String::new(); self.workers];
        let mut all_deterministic = true;
        let mut first_err = None;
        for _ in 0..self.workers {
            match self.rx.recv() {
                Ok(Msg::Ready(w, Ok((p, det)))) => {
                    plants[w] = p;
                    all_deterministic &= det;
                }
                Ok(Msg::Ready(w, Err(source))) => {
                    first_err.get_or_insert(RunnerError::WorkerStart {
                        worker: w,
                        source: Box::new(source),
                    });
                }
                Ok(Msg::Done(..)) => {}
                Err(_) => break,
            }
        }
        match first_err {
            Some(e) => Err(e),
            None => Ok((plants, all_deterministic)),
        }
    }
}

/// The coordinating thread of a run: asks the tuners, hands episodes to
/// the workers (or replays or reuses them), journals what comes back in
/// the order it comes, and tells the tuners in their fixed order.
struct Coordinator<'a> {
    spec: &'a RunSpec,
    pool: Pool<'a>,
    runs: Vec<RunState>,
    /// Episodes of the journal not yet reused.
    known: HashMap<EpisodeKey, EpisodeRecord>,
    journal: Journal,
    obs: &'a mut dyn Observer,
    /// Plant of each worker.
    plants: Vec<String>,
    replays: Replays,
    /// Re-evaluations still out, by (run, checkpoint).
    reevals: HashMap<(usize, usize), Reeval>,
    /// Every finished episode, reused and new.
    all: Vec<EpisodeRecord>,
    in_flight: usize,
    ran: usize,
    lost: usize,
    alive: usize,
    replayed: usize,
}

impl<'a> Coordinator<'a> {
    /// Waits for the workers, then opens the journal and starts a session.
    fn start(
        ex: &Execution<'a>,
        pool: Pool<'a>,
        runs: Vec<RunState>,
        known: HashMap<EpisodeKey, EpisodeRecord>,
        open_journal: &mut dyn FnMut() -> Result<Journal>,
        obs: &'a mut dyn Observer,
    ) -> Result<Self> {
        let (plants, all_deterministic) = pool.ready()?;
        let mut journal = open_journal()?;
        journal.append(&Entry::Session {
            how: ex.how,
            workers: pool.workers,
            unix_time: unix_time(),
            cost_path: ex.cost_path.clone(),
            tuner_notes: ex.tuner_notes.clone(),
        })?;
        let spec = ex.spec;
        let total = total_episodes(spec);
        let reusable = known.len().min(total);
        let replays = Replays::new(ex.replay && all_deterministic);
        obs.event(&Event::Started {
            total,
            done: reusable,
            plants: &plants,
            replaying: replays.on,
        });
        Ok(Self {
            spec,
            alive: pool.workers,
            pool,
            runs,
            known,
            journal,
            obs,
            plants,
            replays,
            reevals: HashMap::new(),
            all: Vec::new(),
            in_flight: 0,
            ran: 0,
            lost: 0,
            replayed: 0,
        })
    }

    /// Until every episode is in: ask what can be asked, then take the
    /// next episode that finished.
    fn run(mut self) -> Result<EngineOutput> {
        loop {
            for ri in 0..self.runs.len() {
                while self.runs[ri].batch.is_none()
                    && self.runs[ri].next_iter < self.spec.iterations
                {
                    self.ask(ri)?;
                }
            }
            if self.in_flight == 0 {
                break;
            }
            if let Some((job, rec)) = self.next_episode()? {
                self.accept(job, rec)?;
            }
        }
        self.journal.append(&Entry::Done {
            unix_time: unix_time(),
        })?;
        self.all.sort_by_key(EpisodeKey::of);
        Ok(EngineOutput {
            episodes: self.all,
            ran: self.ran,
            lost: self.lost,
            replayed: self.replayed,
        })
    }

    /// Run `ri`'s next iteration: its tuner's points, each point's
    /// episodes reused from the journal or queued.
    fn ask(&mut self, ri: usize) -> Result<()> {
        let spec = self.spec;
        let r = &mut self.runs[ri];
        let iter = r.next_iter;
        let q = points_at(spec, iter);
        let tuner_err = |r: &RunState, source| RunnerError::Tuner {
            method: r.method.clone(),
            seed: r.seed,
            source: Box::new(source),
        };
        // The tuner hands out the start point first (hetbo-opt's contract).
        let props = r.tuner.ask(q).map_err(|e| tuner_err(r, e))?;
        if props.len() != q || props.iter().any(|p| p.x.len() != spec.dims.len()) {
            let e = TunerError::BadAnswer {
                asked: q,
                dim: spec.dims.len(),
                got: format!("{props:?}"),
            };
            return Err(tuner_err(r, e));
        }
        let notices = r.tuner.notices();
        let sources: Vec<String> = props.iter().map(|p| p.source.to_string()).collect();
        let mut b = Batch {
            iter,
            slots: vec![vec![None; spec.episodes]; q],
            xs: props.into_iter().map(|p| p.x).collect(),
            missing: 0,
        };
        for (p, x) in b.xs.iter().enumerate() {
            for rep in 0..spec.episodes {
                let key = EpisodeKey {
                    method: r.method.clone(),
                    seed: r.seed,
                    iter,
                    point: p,
                    rep,
                    reeval: None,
                };
                if let Some(rec) = self.known.remove(&key) {
                    if !same_x(&rec.x, x) {
                        return Err(RunnerError::Replay(format!(
                            "{key}: the journal has x = {:?} but the rebuilt tuner proposes {x:?}; the experiment or hetbo changed since the run started",
                            rec.x
                        )));
                    }
                    self.obs.event(&Event::Episode {
                        rec: &rec,
                        reused: true,
                    });
                    self.replays.known(&rec);
                    b.slots[p][rep] = Some(rec);
                } else {
                    let seed = episode_seed(spec.seed, r.seed, iter, p, rep);
                    let job = Job {
                        run: ri,
                        key,
                        x: x.clone(),
                        seed,
                        source: sources[p].clone(),
                    };
                    self.replays.dispatch(self.pool.queue, job);
                    self.in_flight += 1;
                    b.missing += 1;
                }
            }
        }
        for notice in &notices {
            // Journalled once: a resumed run replays the same notice for a
            // batch whose episodes are all known.
            if b.missing > 0 {
                self.journal.append(&match notice {
                    Notice::FitFailed(reason) => Entry::FitFailed {
                        method: r.method.clone(),
                        seed: r.seed,
                        iter,
                        reason: reason.clone(),
                    },
                    Notice::NoSafePoint { probability } => Entry::NoSafePoint {
                        method: r.method.clone(),
                        seed: r.seed,
                        iter,
                        probability: probability.is_finite().then_some(*probability),
                    },
                })?;
            }
            self.obs.event(&match notice {
                Notice::FitFailed(reason) => Event::FitFailed {
                    method: &r.method,
                    seed: r.seed,
                    iter,
                    reason,
                },
                Notice::NoSafePoint { probability } => Event::NoSafePoint {
                    method: &r.method,
                    seed: r.seed,
                    iter,
                    probability: *probability,
                },
            });
        }
        let complete = b.missing == 0;
        r.batch = Some(b);
        if complete {
            self.iteration_done(ri)?;
        }
        Ok(())
    }

    /// The next finished episode: a replay ready to go, else a worker's
    /// result; `None` when a worker was lost (its episode is queued again).
    fn next_episode(&mut self) -> Result<Option<(Job, EpisodeRecord)>> {
        if let Some((job, out, origin)) = self.replays.ready.pop_front() {
            self.replayed += 1;
            // No plant ran it: `plant` says so, `replay_of` names the one that did.
            let rec = record(
                &job,
                &out,
                0.0,
                "replay".into(),
                origin.worker,
                Some(origin.key),
            );
            return Ok(Some((job, rec)));
        }
        let msg = self
            .pool
            .rx
            .recv()
            .map_err(|_| RunnerError::AllWorkersLost {
                workers: self.pool.workers,
                last: "every worker thread ended".into(),
            })?;
        let Msg::Done(w, job, res, wall) = msg else {
            return Ok(None);
        };
        match res {
            Ok(out) => {
                self.ran += 1;
                let rec = record(&job, &out, wall, self.plants[w].clone(), w, None);
                self.replays.ran(&rec, &out);
                Ok(Some((job, rec)))
            }
            Err(EpisodeError::Lost(cause)) => {
                self.worker_lost(w, job, cause.to_string())?;
                Ok(None)
            }
            Err(source @ EpisodeError::Fatal(_)) => {
                let err = RunnerError::Episode {
                    job: job.key.to_string(),
                    source,
                };
                self.drain()?;
                Err(err)
            }
        }
    }

    /// The run stops: no episode starts any more, and the ones other
    /// workers are running are awaited and journalled, so that a resume
    /// does not run them again (a robot ends its episode as usual).
    fn drain(&mut self) -> Result<()> {
        self.pool.queue.close();
        // Every worker ends after its current episode; then the channel closes.
        while let Ok(msg) = self.pool.rx.recv() {
            if let Msg::Done(w, job, Ok(out), wall) = msg {
                self.ran += 1;
                let rec = record(&job, &out, wall, self.plants[w].clone(), w, None);
                self.journal.append(&Entry::Episode(rec.clone()))?;
                self.obs.event(&Event::Episode {
                    rec: &rec,
                    reused: false,
                });
            }
        }
        Ok(())
    }

    /// Worker `w` died running `job`: journal it, and queue the job again
    /// unless no worker is left.
    fn worker_lost(&mut self, w: usize, job: Job, reason: String) -> Result<()> {
        self.lost += 1;
        self.alive -= 1;
        self.journal.append(&Entry::WorkerLost {
            worker: w,
            plant: self.plants[w].clone(),
            reason: reason.clone(),
            episode: Some(job.key.to_string()),
        })?;
        self.obs.event(&Event::WorkerLost {
            worker: w,
            plant: &self.plants[w],
            reason: &reason,
            alive: self.alive,
        });
        if self.alive == 0 {
            return Err(RunnerError::AllWorkersLost {
                workers: self.pool.workers,
                last: reason,
            });
        }
        // Back in the queue as it is: its twins still wait on it.
        self.pool.queue.push(job);
        Ok(())
    }

    /// A finished episode: journal it, then fill its batch or its
    /// re-evaluation.
    fn accept(&mut self, job: Job, rec: EpisodeRecord) -> Result<()> {
        self.in_flight -= 1;
        self.journal.append(&Entry::Episode(rec.clone()))?;
        for reason in hetbo_script::take_cost_switches() {
            self.obs.event(&Event::CostSwitched { reason: &reason });
            self.journal.append(&Entry::CostSwitched { reason })?;
        }
        self.obs.event(&Event::Episode {
            rec: &rec,
            reused: false,
        });
        if let Some(c) = job.key.reeval {
            self.reeval_done(job.run, c, rec);
            return Ok(());
        }
        let Some(b) = self.runs[job.run].batch.as_mut() else {
            return Ok(());
        };
        b.slots[job.key.point][job.key.rep] = Some(rec);
        b.missing -= 1;
        if b.missing == 0 {
            self.iteration_done(job.run)?;
        }
        Ok(())
    }

    /// Run `ri`'s batch is complete: tell its tuner, then re-evaluate at a
    /// checkpoint.
    fn iteration_done(&mut self, ri: usize) -> Result<()> {
        self.tell(ri)?;
        self.schedule_reeval(ri)
    }

    /// Tells run `ri`'s tuner its batch: each point's returns.
    fn tell(&mut self, ri: usize) -> Result<()> {
        let r = &mut self.runs[ri];
        let Some(b) = r.batch.take() else {
            return Ok(());
        };
        let mut ys = Vec::with_capacity(b.xs.len());
        let mut returns = Vec::with_capacity(b.xs.len());
        for point in &b.slots {
            let rets: Vec<f64> = point.iter().flatten().map(|e| e.ret).collect();
            ys.push(rets.iter().sum::<f64>() / rets.len().max(1) as f64);
            returns.push(rets);
        }
        r.tuner
            .tell(&b.xs, &returns)
            .map_err(|source| RunnerError::Tuner {
                method: r.method.clone(),
                seed: r.seed,
                source: Box::new(source),
            })?;
        for &y in &ys {
            if y > r.best {
                r.best = y;
            }
        }
        self.obs.event(&Event::Iteration {
            method: &r.method,
            seed: r.seed,
            iter: b.iter,
            xs: &b.xs,
            ys: &ys,
            best_y: r.best,
        });
        self.all.extend(b.slots.into_iter().flatten().flatten());
        r.next_iter += 1;
        Ok(())
    }

    /// After an iteration: at a checkpoint, queue the re-evaluation of the
    /// tuner's recommendation on fresh episodes (seeds disjoint from the
    /// run's, the same for every method and every checkpoint), reusing
    /// journalled ones.
    fn schedule_reeval(&mut self, ri: usize) -> Result<()> {
        let spec = self.spec;
        let r = &self.runs[ri];
        let c = r.next_iter;
        if spec.reevaluate == 0 || !spec.checkpoints.contains(&c) {
            return Ok(());
        }
        let rec = r.tuner.recommend().ok_or_else(|| RunnerError::Tuner {
            method: r.method.clone(),
            seed: r.seed,
            source: Box::new(TunerError::NoRecommendation(c)),
        })?;
        let mut pending = Reeval {
            x: rec.x.clone(),
            how: rec.how.clone(),
            returns: vec![f64::NAN; spec.reevaluate],
            missing: 0,
        };
        let mut done = Vec::new();
        for rep in 0..spec.reevaluate {
            let key = EpisodeKey {
                method: r.method.clone(),
                seed: r.seed,
                iter: c,
                point: 0,
                rep,
                reeval: Some(c),
            };
            if let Some(e) = self.known.remove(&key) {
                if !same_x(&e.x, &rec.x) {
                    return Err(RunnerError::Replay(format!(
                        "{key}: the journal re-evaluates x = {:?} but the rebuilt tuner recommends {:?}; the experiment or hetbo changed since the run started",
                        e.x, rec.x
                    )));
                }
                self.obs.event(&Event::Episode {
                    rec: &e,
                    reused: true,
                });
                pending.returns[rep] = e.ret;
                self.replays.known(&e);
                done.push(e);
            } else {
                let job = Job {
                    run: ri,
                    key,
                    x: rec.x.clone(),
                    seed: reeval_seed(spec.seed, r.seed, rep),
                    source: rec.how.clone(),
                };
                self.replays.dispatch(self.pool.queue, job);
                self.in_flight += 1;
                pending.missing += 1;
            }
        }
        self.all.extend(done);
        if pending.missing == 0 {
            self.reevaluated(ri, c, &pending);
        } else {
            self.reevals.insert((ri, c), pending);
        }
        Ok(())
    }

    /// One re-evaluation episode of run `ri` at checkpoint `c` came back.
    fn reeval_done(&mut self, ri: usize, c: usize, rec: EpisodeRecord) {
        if let Some(p) = self.reevals.get_mut(&(ri, c)) {
            p.returns[rec.rep] = rec.ret;
            p.missing -= 1;
            if p.missing == 0 {
                if let Some(p) = self.reevals.remove(&(ri, c)) {
                    self.reevaluated(ri, c, &p);
                }
            }
        }
        self.all.push(rec);
    }

    /// Every re-evaluation episode of run `ri` at checkpoint `c` is in.
    fn reevaluated(&mut self, ri: usize, c: usize, p: &Reeval) {
        let r = &self.runs[ri];
        let mean = p.returns.iter().sum::<f64>() / p.returns.len().max(1) as f64;
        self.obs.event(&Event::Reevaluated {
            method: &r.method,
            seed: r.seed,
            checkpoint: c,
            x: &p.x,
            mean,
            how: &p.how,
        });
    }
}

/// Whether two points are the same bits.
fn same_x(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(a, b)| a.to_bits() == b.to_bits())
}

/// The record of `job`'s episode.
fn record(
    job: &Job,
    out: &EpisodeOutcome,
    wall_s: f64,
    plant: String,
    worker: usize,
    replay_of: Option<String>,
) -> EpisodeRecord {
    EpisodeRecord {
        method: job.key.method.clone(),
        seed: job.key.seed,
        iter: job.key.iter,
        point: job.key.point,
        rep: job.key.rep,
        x: job.x.clone(),
        episode_seed: job.seed,
        ret: out.ret,
        steps: out.steps,
        wall_s,
        plant,
        worker,
        source: job.source.clone(),
        reeval: job.key.reeval,
        replay_of,
    }
}

/// The episode an identical one replays, and the worker that ran it.
#[derive(Debug, Clone)]
struct Origin {
    key: String,
    worker: usize,
}

enum Seen {
    /// Out on a worker; these identical jobs wait for it.
    Running(Vec<Job>),
    /// Ran (now or in the journal).
    Done(EpisodeOutcome, Origin),
}

/// Identical episodes (x equal bit for bit, the same episode seed) on
/// deterministic plants are run once and replayed after. Methods share
/// episode seeds seed by seed, so every method's start point, and every
/// recommendation that did not move between checkpoints or that two
/// methods share, would otherwise be run again for the same return. A
/// replay is journalled as an episode with `replay_of` naming the one it
/// copies, plant `replay` and a wall time of 0; each method is still
/// charged for it.
struct Replays {
    on: bool,
    seen: HashMap<(Vec<u64>, u64), Seen>,
    ready: VecDeque<(Job, EpisodeOutcome, Origin)>,
}

fn twin_key(x: &[f64], seed: u64) -> (Vec<u64>, u64) {
    (x.iter().map(|v| v.to_bits()).collect(), seed)
}

impl Replays {
    fn new(on: bool) -> Self {
        Self {
            on,
            seen: HashMap::new(),
            ready: VecDeque::new(),
        }
    }

    /// Queues `job` for a worker, or holds it as a replay of its twin.
    fn dispatch(&mut self, queue: &Queue, job: Job) {
        if !self.on {
            queue.push(job);
            return;
        }
        match self.seen.entry(twin_key(&job.x, job.seed)) {
            std::collections::hash_map::Entry::Occupied(mut e) => match e.get_mut() {
                Seen::Running(waiting) => waiting.push(job),
                Seen::Done(out, origin) => {
                    let (out, origin) = (out.clone(), origin.clone());
                    self.ready.push_back((job, out, origin));
                }
            },
            std::collections::hash_map::Entry::Vacant(v) => {
                v.insert(Seen::Running(Vec::new()));
                queue.push(job);
            }
        }
    }

    /// An episode ran: its waiting twins become ready.
    fn ran(&mut self, rec: &EpisodeRecord, out: &EpisodeOutcome) {
        if !self.on || rec.replay_of.is_some() {
            return;
        }
        let origin = Origin {
            key: EpisodeKey::of(rec).to_string(),
            worker: rec.worker,
        };
        let done = Seen::Done(out.clone(), origin.clone());
        if let Some(Seen::Running(waiting)) =
            self.seen.insert(twin_key(&rec.x, rec.episode_seed), done)
        {
            for j in waiting {
                self.ready.push_back((j, out.clone(), origin.clone()));
            }
        }
    }

    /// An episode came from the journal: later twins replay it.
    fn known(&mut self, rec: &EpisodeRecord) {
        let out = EpisodeOutcome {
            ret: rec.ret,
            steps: rec.steps,
        };
        self.ran(rec, &out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::journal::{self, DimSpec};
    use std::sync::atomic::{AtomicUsize, Ordering};

    /// Deterministic toy tuner: x = frac(seed·φ + Σy) — depends on what it was told.
    struct Toy {
        state: f64,
        start: Option<Vec<f64>>,
        best: Option<Vec<f64>>,
    }
    impl Proposer for Toy {
        fn ask(&mut self, q: usize) -> std::result::Result<Vec<Proposal>, TunerError> {
            if let Some(s) = self.start.take() {
                return Ok(vec![Proposal {
                    x: s,
                    source: Source::Start,
                }]);
            }
            Ok((0..q)
                .map(|i| Proposal {
                    x: vec![(self.state + 0.618 * (i as f64 + 1.0)).fract()],
                    source: Source::Model,
                })
                .collect())
        }
        fn tell(
            &mut self,
            xs: &[Vec<f64>],
            rets: &[Vec<f64>],
        ) -> std::result::Result<(), TunerError> {
            let ys: f64 = rets
                .iter()
                .map(|r| r.iter().sum::<f64>() / r.len() as f64)
                .sum();
            self.state = (self.state + ys.abs() * 1e-3 + 0.37).fract();
            self.best = xs.last().cloned();
            Ok(())
        }
        fn recommend(&self) -> Option<Recommended> {
            self.best.clone().map(|x| Recommended {
                x,
                how: "best-observed".into(),
            })
        }
    }
    struct ToyTuners;
    impl TunerFactory for ToyTuners {
        fn make(&self, _m: &str, seed: u64) -> std::result::Result<Box<dyn Proposer>, TunerError> {
            Ok(Box::new(Toy {
                state: (seed % 1000) as f64 / 1000.0,
                start: Some(vec![0.9]),
                best: None,
            }))
        }
    }

    /// Return = a function of (x, seed) only; worker `die` loses its second episode.
    struct ToyWorker {
        die: bool,
        count: usize,
        det: bool,
    }
    impl EpisodeWorker for ToyWorker {
        fn plant(&self) -> String {
            "toy/0".into()
        }
        fn deterministic(&self) -> bool {
            self.det
        }
        fn episode(
            &mut self,
            x: &[f64],
            seed: u64,
        ) -> std::result::Result<EpisodeOutcome, EpisodeError> {
            self.count += 1;
            if self.die && self.count == 2 {
                return Err(EpisodeError::lost(std::io::Error::other(
                    "simulator vanished",
                )));
            }
            std::thread::sleep(std::time::Duration::from_millis(seed % 3));
            Ok(EpisodeOutcome {
                ret: -(x[0] - 0.3).powi(2) * 100.0 + (seed % 17) as f64,
                steps: 5,
            })
        }
    }
    struct ToyWorkers {
        die: Option<usize>,
        made: AtomicUsize,
        /// Worker indices whose plant declares itself deterministic.
        det: Vec<usize>,
    }
    impl WorkerFactory for ToyWorkers {
        fn make(&self, i: usize) -> std::result::Result<Box<dyn EpisodeWorker>, RunnerError> {
            self.made.fetch_add(1, Ordering::SeqCst);
            Ok(Box::new(ToyWorker {
                die: self.die == Some(i),
                count: 0,
                det: self.det.contains(&i),
            }))
        }
    }

    fn spec() -> RunSpec {
        RunSpec {
            experiment: "toy.lua".into(),
            experiment_hash: "0".into(),
            name: "toy".into(),
            task: String::new(),
            task_score: false,
            model: String::new(),
            methods: vec!["a".into(), "b".into()],
            seeds: 2,
            first_seed: 0,
            iterations: 4,
            episodes: 3,
            steps: 5,
            batch: 2,
            seed: 9,
            dims: vec![DimSpec::linear("lambda", 0.0, 1.0)],
            start: Some(vec![0.9]),
            plant: "toy".into(),
            kind: crate::journal::RunKind::Run,
            noise_degree: 4,
            grid_points: None,
            reevaluate: 2,
            checkpoints: vec![2, 4],
            risk: Default::default(),
            risk_handling: Default::default(),
            tuners: Default::default(),
        }
    }

    fn strip(v: &[EpisodeRecord]) -> Vec<(EpisodeKey, Vec<u64>, u64, u64)> {
        v.iter()
            .map(|r| {
                (
                    EpisodeKey::of(r),
                    r.x.iter().map(|x| x.to_bits()).collect(),
                    r.episode_seed,
                    r.ret.to_bits(),
                )
            })
            .collect()
    }

    fn run(
        dir: &Path,
        workers: usize,
        die: Option<usize>,
        known: Vec<EpisodeRecord>,
    ) -> Result<EngineOutput> {
        run_with(dir, workers, die, Vec::new(), true, known)
    }

    fn run_with(
        dir: &Path,
        workers: usize,
        die: Option<usize>,
        det: Vec<usize>,
        replay: bool,
        known: Vec<EpisodeRecord>,
    ) -> Result<EngineOutput> {
        let s = spec();
        let p = dir.join("journal.jsonl");
        let mut open = || {
            if p.exists() {
                Journal::open_append(&p, journal::read(&p)?.valid_len)
            } else {
                Journal::create(&p, &s)
            }
        };
        let toy = ToyWorkers {
            die,
            made: AtomicUsize::new(0),
            det,
        };
        let ex = Execution {
            spec: &s,
            tuners: &ToyTuners,
            workers: &toy,
            n_workers: workers,
            how: Start::Run,
            replay,
            cost_path: None,
            tuner_notes: Vec::new(),
        };
        execute(&ex, known, &mut open, &mut Quiet)
    }
    use std::path::Path;

    #[test]
    fn results_do_not_depend_on_worker_count() {
        let (d1, d3) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let one = run(d1.path(), 1, None, vec![]).unwrap();
        let three = run(d3.path(), 3, None, vec![]).unwrap();
        assert_eq!(one.episodes.len(), total_episodes(&spec()));
        assert_eq!(total_episodes(&spec()), 2 * 2 * ((1 + 3 * 2) * 3 + 2 * 2));
        assert_eq!(strip(&one.episodes), strip(&three.episodes));
        // Start point first, for every method and seed.
        assert!(one
            .episodes
            .iter()
            .filter(|e| e.iter == 0)
            .all(|e| e.x == vec![0.9] && e.source == "start"));
        // Methods of one seed see the same episode seeds (common random numbers).
        for e in one.episodes.iter().filter(|e| e.method == "a") {
            let twin = one
                .episodes
                .iter()
                .find(|o| {
                    o.method == "b"
                        && (o.seed, o.iter, o.point, o.rep, o.reeval)
                            == (e.seed, e.iter, e.point, e.rep, e.reeval)
                })
                .expect("same episode in method b");
            assert_eq!(twin.episode_seed, e.episode_seed);
        }
        // Re-evaluations at checkpoints 2 and 4, on seeds disjoint from the run's.
        let re: Vec<&EpisodeRecord> = one.episodes.iter().filter(|e| e.reeval.is_some()).collect();
        assert_eq!(re.len(), 2 * 2 * 2 * 2);
        assert!(re.iter().all(|e| e.source == "best-observed"));
        assert!(re.iter().all(|r| one
            .episodes
            .iter()
            .filter(|e| e.reeval.is_none())
            .all(|e| e.episode_seed != r.episode_seed)));
        let j = journal::read(&d3.path().join("journal.jsonl")).unwrap();
        assert!(j.done);
        assert_eq!(j.episodes.len(), one.episodes.len());
    }

    #[test]
    fn resume_from_partial_journal_gives_same_result() {
        let (full, part) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let reference = run(full.path(), 2, None, vec![]).unwrap();
        // Keep an arbitrary subset (every third episode) as the "killed" journal.
        let kept: Vec<EpisodeRecord> = reference.episodes.iter().step_by(3).cloned().collect();
        let resumed = run(part.path(), 2, None, kept.clone()).unwrap();
        assert_eq!(strip(&reference.episodes), strip(&resumed.episodes));
        assert_eq!(resumed.ran, reference.episodes.len() - kept.len());
    }

    /// Toy tuners ignore the method, so method b asks what a asks: every
    /// episode of b is a twin of one of a's (same x, same seed).
    #[test]
    fn twins_on_deterministic_plants_are_replayed_with_the_same_results() {
        let (a, b, c) = (
            tempfile::tempdir().unwrap(),
            tempfile::tempdir().unwrap(),
            tempfile::tempdir().unwrap(),
        );
        let reference = run(a.path(), 2, None, vec![]).unwrap();
        assert_eq!(reference.replayed, 0, "a plant that is not deterministic");
        let out = run_with(b.path(), 2, None, vec![0, 1], true, vec![]).unwrap();
        assert_eq!(strip(&reference.episodes), strip(&out.episodes));
        let n = total_episodes(&spec());
        assert_eq!(out.ran + out.replayed, n);
        assert!(
            out.replayed >= n / 2,
            "b's episodes are all twins: {}",
            out.replayed
        );
        let by_key: HashMap<String, &EpisodeRecord> = out
            .episodes
            .iter()
            .map(|e| (EpisodeKey::of(e).to_string(), e))
            .collect();
        let mut replays = 0;
        for e in &out.episodes {
            let Some(o) = &e.replay_of else { continue };
            replays += 1;
            let origin = by_key[o];
            assert!(origin.replay_of.is_none(), "a replay copies a run episode");
            assert_eq!(
                (origin.x.clone(), origin.episode_seed),
                (e.x.clone(), e.episode_seed)
            );
            assert_eq!(origin.ret.to_bits(), e.ret.to_bits());
            assert_eq!((e.wall_s, e.plant.as_str()), (0.0, "replay"));
        }
        assert_eq!(replays, out.replayed);
        // The journal has them, marked; the summary counts them.
        let j = journal::read(&b.path().join("journal.jsonl")).unwrap();
        assert_eq!(
            j.episodes.iter().filter(|e| e.replay_of.is_some()).count(),
            replays
        );
        assert_eq!(
            hetbo_report::results::summary(&spec(), &out.episodes).replayed,
            replays
        );
        // Resuming from part of that journal gives the same run again.
        let kept: Vec<EpisodeRecord> = j.episodes.iter().step_by(3).cloned().collect();
        let resumed = run_with(c.path(), 2, None, vec![0, 1], true, kept).unwrap();
        assert_eq!(strip(&reference.episodes), strip(&resumed.episodes));
        // One worker that is not deterministic, or --no-replay: every episode runs.
        let d = tempfile::tempdir().unwrap();
        let mixed = run_with(d.path(), 2, None, vec![0], true, vec![]).unwrap();
        assert_eq!((mixed.ran, mixed.replayed), (n, 0));
        let e = tempfile::tempdir().unwrap();
        let off = run_with(e.path(), 2, None, vec![0, 1], false, vec![]).unwrap();
        assert_eq!((off.ran, off.replayed), (n, 0));
        assert_eq!(strip(&reference.episodes), strip(&off.episodes));
    }

    #[test]
    fn a_lost_episode_with_waiting_twins_is_rerun_and_they_follow() {
        let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let reference = run(a.path(), 1, None, vec![]).unwrap();
        let out = run_with(b.path(), 3, Some(1), vec![0, 1, 2], true, vec![]).unwrap();
        assert_eq!(out.lost, 1);
        assert_eq!(strip(&reference.episodes), strip(&out.episodes));
        assert_eq!(out.ran + out.replayed, total_episodes(&spec()));
    }

    #[test]
    fn lost_worker_episode_is_rerun_elsewhere() {
        let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let reference = run(a.path(), 1, None, vec![]).unwrap();
        let out = run(b.path(), 3, Some(1), vec![]).unwrap();
        assert_eq!(out.lost, 1);
        assert_eq!(strip(&reference.episodes), strip(&out.episodes));
        let j = journal::read(&b.path().join("journal.jsonl")).unwrap();
        assert_eq!(j.lost.len(), 1);
        assert!(j.episodes.iter().all(|e| e.worker != 1 || e.steps == 5));
    }

    /// Worker 0 refuses its first episode (a fatal error); worker 1 takes
    /// 300 ms an episode. Counts each worker's episodes.
    struct FatalWorker {
        index: usize,
        started: Arc<[AtomicUsize; 2]>,
    }
    impl EpisodeWorker for FatalWorker {
        fn plant(&self) -> String {
            format!("toy/{}", self.index)
        }
        fn deterministic(&self) -> bool {
            false
        }
        fn episode(
            &mut self,
            x: &[f64],
            _seed: u64,
        ) -> std::result::Result<EpisodeOutcome, EpisodeError> {
            self.started[self.index].fetch_add(1, Ordering::SeqCst);
            if self.index == 0 {
                return Err(EpisodeError::fatal(std::io::Error::other("bad action")));
            }
            std::thread::sleep(std::time::Duration::from_millis(300));
            Ok(EpisodeOutcome {
                ret: x[0],
                steps: 5,
            })
        }
    }
    struct FatalWorkers(Arc<[AtomicUsize; 2]>);
    impl WorkerFactory for FatalWorkers {
        fn make(&self, i: usize) -> std::result::Result<Box<dyn EpisodeWorker>, RunnerError> {
            Ok(Box::new(FatalWorker {
                index: i,
                started: self.0.clone(),
            }))
        }
    }

    #[test]
    fn after_a_fatal_episode_nothing_starts_and_what_ran_is_journalled() {
        let d = tempfile::tempdir().unwrap();
        let s = spec();
        let p = d.path().join("journal.jsonl");
        let mut open = || Journal::create(&p, &s);
        let started = Arc::new([AtomicUsize::new(0), AtomicUsize::new(0)]);
        let workers = FatalWorkers(started.clone());
        let ex = Execution {
            spec: &s,
            tuners: &ToyTuners,
            workers: &workers,
            n_workers: 2,
            how: Start::Run,
            replay: false,
            cost_path: None,
            tuner_notes: Vec::new(),
        };
        let e = execute(&ex, vec![], &mut open, &mut Quiet).unwrap_err();
        assert!(e.to_string().contains("bad action"), "{e}");
        // The failing worker took no second episode.
        assert_eq!(started[0].load(Ordering::SeqCst), 1);
        // Every episode the other worker started finished and is journalled,
        // and it started at most the one it held when the error came.
        let j = journal::read(&p).unwrap();
        let ran = started[1].load(Ordering::SeqCst);
        assert!(ran <= 2, "{ran} episodes after the fatal error");
        assert_eq!(j.episodes.len(), ran, "{:?}", j.episodes);
        assert!(j.episodes.iter().all(|e| e.worker == 1));
    }

    #[test]
    fn replay_mismatch_is_reported() {
        let d = tempfile::tempdir().unwrap();
        let reference = run(d.path(), 1, None, vec![]).unwrap();
        let mut bad: Vec<EpisodeRecord> = reference.episodes[..10].to_vec();
        bad[5].x[0] += 1e-9;
        let e = tempfile::tempdir().unwrap();
        let err = run(e.path(), 1, None, bad).unwrap_err().to_string();
        assert!(err.contains("rebuilt tuner proposes"), "{err}");
    }

    /// Asks one fallback point at iteration 2 and says why, and one point
    /// kept near a safe one at iteration 3.
    struct Flaky {
        n: usize,
        notices: Vec<Notice>,
    }
    impl Proposer for Flaky {
        fn ask(&mut self, _q: usize) -> std::result::Result<Vec<Proposal>, TunerError> {
            self.n += 1;
            let source = if self.n == 3 {
                self.notices.push(Notice::FitFailed(
                    "GP fit on 2 points failed: too few points".into(),
                ));
                Source::Fallback
            } else if self.n == 4 {
                self.notices.push(Notice::NoSafePoint { probability: 0.25 });
                Source::Safe
            } else {
                Source::Model
            };
            Ok(vec![Proposal {
                x: vec![0.1 * self.n as f64],
                source,
            }])
        }
        fn tell(&mut self, _: &[Vec<f64>], _: &[Vec<f64>]) -> std::result::Result<(), TunerError> {
            Ok(())
        }
        fn notices(&mut self) -> Vec<Notice> {
            std::mem::take(&mut self.notices)
        }
        fn recommend(&self) -> Option<Recommended> {
            Some(Recommended {
                x: vec![0.5],
                how: "best-observed".into(),
            })
        }
    }
    struct FlakyTuners;
    impl TunerFactory for FlakyTuners {
        fn make(&self, _m: &str, _seed: u64) -> std::result::Result<Box<dyn Proposer>, TunerError> {
            Ok(Box::new(Flaky {
                n: 0,
                notices: Vec::new(),
            }))
        }
    }

    #[test]
    fn fit_failures_and_safe_asks_are_journalled_once_and_counted() {
        let mut s = spec();
        s.batch = 1;
        s.start = None;
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("journal.jsonl");
        let mut open = || {
            if p.exists() {
                Journal::open_append(&p, journal::read(&p)?.valid_len)
            } else {
                Journal::create(&p, &s)
            }
        };
        let workers = ToyWorkers {
            die: None,
            made: AtomicUsize::new(0),
            det: Vec::new(),
        };
        let ex = |n_workers, how| Execution {
            spec: &s,
            tuners: &FlakyTuners,
            workers: &workers,
            n_workers,
            how,
            replay: true,
            cost_path: None,
            tuner_notes: Vec::new(),
        };
        let out = execute(&ex(2, Start::Run), vec![], &mut open, &mut Quiet).unwrap();
        let j = journal::read(&p).unwrap();
        // One per (method, seed): 2 methods × 2 seeds.
        assert_eq!(j.fit_failures.len(), 4);
        assert!(j.fit_failures.iter().all(|e| matches!(e,
            Entry::FitFailed { iter: 2, reason, .. } if reason.contains("too few points"))));
        assert_eq!(j.no_safe_points.len(), 4);
        assert!(j.no_safe_points.iter().all(|e| matches!(e,
            Entry::NoSafePoint { iter: 3, probability: Some(p), .. } if *p == 0.25)));
        let sum = hetbo_report::results::summary(&s, &out.episodes);
        for m in &sum.methods {
            assert_eq!(m.fit_failures, 2, "{}", m.method);
            assert_eq!(m.sources.get("fallback"), Some(&2));
            assert_eq!(m.sources.get("safe"), Some(&2));
            assert_eq!(m.sources.get("model"), Some(&4));
            // The re-evaluations say the recommendation was not the model's.
            assert!(m
                .reevaluated
                .iter()
                .all(|c| c.by_model == 0 && c.seeds == 2));
        }
        // Resuming the complete run replays the failures without journalling them again.
        let again = execute(
            &ex(1, Start::Resume),
            j.episodes.clone(),
            &mut open,
            &mut Quiet,
        )
        .unwrap();
        assert_eq!(again.ran, 0);
        let j = journal::read(&p).unwrap();
        assert_eq!((j.fit_failures.len(), j.no_safe_points.len()), (4, 4));
    }

    #[test]
    fn worker_start_failure_writes_nothing() {
        struct Bad;
        impl WorkerFactory for Bad {
            fn make(&self, _: usize) -> std::result::Result<Box<dyn EpisodeWorker>, RunnerError> {
                Err(RunnerError::Config("no simulator answered".into()))
            }
        }
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("journal.jsonl");
        let s = spec();
        let mut open = || Journal::create(&p, &s);
        let ex = Execution {
            spec: &s,
            tuners: &ToyTuners,
            workers: &Bad,
            n_workers: 2,
            how: Start::Run,
            replay: true,
            cost_path: None,
            tuner_notes: Vec::new(),
        };
        let err = execute(&ex, vec![], &mut open, &mut Quiet)
            .unwrap_err()
            .to_string();
        assert!(err.contains("no simulator answered"), "{err}");
        assert!(!p.exists());
    }

    #[test]
    fn each_session_journals_its_cost_path() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("journal.jsonl");
        let s = spec();
        let mut open = || {
            if p.exists() {
                Journal::open_append(&p, journal::read(&p)?.valid_len)
            } else {
                Journal::create(&p, &s)
            }
        };
        let workers = ToyWorkers {
            die: None,
            made: AtomicUsize::new(0),
            det: Vec::new(),
        };
        let note = |traced: bool, text: &str| CostPathNote {
            traced,
            text: text.into(),
        };
        let ex = |how, cost_path| Execution {
            spec: &s,
            tuners: &ToyTuners,
            workers: &workers,
            n_workers: 1,
            how,
            replay: false,
            cost_path: Some(cost_path),
            tuner_notes: Vec::new(),
        };
        let traced = note(true, "task `t`: `cost` traced into 12 instructions");
        let out = execute(
            &ex(Start::Run, traced.clone()),
            vec![],
            &mut open,
            &mut Quiet,
        )
        .unwrap();
        assert_eq!(journal::read(&p).unwrap().cost_path.as_ref(), Some(&traced));
        // A resume under another hetbo may take the other path: the latest wins.
        let per_state = note(false, "task `t`: `cost` is evaluated per state in LuaJIT");
        execute(
            &ex(Start::Resume, per_state.clone()),
            out.episodes,
            &mut open,
            &mut Quiet,
        )
        .unwrap();
        assert_eq!(journal::read(&p).unwrap().cost_path, Some(per_state));
        // On the session lines themselves, as the journal's readers see them.
        let text = std::fs::read_to_string(&p).unwrap();
        let sessions: Vec<serde_json::Value> = text
            .lines()
            .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
            .filter(|v| v["kind"] == "session")
            .collect();
        assert_eq!(sessions.len(), 2);
        assert_eq!(
            sessions[0]["cost_path"],
            serde_json::json!({"traced": true, "text": "task `t`: `cost` traced into 12 instructions"})
        );
        assert_eq!(sessions[1]["how"], "resume");
        assert_eq!(sessions[1]["cost_path"]["traced"], false);
        // A session line of a journal written before the cost path was recorded.
        let old: Entry =
            serde_json::from_str(r#"{"kind":"session","how":"run","workers":1,"unix_time":1.0}"#)
                .unwrap();
        assert!(matches!(
            old,
            Entry::Session {
                cost_path: None,
                ..
            }
        ));
    }
}
