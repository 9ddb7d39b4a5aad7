//! The crate's one error type.

use std::path::PathBuf;

/// What can go wrong in an evaluation.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// `randint(low, high)` with `high <= low` (numpy raises too).
    #[error("randint: low {low} >= high {high}")]
    EmptyRange {
        /// Inclusive lower bound.
        low: i64,
        /// Exclusive upper bound.
        high: i64,
    },
    /// A test file too short for one window of context + horizon frames.
    #[error("{}: {frames} frames, fewer than the {needed} of one window", path.display())]
    TooShort {
        /// The file.
        path: PathBuf,
        /// Its frames (after downsampling).
        frames: usize,
        /// Context + horizon (+ 1: numpy's randint needs a nonempty range).
        needed: usize,
    },
    /// Rows of the wrong width for the benchmark's layout.
    #[error("{what}: {width} values a row, expected 3 root positions + 3 per joint")]
    Width {
        /// Which rows.
        what: String,
        /// Their width.
        width: usize,
    },
    /// Reading the data failed.
    #[error(transparent)]
    Data(#[from] mosyn_data::Error),
}
