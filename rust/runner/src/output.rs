//! hetbo's own stdout and stderr. Every line hetbo prints goes through
//! [`say`], which never panics or blocks on a reader that went away: a
//! closed stream is recorded ([`closed_output`]) and later lines to it are
//! dropped, and the journal refuses its next line, so the run stops
//! resumable.
//!
//! Numbers meant for people go through [`num`] (four significant digits,
//! scientific notation for large and tiny magnitudes, so λ = 1e-10 never
//! reads as 0.0000); files meant for programs keep every digit.

use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicPtr, AtomicU8, AtomicUsize, Ordering};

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

/// The line that continues the run in progress, and its journal's path
/// (NUL-terminated), for a signal handler: set once per run, never freed.
static HINT: AtomicPtr<u8> = AtomicPtr::new(std::ptr::null_mut());
static HINT_LEN: AtomicUsize = AtomicUsize::new(0);
static JOURNAL: AtomicPtr<u8> = AtomicPtr::new(std::ptr::null_mut());

/// Records that the run in `dir` is under way, so that a process stopped
/// by a signal (Ctrl-C) can say how to continue it ([`resume_hint`]).
pub fn set_resume_hint(dir: &Path) {
    let line = format!(
        "\ninterrupted: the journal keeps every finished episode — continue the run with `hetbo resume {}`\n",
        dir.display()
    );
    let mut journal = dir.join("journal.jsonl").display().to_string().into_bytes();
    journal.push(0);
    let line: &'static mut [u8] = Box::leak(line.into_bytes().into_boxed_slice());
    let journal: &'static mut [u8] = Box::leak(journal.into_boxed_slice());
    HINT_LEN.store(0, Ordering::SeqCst);
    JOURNAL.store(journal.as_mut_ptr(), Ordering::SeqCst);
    HINT.store(line.as_mut_ptr(), Ordering::SeqCst);
    HINT_LEN.store(line.len(), Ordering::SeqCst);
}

/// The resume line of the run in progress and its journal's path
/// (NUL-terminated bytes), if one is under way: atomic loads only, so a
/// signal handler may call it.
pub fn resume_hint() -> Option<(&'static [u8], *const u8)> {
    let len = HINT_LEN.load(Ordering::SeqCst);
    let p = HINT.load(Ordering::SeqCst);
    let j = JOURNAL.load(Ordering::SeqCst);
    if len == 0 || p.is_null() || j.is_null() {
        return None;
    }
    // SAFETY: `p` points to a leaked slice of `len` bytes that is never
    // freed or written again (a later hint leaks a new one).
    Some((
        unsafe { std::slice::from_raw_parts(p, len) },
        j as *const u8,
    ))
}

/// A number for people, in the manner of C's `%.4g`: four significant
/// digits, trailing zeros dropped, and scientific notation (`1e-10`,
/// `6.977e29`, `-1.87e4`) when the decimal exponent is below −4 or 4 and
/// above. JSON and CSV files keep full precision; this is for text.
pub fn num(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    if !v.is_finite() {
        return format!("{v}");
    }
    // The exponent after rounding to four digits (9999.6 is 1e4).
    let sci = format!("{v:.3e}");
    let (mant, exp) = sci.split_once('e').unwrap_or((&sci, "0"));
    let e: i32 = exp.parse().unwrap_or(0);
    let trim = |s: &str| -> String {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s.to_string()
        }
    };
    if !(-4..4).contains(&e) {
        return format!("{}e{e}", trim(mant));
    }
    let decimals = (3 - e).max(0) as usize;
    trim(&format!("{v:.decimals$}"))
}

/// Numbers for people ([`num`]), comma-separated in brackets: `[1e-10, 1.2]`.
pub fn nums(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|&x| num(x)).collect();
    format!("[{}]", parts.join(", "))
}

#[cfg(test)]
mod tests {
    use super::num;

    #[test]
    fn numbers_read_as_c_percent_g_with_four_digits() {
        // Expected strings: C's printf("%.4g") (glibc), with the exponent's
        // `+` and leading zeros dropped.
        let cases: [(f64, &str); 16] = [
            (1e-10, "1e-10"),
            (1.2, "1.2"),
            (3.0, "3"),
            (0.05, "0.05"),
            (0.0001234, "0.0001234"),
            (0.00001234, "1.234e-5"),
            (697_736_950_500_351_979_864_421_564_416.0, "6.977e29"),
            (-8849.37, "-8849"),
            (-18_703.2, "-1.87e4"),
            (9999.6, "1e4"),
            (398_000.0, "3.98e5"),
            (0.30000000000000004, "0.3"),
            (2.6549, "2.655"),
            (-0.0, "0"),
            (123.456, "123.5"),
            (f64::NAN, "NaN"),
        ];
        for (v, want) in cases {
            assert_eq!(num(v), want, "num({v:e})");
        }
    }
}
