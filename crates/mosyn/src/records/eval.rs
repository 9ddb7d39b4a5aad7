//! `eval.json` (`mosyn eval`): a run's test likelihoods and the Gaussian baseline on the same windows.

use std::path::PathBuf;

use mosyn_experiment::ModelKind;
use mosyn_train::EvalReport;

/// What `mosyn eval` writes.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EvalRecord {
    /// The run folder.
    pub run: PathBuf,
    /// The run's model.
    pub model: ModelKind,
    /// The run's band count.
    pub bands: usize,
    /// The split evaluated (`test`).
    pub split: String,
    /// The likelihoods.
    pub test: EvalReport,
    /// The per-dimension Gaussian of the training frames scored on the same windows, nats per
    /// frame-dimension (`None`: no training windows, or a file from before it was recorded).
    #[serde(default)]
    pub gaussian_baseline: Option<f64>,
}
