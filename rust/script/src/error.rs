//! Errors of the script host. Every error that comes from a script names the
//! file, the line and, where there is one, the function.

use std::path::PathBuf;
use std::sync::Arc;

/// Everything that can go wrong while loading or running a script.
#[derive(Debug, thiserror::Error)]
pub enum ScriptError {
    /// A script file could not be read.
    #[error("{}: cannot read script: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The script does not parse.
    #[error("{location}: syntax error: {message}")]
    Syntax {
        /// `file:line`.
        location: String,
        /// Lua's message, without the location prefix.
        message: String,
    },
    /// A value in the configuration is wrong (unknown key, wrong type, out of range).
    #[error("{location}: in {context}: {message}")]
    Config {
        /// `file:line` of the constructor call the value belongs to.
        location: String,
        /// The constructor and key, e.g. ``mppi{…}.lambda``.
        context: String,
        /// What is wrong.
        message: String,
    },
    /// A script function raised an error, returned a bad value, or hit a limit.
    #[error("{location}: in function `{function}`: {message}")]
    Runtime {
        /// `file:line` where it happened (for a bad return value: where the
        /// function is defined).
        location: String,
        /// The user function that was called (`cost`, `reward`, `done`,
        /// `terminal`, `noise`, or `main chunk`).
        function: String,
        /// What went wrong.
        message: String,
    },
    /// `require` of a module that is not allowed or does not exist.
    #[error("{location}: require \"{module}\": {message}")]
    Require {
        /// Where `require` was called.
        location: String,
        /// The module name.
        module: String,
        /// Why it failed.
        message: String,
    },
    /// The batch given to a cost does not fit the task.
    #[error("{what}: expected {expected}, got {got}")]
    Dim {
        /// What was measured.
        what: String,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// An error of the Lua host itself (not of the user's script).
    #[error("Lua host: {0}")]
    Lua(#[from] mlua::Error),
    /// A method's feature map failed on the centre of the search space
    /// when the experiment was checked.
    #[error("Lua host: method {method}: {source}")]
    FeatureMap {
        /// The method's name.
        method: String,
        /// The map's error.
        #[source]
        source: SharedError,
    },
    /// A task parameter set to a value that is not a finite number.
    #[error("task `{task}`: parameter `{name}` = {value} is not a finite number")]
    BadParam {
        /// The task.
        task: String,
        /// The parameter.
        name: String,
        /// The value given.
        value: f64,
    },
    /// A task's batched cost failed in the check of `hetbo check`.
    #[error("Lua host: {0}")]
    Cost(#[source] SharedError),
    /// A task's batched cost differs from its per-state cost at the same
    /// state (a cost that keeps state between calls, say).
    #[error("Lua host: batch cost {batch} differs from single cost {single}")]
    CostMismatch {
        /// The batched cost.
        batch: f64,
        /// The per-state cost.
        single: f64,
    },
}

/// A cause kept with its error; shared, so that [`ScriptError`] can be
/// copied for every thread that reports it.
pub type SharedError = Arc<dyn std::error::Error + Send + Sync>;

/// Result alias of this crate.
pub type Result<T, E = ScriptError> = std::result::Result<T, E>;
