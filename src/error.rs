//! The library's error type: every failure a user can cause, as one clear line.

use std::path::PathBuf;

/// Errors raised by pegrl's library code. The binary prints them on one line and exits 2.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("invalid config {path}: {message}")]
    Config { path: PathBuf, message: String },
    #[error("invalid value: {0}")]
    Invalid(String),
    #[error("MuJoCo model {path}: {message}")]
    Model { path: PathBuf, message: String },
    #[error("checkpoint {path}: {message}")]
    Checkpoint { path: PathBuf, message: String },
    #[error("simulation: {0}")]
    Simulation(String),
    #[error("render: {0}")]
    Render(String),
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
