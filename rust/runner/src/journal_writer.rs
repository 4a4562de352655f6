//! The run journal as hetbo-runner writes it: [`Journal`] appends one line
//! per episode and fsyncs it. The format of the lines and the reader are
//! hetbo-report's ([`hetbo_report::journal`]), re-exported here so the
//! engine and the subcommands name one module for the journal.

pub use hetbo_report::journal::*;

use crate::error::{io_err, Result, RunnerError};
use std::fs::{File, OpenOptions};
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// An open journal, appending.
pub struct Journal {
    file: File,
    path: PathBuf,
}

impl Journal {
    /// Creates a new journal with its header; fails if one exists.
    pub fn create(path: &Path, spec: &RunSpec) -> Result<Self> {
        let file = OpenOptions::new()
            .create_new(true)
            .append(true)
            .open(path)
            .map_err(io_err("cannot create journal", path))?;
        let mut j = Self {
            file,
            path: path.to_path_buf(),
        };
        j.append(&Entry::Header {
            version: JOURNAL_VERSION,
            spec: Box::new(spec.clone()),
        })?;
        Ok(j)
    }

    /// Opens an existing journal for appending, first cutting a torn last
    /// line (a write the kill interrupted) so that appends start on a fresh line.
    pub fn open_append(path: &Path, valid_len: u64) -> Result<Self> {
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .open(path)
            .map_err(io_err("cannot open journal", path))?;
        file.set_len(valid_len)
            .map_err(io_err("cannot truncate torn line of journal", path))?;
        let mut file = file;
        file.seek(SeekFrom::End(0))
            .map_err(io_err("cannot seek journal", path))?;
        file.sync_all()
            .map_err(io_err("cannot sync journal", path))?;
        Ok(Self {
            file,
            path: path.to_path_buf(),
        })
    }

    /// Appends one entry and fsyncs it.
    ///
    /// Refused once hetbo's stdout or stderr was found closed
    /// ([`crate::output::closed_output`]): that is how a run whose reader
    /// went away stops, between two whole lines, resumable.
    pub fn append(&mut self, e: &Entry) -> Result<()> {
        if let Some(stream) = crate::output::closed_output() {
            return Err(RunnerError::OutputClosed {
                stream: stream.name(),
                journal: self.path.display().to_string(),
            });
        }
        let mut line = serde_json::to_string(e).map_err(|source| RunnerError::Json {
            what: "cannot encode journal entry".into(),
            source,
        })?;
        line.push('\n');
        self.file
            .write_all(line.as_bytes())
            .map_err(io_err("cannot append to journal", &self.path))?;
        self.file
            .sync_data()
            .map_err(io_err("cannot sync journal", &self.path))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn spec() -> RunSpec {
        RunSpec {
            experiment: "e.lua".into(),
            experiment_hash: "0".into(),
            name: "e".into(),
            task: String::new(),
            task_score: false,
            model: String::new(),
            methods: vec!["random".into()],
            seeds: 1,
            first_seed: 0,
            iterations: 2,
            episodes: 2,
            steps: 10,
            batch: 1,
            seed: 1,
            dims: vec![DimSpec::linear("lambda", 0.1, 1.0)],
            start: None,
            plant: "pendulum".into(),
            kind: RunKind::Run,
            noise_degree: 4,
            grid_points: None,
            reevaluate: 0,
            checkpoints: Vec::new(),
            risk: Default::default(),
            risk_handling: Default::default(),
            tuners: Default::default(),
        }
    }

    fn rec(rep: usize) -> EpisodeRecord {
        EpisodeRecord {
            method: "random".into(),
            seed: 0,
            iter: 0,
            point: 0,
            rep,
            x: vec![0.5],
            episode_seed: 7,
            ret: -1.25,
            steps: 10,
            wall_s: 0.1,
            plant: "pendulum/a".into(),
            worker: 0,
            source: "design".into(),
            reeval: None,
            replay_of: None,
        }
    }

    #[test]
    fn torn_last_line_is_dropped_and_truncated() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("journal.jsonl");
        let mut j = Journal::create(&p, &spec()).unwrap();
        j.append(&Entry::Episode(rec(0))).unwrap();
        drop(j);
        // Simulate a kill in the middle of the second append.
        let mut f = OpenOptions::new().append(true).open(&p).unwrap();
        f.write_all(br#"{"kind":"episode","method":"ran"#).unwrap();
        drop(f);
        let data = read(&p).unwrap();
        assert!(data.torn);
        assert_eq!(data.torn_bytes, 31);
        assert_eq!(data.episodes, vec![rec(0)]);
        let mut j = Journal::open_append(&p, data.valid_len).unwrap();
        j.append(&Entry::Episode(rec(1))).unwrap();
        let data = read(&p).unwrap();
        assert!(!data.torn);
        assert_eq!(data.episodes, vec![rec(0), rec(1)]);
        assert_eq!(data.spec, spec());
    }

    #[test]
    fn malformed_middle_line_names_the_line() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("journal.jsonl");
        drop(Journal::create(&p, &spec()).unwrap());
        let mut f = OpenOptions::new().append(true).open(&p).unwrap();
        f.write_all(b"{not json}\n").unwrap();
        let err = read(&p).unwrap_err().to_string();
        assert!(err.contains("line 2"), "{err}");
    }

    #[test]
    fn create_refuses_to_overwrite() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("journal.jsonl");
        drop(Journal::create(&p, &spec()).unwrap());
        assert!(Journal::create(&p, &spec()).is_err());
    }
}
