//! A run directory as the dashboard sees it: what its journal says now,
//! kept up to date as the journal grows.
//!
//! The journal is read with hetbo-report's own reader ([`journal::read`])
//! when a run is first seen and whenever the file shrank or was replaced
//! (`hetbo resume` cuts a torn last line). After that only the appended
//! bytes are read: each new whole line is decoded as the runner's
//! [`Entry`], the same type `journal::read` decodes, so there is one
//! journal format. Bytes after the last newline are a line still being
//! written, or a torn one a killed run left: they are counted, never
//! decoded, exactly as `journal::read` leaves them.

use hetbo_report::journal::{self, CostPathNote, Entry};
use hetbo_report::{EpisodeRecord, RunSpec};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant, SystemTime};

/// A fit failure as journalled.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FitFailure {
    /// Method.
    pub method: String,
    /// Seed index.
    pub seed: usize,
    /// Iteration whose ask fell back.
    pub iter: usize,
    /// The fit's error.
    pub reason: String,
}

/// A worker lost during the run.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct WorkerLost {
    /// Worker index.
    pub worker: usize,
    /// Plant instance.
    pub plant: String,
    /// Why.
    pub reason: String,
    /// The episode it was running.
    pub episode: Option<String>,
}

/// What the journal holds so far.
#[derive(Debug, Clone)]
pub struct RunData {
    /// The run's header.
    pub spec: RunSpec,
    /// Finished episodes, in journal order (re-evaluations included).
    pub episodes: Vec<EpisodeRecord>,
    /// Fit failures, in journal order.
    pub fit_failures: Vec<FitFailure>,
    /// Workers lost.
    pub workers_lost: Vec<WorkerLost>,
    /// Why a traced cost was switched to the per-state path.
    pub cost_switches: Vec<String>,
    /// How the latest session evaluates the task cost, as journalled.
    pub cost_path: Option<CostPathNote>,
    /// The run wrote its `done` line.
    pub done: bool,
    /// Bytes of whole lines read.
    pub valid_len: u64,
    /// Bytes after the last newline: a line being written or a torn one.
    pub pending_bytes: u64,
    /// The journal's modification time.
    pub modified: Option<SystemTime>,
    /// When the episode count last grew, and the count then, as seen by
    /// this process (the observed rate of a run being written).
    pub growth: Vec<(Instant, usize)>,
    inode: u64,
}

/// A run directory's state.
#[derive(Debug, Clone)]
pub enum Content {
    /// Not (yet) a run: no journal, or a journal without its header.
    NotARun(String),
    /// A journal that cannot be read: a malformed line, an I/O error.
    Broken(String),
    /// A run.
    Run(Box<RunData>),
}

/// One watched run directory.
pub struct RunDir {
    /// Name on the page and in the API (the directory's name, made unique).
    pub name: String,
    /// The directory.
    pub dir: PathBuf,
    content: Mutex<Content>,
    version: tokio::sync::watch::Sender<u64>,
    // Bumped when the journal is read again whole (replaced, or cut by a
    // resume): a page's cursor into the old episodes means nothing then.
    epoch: AtomicU64,
}

/// How long after its last write a journal that is not done still counts
/// as being written.
pub const RUNNING_FOR: Duration = Duration::from_secs(60);

impl RunDir {
    /// Reads `dir` as it is now.
    pub fn open(name: String, dir: PathBuf) -> Arc<Self> {
        let content = load(&dir);
        Arc::new(Self {
            name,
            dir,
            content: Mutex::new(content),
            version: tokio::sync::watch::channel(0).0,
            epoch: AtomicU64::new(0),
        })
    }

