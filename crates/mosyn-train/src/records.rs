//! What training reports: step and epoch records (the lines of `metrics.jsonl`) and evaluation results.

/// One logged training step.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StepRecord {
    /// `"step"`.
    pub kind: String,
    /// Global step (1-based: the number of steps taken including this one).
    pub step: usize,
    /// Epoch (0-based).
    pub epoch: usize,
    /// The loss minimised: `-(recon - kl_weight kl) / (frames dims)`.
    pub loss: f64,
    /// Reconstruction log-likelihood per frame-dimension.
    pub recon: f64,
    /// KL per band (nats per window).
    pub kl: Vec<f64>,
    /// The KL weight used.
    pub kl_weight: f64,
    /// The learning rate used.
    pub lr: f64,
    /// Global gradient norm before clipping.
    pub grad_norm: f64,
    /// ODE function evaluations of the step's forward pass (0 for models without an ODE).
    pub nfe: usize,
    /// Seconds since training (this process) started.
    pub seconds: f64,
    /// True when the step was skipped because the loss or gradient was not finite.
    pub skipped: bool,
}

/// Band ELBO and sequence ELBO of a set of windows.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EvalReport {
    /// Windows evaluated.
    pub windows: usize,
    /// Band ELBO (the paper's objective), nats per frame-dimension.
    pub band_elbo: f64,
    /// ELBO of the original windows under Eq. 4, nats per frame-dimension (comparable across models and band
    /// counts).
    pub sequence_elbo: f64,
    /// Per-band reconstruction log-likelihood, nats per window.
    pub band_recon: Vec<f64>,
    /// Per-band KL, nats per window.
    pub band_kl: Vec<f64>,
    /// Importance-weighted bound on `log p(x)` per frame-dimension, when computed.
    pub iwae: Option<f64>,
    /// Per band, the active latent units (posterior-mean variance over the data above 0.01), when the model
    /// reports its posterior means.
    #[serde(default)]
    pub active_units: Option<Vec<usize>>,
    /// Latent units per band (the denominator of `active_units`).
    #[serde(default)]
    pub latent_units: Option<usize>,
}

/// One finished epoch.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EpochRecord {
    /// `"epoch"`.
    pub kind: String,
    /// Epoch (0-based).
    pub epoch: usize,
    /// Global step at its end.
    pub step: usize,
    /// Mean training loss over the epoch's steps.
    pub train_loss: f64,
    /// Validation, when there are validation windows.
    pub valid: Option<EvalReport>,
    /// True when this epoch's validation is the best so far (its weights are in `model.safetensors`).
    pub best: bool,
    /// Seconds since training (this process) started.
    pub seconds: f64,
}

/// One line of `metrics.jsonl`: a step or an epoch.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(untagged)]
pub enum MetricsLine {
    /// A logged training step.
    Step(StepRecord),
    /// A finished epoch.
    Epoch(EpochRecord),
}

impl MetricsLine {
    /// The record one line holds (by its fields: a step's loss, an epoch's training loss).
    pub fn parse(line: &str) -> serde_json::Result<MetricsLine> {
        serde_json::from_str(line)
    }
}

/// What a run ends with (`summary.json`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrainSummary {
    /// Steps taken in total.
    pub steps: usize,
    /// Epochs completed.
    pub epochs: usize,
    /// Why training stopped.
    pub stopped: String,
    /// Final training windows' evaluation.
    pub train: EvalReport,
    /// Final validation windows' evaluation (with the best weights), if any.
    pub valid: Option<EvalReport>,
    /// The per-dimension Gaussian baseline (fitted to the training windows) on the validation windows, nats per
    /// frame-dimension: the sequence ELBO should beat it.
    pub valid_baseline: Option<f64>,
    /// Non-finite steps skipped.
    pub nonfinite_steps: usize,
    /// Seconds of training in this process.
    pub seconds: f64,
    /// Trainable parameters.
    pub parameters: usize,
    /// The shrinkage towards independent noise that the fit after training chose for the model's noise
    /// correlation (`mosyn_nn::NoiseCorrelation::fit`: 0 keeps the training windows' correlation, 1 drops it);
    /// `None` for models without one. Written only when set.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_shrinkage: Option<f64>,
}

/// Receives progress (the command line draws a progress bar from it); every method has a no-op default.
pub trait Observer {
    /// Training starts at `step` of `total` steps.
    fn on_start(&mut self, _step: usize, _total: usize) {}
    /// After every step (logged or not).
    fn on_step(&mut self, _record: &StepRecord) {}
    /// After every epoch.
    fn on_epoch(&mut self, _record: &EpochRecord) {}
}

/// An observer that ignores everything.
pub struct Quiet;

impl Observer for Quiet {}
