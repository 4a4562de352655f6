//! Why a frame was rejected: the protocol's error codes, [`WireError`],
//! and [`RejectStats`], the counts of rejections a server keeps.

use crate::VERSION;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicU64, Ordering};

/// Protocol error codes (`error.code`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Hash)]
#[serde(rename_all = "snake_case")]
pub enum ErrorCode {
    /// Magic, lengths or JSON.
    BadFrame,
    /// Another protocol version.
    Version,
    /// Unknown or missing field, wrong shape, non-finite number.
    BadRequest,
    /// The operation is not served by this simulator.
    Unsupported,
    /// Step before reset.
    NotReset,
    /// The simulator failed.
    Internal,
}

impl ErrorCode {
    /// The code as it appears on the wire.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::BadFrame => "bad_frame",
            Self::Version => "version",
            Self::BadRequest => "bad_request",
            Self::Unsupported => "unsupported",
            Self::NotReset => "not_reset",
            Self::Internal => "internal",
        }
    }
}

impl std::fmt::Display for ErrorCode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Why a frame was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WireError {
    /// Magic, lengths, JSON syntax.
    #[error("bad frame: {0}")]
    BadFrame(String),
    /// The frame speaks another protocol version.
    #[error("protocol version {got}, this side speaks version {VERSION}")]
    Version {
        /// The version in the frame.
        got: u16,
    },
    /// A well-formed frame whose message is wrong (fields, shapes, numbers).
    #[error("{op}: {message}")]
    BadMessage {
        /// The `op` of the message.
        op: String,
        /// What is wrong.
        message: String,
    },
}

impl WireError {
    /// The protocol error code an `error` reply to this carries.
    pub fn code(&self) -> ErrorCode {
        match self {
            Self::BadFrame(_) => ErrorCode::BadFrame,
            Self::Version { .. } => ErrorCode::Version,
            Self::BadMessage { .. } => ErrorCode::BadRequest,
        }
    }
    pub(crate) fn msg(op: &str, m: impl Into<String>) -> Self {
        Self::BadMessage {
            op: op.to_string(),
            message: m.into(),
        }
    }
}

/// Counts of rejected frames, by error code; shared between threads.
#[derive(Debug, Default)]
pub struct RejectStats {
    bad_frame: AtomicU64,
    version: AtomicU64,
    bad_request: AtomicU64,
}

impl RejectStats {
    /// Records one rejection.
    pub fn record(&self, e: &WireError) {
        let c = match e.code() {
            ErrorCode::BadFrame => &self.bad_frame,
            ErrorCode::Version => &self.version,
            _ => &self.bad_request,
        };
        c.fetch_add(1, Ordering::Relaxed);
    }
    /// Frames rejected for magic, lengths or JSON.
    pub fn bad_frame(&self) -> u64 {
        self.bad_frame.load(Ordering::Relaxed)
    }
    /// Frames rejected for their version.
    pub fn version(&self) -> u64 {
        self.version.load(Ordering::Relaxed)
    }
    /// Frames rejected for their content.
    pub fn bad_request(&self) -> u64 {
        self.bad_request.load(Ordering::Relaxed)
    }
    /// All rejections.
    pub fn total(&self) -> u64 {
        self.bad_frame() + self.version() + self.bad_request()
    }
}