    /// The current state; the lock is held while the guard lives.
    pub fn content(&self) -> MutexGuard<'_, Content> {
        match self.content.lock() {
            Ok(g) => g,
            // A panic while holding the lock left whole values behind
            // (every update replaces fields, never half of one).
            Err(p) => p.into_inner(),
        }
    }

    /// The version: bumped whenever the content changed.
    pub fn version(&self) -> u64 {
        *self.version.borrow()
    }

    /// How many times the journal was read again whole since the server
    /// started: an episode cursor holds only within one epoch.
    pub fn epoch(&self) -> u64 {
        self.epoch.load(Ordering::Relaxed)
    }

    /// Notified on every change.
    pub fn subscribe(&self) -> tokio::sync::watch::Receiver<u64> {
        self.version.subscribe()
    }

    /// Looks at the directory again; returns whether anything changed.
    pub fn refresh(&self) -> bool {
        let changed = {
            let mut c = self.content();
            let r = refresh(&self.dir, &mut c);
            if r == Refresh::Reloaded {
                self.epoch.fetch_add(1, Ordering::Relaxed);
            }
            r != Refresh::Same
        };
        if changed {
            self.version.send_modify(|v| *v += 1);
        }
        changed
    }
}

fn journal_path(dir: &Path) -> PathBuf {
    dir.join("journal.jsonl")
}

fn not_a_run(dir: &Path) -> Content {
    let msg = if !dir.exists() {
        format!(
            "`{}` does not exist (yet): it is watched, and shown here once `hetbo run --out` writes its journal",
            dir.display()
        )
    } else if !dir.is_dir() {
        format!(
            "`{}` is not a directory: give a run directory",
            dir.display()
        )
    } else {
        format!(
            "`{}` is not a hetbo run: it has no journal.jsonl (a run directory is what `hetbo run` or `hetbo grid` writes, e.g. results/<run>/)",
            dir.display()
        )
    };
    Content::NotARun(msg)
}

/// Reads a run directory from scratch with the runner's reader.
fn load(dir: &Path) -> Content {
    let path = journal_path(dir);
    let Ok(meta) = std::fs::metadata(&path) else {
        return not_a_run(dir);
    };
    if meta.len() == 0 {
        return Content::NotARun(format!(
            "`{}` is empty: a run that has not written its header yet",
            path.display()
        ));
    }
    match journal::read(&path) {
        Ok(d) => {
            let n = d.episodes.len();
            let fit_failures = d.fit_failures.into_iter().filter_map(fit_failure).collect();
            let workers_lost = d.lost.into_iter().filter_map(worker_lost).collect();
            Content::Run(Box::new(RunData {
                spec: d.spec,
                episodes: d.episodes,
                fit_failures,
                workers_lost,
                cost_switches: d.cost_switches,
                cost_path: d.cost_path,
                done: d.done,
                valid_len: d.valid_len,
                pending_bytes: d.torn_bytes,
                modified: meta.modified().ok(),
                growth: vec![(Instant::now(), n)],
                inode: meta.ino(),
            }))
        }
        Err(e) => {
            let msg = e.to_string();
            if msg.contains("no header") {
                Content::NotARun(format!(
                    "`{}` has no header line: not a hetbo journal, or a run that has not written its first line ({msg})",
                    path.display()
                ))
            } else {
                Content::Broken(msg)
            }
        }
    }
}

fn fit_failure(e: Entry) -> Option<FitFailure> {
    match e {
        Entry::FitFailed {
            method,
            seed,
            iter,
            reason,
        } => Some(FitFailure {
            method,
            seed,
            iter,
            reason,
        }),
        _ => None,
    }
}

fn worker_lost(e: Entry) -> Option<WorkerLost> {
    match e {
        Entry::WorkerLost {
            worker,
            plant,
            reason,
            episode,
        } => Some(WorkerLost {
            worker,
            plant,
            reason,
            episode,
        }),
        _ => None,
    }
}

/// What a look at the directory found.
#[derive(Debug, PartialEq, Eq)]
enum Refresh {
    Same,
    /// Lines appended (or the state changed without a new reading).
    Grew,
    /// Read again from scratch: the episodes may not extend the old ones.
    Reloaded,
}

