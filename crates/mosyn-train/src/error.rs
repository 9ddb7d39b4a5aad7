//! The trainer's one error type: what failed, naming the file when a file is involved.

use std::path::{Path, PathBuf};

/// A training, checkpoint or evaluation failure.
#[derive(Debug)]
pub enum Error {
    /// A configuration that does not validate (the trainer's or the model's), with the reason.
    Config(String),
    /// A file of the run folder that cannot be read, parsed or written.
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// A run that cannot go on: no windows, too many non-finite steps in a row, non-finite weights.
    Run(String),
    /// The model's tensor computation (candle's error, which carries an ODE solver's failure too).
    Model(candle_core::Error),
}

/// The trainer's result.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// A file error from anything displayable.
    pub fn file(path: &Path, e: impl std::fmt::Display) -> Error {
        Error::File { path: path.to_path_buf(), message: e.to_string() }
    }
}

impl std::fmt::Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Error::Config(m) => write!(f, "configuration: {m}"),
            Error::File { path, message } => write!(f, "{}: {message}", path.display()),
            Error::Run(m) => f.write_str(m),
            Error::Model(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Error::Model(e) => Some(e),
            _ => None,
        }
    }
}

impl From<candle_core::Error> for Error {
    fn from(e: candle_core::Error) -> Error {
        Error::Model(e)
    }
}
