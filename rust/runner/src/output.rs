//! hetbo's own stdout and stderr. Every line hetbo prints goes through
//! [`say`], which never panics or blocks on a reader that went away: a
//! closed stream is recorded ([`closed_output`]) and later lines to it are
//! dropped, and the journal refuses its next line, so the run stops
//! resumable.

use std::io::Write;
use std::sync::atomic::{AtomicU8, Ordering};

/// A standard stream hetbo writes to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    /// Results, and JSON progress lines.
    Stdout,
    /// Plain progress lines, warnings and errors.
    Stderr,
}

impl Stream {
    /// `stdout` or `stderr`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Stdout => "stdout",
            Self::Stderr => "stderr",
        }
    }
    fn bit(self) -> u8 {
        match self {
            Self::Stdout => 1,
            Self::Stderr => 2,
        }
    }
}

/// The streams found closed, as [`Stream::bit`]s.
static CLOSED: AtomicU8 = AtomicU8::new(0);

/// Writes `text` and a newline to `stream`, flushed. Never panics: if the
/// reader has gone away (a closed pipe), the stream is recorded as closed
/// ([`closed_output`]) and this and later lines to it are dropped; any
/// other write error drops the line.
pub fn say(stream: Stream, text: &str) {
    if CLOSED.load(Ordering::Relaxed) & stream.bit() != 0 {
        return;
    }
    let r = match stream {
        Stream::Stdout => {
            let mut out = std::io::stdout().lock();
            writeln!(out, "{text}").and_then(|()| out.flush())
        }
        Stream::Stderr => {
            let mut err = std::io::stderr().lock();
            writeln!(err, "{text}").and_then(|()| err.flush())
        }
    };
    if let Err(e) = r {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            CLOSED.fetch_or(stream.bit(), Ordering::Relaxed);
        }
    }
}

/// The stream found closed by [`say`], if any (stdout first).
pub fn closed_output() -> Option<Stream> {
    let c = CLOSED.load(Ordering::Relaxed);
    [Stream::Stdout, Stream::Stderr]
        .into_iter()
        .find(|s| c & s.bit() != 0)
}
