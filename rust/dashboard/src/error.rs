//! What stops the dashboard: a directory it was given, or the address it
//! was asked to listen on.

/// Errors of hetbo-dashboard.
#[derive(Debug, thiserror::Error)]
pub enum DashboardError {
    /// No run directory was given and `results/` holds none.
    #[error("no run directories: give one or more (a directory with journal.jsonl, or one whose subdirectories have one)")]
    NoRuns,
    /// A directory could not be listed.
    #[error("cannot list `{path}`: {source}")]
    List {
        /// The directory.
        path: String,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The listening address is not an IP address and port.
    #[error("--listen `{0}`: not an address (give an IP address such as 127.0.0.1 or 0.0.0.0)")]
    Address(String),
    /// The socket could not be bound.
    #[error("cannot listen on {addr}: {source}{hint}")]
    Bind {
        /// The address.
        addr: String,
        /// What to do about it, for the usual causes (empty otherwise).
        hint: &'static str,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The HTTP server or its runtime failed.
    #[error("dashboard server: {0}")]
    Serve(#[source] std::io::Error),
}

/// Result of hetbo-dashboard.
pub type Result<T> = std::result::Result<T, DashboardError>;