/// Brings `c` up to date with the directory.
fn refresh(dir: &Path, c: &mut Content) -> Refresh {
    let path = journal_path(dir);
    let meta = std::fs::metadata(&path).ok();
    let Content::Run(d) = c else {
        // Not a run, or broken: read again only when the file changed.
        let fresh = load(dir);
        let same = match (&*c, &fresh) {
            (Content::NotARun(a), Content::NotARun(b)) => a == b,
            (Content::Broken(a), Content::Broken(b)) => a == b,
            _ => false,
        };
        if same {
            return Refresh::Same;
        }
        *c = fresh;
        return Refresh::Reloaded;
    };
    let Some(meta) = meta else {
        *c = not_a_run(dir);
        return Refresh::Reloaded;
    };
    let len = meta.len();
    if meta.ino() != d.inode || len < d.valid_len {
        // Replaced, or cut (a resume dropped a torn line): read it whole.
        *c = load(dir);
        return Refresh::Reloaded;
    }
    if len == d.valid_len + d.pending_bytes {
        return Refresh::Same;
    }
    match read_tail(&path, d.valid_len) {
        Ok((entries, whole, pending)) => {
            let before = d.episodes.len();
            for e in entries {
                match e {
                    Entry::Episode(r) => d.episodes.push(r),
                    Entry::FitFailed { .. } => d.fit_failures.extend(fit_failure(e)),
                    Entry::WorkerLost { .. } => d.workers_lost.extend(worker_lost(e)),
                    Entry::CostSwitched { reason } => d.cost_switches.push(reason),
                    Entry::Done { .. } => d.done = true,
                    Entry::Session { cost_path, .. } => {
                        d.cost_path = cost_path.or(d.cost_path.take());
                    }
                    // Shown as the `safe` points by source.
                    Entry::NoSafePoint { .. } => {}
                    Entry::Header { .. } => {
                        *c = Content::Broken(format!(
                            "journal `{}`: a second header after byte {}",
                            path.display(),
                            d.valid_len
                        ));
                        return Refresh::Reloaded;
                    }
                }
            }
            d.valid_len += whole;
            d.pending_bytes = pending;
            d.modified = meta.modified().ok();
            if d.episodes.len() > before {
                d.growth.push((Instant::now(), d.episodes.len()));
                // The last minute is enough for a rate.
                let cut = Instant::now().checked_sub(Duration::from_secs(60));
                if let Some(cut) = cut {
                    let keep = d.growth.iter().position(|g| g.0 >= cut).unwrap_or(0);
                    d.growth.drain(..keep.saturating_sub(1));
                }
            }
            Refresh::Grew
        }
        Err(msg) => {
            *c = Content::Broken(msg);
            Refresh::Reloaded
        }
    }
}

/// Decodes the whole lines after `from`; returns them, the bytes they
/// took and the bytes left after the last newline.
fn read_tail(path: &Path, from: u64) -> Result<(Vec<Entry>, u64, u64), String> {
    let io = |e: std::io::Error| format!("cannot read journal `{}`: {e}", path.display());
    let mut f = File::open(path).map_err(io)?;
    f.seek(SeekFrom::Start(from)).map_err(io)?;
    let mut buf = Vec::new();
    f.read_to_end(&mut buf).map_err(io)?;
    let whole = buf.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    let mut out = Vec::new();
    let mut at = from;
    for line in buf[..whole].split_inclusive(|&b| b == b'\n') {
        let e: Entry = serde_json::from_slice(line)
            .map_err(|e| format!("journal `{}`: the line at byte {at}: {e}", path.display()))?;
        out.push(e);
        at += line.len() as u64;
    }
    Ok((out, whole as u64, (buf.len() - whole) as u64))
}

/// The run directories to watch: each given directory that is a run (or
/// not a directory of runs), and every run directly inside one that holds
/// runs but is none itself (`hetbo dashboard results/`).
pub fn expand(dirs: &[PathBuf]) -> crate::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for d in dirs {
        if d.is_dir() && !journal_path(d).exists() {
            let rd = std::fs::read_dir(d).map_err(|source| crate::DashboardError::List {
                path: d.display().to_string(),
                source,
            })?;
            let mut runs: Vec<PathBuf> = rd
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| journal_path(p).is_file())
                .collect();
            if !runs.is_empty() {
                runs.sort();
                out.extend(runs);
                continue;
            }
        }
        out.push(d.clone());
    }
    Ok(out)
}

/// Unique names for the directories: their last component, numbered when
/// two are the same.
pub fn names(dirs: &[PathBuf]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for d in dirs {
        let base = d
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .filter(|n| !n.is_empty())
            .unwrap_or_else(|| "run".into());
        let mut name = base.clone();
        let mut k = 2;
        while out.contains(&name) {
            name = format!("{base}-{k}");
            k += 1;
        }
        out.push(name);
    }
    out
}
