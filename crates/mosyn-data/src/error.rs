//! The one error type of `mosyn-data`: every failure names the file and, where it has one, the line and column.

use std::fmt;
use std::path::{Path, PathBuf};

/// A position inside a text file, both 1-based. `col` 0 means "the whole line".
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Location {
    /// 1-based line number.
    pub line: usize,
    /// 1-based column (byte offset in the line + 1); 0 when the error concerns the whole line.
    pub col: usize,
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.col == 0 {
            write!(f, "line {}", self.line)
        } else {
            write!(f, "line {}, column {}", self.line, self.col)
        }
    }
}

/// A problem found while parsing text, before it is tied to a file name.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{at}: {message}")]
pub struct ParseError {
    /// Where in the text.
    pub at: Location,
    /// What is wrong, in one line.
    pub message: String,
}

impl ParseError {
    /// A parse error at `line`/`col` (1-based; `col` 0 for the whole line).
    pub fn new(line: usize, col: usize, message: impl Into<String>) -> Self {
        Self { at: Location { line, col }, message: message.into() }
    }
}

/// Everything that can go wrong in `mosyn-data`.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Reading or writing a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// A text file does not follow its format.
    #[error("{}: {source}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// Where and what.
        source: ParseError,
    },
    /// A file is well formed but its content cannot be used as asked (wrong shape, unknown layout, ...).
    #[error("{}: {message}", path.display())]
    Invalid {
        /// The file (or folder).
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A request that does not fit the data (no file involved).
    #[error("{0}")]
    Usage(String),
}

impl Error {
    /// An [`Error::Io`] for `path`.
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        Error::Io { path: path.to_path_buf(), source }
    }

    /// An [`Error::Parse`] for `path`.
    pub fn parse(path: &Path, source: ParseError) -> Self {
        Error::Parse { path: path.to_path_buf(), source }
    }

    /// An [`Error::Invalid`] for `path`.
    pub fn invalid(path: &Path, message: impl Into<String>) -> Self {
        Error::Invalid { path: path.to_path_buf(), message: message.into() }
    }

    /// An [`Error::Usage`].
    pub fn usage(message: impl Into<String>) -> Self {
        Error::Usage(message.into())
    }
}

/// `Result` with [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
