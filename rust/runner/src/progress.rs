//! Progress of a run: a bar on a terminal, plain lines otherwise, JSON
//! lines for machines.
//!
//! Every line hetbo prints goes through [`say`], which never panics or
//! blocks on a reader that went away: a closed stdout or stderr (`hetbo run
//! --json | head -1`) is recorded, later lines to it are dropped, and the run
//! stops at its next journal write ([`crate::journal::Journal::append`]
//! refuses it), so that every finished episode is in the journal and
//! `hetbo resume` continues the run.

use crate::engine::{Event, Observer};
pub use crate::output::{closed_output, num, nums, say, Stream};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::time::Instant;

/// Said once when replays are on. Every plant reproduces an episode from
/// its seed, process noise included (the noise is drawn from the episode
/// seed), so the line must not read as if the noise were ignored.
pub const REPLAY_LINE: &str = "every plant is reproducible (the same x and episode seed give the same episode, any process noise included, as it is drawn from the seed): an episode identical to one already run is replayed from it, not run again (--no-replay runs them all)";

/// How progress is shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// A bar when stderr is a terminal, else plain lines.
    Auto,
    /// Plain lines on stderr.
    Plain,
    /// One JSON object per line on stdout.
    Json,
    /// Nothing.
    Quiet,
}

/// The progress observer.
pub struct Progress {
    mode: Mode,
    bar: Option<ProgressBar>,
    total: usize,
    done: usize,
    /// Episodes already in the journal when this session started: they took
    /// no time here, so the ETA's rate leaves them out.
    done_at_start: usize,
    best: f64,
    t0: Instant,
    last_line: Instant,
}

impl Progress {
    /// A progress display in `mode`.
    pub fn new(mode: Mode) -> Self {
        let mode = match mode {
            Mode::Auto if std::io::stderr().is_terminal() => Mode::Auto,
            Mode::Auto => Mode::Plain,
            m => m,
        };
        Self {
            mode,
            bar: None,
            total: 0,
            done: 0,
            done_at_start: 0,
            best: f64::NEG_INFINITY,
            t0: Instant::now(),
            last_line: Instant::now(),
        }
    }

    /// Prints a line that does not disturb the bar.
    pub fn line(&self, s: &str) {
        match (&self.bar, self.mode) {
            (_, Mode::Quiet) => {}
            (Some(b), _) => b.println(s),
            (None, Mode::Json) => {}
            (None, _) => say(Stream::Stderr, s),
        }
    }

    /// Says how MPPI evaluates the task's cost (`traced`: as a program in
    /// Rust; otherwise per state in LuaJIT, with the reason in `text`).
    pub fn cost_path(&self, text: &str, traced: bool) {
        match self.mode {
            Mode::Json => {
                self.json(serde_json::json!({"event": "cost", "traced": traced, "text": text}))
            }
            Mode::Quiet => {}
            _ if traced => self.line(&format!("cost: {text}")),
            _ => self.line(&format!("warning: cost: {text}")),
        }
    }

    /// Removes the bar.
    pub fn finish(&mut self) {
        if let Some(b) = self.bar.take() {
            b.finish_and_clear();
        }
    }

    fn json(&self, v: serde_json::Value) {
        say(Stream::Stdout, &v.to_string());
    }

    fn eta(&self) -> String {
        match eta_secs(
            self.t0.elapsed().as_secs_f64(),
            self.done_at_start,
            self.done,
            self.total,
        ) {
            Some(rem) => format!("{rem:.0}s"),
            None => "?".into(),
        }
    }
}

/// Seconds left at the rate of this session: `elapsed` seconds for the
/// episodes done since it started (`done - done_at_start`). `None` before the
/// first one.
fn eta_secs(elapsed: f64, done_at_start: usize, done: usize, total: usize) -> Option<f64> {
    let here = done.checked_sub(done_at_start).filter(|&n| n > 0)?;
    Some(elapsed / here as f64 * total.saturating_sub(done) as f64)
}

