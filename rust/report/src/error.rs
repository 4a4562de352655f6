//! Errors of the report side: a journal that cannot be read, a results
//! file or a figure that cannot be written.

use plotters::drawing::DrawingAreaErrorKind;

/// Everything that can stop reading a journal or writing what is derived
/// from it.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A file could not be read or written.
    #[error("{what} `{path}`: {source}")]
    Io {
        /// What was being done.
        what: &'static str,
        /// The file or directory.
        path: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The journal is malformed (other than a torn last line).
    #[error("journal `{path}` line {line}: {reason}")]
    Journal {
        /// Journal path.
        path: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// `summary.json` could not be encoded.
    #[error("cannot encode summary: {0}")]
    Summary(#[source] serde_json::Error),
    /// Drawing a plot failed.
    #[error("plot `{path}`: {source}")]
    Plot {
        /// Output file.
        path: String,
        /// Why.
        #[source]
        source: DrawError,
    },
}

/// A drawing error of plotters, whichever backend (SVG or bitmap) it came
/// from.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct DrawError(#[source] Box<dyn std::error::Error + Send + Sync>);

impl<E: std::error::Error + Send + Sync + 'static> From<DrawingAreaErrorKind<E>> for DrawError {
    fn from(e: DrawingAreaErrorKind<E>) -> Self {
        Self(Box::new(e))
    }
}

/// Result alias of this crate.
pub type Result<T, E = ReportError> = std::result::Result<T, E>;

/// Maps an I/O error on `path` to [`ReportError::Io`], saying what was
/// being done.
pub fn io_err<'a>(
    what: &'static str,
    path: &'a std::path::Path,
) -> impl FnOnce(std::io::Error) -> ReportError + 'a {
    move |source| ReportError::Io {
        what,
        path: path.display().to_string(),
        source,
    }
}
