//! `prediction.json` (`mosyn predict`): which take was continued, from where, with how much context.

use std::path::PathBuf;

/// What `mosyn predict` writes beside its continuations.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PredictionRecord {
    /// The input take's file.
    pub input: PathBuf,
    /// The take's name.
    pub take: String,
    /// Context frames (the ground truth's and every continuation's first frames).
    pub context: usize,
    /// Predicted frames.
    pub horizon: usize,
    /// Continuations.
    pub samples: usize,
    /// First frame of the context in the take.
    pub start: usize,
    /// Frames per second of the files.
    pub fps: f64,
}