impl Observer for Progress {
    fn event(&mut self, e: &Event<'_>) {
        match e {
            Event::Started {
                total,
                done,
                plants,
                replaying,
            } => {
                if *replaying && self.mode != Mode::Json && self.mode != Mode::Quiet {
                    say(Stream::Stderr, REPLAY_LINE);
                }
                self.total = *total;
                self.done = *done;
                self.done_at_start = *done;
                self.t0 = Instant::now();
                match self.mode {
                    Mode::Auto => {
                        let b = ProgressBar::with_draw_target(Some(*total as u64), ProgressDrawTarget::stderr());
                        let style = ProgressStyle::with_template("{bar:30} {pos}/{len} episodes  {msg}  elapsed {elapsed} ETA {eta}")
                            .unwrap_or_else(|_| ProgressStyle::default_bar());
                        b.set_style(style);
                        b.set_position(*done as u64);
                        b.reset_eta();
                        self.bar = Some(b);
                    }
                    Mode::Plain => say(Stream::Stderr, &format!("{} worker{} on {}; {done}/{total} episodes already done", plants.len(), if plants.len() == 1 { "" } else { "s" }, plants.join(", "))),
                    Mode::Json => self.json(serde_json::json!({"event": "started", "total": total, "done": done, "plants": plants, "replaying": replaying})),
                    Mode::Quiet => {}
                }
            }
            Event::Episode { reused, .. } => {
                if *reused {
                    return;
                }
                self.done += 1;
                if let Some(b) = &self.bar {
                    b.set_position(self.done as u64);
                }
            }
            Event::Iteration {
                method,
                seed,
                iter,
                xs,
                ys,
                best_y,
            } => {
                self.best = self.best.max(*best_y);
                match self.mode {
                    Mode::Auto => {
                        if let Some(b) = &self.bar {
                            b.set_message(format!(
                                "{method} seed {seed} iteration {} best y {}",
                                iter + 1,
                                num(self.best)
                            ));
                        }
                    }
                    Mode::Plain => {
                        // At most one line per second, plus every iteration of a slow run.
                        if self.last_line.elapsed().as_secs_f64() >= 1.0 || self.done == self.total
                        {
                            self.last_line = Instant::now();
                            say(Stream::Stderr, &format!(
                                "[{}/{} episodes, ETA {}] {method} seed {seed} iteration {}: y = {} at {}, best {}",
                                self.done,
                                self.total,
                                self.eta(),
                                iter + 1,
                                num(ys.first().copied().unwrap_or(f64::NAN)),
                                nums(xs.first().map_or(&[][..], |x| x.as_slice())),
                                num(*best_y)
                            ));
                        }
                    }
                    Mode::Json => self.json(serde_json::json!({
                        "event": "iteration", "method": method, "seed": seed, "iter": iter,
                        "x": xs, "y": ys, "best_y": best_y, "done": self.done, "total": self.total
                    })),
                    Mode::Quiet => {}
                }
            }
            Event::FitFailed {
                method,
                seed,
                iter,
                reason,
            } => {
                let msg = format!(
                    "warning: {method} seed {seed} iteration {}: {reason}; this ask is a design point (source `fallback`)",
                    iter + 1
                );
                match self.mode {
                    Mode::Json => self.json(serde_json::json!({"event": "fit_failed", "method": method, "seed": seed, "iter": iter, "reason": reason})),
                    Mode::Quiet => {}
                    _ => self.line(&msg),
                }
            }
            Event::NoSafePoint {
                method,
                seed,
                iter,
                probability,
            } => {
                let p = if probability.is_finite() {
                    format!("predicted failure probability {probability:.3}")
                } else {
                    "no model yet".to_string()
                };
                let msg = format!(
                    "warning: {method} seed {seed} iteration {}: safety: no candidate was predicted safe; this ask stays near a point seen safe ({p}; source `safe`)",
                    iter + 1
                );
                match self.mode {
                    Mode::Json => self.json(serde_json::json!({"event": "no_safe_point", "method": method, "seed": seed, "iter": iter, "probability": probability.is_finite().then_some(*probability)})),
                    Mode::Quiet => {}
                    _ => self.line(&msg),
                }
            }
            Event::Reevaluated {
                method,
                seed,
                checkpoint,
                x,
                mean,
                how,
            } => match self.mode {
                Mode::Json => self.json(serde_json::json!({"event": "reevaluated", "method": method, "seed": seed, "checkpoint": checkpoint, "x": x, "mean": mean, "how": how})),
                Mode::Plain => say(Stream::Stderr, &format!(
                    "{method} seed {seed} after {checkpoint} iterations: recommendation {} ({how}) re-evaluated at {}", nums(x), num(*mean)
                )),
                _ => {}
            },
            Event::CostSwitched { reason } => {
                let msg = format!(
                    "warning: cost: {reason}; the rest of the run costs it per state in LuaJIT"
                );
                match self.mode {
                    Mode::Json => self.json(serde_json::json!({"event": "cost_switched", "reason": reason})),
                    Mode::Quiet => {}
                    _ => self.line(&msg),
                }
            }
            Event::WorkerLost {
                worker,
                plant,
                reason,
                alive,
            } => {
                let msg = if *alive == 0 {
                    format!("warning: worker {worker} ({plant}) lost: {reason}; no worker is left, so the run stops")
                } else {
                    format!("warning: worker {worker} ({plant}) lost: {reason}; its episode is rerun on another worker ({alive} left)")
                };
                match self.mode {
                    Mode::Json => self.json(serde_json::json!({"event": "worker_lost", "worker": worker, "plant": plant, "reason": reason, "alive": alive})),
                    Mode::Quiet => {}
                    _ => self.line(&msg),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::eta_secs;

    #[test]
    fn eta_counts_only_this_sessions_episodes() {
        // A resumed run: 12 000 of 17 000 were in the journal, 100 ran in 60 s.
        let rem = eta_secs(60.0, 12_000, 12_100, 17_000).unwrap();
        assert!((rem - 60.0 / 100.0 * 4_900.0).abs() < 1e-9, "{rem}");
        // A fresh run.
        assert_eq!(eta_secs(10.0, 0, 50, 100), Some(10.0));
        // Nothing run yet in this session: no rate to extrapolate.
        assert_eq!(eta_secs(5.0, 12_000, 12_000, 17_000), None);
        assert_eq!(eta_secs(5.0, 0, 0, 17_000), None);
        // Finished.
        assert_eq!(eta_secs(5.0, 0, 100, 100), Some(0.0));
    }
}
