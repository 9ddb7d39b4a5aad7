//! The trainer's one error type: what failed, naming the file when a file is involved.

use std::path::{Path, PathBuf};

/// A training, checkpoint or evaluation failure.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A configuration that does not validate (the trainer's or the model's), with the field and the reason.
    #[error("configuration: {0}")]
    Config(String),
    /// A file of the run folder that cannot be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// A file whose content cannot be parsed or used (JSON, safetensors).
    #[error("{}: {message}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// A checkpoint that does not belong to this run or model: a checksum, a tensor name, shape or dtype, or
    /// counters that do not match.
    #[error("{}: {message}", path.display())]
    Checkpoint {
        /// The checkpoint's file that does not match.
        path: PathBuf,
        /// What does not match.
        message: String,
    },
    /// Non-finite values where finite ones are needed: weights to be written or read, or too many non-finite
    /// training steps in a row.
    #[error("{0}")]
    NonFinite(String),
    /// A run that cannot start: no windows.
    #[error("{0}")]
    Run(String),
    /// The model's tensor computation (candle's error, which carries an ODE solver's failure too).
    #[error("{0}")]
    Model(#[from] candle_core::Error),
}

/// The trainer's result.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// A file whose content is wrong, from anything displayable.
    pub fn file(path: &Path, e: impl std::fmt::Display) -> Error {
        Error::File { path: path.to_path_buf(), message: e.to_string() }
    }

    /// A file that cannot be read or written.
    pub fn io(path: &Path, source: std::io::Error) -> Error {
        Error::Io { path: path.to_path_buf(), source }
    }

    /// A checkpoint file that does not match the run.
    pub fn checkpoint(path: &Path, message: impl std::fmt::Display) -> Error {
        Error::Checkpoint { path: path.to_path_buf(), message: message.to_string() }
    }
}

impl From<mosyn_data::Error> for Error {
    /// An I/O failure stays one (with its path); anything else names its file where it has one.
    fn from(e: mosyn_data::Error) -> Error {
        match e {
            mosyn_data::Error::Io { path, source } => Error::Io { path, source },
            other => Error::Run(other.to_string()),
        }
    }
}
