//! Errors of the edge binary's library: each names the file or field it is about.

use std::path::PathBuf;

/// What can go wrong outside the engine.
#[derive(Debug, thiserror::Error)]
pub enum EdgeError {
    /// A bad input file (missing, unreadable, malformed): the message names it.
    #[error("{path}: {reason}")]
    File { path: PathBuf, reason: String },
    /// A bad model file or a model the decoders do not know.
    #[error("model {path}: {reason}")]
    Model { path: PathBuf, reason: String },
    /// A bad argument or configuration value.
    #[error("{what}: {reason}")]
    Invalid { what: String, reason: String },
    #[error(transparent)]
    Core(#[from] dags_core::CoreError),
}

impl EdgeError {
    pub fn file(path: impl Into<PathBuf>, reason: impl ToString) -> Self {
        Self::File {
            path: path.into(),
            reason: reason.to_string(),
        }
    }
    pub fn model(path: impl Into<PathBuf>, reason: impl ToString) -> Self {
        Self::Model {
            path: path.into(),
            reason: reason.to_string(),
        }
    }
    pub fn invalid(what: impl Into<String>, reason: impl ToString) -> Self {
        Self::Invalid {
            what: what.into(),
            reason: reason.to_string(),
        }
    }
}

pub type EdgeResult<T> = Result<T, EdgeError>;
