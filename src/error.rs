//! The library's error type: every failure a user can cause, as one clear line.
//!
//! I/O variants leave the OS error to `source()`, so `{:#}` (anyhow's chain, as `main` prints)
//! shows it once.

use std::path::{Path, PathBuf};

/// Errors raised by pegrl's library code. The binary prints them on one line and exits 2
/// (3 for [`Error::Diverged`], 128 + the signal for [`Error::Interrupted`]).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    #[error("cannot read {path}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot write {path}")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A folder, FIFO or device where a regular file was expected.
    #[error("{path} is {kind}, not a regular file")]
    NotAFile { path: PathBuf, kind: &'static str },
    #[error("invalid config {path}: {message}")]
    Config { path: PathBuf, message: String },
    #[error("invalid value: {0}")]
    Invalid(String),
    /// No folder with the project's `configs/` was found (the places looked in).
    #[error("cannot find the project's configs/ folder: {0}")]
    NoProjectRoot(String),
    #[error("MuJoCo model {path}: {message}")]
    Model { path: PathBuf, message: String },
    #[error("checkpoint {path}: {message}")]
    Checkpoint { path: PathBuf, message: String },
    #[error("simulation: {0}")]
    Simulation(String),
    /// Another process holds the run's lock.
    #[error("{path} is in use by another training ({holder}); wait for it or choose another --out")]
    Locked { path: PathBuf, holder: String },
    /// A loss or parameter stopped being finite; nothing was written after the last good set.
    #[error("training diverged at step {step}: {what}; {kept}")]
    Diverged {
        step: u64,
        what: String,
        kept: String,
    },
    /// SIGINT or SIGTERM: the current step was finished and a consistent set written.
    #[error("interrupted by {signal_name} at step {step}; {saved}; {resume}")]
    Interrupted {
        signal: i32,
        signal_name: &'static str,
        step: u64,
        saved: String,
        resume: String,
    },
    /// SIGINT or SIGTERM during `pegrl study --train`: every running training was stopped
    /// with a complete set, and no report was written.
    #[error(
        "interrupted by {signal_name}: the running trainings saved complete checkpoint sets and \
         no report was written; continue with: {resume}"
    )]
    StudyInterrupted {
        signal: i32,
        signal_name: &'static str,
        resume: String,
    },
    #[error("render: {0}")]
    Render(String),
}

/// The name of a stopping signal, for messages.
pub fn signal_name(signal: i32) -> &'static str {
    match signal {
        2 => "SIGINT",
        15 => "SIGTERM",
        _ => "a signal",
    }
}

impl Error {
    /// For `map_err`: an I/O failure on `path`.
    pub fn io_at(path: &Path) -> impl FnOnce(std::io::Error) -> Error + use<> {
        let path = path.to_path_buf();
        move |source| Error::Io { path, source }
    }

    /// The process exit code for this error: 2 (bad input or a failure), 3 (diverged), or
    /// 128 + the signal number when stopped by a signal (the shell's convention).
    pub fn exit_code(&self) -> u8 {
        match self {
            Error::Diverged { .. } => 3,
            Error::Interrupted { signal, .. } | Error::StudyInterrupted { signal, .. } => {
                (128 + signal.clamp(&1, &127)) as u8
            }
            _ => 2,
        }
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
