//! Error type shared by the engine's fallible operations.

use thiserror::Error;

/// Errors raised by `dags-core`. Each variant names the offending input so that a user can
/// find it; no engine routine panics on bad data.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum CoreError {
    /// An input array or image has the wrong size.
    #[error("{what}: expected {expected}, got {got}")]
    Shape {
        what: String,
        expected: String,
        got: String,
    },
    /// An input holds NaN or infinite values.
    #[error("{what}: non-finite value at index {index}")]
    NonFinite { what: String, index: usize },
    /// Too few samples for the requested estimate.
    #[error("{what}: need at least {needed} samples, got {got}")]
    TooFewSamples {
        what: String,
        needed: usize,
        got: usize,
    },
    /// The input is degenerate for the requested estimate (collinear points, zero variance...).
    #[error("{what}: degenerate input ({reason})")]
    Degenerate { what: String, reason: String },
    /// An invalid parameter value (camera intrinsics, config field...).
    #[error("invalid {what}: {reason}")]
    InvalidParameter { what: String, reason: String },
    /// An entry of an input array lies outside its valid range (negative depth, a probability
    /// outside [0, 1]...). `expected` says what is valid.
    #[error("{what}[{index}] = {value}: {expected}")]
    OutOfRange {
        what: String,
        index: usize,
        value: f64,
        expected: String,
    },
    /// A requested compute backend cannot be used (not built in, no adapter...).
    #[error("{backend} backend unavailable: {reason}")]
    BackendUnavailable { backend: String, reason: String },
    /// A file cannot be opened, read or written (the operating system's error; `kind` tells
    /// a missing file from a permission problem).
    #[error("{path}: {reason}")]
    Io {
        path: String,
        kind: std::io::ErrorKind,
        reason: String,
    },
    /// A file was read but its content is malformed (bad header, missing field, truncated
    /// data, a value out of range); `reason` names the offending field.
    #[error("{path}: {reason}")]
    FileFormat { path: String, reason: String },
    /// A stage of the running system failed or stopped (a segmenter error, a thread that
    /// ended); `stage` names it.
    #[error("{stage}: {reason}")]
    Stage { stage: String, reason: String },
}

/// Result alias for `dags-core`.
pub type CoreResult<T> = Result<T, CoreError>;
